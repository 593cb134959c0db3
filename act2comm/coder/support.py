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
import torch.nn.functional as F
from scipy import sparse

from act2comm.coder import bound

SPARSE_FRACTION = 1 / 4  # edges / S^2 at or below which the edge form is used (act2comm bench
# search: 2.9x faster than Full at 256 x 5 with 4 successors a row, 7.6% of S^2; at 8, 15%,
# the two were within the machine's noise; at 28% Full was 1.7x faster)
DENSE_ROWS = 1 << 17  # S x E up to which Edges.round_product carries dense rows
PAPER_STATES = 32  # MDPs of at most this many states keep coder/bound.py's own dense search


@dataclass(frozen=True)
class Edges:
    """The (s, s') pairs some action reaches, sorted by s: ``src``, ``dst`` (E,) and
    ``T_x`` (X, E) = T(src, x, dst). ``shape``, ``dtype`` and ``device`` are those of the dense T.
    Values on the edges have one trailing axis E."""

    src: torch.Tensor
    dst: torch.Tensor
    T_x: torch.Tensor
    n_states: int

    @classmethod
    def of(cls, T: torch.Tensor) -> Edges:
        src, dst = torch.nonzero(T.sum(1) > 0, as_tuple=True)  # row-major: sorted by src
        return cls(src, dst, T[src, :, dst].T.contiguous(), T.shape[0])

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.n_states, self.T_x.shape[0], self.n_states)

    @property
    def dtype(self) -> torch.dtype:
        return self.T_x.dtype

    @property
    def device(self) -> torch.device:
        return self.T_x.device

    def played(self, U: torch.Tensor) -> torch.Tensor:
        """P_v(dst | src, t) on the edges for hard codebooks U (N, V, S, n): (N, V, n, E)."""
        actions = U[:, :, self.src].transpose(2, 3)  # (N, V, n, E): u_v(src, t)
        return self.T_x[actions, torch.arange(len(self.src))]

    def mixed(self, pi: torch.Tensor) -> torch.Tensor:
        """P_v(dst | src, t) = sum_x pi_v(x | src, t) T(src, x, dst) on the edges for
        stochastic codebooks pi (N, V, S, n, X): (N, V, n, E)."""
        return torch.einsum("nvetx,xe->nvte", pi[:, :, self.src], self.T_x)

    def at_src(self, x: torch.Tensor) -> torch.Tensor:
        """x(src) on the edges for x (..., S)."""
        return x[..., self.src]

    def at_dst(self, x: torch.Tensor) -> torch.Tensor:
        """x(dst) on the edges for x (..., S)."""
        return x[..., self.dst]

    def to_src(self, values: torch.Tensor) -> torch.Tensor:
        """sum over the edges of each src of ``values`` on the edges: (..., S)."""
        out = values.new_zeros(values.shape[:-1] + (self.n_states,))
        return out.index_add_(-1, self.src, values)

    def to_dst(self, values: torch.Tensor) -> torch.Tensor:
        """sum over the edges into each dst of ``values`` on the edges: (..., S)."""
        out = values.new_zeros(values.shape[:-1] + (self.n_states,))
        return out.index_add_(-1, self.dst, values)

    def push(self, x: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
        """sum_s x(s) M(s, s') for x (..., S) and M on the edges: (..., S)."""
        return self.to_dst(self.at_src(x) * M)

    def pull(self, M: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """sum_s' M(s, s') x(s') for M on the edges and x (..., S): (..., S)."""
        return self.to_src(M * self.at_dst(x))

    def weigh(self, D: torch.Tensor, M_x: torch.Tensor) -> torch.Tensor:
        """sum_s' D(s, s') M_x(x, s, s') for D and M_x (X, edges) on the edges: (..., X, S)."""
        return self.to_src(D[..., None, :] * M_x)

    def ahead(self, x: torch.Tensor) -> torch.Tensor:
        """sum_s' T(s, a, s') x(s') for every action a, x (..., S): (..., X, S)."""
        return self.to_src(self.T_x * self.at_dst(x)[..., None, :])

    def round_product(self, P: torch.Tensor) -> torch.Tensor:
        """mean_v prod_t P_v(t) from P (A, V, n, edges): (A, S, S). Up to ``DENSE_ROWS``
        numbers S x E, every start's row is pushed along the steps at once (one batched push
        a step: values x steps x S x E work); above it each P_v(t) is a sparse matrix
        (scipy.sparse: products of few edges stay sparse, and S x S rows would not), dense
        only at the end. The sparse loop makes values x steps products, each some 0.5 ms of
        Python and scipy, which dominated a search at mu = 6 on 27 states."""
        A, V, n, _ = P.shape
        S = self.n_states
        if S * len(self.src) <= DENSE_ROWS:
            rows = torch.eye(S, dtype=P.dtype).expand(A, V, S, S)
            for t in range(n):
                rows = self.push(rows, P[:, :, t, None])
            return rows.mean(1)
        P, edges = P.numpy(), (self.src.numpy(), self.dst.numpy())
        M = np.zeros((A, S, S))
        for a, v in np.ndindex(A, V):
            product = sparse.csr_matrix((P[a, v, 0], edges), shape=(S, S))
            for t in range(1, n):
                product = product @ sparse.csr_matrix((P[a, v, t], edges), shape=(S, S))
            M[a] += product.toarray() / V
        return torch.from_numpy(M)


class Full(Edges):
    """Every (s, s') pair, values on them as two trailing axes (S, S): the edge form's sums
    become reductions and its gathers broadcasts (the edge form on a dense T of many states)."""

    @classmethod
    def of(cls, T: torch.Tensor) -> Full:
        S = T.shape[0]
        pairs = torch.arange(S).repeat_interleave(S), torch.arange(S).repeat(S)
        return cls(*pairs, T.permute(1, 0, 2).contiguous(), S)

    def played(self, U: torch.Tensor) -> torch.Tensor:
        """P_v(s' | s, t) for U (N, V, S, n): (N, V, n, S, S)."""
        return self.T_x[U.transpose(2, 3), torch.arange(self.n_states)]

    def mixed(self, pi: torch.Tensor) -> torch.Tensor:
        return torch.einsum("nvstx,xsy->nvtsy", pi, self.T_x)

    def at_src(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., :, None]

    def at_dst(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., None, :]

    def to_src(self, values: torch.Tensor) -> torch.Tensor:
        return values.sum(-1)

    def to_dst(self, values: torch.Tensor) -> torch.Tensor:
        return values.sum(-2)

    def push(self, x: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
        return (x[..., None, :] @ M)[..., 0, :]

    def pull(self, M: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return (M @ x[..., None])[..., 0]

    def weigh(self, D: torch.Tensor, M_x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("...sy,xsy->...xs", D, M_x)

    def ahead(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("xsy,...y->...xs", self.T_x, x)

    def round_product(self, P: torch.Tensor) -> torch.Tensor:
        return _chain(P)


def search_form(T: torch.Tensor | Edges) -> torch.Tensor | Edges:
    """T as the search uses it: itself on at most ``PAPER_STATES`` states (the paper's MDPs:
    coder/bound.py's dense forms, whose rounding their results were found with), else its
    :class:`Edges` where they are at most ``SPARSE_FRACTION`` of S^2, else :class:`Full`."""
    if isinstance(T, Edges) or T.shape[0] <= PAPER_STATES:
        return T
    edges = Edges.of(T)
    return edges if len(edges.src) <= SPARSE_FRACTION * T.shape[0] ** 2 else Full.of(T)


def pair_keys(T: torch.Tensor) -> torch.Tensor | None:
    """The support's (s, s') pairs as sorted keys s |S| + s' where :func:`search_form` takes
    the edge form, else None (every pair): the pairs decoder's lookup (coder/decoder.py)."""
    G = search_form(T)
    return G.src * G.n_states + G.dst if type(G) is Edges else None


def search_bytes(N: int, V: int, n: int, T: torch.Tensor | Edges, item: int, grad: bool) -> int:
    """About the peak bytes of one round's bound and flip gains for N codebooks of V values
    over n steps in T's form, ``item`` bytes a number; ``grad``: with the autograd graph of
    the straight-through bound (the training loss). An estimate, for the refusal before a run
    (training/memory.py); the factors count the tensors alive at once."""
    S, X = T.shape[0], T.shape[1]
    if not isinstance(T, Edges):  # bound.py: K, K_new and the gains' einsum output
        numbers = 3 * N * V * V * n * S * S + N * V * n * S * X * S + N * V * V * n * S * X
        return item * (numbers + (2 * N * V * V * n * S * S if grad else 0))
    P, E = V * (V - 1) // 2, len(T.src)
    numbers = 2 * N * P * (n + 1) * S + 2 * N * P * E + N * V * (X + n) * E
    return item * (numbers + (3 * N * P * n * E if grad else 0))


def _kernel(root: torch.Tensor, t: int) -> torch.Tensor:
    """K_t(s, s') = sqrt(P_v(s'|s, t)) sqrt(P_w(s'|s, t)) (bound.pair_kernels) on the edges,
    for the pairs v < w only (B(v, w) = B(w, v), and h(v, v) = 0), from root = sqrt(P)
    (N, V, n, E): (N, pairs, E). Made one step at a time, never for all steps at once."""
    v, w = torch.triu_indices(root.shape[1], root.shape[1], 1)
    return root[:, v, t] * root[:, w, t]


def _forward(G: Edges, root: torch.Tensor, s0: torch.Tensor, kernel=None) -> list[torch.Tensor]:
    """bound.forward_messages for the pairs v < w: alpha_{t+1}(s') = sum_s alpha_t(s) K_t(s, s'),
    n + 1 tensors (N, pairs, S); ``kernel``: K_t (N, pairs, E) from t (default: _kernel)."""
    N, V, n = root.shape[:3]
    kernel = kernel or (lambda t: _kernel(root, t))
    start = bound.start_rows(s0, G.n_states, root.dtype)[:, None]
    alpha = [start.expand(N, V * (V - 1) // 2, -1)]
    for t in range(n):
        alpha.append(G.push(alpha[-1], kernel(t)))
    return alpha


def _backward(G: Edges, root: torch.Tensor) -> list[torch.Tensor]:
    """bound.backward_messages for the pairs v < w: beta_t(s) = sum_s' K_t(s, s')
    beta_{t+1}(s'), n + 1 tensors (N, pairs, S)."""
    N, V, n = root.shape[:3]
    beta = [root.new_ones(N, V * (V - 1) // 2, G.n_states)]
    for t in range(n - 1, -1, -1):
        beta.insert(0, G.pull(_kernel(root, t), beta[0]))
    return beta


def _union_bound(B: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """bound.union_bound from B of the pairs v < w (N, pairs): each pair counts twice."""
    v, w = torch.triu_indices(h.shape[0], h.shape[0], 1)
    return 2.0 * (B * h[v, w]).sum(1) / h.shape[0]


def hard_bound(U: torch.Tensor, T: torch.Tensor | Edges, s0: torch.Tensor, h: torch.Tensor):
    """bound.hard_bound in either form."""
    if not isinstance(T, Edges):
        return bound.hard_bound(U, T, s0, h)
    return _union_bound(_forward(T, T.played(U).sqrt(), s0)[-1].sum(-1), h)


def straight_through_bound(
    U: torch.Tensor, soft: torch.Tensor | None, T: torch.Tensor | Edges, s0, h: torch.Tensor
) -> torch.Tensor:
    """J per codebook (N,) of hard codebooks U (N, V, S, n) from s0, with the gradient of J at
    the soft actions ``soft`` (N, V, S, n, X) where given: straight-through at the pair
    kernels, K = K_hard + K_soft - K_soft.detach() (the search loss's, coder/objective.py)."""
    if not isinstance(T, Edges):
        X = T.shape[1]
        K = bound.pair_kernels(bound.transition_kernels(F.one_hot(U, X).to(T.dtype), T))
        if soft is not None:
            K_soft = bound.pair_kernels(bound.transition_kernels(soft, T))
            K = K + K_soft - K_soft.detach()
        return bound.union_bound(bound.forward_messages(K, s0)[-1].sum(-1), h)
    root = T.played(U).sqrt()
    if soft is None:
        return _union_bound(_forward(T, root, s0)[-1].sum(-1), h)
    P_soft = T.mixed(soft)
    root_soft = P_soft.clamp_min(1e-30).sqrt()  # the floor keeps sqrt's gradient finite

    def kernel(t):
        K_soft = _kernel(root_soft, t)
        return _kernel(root, t) + K_soft - K_soft.detach()

    return _union_bound(_forward(T, root, s0, kernel)[-1].sum(-1), h)


def flip_gains(U: torch.Tensor, T: torch.Tensor | Edges, s0: torch.Tensor, h: torch.Tensor):
    """bound.flip_gains in either form: J (N,) and its change (N, V, S, n, X) when one entry
    u_v(s, t) becomes x, the sums over s' on the edges of s.

    The edge form factors the kernels, sqrt(P_v P_w) = sqrt(P_v) sqrt(P_w): with
    D_t(e) = sum_w h(v, w) alpha_t(src) beta_{t+1}(dst) sqrt(P_w(dst | src, t)), the change
    is (2 / V) sum over the edges e of s of D_t(e) (sqrt T(s, x, dst) - sqrt P_v(dst | s, t)),
    bound.flip_gains' dB summed over w before the sum over s' (values x steps x E x X numbers
    where the dense form holds values^2 x steps x S^2 x X)."""
    if not isinstance(T, Edges):
        return bound.flip_gains(U, T, s0, h)
    G, V = T, U.shape[1]
    root = G.played(U).sqrt()  # (N, V, n, E): sqrt P_v(dst | src, t)
    alpha, beta = _forward(G, root, s0), _backward(G, root)
    root_T = G.T_x.sqrt()  # (X, E): sqrt T(src, x, dst)
    v, w = torch.triu_indices(V, V, 1)
    h_pairs = h[v, w].reshape(-1, *[1] * (root.dim() - 3))  # against the edge axes
    dJ = []
    for t in range(root.shape[2]):
        pair = h_pairs * G.at_src(alpha[t]) * G.at_dst(beta[t + 1])  # (N, pairs, E)
        D = torch.zeros_like(root[:, :, t]).index_add_(1, v, pair * root[:, w, t])
        D = D.index_add_(1, w, pair * root[:, v, t])  # (N, V, E): the sum over w of D_t
        dJ.append(G.weigh(D, root_T) - G.to_src(D * root[:, :, t])[:, :, None])  # (N,V,X,S)
    dJ = 2.0 / V * torch.stack(dJ, dim=2)  # (N, V, n, X, S)
    return _union_bound(alpha[-1].sum(-1), h), dJ.permute(0, 1, 4, 2, 3)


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
        p.append(G.push(p[-1], P[:, :, t]))
    togo = [played.new_zeros(N, V, S)]  # G_n
    for t in range(n - 1, -1, -1):
        togo.insert(0, played[..., t] + G.pull(P[:, :, t], togo[0]))
    p_t = torch.stack(p, dim=3)  # (N, V, S, n)
    togo_next = torch.stack(togo[1:], dim=2)  # (N, V, n, S): G_{t+1}
    ahead = G.ahead(togo_next)  # (N, V, n, X, S)
    here = G.pull(P, togo_next)  # (N, V, n, S)
    change = (
        r[None, None, :, None, :]
        - played[..., None]
        + ahead.permute(0, 1, 4, 2, 3)
        - here.transpose(2, 3)[..., None]
    )
    mean = torch.einsum("ns,nvs->n", p[0][:, 0], togo[0]) / (n * V)
    return mean, p_t[..., None] * change / (n * V)


def mean_round_product(per_start: torch.Tensor, T: torch.Tensor | Edges) -> torch.Tensor:
    """mean_v prod_t P_v(t) for codebooks (A, V, S, n), each an (S, S) matrix: (A, S, S)."""
    if isinstance(T, Edges):
        return T.round_product(T.played(per_start))
    X = T.shape[1]
    return _chain(bound.transition_kernels(F.one_hot(per_start, X).to(T.dtype), T))


def _chain(P: torch.Tensor) -> torch.Tensor:
    """mean_v P_v(0) P_v(1) ... P_v(n - 1) for P (A, V, n, S, S): (A, S, S)."""
    M = P[:, :, 0]
    for t in range(1, P.shape[2]):
        M = M @ P[:, :, t]
    return M.mean(1)
