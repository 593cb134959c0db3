"""Multi-head self-attention over short sequences as one compiled loop (numba), forward and
backward: softmax(q k^T / sqrt(d_h)) v per head (Vaswani et al., eq. 1), keys that are
``hidden`` left out, and with ``causal`` the keys after each query too.

The coder's sequences have one row per coding round (4 at k = 12, mu = 3). At that length
torch's batched matrix products, the softmax over 4 keys and the head reshapes (copies of
the (N, h, L, d_h) layouts) took more time than every linear layer of the transformer: each
makes a pass over tensors larger than the cache for a few operations per number. The loop
reads one sequence's q, k, v from the (N, L, 3d) output of the input projection, keeps its
scores in registers and writes (N, L, d) rows ready for the output projection: one pass in,
one pass out. The messages of a batch are independent, so it runs over them in parallel
(as many threads as torch, :func:`act2comm.runtime.compiled.threads`). ``tests/test_fast_paths.py``
checks it against the tensor form, and its gradient with ``gradcheck``.

The loop's work per query grows with the sequence: beyond ``SHORT`` rows (8; 32 at k = 128,
mu = 4) torch's fused ``scaled_dot_product_attention`` is faster (2 to 3 times at 32 rows,
forward and backward, one thread) and runs instead.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from numba import njit, prange

from act2comm.runtime.compiled import threads

SHORT = 8  # the longest sequence the compiled loop runs; longer ones go to torch's kernel


@njit(parallel=True, cache=True)
def _forward(qkv, hidden, causal, heads, scale, out, p):  # pragma: no cover (compiled)
    """qkv (N, L, 3d) = [q | k | v], head j in columns j d_h ... (j + 1) d_h - 1 of each;
    hidden (N, L) bool (keys left out); causal: query i sees keys t <= i only; -> out
    (N, L, d), p (N, h, L, L) the weights."""
    N, L, d = out.shape
    dh = d // heads
    for n in prange(N):
        for j in range(heads):
            q0, k0, v0 = j * dh, d + j * dh, 2 * d + j * dh
            for i in range(L):
                top = -np.inf
                for t in range(L):
                    if hidden[n, t] or (causal and t > i):
                        p[n, j, i, t] = -np.inf
                        continue
                    s = 0.0
                    for c in range(dh):
                        s += (qkv[n, i, q0 + c] * scale) * qkv[n, t, k0 + c]
                    p[n, j, i, t] = s
                    top = max(top, s)
                total = 0.0
                for t in range(L):
                    e = np.exp(p[n, j, i, t] - top)
                    p[n, j, i, t] = e
                    total += e
                for t in range(L):
                    p[n, j, i, t] /= total
                for c in range(dh):
                    o = 0.0
                    for t in range(L):
                        o += p[n, j, i, t] * qkv[n, t, v0 + c]
                    out[n, i, j * dh + c] = o


@njit(parallel=True, cache=True)
def _backward(qkv, p, grad_out, heads, scale, grad_qkv):  # pragma: no cover (compiled)
    """The gradient of :func:`_forward` with respect to qkv: with s_it = scale q_i . k_t,
    dv_t = sum_i p_it do_i, dp_it = do_i . v_t, ds_it = p_it (dp_it - sum_t' p_it' dp_it'),
    dq_i = scale sum_t ds_it k_t, dk_t = scale sum_i ds_it q_i (keys left out have p = 0)."""
    N, L, d = grad_out.shape
    dh = d // heads
    for n in prange(N):
        g = grad_qkv[n]
        g[:] = 0.0
        dp = np.empty(L)
        for j in range(heads):
            q0, k0, v0 = j * dh, d + j * dh, 2 * d + j * dh
            for i in range(L):
                inner = 0.0
                for t in range(L):
                    w = p[n, j, i, t]
                    s = 0.0
                    for c in range(dh):
                        do = grad_out[n, i, j * dh + c]
                        g[t, v0 + c] += w * do
                        s += do * qkv[n, t, v0 + c]
                    dp[t] = s
                    inner += w * s
                for t in range(L):
                    ds = p[n, j, i, t] * (dp[t] - inner) * scale
                    if ds != 0.0:
                        for c in range(dh):
                            g[i, q0 + c] += ds * qkv[n, t, k0 + c]
                            g[t, k0 + c] += ds * qkv[n, i, q0 + c]


class _Attention(torch.autograd.Function):
    @staticmethod
    def forward(ctx, qkv, hidden, causal, heads):
        N, L, three_d = qkv.shape
        d = three_d // 3
        scale = (d // heads) ** -0.5
        out = qkv.new_empty((N, L, d))
        p = qkv.new_empty((N, heads, L, L))
        threads()
        _forward(qkv.numpy(), hidden.numpy(), causal, heads, scale, out.numpy(), p.numpy())
        ctx.save_for_backward(qkv, p)
        ctx.heads, ctx.scale = heads, scale
        return out

    @staticmethod
    def backward(ctx, grad_out):
        qkv, p = ctx.saved_tensors
        grad = torch.empty_like(qkv)
        threads()
        _backward(
            qkv.numpy(),
            p.numpy(),
            grad_out.contiguous().numpy(),
            ctx.heads,
            ctx.scale,
            grad.numpy(),
        )
        return grad, None, None, None


def self_attention(
    qkv: torch.Tensor, heads: int, hidden: torch.Tensor | None, causal: bool = False
) -> torch.Tensor:
    """qkv (N, L, 3d), the input projection's output; hidden (N, L) bool or None; causal:
    each row attends to itself and the rows before it only -> the heads' outputs
    concatenated, (N, L, d), before the output projection."""
    N, L, _ = qkv.shape
    if L > SHORT:
        return _fused(qkv, heads, hidden, causal)
    if hidden is None:
        hidden = torch.zeros((N, L), dtype=torch.bool, device=qkv.device)
    return _Attention.apply(qkv.contiguous(), hidden.contiguous(), causal, heads)


def _fused(qkv: torch.Tensor, heads: int, hidden: torch.Tensor | None, causal: bool):
    """:func:`self_attention` by torch's fused kernel (long sequences)."""
    N, L, three_d = qkv.shape
    d = three_d // 3
    q, k, v = qkv.view(N, L, 3, heads, d // heads).permute(2, 0, 3, 1, 4)  # (N, h, L, d_h)
    seen = None if hidden is None else ~hidden[:, None, None, :]  # (N, 1, 1, L): keys taken
    if seen is not None and causal:
        seen = seen & torch.ones(L, L, dtype=torch.bool, device=qkv.device).tril()
    o = F.scaled_dot_product_attention(q, k, v, attn_mask=seen, is_causal=causal and seen is None)
    return o.transpose(1, 2).reshape(N, L, d)
