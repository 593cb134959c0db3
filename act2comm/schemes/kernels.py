"""Compiled loops (numba) for the two exact decoders that make hundreds of passes over
batch x 2^k numbers: the codebook log-likelihood and posterior matching. Tensor code made
about twenty full passes over the posteriors at every step of posterior matching (sort,
gather, cumsum, scatter, group, Bayes, compaction); a loop per message makes one, over the
messages still alive, and keeps each message's arrays in the cache. The messages of a batch
are independent, so the loops run over them in parallel (``prange``; as many threads as
torch uses, :func:`act2comm.runtime.compiled.threads`).

They compute the same IEEE operations in the same order as the tensor forms they replace;
posterior matching's normaliser Z is left to torch's ``sum`` (the caller's), whose
vectorised order a loop does not reproduce. ``tests/test_fast_paths.py`` checks that
posteriors, states, actions and decoded bits are those of the tensor forms.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit, prange

from act2comm.channel import action_dtype, next_state


@njit(parallel=True, cache=True)
def codebook_log_likelihood(log_T, rules, states, out):  # pragma: no cover (compiled)
    """out[b, m] = sum_t log T(s_{t+1} | s_t, U_m[s_t, t]), summed over t in order.

    ``rules`` (S, n, M) int8 holds U_m[s, t] contiguous in m, so for one received sequence
    each step adds a lookup in the X values log T(s_{t+1} | s_t, .) along a row of M."""
    B, M, n = states.shape[0], rules.shape[2], rules.shape[1]
    for b in prange(B):
        row = out[b]
        s, s_next = states[b, 0], states[b, 1]
        table, rule = log_T[s, :, s_next], rules[s, 0]
        for m in range(M):
            row[m] = table[rule[m]]
        for t in range(1, n):
            s, s_next = states[b, t], states[b, t + 1]
            table, rule = log_T[s, :, s_next], rules[s, t]
            for m in range(M):
                row[m] += table[rule[m]]


@njit(parallel=True, cache=True)
def bit_marginals(p, out):  # pragma: no cover (compiled)
    """out[b, j, v] = sum of p[b, m] over the messages m whose bit j is v, in one pass over
    each row, m ascending (k the number of bits, M = 2^k; most significant bit first).

    Each half of a bit is summed in the same order of its messages (m and m + 2^(k-1-j) in
    step), so a posterior symmetric in bit j gives two equal sums: an exact tie."""
    k = out.shape[1]
    for b in prange(p.shape[0]):
        acc = np.zeros((k, 2))
        for m in range(p.shape[1]):
            v = p[b, m]
            if v != 0:  # adding 0 changes no sum
                for j in range(k):
                    acc[j, (m >> (k - 1 - j)) & 1] += v
        out[b] = acc


@njit(cache=True)
def _group(cuts, theta):  # pragma: no cover (compiled)
    """The number of cuts at or below theta: the point's group (action)."""
    g = 0
    for j in range(cuts.shape[0]):
        if cuts[j] <= theta:
            g += 1
    return g


@njit(cache=True)
def _sort_ties(order, post, start, stop):  # pragma: no cover (compiled)
    """Within order[start:stop], already in non-increasing posterior, put equal posteriors
    in index order (insertion sort: a rounding may have made two unequal ones equal)."""
    for i in range(start + 1, stop):
        m = order[i]
        j = i - 1
        while j >= start and post[order[j]] == post[m] and order[j] > m:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = m


@njit(parallel=True, cache=True)
def matching_step(
    post, order, alive, x, cuts, T, cdf_rows, states, u, noise, true_col, send, actions, rules, t
):  # pragma: no cover (compiled)
    """Step t of posterior matching for B messages, up to the normaliser: the points
    theta_m = F_m + u_t p_m in each message's ``order``, their groups ``x``, with ``send`` the
    true message's decision rules, action and next state, and then p_m T(s' | s, x_m) in
    place in ``post`` (B, W).

    ``order[b, :alive[b]]`` holds the columns of nonzero posterior, sorted by posterior
    descending, ties by column (the columns are in message order); the rest of a row's
    columns have posterior 0 and stay so."""
    S, X = T.shape[0], T.shape[1]
    for b in prange(post.shape[0]):
        row, s, ut = post[b], states[b, t], u[b, t]
        mass, theta_true = 0.0, 0.0
        for i in range(alive[b]):
            c = order[b, i]
            p = row[c]
            mass += p  # F_m + p_m: the cumulative sum, in the order
            theta = (mass - p) + ut * p  # as cumsum - p + u p in the tensor form
            x[b, c] = _group(cuts[s], theta)
            if c == true_col[b]:
                theta_true = theta
        if send:
            for s_rule in range(S):  # the true message's rule u_t(s) in every state
                rules[b, s_rule, t] = _group(cuts[s_rule], theta_true)
            a = x[b, true_col[b]]
            actions[b, t] = a
            states[b, t + 1] = next_state(cdf_rows[s * X + a], noise[b, t])
        s_next = states[b, t + 1]
        for i in range(alive[b]):  # Bayes' numerator p_m T(s' | s, x_m)
            c = order[b, i]
            row[c] *= T[s, x[b, c], s_next]


@njit(parallel=True, cache=True)
def matching_order(post, order, alive, x, z, members, n_actions, by_posterior):  # pragma: no cover
    """Bayes' division by the normaliser ``z`` (B,) and the next order of every row.

    All messages of one group were multiplied by the same T(s' | s, x), which keeps each
    group's order (rounding is monotone, up to new ties, put in column order), so the next
    order is a merge of the groups rather than a new sort; posteriors of 0 leave it. The
    groups lie one after another in ``members`` (B, W), a counting sort's layout: one list
    of columns per row, not one per group."""
    X = n_actions
    for b in prange(post.shape[0]):
        row, sizes = post[b], np.zeros(X, np.int64)
        for i in range(alive[b]):
            c = order[b, i]
            row[c] /= z[b]
            if row[c] > 0:
                sizes[x[b, c]] += 1
        starts = np.zeros(X + 1, np.int64)
        starts[1:] = np.cumsum(sizes)
        heads = starts[:X].copy()
        for i in range(alive[b]):
            c = order[b, i]
            if row[c] > 0:
                g = x[b, c]
                members[b, heads[g]] = c
                heads[g] += 1
        n_alive = starts[X]
        if not by_posterior:  # order=index: the survivors in column order
            n_alive = 0
            for c in range(row.shape[0]):
                if row[c] > 0:
                    order[b, n_alive] = c
                    n_alive += 1
        else:
            heads[:] = starts[:X]
            for g in range(X):
                _sort_ties(members[b], row, starts[g], starts[g + 1])
            for i in range(n_alive):  # merge: posterior descending, ties by column
                best, best_c = -1, 0
                for g in range(X):
                    if heads[g] < starts[g + 1]:
                        c = members[b, heads[g]]
                        if (
                            best < 0
                            or row[c] > row[best_c]
                            or (row[c] == row[best_c] and c < best_c)
                        ):
                            best, best_c = g, c
                order[b, i] = best_c
                heads[best] += 1
        alive[b] = n_alive


@njit(parallel=True, cache=True)
def compact(post, cand, order, alive, true_col, new_post, new_cand):  # pragma: no cover
    """The first ``width`` columns of every row in this order: those of nonzero posterior,
    then those of posterior 0, each in column order (torch's stable sort of the nonzero
    flags, as the tensor form drops messages); the orders and the true message's column
    follow. ``new_post`` and ``new_cand`` (B, width) receive them."""
    B, W = post.shape
    width = new_post.shape[1]
    for b in prange(B):
        where, k = np.empty(W, np.int64), 0
        for c in range(W):
            if post[b, c] > 0:
                where[c] = k
                new_post[b, k], new_cand[b, k] = post[b, c], cand[b, c]
                k += 1
        for c in range(W):
            if k < width and post[b, c] == 0:
                new_post[b, k], new_cand[b, k] = 0.0, cand[b, c]
                k += 1
        for i in range(alive[b]):
            order[b, i] = where[order[b, i]]
        if true_col[b] >= 0:
            true_col[b] = where[true_col[b]]


def as_rules(codebook: torch.Tensor) -> np.ndarray:
    """A codebook (M, S, n) of actions as :func:`codebook_log_likelihood` reads it: (S, n, M),
    in the smallest type that holds its actions (a row of M then spans M bytes of the cache
    where they fit in int8)."""
    dtype = action_dtype(int(codebook.max()) + 1)
    return np.ascontiguousarray(codebook.permute(1, 2, 0).numpy().astype(dtype, copy=False))
