"""Posterior matching's posterior as index intervals, for messages of any length (numba).

Messages m = 0 .. 2^k - 1 that have been in the same group at every step so far have the
same posterior; they are a run of consecutive indices (the order lays each such class out
contiguously, its members by index), so the posterior is a list of classes (start, size,
posterior of each member). A step's |X| - 1 cuts fall inside at most |X| - 1 classes, so the
list grows by at most |X| - 1 classes a step and classes of posterior 0 leave it: memory and
time follow the steps and |X|, not 2^k. Indices are unsigned integers of ``limbs`` 64-bit
words (least significant first), so k is limited only by the posterior of one message,
2^-k, staying a normal float64 (``MAX_K``).

A class [a, a + L) of posterior p per message at offset F (the mass laid before it) holds
the points theta_j = F + (j + u) p, j = 0 .. L - 1; the members in group >= g are those with
theta_j >= cut_g, i.e. j >= ceil((cut_g - F) / p - u). The tensor form over 2^k messages
(schemes/kernels.py) computes each theta_j in floats instead, so the two can place a member
whose point lies within a rounding of a cut in different groups, and they break ties between
posteriors equal but for a rounding each its own way (tests/test_posterior_matching.py checks
that they agree where no posteriors tie).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from act2comm.channel import next_state
from act2comm.schemes.kernels import _group  # the group of a point: the cuts at or below it

MAX_K = 960  # 2^-k stays a normal float64 with room for the posteriors to fall below it
WORD = 18446744073709551616.0  # 2^64


def limbs_for(k: int) -> int:
    """64-bit words of an index up to 2^k (the size of the whole range needs bit k)."""
    return k // 64 + 1


def from_bits(bits: np.ndarray, limbs: int) -> np.ndarray:
    """Messages (B, k) of bits, most significant first, as indices (B, limbs) uint64."""
    B, k = bits.shape
    out = np.zeros((B, limbs), np.uint64)
    for j in range(k):
        w = k - 1 - j
        out[:, w // 64] |= bits[:, j].astype(np.uint64) << np.uint64(w % 64)
    return out


def to_bits(index: np.ndarray, k: int) -> np.ndarray:
    """Indices (B, limbs) as bits (B, k), most significant first."""
    out = np.empty((index.shape[0], k), np.int64)
    for j in range(k):
        w = k - 1 - j
        out[:, j] = (index[:, w // 64] >> np.uint64(w % 64)) & np.uint64(1)
    return out


@njit(cache=True)
def _float(x):  # pragma: no cover (compiled)
    """An index as a float (rounded to 53 bits)."""
    v = 0.0
    for i in range(x.shape[0] - 1, -1, -1):
        v = v * WORD + float(x[i])
    return v


@njit(cache=True)
def _set_float(out, v):  # pragma: no cover (compiled)
    """out = the integer v (a float >= 0 with no fraction), exactly."""
    for i in range(out.shape[0] - 1, -1, -1):
        scale = WORD**i
        word = np.floor(v / scale)
        out[i] = np.uint64(word)
        v -= word * scale


@njit(cache=True)
def _add(a, b, out):  # pragma: no cover (compiled)
    carry = np.uint64(0)
    for i in range(a.shape[0]):
        s = a[i] + b[i]
        c1 = s < a[i]
        s2 = s + carry
        carry = np.uint64(1) if (c1 or s2 < s) else np.uint64(0)
        out[i] = s2


@njit(cache=True)
def _sub(a, b, out):  # pragma: no cover (compiled)
    """out = a - b for a >= b."""
    borrow = np.uint64(0)
    for i in range(a.shape[0]):
        d = a[i] - b[i]
        b1 = a[i] < b[i]
        d2 = d - borrow
        borrow = np.uint64(1) if (b1 or d < borrow) else np.uint64(0)
        out[i] = d2


@njit(cache=True)
def _less(a, b):  # pragma: no cover (compiled)
    for i in range(a.shape[0] - 1, -1, -1):
        if a[i] != b[i]:
            return a[i] < b[i]
    return False


@njit(cache=True)
def _is_zero(a):  # pragma: no cover (compiled)
    for i in range(a.shape[0]):
        if a[i] != 0:
            return False
    return True


@njit(cache=True)
def _split(size, p, F, u, cut, out):  # pragma: no cover (compiled)
    """out = the members j of a class of ``size`` whose point F + (j + u) p lies below cut."""
    y = (cut - F) / p - u
    if y <= 0.0:
        out[:] = 0
        return
    j = np.ceil(y)
    if j >= _float(size):
        out[:] = size
    else:
        _set_float(out, j)


@njit(cache=True)
def _before(p, a, q, b):  # pragma: no cover (compiled)
    """Class (posterior p, start a) comes before (q, b): posterior descending, ties by start."""
    return p > q or (p == q and _less(a, b))


@njit(cache=True)
def _sort_ties(idx, lo, hi, post, start):  # pragma: no cover (compiled)
    """idx[lo:hi], already by posterior descending, with equal posteriors put by start (one
    group's classes keep their order under Bayes' common factor, but for ties a rounding
    makes)."""
    for i in range(lo + 1, hi):
        m = idx[i]
        j = i - 1
        while j >= lo and post[idx[j]] == post[m] and _less(start[m], start[idx[j]]):
            idx[j + 1] = idx[j]
            j -= 1
        idx[j + 1] = m


@njit(parallel=True, cache=True)
def matching_steps(
    start,
    size,
    post,
    count,
    cuts,
    T,
    cdf_rows,
    states,
    u,
    noise,
    true,
    send,
    actions,
    rules,
    by_posterior,
    piece_start,
    piece_size,
    piece_post,
    piece_group,
    idx,
    heads,
    work,
):  # pragma: no cover (compiled)
    """Every step of posterior matching for B messages. Row b's classes are
    ``start[b, :count[b]]`` (indices), ``size`` (indices) and ``post`` (each member's
    posterior), in the order they are laid on [0, 1). With ``send`` the true message
    ``true[b]`` (an index) plays its group's action, the channel draws the next state into
    ``states`` and the true message's decision rule in every state goes to ``rules``;
    without, the states are read. The ``piece_*`` arrays (B, capacity, ...) hold a step's
    classes split at the cuts, ``idx`` (B, capacity) and ``heads`` (B, 2 |X| + 1) their order,
    ``work`` (B, 4, limbs) one class's integers."""
    B, n = states.shape[0], states.shape[1] - 1
    S, X = T.shape[0], T.shape[1]
    for b in prange(B):
        cut_lo, cut_hi, offset, piece = work[b, 0], work[b, 1], work[b, 2], work[b, 3]
        p_start, p_size, p_post, p_group = (
            piece_start[b],
            piece_size[b],
            piece_post[b],
            piece_group[b],
        )
        order, head = idx[b], heads[b]
        for t in range(n):
            s, ut = states[b, t], u[b, t]
            F, pieces, true_piece, theta_true = 0.0, 0, -1, 0.0
            for c in range(count[b]):  # split every class at the cuts of pi(.|s)
                p, L = post[b, c], size[b, c]
                holds_true = False
                if send and not _less(true[b], start[b, c]):
                    _sub(true[b], start[b, c], offset)
                    holds_true = _less(offset, L)
                    if holds_true:
                        theta_true = F + (_float(offset) + ut) * p
                cut_lo[:] = 0
                for g in range(X):
                    if g < X - 1:
                        _split(L, p, F, ut, cuts[s, g], cut_hi)
                    else:
                        cut_hi[:] = L
                    _sub(cut_hi, cut_lo, piece)
                    if not _is_zero(piece):
                        _add(start[b, c], cut_lo, p_start[pieces])
                        p_size[pieces, :] = piece
                        p_post[pieces], p_group[pieces] = p, g
                        if holds_true and _less(offset, cut_hi) and not _less(offset, cut_lo):
                            true_piece = pieces
                        pieces += 1
                    cut_lo[:] = cut_hi
                F += p * _float(L)
            if send:
                a = p_group[true_piece]
                actions[b, t] = a
                for s_rule in range(S):  # the true message's rule u_t(s) in every state
                    rules[b, s_rule, t] = _group(cuts[s_rule], theta_true)
                rules[b, s, t] = a  # the split's group, exact where theta is rounded
                states[b, t + 1] = next_state(cdf_rows[s * X + a], noise[b, t])
            s_next = states[b, t + 1]
            z = 0.0
            for i in range(pieces):  # Bayes' numerator p T(s' | s, x) and normaliser Z
                p_post[i] *= T[s, p_group[i], s_next]
                z += p_post[i] * _float(p_size[i])
            live = 0
            if by_posterior:  # each group's live pieces in their order, then a merge
                for g in range(X):
                    head[g] = live
                    for i in range(pieces):
                        if p_group[i] == g and p_post[i] > 0:
                            order[live] = i
                            live += 1
                    _sort_ties(order, head[g], live, p_post, p_start)
                    head[X + g] = head[g]  # the merge's position in group g
                head[2 * X] = live
                for out in range(live):
                    best, bi = -1, 0
                    for g in range(X):
                        end = head[g + 1] if g + 1 < X else head[2 * X]
                        if head[X + g] < end:
                            i = order[head[X + g]]
                            if best < 0 or _before(p_post[i], p_start[i], p_post[bi], p_start[bi]):
                                best, bi = g, i
                    head[X + best] += 1
                    start[b, out, :] = p_start[bi]
                    size[b, out, :] = p_size[bi]
                    post[b, out] = p_post[bi] / z
            else:  # index order: the pieces are in it already
                for i in range(pieces):
                    if p_post[i] > 0:
                        start[b, live, :] = p_start[i]
                        size[b, live, :] = p_size[i]
                        post[b, live] = p_post[i] / z
                        live += 1
            count[b] = live


@njit(cache=True)
def _ones_below(x, w, out):  # pragma: no cover (compiled)
    """out = #{m < x : bit w of m is 1} = ((x >> 1) with the bits below w cleared), plus the
    bits of x below w where bit w of x is 1."""
    K = x.shape[0]
    bit_w = (x[w // 64] >> np.uint64(w % 64)) & np.uint64(1)
    for i in range(K):
        shifted = x[i] >> np.uint64(1)
        if i + 1 < K:
            shifted |= x[i + 1] << np.uint64(63)
        if w >= 64 * (i + 1):
            low = ~np.uint64(0)
        elif w <= 64 * i:
            low = np.uint64(0)
        else:
            low = (np.uint64(1) << np.uint64(w - 64 * i)) - np.uint64(1)
        out[i] = (shifted & ~low) | ((x[i] & low) if bit_w else np.uint64(0))


@njit(parallel=True, cache=True)
def bit_marginals(start, size, post, count, out, work):  # pragma: no cover (compiled)
    """out[b, j, v] = the posterior mass of the messages whose bit j (most significant
    first) is v: each class adds its posterior times its members of either value."""
    k = out.shape[1]
    for b in prange(start.shape[0]):
        end, below_end, below_start, ones = work[b, 0], work[b, 1], work[b, 2], work[b, 3]
        out[b] = 0.0
        for c in range(count[b]):
            _add(start[b, c], size[b, c], end)
            p = post[b, c]
            for j in range(k):
                w = k - 1 - j
                _ones_below(end, w, below_end)
                _ones_below(start[b, c], w, below_start)
                _sub(below_end, below_start, ones)
                n_ones = _float(ones)
                _sub(size[b, c], ones, below_end)  # the members whose bit is 0
                out[b, j, 1] += p * n_ones
                out[b, j, 0] += p * _float(below_end)


@njit(parallel=True, cache=True)
def block_map(start, size, post, count, v, out, work):  # pragma: no cover (compiled)
    """out[b] = the most likely message (uniform prior): of the members of the classes of
    largest posterior, the one at fraction v[b] of their number (a tie broken at random)."""
    for b in prange(start.shape[0]):
        best = 0.0
        for c in range(count[b]):
            best = max(best, post[b, c])
        total = 0.0
        for c in range(count[b]):
            if post[b, c] == best:
                total += _float(size[b, c])
        target, seen, chosen = v[b] * total, 0.0, -1
        for c in range(count[b]):
            if post[b, c] == best:
                L = _float(size[b, c])
                chosen = c
                if target < seen + L:
                    break
                seen += L
        offset = work[b, 0]
        _set_float(offset, max(0.0, np.floor(target - seen)))
        if not _less(offset, size[b, chosen]):  # a rounding past the class's last member
            one = work[b, 1]
            one[:] = 0
            one[0] = 1
            _sub(size[b, chosen], one, offset)
        _add(start[b, chosen], offset, out[b])
