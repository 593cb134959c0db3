"""Model-based encoder objectives (our addition, ``model.loss.encoder=bound|search``): the
union-Bhattacharyya bound on each coding round's bit error rate, in place of the critic.

The paper trains the encoder through a critic that mimics the frozen decoder on noisy
neighbours of Z (Sec. 5 (5a)). On the Lucky Wheel that critic left the round codes no better
than random codebooks (README, "Reproducing the paper"): a decoder matched to the current code
scores every change of it as worse, so the encoder mostly learns to keep Z away from the
quantizer's thresholds. When T is known, a round's code can instead be scored directly.

At round tau, with the earlier blocks and the feedback fixed, the encoder's z^(tau) for each of
the 2^mu values v of block tau is a codebook of decision rules u_v(s, t). Value v drives the
MDP by P_v(s' | s, t) = T(s, u_v(s, t), s'). The Bhattacharyya coefficient of the state paths
of v and w from the round's start state s_0,

    B(v, w) = sum over paths of prod_t sqrt(P_v(s_{t+1} | s_t, t) P_w(s_{t+1} | s_t, t)),

is a forward recursion over states and bounds P(ML prefers w to v). So, with h(v, w) the
fraction of the mu bits in which v and w differ,

    J = (1 / 2^mu) sum_v sum_{w != v} h(v, w) B(v, w)

bounds the round's bit error rate under ML decoding (union bound). On a BEC(e) state, as on
every Lucky Wheel state, B = e^d with d the Hamming distance of the rules played.

``bound``: J of the hard code, with the gradient of its relaxation (the quantizer's soft
one-hot, temperature ``model.loss.gamma``; straight-through). ``search`` adds greedy flips of the
hard code's entries, each the one that lowers J most (exact gains by a forward-backward pass), and
a cross-entropy that pulls just the flipped entries to the centres of their new quantizer bins
(the training loss: coder/objective.py; the same sums on T's support: coder/support.py).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from act2comm.bits import all_values
from act2comm.coder.encoder import Encoder


def round_codebooks(
    encoder: Encoder, message: torch.Tensor, feedback: torch.Tensor | None, tau: int
) -> torch.Tensor:
    """z^(tau) for every value of block tau, the other blocks and the feedback as given:
    message (N, l, mu) in +-1 -> (N, 2^mu, |S|, mu / R)."""
    spec = encoder.spec
    V = spec.n_symbols
    variants = message[:, None, : tau + 1].repeat(1, V, 1, 1)
    variants[:, :, tau] = 2.0 * all_values(spec.mu, message.device).float() - 1.0
    N = message.shape[0]
    fb = None if feedback is None else feedback[:, None, : tau + 1].expand(-1, V, -1, -1)
    z = encoder.beliefs(
        variants.reshape(N * V, tau + 1, spec.mu),
        None if fb is None else fb.reshape(N * V, tau + 1, -1),
        [tau],
    )
    return z.reshape(N, V, *z.shape[-2:])


def bit_fractions(mu: int) -> torch.Tensor:
    """h(v, w): the fraction of the mu bits in which values v and w differ, (2^mu, 2^mu)."""
    bits = all_values(mu)
    return (bits[:, None] != bits[None]).float().mean(-1)


def transition_kernels(pi: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """P_v(s' | s, t) = sum_x pi_v(x | s, t) T(s, x, s'): pi (N, V, S, n, X) -> (N, V, n, S, S)."""
    return torch.einsum("nvstx,sxy->nvtsy", pi, T)


def pair_kernels(P: torch.Tensor) -> torch.Tensor:
    """K_t(s, s') = sqrt(P_v(s'|s,t) P_w(s'|s,t)) for every pair: (N, V, n, S, S) ->
    (N, V, V, n, S, S). The floor keeps sqrt's gradient finite."""
    return (P[:, :, None] * P[:, None]).clamp_min(1e-30).sqrt()


def start_rows(s0: torch.Tensor, S: int, dtype: torch.dtype) -> torch.Tensor:
    """The round's start: state indices (N,) as one-hot rows, or distributions (N, S) as given.
    B(v, w) and the round's reward are linear in the start distribution, so one row weighted
    by a distribution over start states gives their average over those states."""
    return F.one_hot(s0, S).to(dtype) if s0.dtype == torch.long else s0.to(dtype)


def forward_messages(K: torch.Tensor, s0: torch.Tensor) -> list[torch.Tensor]:
    """alpha_0 = e_{s0} (or the start distribution s0), alpha_{t+1}(s') = sum_s alpha_t(s)
    K_t(s, s'): n + 1 tensors (N, V, V, S); B(v, w) = sum_s alpha_n(s)."""
    N, V, _, n, S, _ = K.shape
    alpha = [start_rows(s0, S, K.dtype)[:, None, None].expand(N, V, V, S)]
    for t in range(n):
        alpha.append(torch.einsum("nvws,nvwsy->nvwy", alpha[-1], K[:, :, :, t]))
    return alpha


def backward_messages(K: torch.Tensor) -> list[torch.Tensor]:
    """beta_n = 1, beta_t(s) = sum_s' K_t(s, s') beta_{t+1}(s'): n + 1 tensors (N, V, V, S)."""
    n = K.shape[3]
    beta = [torch.ones_like(K[:, :, :, 0, :, 0])]
    for t in range(n - 1, -1, -1):
        beta.insert(0, torch.einsum("nvwsy,nvwy->nvws", K[:, :, :, t], beta[0]))
    return beta


def union_bound(B: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """J per round (N,) from B (N, V, V): (1/V) sum_v sum_{w != v} h(v, w) B(v, w)
    (h vanishes on the diagonal)."""
    return (B * h).sum(dim=(1, 2)) / B.shape[1]


def hard_bound(U: torch.Tensor, T: torch.Tensor, s0: torch.Tensor, h: torch.Tensor):
    """J of hard codebooks U (N, V, S, n), from start states s0 (N,)."""
    P = transition_kernels(F.one_hot(U, T.shape[1]).to(T.dtype), T)
    return union_bound(forward_messages(pair_kernels(P), s0)[-1].sum(-1), h)


def flip_gains(U: torch.Tensor, T: torch.Tensor, s0: torch.Tensor, h: torch.Tensor):
    """J of U (N, V, S, n) and its exact change when one entry u_v(s, t) becomes action x:
    ((N,), (N, V, S, n, X)), zero for the entry's own action.

    B(v, w) is linear in each row s of K_t (a path is in one state at t), so the change of
    that row changes it by alpha_t(s) (K'_t(s, .) - K_t(s, .)) beta_{t+1}; J counts the pair
    twice, (v, w) and (w, v)."""
    X = T.shape[1]
    P = transition_kernels(F.one_hot(U, X).to(T.dtype), T)  # (N, V, n, S, S)
    K = pair_kernels(P)
    alpha, beta = forward_messages(K, s0), backward_messages(K)
    A = torch.stack(alpha[:-1], dim=3)  # (N, V, V, n, S): alpha_t(s)
    Bt = torch.stack(beta[1:], dim=3)  # (N, V, V, n, S'): beta_{t+1}(s')
    # K'_t(s, s') with v's action at (s, t) set to x: sqrt(T(s, x, s') P_w(s' | s, t))
    K_new = (T[None, None, None] * P[:, :, :, :, None, :]).clamp_min(1e-30).sqrt()  # (N,W,n,S,X,S)
    new = torch.einsum("nwtsxy,nvwty->nvwtsx", K_new, Bt)
    old = torch.einsum("nvwtsy,nvwty->nvwts", K, Bt)[..., None]
    dB = A[..., None] * (new - old)  # (N, V, W, n, S, X)
    V = U.shape[1]
    dJ = 2.0 / V * torch.einsum("nvwtsx,vw->nvtsx", dB, h)
    return union_bound(alpha[-1].sum(-1), h), dJ.permute(0, 1, 3, 2, 4)  # (N, V, S, n, X)


def reward_gains(U: torch.Tensor, T: torch.Tensor, r: torch.Tensor, s0: torch.Tensor):
    """The round's mean reward per step and its exact change when one entry u_v(s, t) of U
    (N, V, S, n) becomes action x: ((N,), (N, V, S, n, X)), the mean over the V values.

    With p_t the state distribution at step t under value v's rules (p_0 = e_{s0}) and G_t
    the reward to go, G_t(s) = r(s, u_v(s, t)) + sum_s' P_v(s' | s, t) G_{t+1}(s'), G_n = 0,
    value v earns G_0(s0) / n per step; setting u_v(s, t) = x changes that by
    p_t(s) [r(s, x) - r(s, u) + sum_s' (T(s, x, s') - P_v(s' | s, t)) G_{t+1}(s')] / n."""
    N, V, S, n = U.shape
    P = transition_kernels(F.one_hot(U, T.shape[1]).to(T.dtype), T)  # (N, V, n, S, S)
    played = r[torch.arange(S, device=U.device)[:, None], U]  # (N, V, S, n): r(s, u_v(s, t))
    p = [start_rows(s0, S, T.dtype)[:, None].expand(N, V, S)]
    for t in range(n - 1):
        p.append(torch.einsum("nvs,nvsy->nvy", p[-1], P[:, :, t]))
    G = [torch.zeros(N, V, S, dtype=T.dtype, device=T.device)]  # G_n
    for t in range(n - 1, -1, -1):
        G.insert(0, played[..., t] + torch.einsum("nvsy,nvy->nvs", P[:, :, t], G[0]))
    p_t, G_next = torch.stack(p, dim=3), torch.stack(G[1:], dim=3)  # (N, V, S, n)
    ahead = torch.einsum("sxy,nvyt->nvstx", T, G_next)  # sum_s' T(s, x, s') G_{t+1}(s')
    here = torch.einsum("nvtsy,nvyt->nvst", P, G_next)[..., None]
    change = r[None, None, :, None, :] - played[..., None] + ahead - here
    mean = torch.einsum("ns,nvs->n", p[0][:, 0], G[0]) / (n * V)
    return mean, p_t[..., None] * change / (n * V)
