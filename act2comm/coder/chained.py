"""Tail-biting chained round codes (ours, not in the paper): round tau's rules depend on
block tau - 1 as well as on block tau, C[v_{tau-1}, v_tau, s, t], and the first round's on the
last block, v_0 := v_l.

A round code (coder/warm_start.py) sends each block of mu bits in its own round of mu / R
steps, so every block is decoded from one short round. A chained code spreads block tau over
rounds tau and tau + 1, twice the steps, and the receiver decodes it from both (exact MAP:
schemes/map_decoder.py over the 2^k codewords; the chain decoder, coder/decoder.py). Keyed by
v_0 := 0 instead, the last block would keep its one round, and its errors were most of the
code's: exact block MAP 1.1e-3 against 1.7e-4 tail-biting at Catch the Ball p = 0.2, V = 0.8,
R = 1/4, 1.0e-3 against 2.4e-5 at a random (64, 5) MDP (docs/tradeoff.md). The paper's encoder
sees only the blocks up to tau at round tau (Sec. 5 (2a)); this code needs the last block at
round 1, so its encoder sees the whole message (coder/encoder.py's ``previous_block``).

Its search objective is the union-Bhattacharyya bound per block (coder/bound.py's J, one row
(a, v) of C a value): with alpha the forward messages of the pair of rows (a, v), (a, w) over
a round from the round-start distribution and beta the backward messages of (v, b), (w, b)
over the next,

    B(a; v, w; b) = sum_s alpha_{a,v,w}(s) beta_{v,w,b}(s),

the Bhattacharyya coefficient of (a, v, b) against (a, w, b) over the two rounds, and every
block has J = (1 / V) sum_v sum_{w != v} h(v, w) mean_{a, b} B(a; v, w; b). For the last block
the two rounds are l and 1, which do not follow each other; B is taken as if they did (the
search's objective, not an exact bound there). J is no bound on the chained code's BER: it
counts the messages that differ from the sent one in one block only, and a chained code also
errs in runs of neighbouring blocks (at the Lucky Wheel, V = 1.5, R = 1/3: J = 0.0017 where
exact block MAP has BER 2.3e-2). The sums run over T's edges only
(coder/support.py's :class:`Edges`). The gain of changing one entry is the change of J in that
entry's square-root kernel sqrt T(s, u, s') at the current round-start distribution, taken to
first order: exact but for the pairs in which the entry's row plays in both rounds (row
(x, y) in B(x; v, w; y) with x and y both in {v, w}); within 30% on random 12-state MDPs at
mu = 2, where such pairs weigh most. Autograd gives the derivative, the edges of s the change;
the greedy search re-scores the code it moves to exactly.

Keyed by m blocks before (``model.net.chain_memory``), C[v_{tau-m}, ..., v_tau, s, t] spreads
each block over m + 1 rounds, and B runs over all of them, a = (a_1 .. a_m) the blocks before
and b = (b_1 .. b_m) those after (:func:`chain_bound`); the code of memory m is searched from
the one of memory m - 1 (:func:`searched_chained_codes`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import torch

from act2comm.coder.bound import bit_fractions
from act2comm.coder.spec import CodeSpec
from act2comm.coder.support import Edges, reward_gains, search_form
from act2comm.coder.target import target_policy
from act2comm.coder.warm_start import code_value, greedy_search, policy_rows, round_start


def chain_start(code: torch.Tensor, G: Edges, initial_state: int) -> torch.Tensor:
    """The round-start distribution with every row (a, v) of C (V, ..., V, S, n) played
    uniformly: (S,) float64."""
    return round_start(code.reshape(-1, *code.shape[-2:]), G, initial_state)


class StartTracker:
    """:func:`chain_start` along a search: exact at the first code, then, as one flip moves
    it little, lazy power iterations w <- (w + w M) / 2 of the round chain M from the last
    code's until they move w by less than ``tol`` in L1 (exact again if ``most`` do not)."""

    def __init__(self, G: Edges, initial_state: int, tol: float = 1e-12, most: int = 2000):
        self.G, self.initial_state, self.tol, self.most = G, initial_state, tol, most
        self.w: torch.Tensor | None = None

    def __call__(self, code: torch.Tensor) -> torch.Tensor:
        if self.w is not None:
            rows = code.reshape(1, -1, *code.shape[-2:])  # (1, R, S, n)
            P = self.G.played(rows)[0]  # (R, n, E)
            w = self.w
            for _ in range(self.most):
                x = w.expand(rows.shape[1], -1)
                for t in range(P.shape[1]):
                    x = self.G.push(x, P[:, t])
                new = 0.5 * (w + x.mean(0))
                if float((new - w).abs().sum()) < self.tol:
                    self.w = new
                    return new
                w = new
        self.w = chain_start(code, self.G, self.initial_state)
        return self.w


def _pairs(V: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The value pairs v < w: (P,), (P,)."""
    return torch.triu_indices(V, V, offset=1)


def chain_bound(Q: torch.Tensor, G: Edges, w: torch.Tensor) -> torch.Tensor:
    """J per block from the square-root kernels Q (V, ..., V, n, E) = sqrt P_key(dst | src, t)
    on the edges, the key (v_{tau-m}, ..., v_tau) of m + 1 blocks, and the round-start
    distribution w (S,): every block is alike (tail-biting), so J = (1 / V) sum_{v != w}
    h(v, w) mean_{a, b} B(a; v, w; b), a = (a_1 .. a_m) the blocks before and b = (b_1 .. b_m)
    the blocks after the one that differs. alpha runs over its first round, keyed (a, v);
    beta back over the m rounds after it, round j keyed (a_{j+1} .. a_m, v, b_1 .. b_j), with
    its mean over b_j taken once no earlier round needs it (b_1 stays to the end)."""
    m, V, n = Q.dim() - 3, Q.shape[0], Q.shape[-2]
    pv, pw = _pairs(V)
    P = len(pv)
    h = bit_fractions(V.bit_length() - 1).to(Q.dtype)[pv, pw]  # (P,)
    first = Q.index_select(m, pv) * Q.index_select(m, pw)  # (V_a1 .. V_am, P, n, E)
    alpha = w.to(Q.dtype).expand(*(V,) * m, P, -1)
    for t in range(n):
        alpha = G.push(alpha, first[..., t, :])
    beta = torch.ones_like(alpha[(0,) * m]).reshape(*(1,) * (m - 1), P, *(1,) * m, -1)
    for j in range(m, 0, -1):  # beta (a_2 .. a_m, P, b_1 .. b_m, S), 1 where not keyed yet
        pair = Q.index_select(m - j, pv) * Q.index_select(m - j, pw)
        keyed = (1,) * (j - 1) + (V,) * (m - j) + (P,) + (V,) * j + (1,) * (m - j)
        for t in range(n - 1, -1, -1):
            beta = G.pull(pair[..., t, :].reshape(*keyed, -1), beta)
        if j > 1:
            beta = beta.mean(m + j - 1, keepdim=True)
    beta = beta.reshape(*beta.shape[: m - 1], P, V, -1)  # (a_2 .. a_m, P, b_1, S)
    a = "acdefghijklmnoqrtuvwxyz"[:m]  # einsum letters for a_1 .. a_m (not p, b or s)
    B = torch.einsum(f"{a}ps,{a[1:]}pbs->{a}pb", alpha, beta)  # B(a; v, w; b)
    return (2.0 / V) * torch.einsum(f"{a}pb,p->", B, h) / V ** (m + 1)  # the mean over a, b_1


def chain_reward(code: torch.Tensor, G: Edges, r: torch.Tensor, w: torch.Tensor):
    """The reward per step of C (V, ..., V, S, n) played back to back from w, every row alike
    (tail-biting), and its change (C's shape + (X,)) when one entry becomes x
    (coder/support.py's reward_gains)."""
    reward, dR = reward_gains(code.reshape(1, -1, *code.shape[-2:]), G, r, w[None])
    return float(reward), dR[0].reshape(code.shape + (-1,))


def _kernels(code: torch.Tensor, G: Edges) -> torch.Tensor:
    """Q (V, ..., V, n, E) = sqrt P_key(dst | src, t) on the edges for C (V, ..., V, S, n)."""
    played = code[..., G.src, :].transpose(-1, -2)  # (V, ..., V, n, E): u(src, t)
    return G.T_x.sqrt()[played, torch.arange(len(G.src))]


def chain_value_and_gains(code: torch.Tensor, G: Edges, r: torch.Tensor, w: torch.Tensor):
    """(J, reward, dJ, dR) of the chained code C (V, ..., V, S, n) at the round-start
    distribution w: the changes have C's shape + (X,)."""
    Q = _kernels(code, G).requires_grad_()
    J = chain_bound(Q, G, w)
    (grad,) = torch.autograd.grad(J, Q)
    change = G.T_x.sqrt() - Q.detach()[..., None, :]  # (V, ..., V, n, X, E)
    dJ = G.to_src(grad[..., None, :] * change)  # (V, ..., V, n, X, S)
    reward, dR = chain_reward(code, G, r, w)
    return float(J.detach()), reward, dJ.movedim(-1, -3), dR


def chain_value(code: torch.Tensor, G: Edges, r: torch.Tensor, initial_state: int):
    """(J, reward per step) of the chained code played back to back, from the exact
    round-start distribution (no gains)."""
    w = chain_start(code, G, initial_state)
    return float(chain_bound(_kernels(code, G), G, w)), chain_reward(code, G, r, w)[0]


def chained_code(
    shorter: torch.Tensor,
    policy: torch.Tensor,
    G: Edges,
    r: torch.Tensor,
    floor: float,
    draws: int,
    flips: int,
    initial_state: int,
    seed: int,
    bar=None,
) -> torch.Tensor:
    """A chained code keyed by one block more than ``shorter`` (V, ..., V, S, n), a round code
    (V, S, n) or a chained code, searched from two starts, the lower J met that meets the
    reward ``floor`` kept: ``shorter`` copied for every value of the new oldest block (where J
    is ``shorter``'s: the rows that differ in that block only are equal), and of ``draws``
    codes with entries ~ policy(.|s) (pi at the aimed level, so that a draw earns it in
    expectation) the one of lowest J + 10 (shortfall of the reward below ``floor``). From each,
    up to ``flips`` greedy entry changes (coder/warm_start.py's :func:`greedy_search`) on the
    chained J with the reward kept at ``floor``."""
    gen = torch.Generator().manual_seed(seed)
    V, (S, n) = shorter.shape[0], shorter.shape[-2:]
    shape = (V,) * (shorter.dim() - 1) + (S, n)  # one block axis more
    rows = policy_rows(policy, math.prod(shape[:-2]), n)

    def key(code):
        J, reward = chain_value(code, G, r, initial_state)
        return (reward < floor, J + 10.0 * max(0.0, floor - reward))

    def search(code):  # a start distribution tracked along this search's own path
        start = StartTracker(G, initial_state)

        def gains(code):
            return chain_value_and_gains(code, G, r, start(code))

        return greedy_search(code, G, r, floor, flips, initial_state, bar=bar, gains=gains)

    drawn = [torch.multinomial(rows, 1, generator=gen).reshape(shape) for _ in range(draws)]
    starts = [shorter.expand(shape).clone(), min(drawn, key=key)]
    return min((search(c) for c in starts), key=key)


def searched_chained_codes(
    code: torch.Tensor,
    mdp,
    spec: CodeSpec,
    level: float | None,
    pi: torch.Tensor,
    draws: int,
    flips: int,
    seed: int,
    memory: int = 1,
    bar=None,
) -> Iterator[torch.Tensor]:
    """``model.init.chain``: the chained codes of 1 .. ``memory`` blocks before
    (``model.net.chain_memory``), each yielded as it is found, searched on T's edges by
    :func:`chained_code` from the searched round code (l, S_start, V, S, n), each memory from
    the one below, aimed at ``level`` (the draws from pi*_level; from the target pi and no
    floor for None), for every round and start: (l, S_start, V, ..., V, S, n) with m + 1
    block axes. T's edges and pi*_level are made once for all of them."""
    G, r = Edges.of(torch.tensor(mdp.T)), torch.tensor(mdp.r)
    aimed = pi if level is None else torch.tensor(target_policy(mdp, "capacity", level))
    floor = -math.inf if level is None else level
    chained = code[0, 0]
    for _ in range(memory):
        chained = chained_code(
            chained, aimed, G, r, floor, draws, flips, mdp.initial_state, seed, bar
        )
        yield chained[None, None].expand(spec.rounds, mdp.n_states, *chained.shape)  # a view:
        # one copy, where a clone would hold l |S| of them (604 MB at 256 states and mu = 2)


def fitted_reward(code: torch.Tensor, mdp) -> float:
    """The exact long-run reward of a searched code as the encoder was fitted to it (l,
    S_start, ...): a chained code's (l, S_start, V, ..., V, S, n), a round code's (the same
    rules from every start) or a code per start state's."""
    r = torch.tensor(mdp.r)
    if code.dim() >= 6:
        G = Edges.of(torch.tensor(mdp.T))
        return chain_value(code[0, 0], G, r, mdp.initial_state)[1]
    first = code[0]
    first = first[0] if bool((first == first[:1]).all()) else first  # a round code
    return code_value(first, search_form(torch.tensor(mdp.T)), r, mdp.initial_state)[1]


def chain_bytes(V: int, n: int, G: Edges, memory: int = 1) -> int:
    """About the peak bytes of one evaluation of :func:`chain_value_and_gains` (float64) for a
    code keyed by ``memory`` blocks before: the kernels Q, the memory + 1 rounds' pair
    kernels, each step's products on the edges that autograd keeps and their gradients, the
    forward and backward messages and the gains before their sum over each state's edges. An
    estimate for the refusal before a run (training/memory.py): 955 MiB at a random (256, 5)
    MDP with 4954 edges, mu = 3, 9 steps a round and memory 1, where one evaluation took
    965 MiB above what the process held."""
    S, X, E = G.shape[0], G.shape[1], len(G.src)
    K, P, m = V ** (memory + 1), V * (V - 1) // 2, memory
    pairs = V**m * P  # the rows of alpha and of beta at its widest
    numbers = (
        2 * K * n * E + 9 * (m + 1) * pairs * n * E // 2 + (m + 1) * (n + 1) * pairs * S
    ) + 2 * K * n * X * E
    return 8 * numbers


def chain_evaluation_seconds(
    mu: int, n: int, G: Edges, r: torch.Tensor, initial_state: int, memory: int = 1
) -> float:
    """The wall time of one evaluation of the chained search's gains (the round-start
    distribution, J and the reward with their changes) on a uniformly drawn chained code
    keyed by ``memory`` blocks before."""
    gen, V = torch.Generator().manual_seed(0), 2**mu
    shape = (V,) * (memory + 1) + (G.shape[0], n)
    code = torch.randint(0, G.shape[1], shape, generator=gen)
    start = time.perf_counter()
    chain_value_and_gains(code, G, r, chain_start(code, G, initial_state))
    return time.perf_counter() - start
