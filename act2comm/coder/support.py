"""The code search's exact bound and reward gains (coder/bound.py) on the support of T (ours).

The dense forms hold a pair kernel K_t(s, s') for every (s, s'): values^2 x steps x S^2
numbers, 2.4 GB at 256 states and mu = 3. A real MDP reaches few states from each one (Taxi:
about 9000 of its 250000 (s, s') pairs, terminal restarts included), and every sum over s' in
coder/bound.py runs only over the s' that some action of s reaches. :class:`Edges` lists those
pairs e = (s, s') with T(s, x, s') for every action x, and the functions here are bound.py's
forward-backward recursions with each (S, S) matrix-vector product written as a sum over the
edges (``index_add_``), so time and memory grow with the edges, not with S^2.

:func:`search_form` picks the form: the edges where they are at most ``SPARSE_FRACTION`` of
S^2, else the dense tensor, on which every function here is bound.py's own (the paper's
MDPs keep their dense search, number for number). The sums run in another order, so the two
forms agree to rounding, not bit for bit (tests/test_support.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy import sparse

from act2comm.coder import bound

SPARSE_FRACTION = 1 / 16  # edges / S^2 at or below which the edge form is used


@dataclass(frozen=True)
class Edges:
    """The (s, s') pairs some action reaches, sorted by s: ``src``, ``dst`` (E,) and
    ``T_e`` (E, X) = T(src, x, dst). ``shape`` and ``dtype`` are those of the dense T."""

    src: torch.Tensor
    dst: torch.Tensor
    T_e: torch.Tensor
    n_states: int

    @classmethod
    def of(cls, T: torch.Tensor) -> Edges:
        src, dst = torch.nonzero(T.sum(1) > 0, as_tuple=True)  # row-major: sorted by src
        return cls(src, dst, T[src, :, dst], T.shape[0])

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.n_states, self.T_e.shape[1], self.n_states)

    @property
    def dtype(self) -> torch.dtype:
        return self.T_e.dtype

    def played(self, U: torch.Tensor) -> torch.Tensor:
        """P_v(dst | src, t) on the edges for hard codebooks U (N, V, S, n): (N, V, n, E)."""
        actions = U[:, :, self.src].transpose(2, 3)  # (N, V, n, E): u_v(src, t)
        return self.T_e[torch.arange(len(self.src)), actions]

    def into(self, index: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
        """sum over the edges of ``values`` (..., E) into their ``index`` state: (..., S)."""
        out = values.new_zeros(values.shape[:-1] + (self.n_states,))
        return out.index_add_(-1, index, values)


def search_form(T: torch.Tensor) -> torch.Tensor | Edges:
    """T as the search uses it: its :class:`Edges` where they are few, else T itself."""
    edges = Edges.of(T)
    return edges if len(edges.src) <= SPARSE_FRACTION * T.shape[0] ** 2 else T


def _pairs(P: torch.Tensor) -> torch.Tensor:
    """bound.pair_kernels on the edges: (N, V, n, E) -> (N, V, V, n, E)."""
    return (P[:, :, None] * P[:, None]).clamp_min(1e-30).sqrt()


def _forward(G: Edges, K: torch.Tensor, s0: torch.Tensor) -> list[torch.Tensor]:
    """bound.forward_messages: alpha_{t+1}(s') = sum_s alpha_t(s) K_t(s, s')."""
    N, V, _, n, _ = K.shape
    alpha = [bound.start_rows(s0, G.n_states, K.dtype)[:, None, None].expand(N, V, V, -1)]
    for t in range(n):
        alpha.append(G.into(G.dst, alpha[-1][..., G.src] * K[:, :, :, t]))
    return alpha


def _backward(G: Edges, K: torch.Tensor) -> list[torch.Tensor]:
    """bound.backward_messages: beta_t(s) = sum_s' K_t(s, s') beta_{t+1}(s')."""
    N, V, _, n, _ = K.shape
    beta = [K.new_ones(N, V, V, G.n_states)]
    for t in range(n - 1, -1, -1):
        beta.insert(0, G.into(G.src, K[:, :, :, t] * beta[0][..., G.dst]))
    return beta


def hard_bound(U: torch.Tensor, T: torch.Tensor | Edges, s0: torch.Tensor, h: torch.Tensor):
    """bound.hard_bound in either form."""
    if not isinstance(T, Edges):
        return bound.hard_bound(U, T, s0, h)
    return bound.union_bound(_forward(T, _pairs(T.played(U)), s0)[-1].sum(-1), h)


def flip_gains(U: torch.Tensor, T: torch.Tensor | Edges, s0: torch.Tensor, h: torch.Tensor):
    """bound.flip_gains in either form: J (N,) and its change (N, V, S, n, X) when one entry
    u_v(s, t) becomes x, the sums over s' on the edges of s."""
    if not isinstance(T, Edges):
        return bound.flip_gains(U, T, s0, h)
    G, V = T, U.shape[1]
    P = G.played(U)  # (N, V, n, E)
    K = _pairs(P)
    alpha, beta = _forward(G, K, s0), _backward(G, K)
    # D_t(e) = h(v, w) alpha_t(src) beta_{t+1}(dst): bound.flip_gains' dB summed over w with
    # h, the sum over w taken before the sum over the edges of src (no V x W x E x X tensor)
    A = torch.stack(alpha[:-1], dim=3)[..., G.src]  # (N, V, W, n, E)
    D = h[:, :, None, None] * A * torch.stack(beta[1:], dim=3)[..., G.dst]
    # K'_t(s, s') with v's action at (s, t) set to x: sqrt(T(s, x, s') P_w(s' | s, t))
    K_new = (G.T_e.T * P[..., None, :]).clamp_min(1e-30).sqrt()  # (N, W, n, X, E)
    paths = sum(D[:, :, w, :, None] * K_new[:, None, w] for w in range(V))
    new = G.into(G.src, paths)  # (N, V, n, X, S)
    old = G.into(G.src, (D * K).sum(2))[:, :, :, None]  # (N, V, n, 1, S)
    dJ = 2.0 / V * (new - old)
    return bound.union_bound(alpha[-1].sum(-1), h), dJ.permute(0, 1, 4, 2, 3)


def reward_gains(U: torch.Tensor, T: torch.Tensor | Edges, r: torch.Tensor, s0: torch.Tensor):
    """bound.reward_gains in either form: the round's mean reward per step (N,) and its
    change (N, V, S, n, X) when one entry u_v(s, t) becomes x."""
    if not isinstance(T, Edges):
        return bound.reward_gains(U, T, r, s0)
    G, (N, V, S, n) = T, U.shape
    P = G.played(U)  # (N, V, n, E)
    played = r[torch.arange(S, device=U.device)[:, None], U]  # (N, V, S, n): r(s, u_v(s, t))
    p = [bound.start_rows(s0, S, G.dtype)[:, None].expand(N, V, S)]
    for t in range(n - 1):
        p.append(G.into(G.dst, p[-1][..., G.src] * P[:, :, t]))
    togo = [played.new_zeros(N, V, S)]  # G_n
    for t in range(n - 1, -1, -1):
        togo.insert(0, played[..., t] + G.into(G.src, P[:, :, t] * togo[0][..., G.dst]))
    p_t = torch.stack(p, dim=3)  # (N, V, S, n)
    next_e = torch.stack(togo[1:], dim=2)[..., G.dst]  # (N, V, n, E): G_{t+1}(dst)
    ahead = G.into(G.src, (G.T_e * next_e[..., None]).movedim(-1, -2))  # (N, V, n, X, S)
    here = G.into(G.src, P * next_e)  # (N, V, n, S)
    change = (
        r[None, None, :, None, :]
        - played[..., None]
        + ahead.permute(0, 1, 4, 2, 3)
        - here.transpose(2, 3)[..., None]
    )
    mean = torch.einsum("ns,nvs->n", p[0][:, 0], togo[0]) / (n * V)
    return mean, p_t[..., None] * change / (n * V)


def mean_round_product(per_start: torch.Tensor, T: torch.Tensor | Edges) -> torch.Tensor:
    """mean_v prod_t P_v(t) for codebooks (A, V, S, n): (A, S, S). In the edge form each
    P_v(t) is a sparse matrix (scipy.sparse: its products stay sparse), dense only at the end."""
    if not isinstance(T, Edges):
        X = T.shape[1]
        P = bound.transition_kernels(torch.nn.functional.one_hot(per_start, X).to(T.dtype), T)
        M = P[:, :, 0]
        for t in range(1, P.shape[2]):
            M = M @ P[:, :, t]
        return M.mean(1)
    P, S = T.played(per_start).numpy(), T.n_states  # (A, V, n, E)
    edges = (T.src.numpy(), T.dst.numpy())
    A, V, n, _ = P.shape
    M = np.zeros((A, S, S))
    for a, v in np.ndindex(A, V):
        product = sparse.csr_matrix((P[a, v, 0], edges), shape=(S, S))
        for t in range(1, n):
            product = product @ sparse.csr_matrix((P[a, v, t], edges), shape=(S, S))
        M[a] += product.toarray() / V
    return torch.from_numpy(M)
