"""Block codes on the binary erasure channel: what one coding round can reach on the wheel.

Not in the paper. On the Lucky Wheel every state's channel is a BEC(0.2) for the binary
action (the pointer moves the chosen way or stays), so one round of a Markov code is a
binary (mu / R, mu) block code, and the best such code bounds a round's BER without
feedback. ``act2comm erasure`` (:mod:`act2comm.apps.erasure`) prints that floor next to the
paper's numbers.
"""

from __future__ import annotations

import itertools

import numpy as np

from act2comm.bits import all_values


def message_bits(k: int) -> np.ndarray:
    """Row m: the k bits of message m, most significant first: (2^k, k)."""
    return all_values(k).numpy()


def bitwise_map_ber(codebook: np.ndarray, erasure: float) -> float:
    """Exact BER of bitwise-MAP decoding of a binary block code on a BEC, every erasure
    pattern enumerated; a bit the unerased positions leave at even odds counts 1/2.

    ``codebook`` (2^k, n): row m is message m's codeword (messages uniform)."""
    M, n = codebook.shape
    bits = message_bits(int(np.log2(M)))
    total = 0.0
    for kept in itertools.product((False, True), repeat=n):
        kept = np.array(kept)
        p = (1 - erasure) ** kept.sum() * erasure ** (n - kept.sum())
        seen = codebook[:, kept]
        alike = (seen[:, None] == seen[None]).all(-1)  # messages the receiver cannot tell apart
        ones = alike @ bits / alike.sum(1, keepdims=True)  # posterior of each bit being 1
        wrong = np.where(bits == 1, 1 - ones, ones)
        total += p * np.where(wrong == 0.5, 0.5, wrong > 0.5).mean()
    return float(total)


def simplex_generator(k: int, n: int) -> np.ndarray:
    """The generator (k, n) whose columns cycle through the 2^k - 1 nonzero k-bit columns,
    the unit columns first (so rank k for n >= k): the simplex code, repeated and cut to n.
    For k = 3 it matches the exhaustive optimum on BEC(0.2) at n = 6 and 9 (tests)."""
    if n < k:
        raise ValueError(f"a rank-{k} code needs n >= {k}, got n = {n}")
    columns = message_bits(k)[1:]  # nonzero columns, in numeric order
    units = [int(2**i) - 1 for i in range(k - 1, -1, -1)]  # rows of 100.., 010.., ..001
    order = units + [c for c in range(len(columns)) if c not in units]
    return columns[[order[j % len(order)] for j in range(n)]].T


def best_linear_code(n: int, k: int, erasure: float) -> tuple[np.ndarray, float]:
    """The binary linear (n, k) code of least bitwise-MAP BER on BEC(erasure), by exhaustive
    search over its generator's columns (a multiset of the nonzero k-bit columns)."""
    columns = message_bits(k)[1:]  # the 2^k - 1 nonzero columns
    best = (None, np.inf)
    for chosen in itertools.combinations_with_replacement(range(len(columns)), n):
        G = columns[list(chosen)].T  # (k, n)
        if np.linalg.matrix_rank(G) < k:
            continue
        codebook = message_bits(k) @ G % 2
        ber = bitwise_map_ber(codebook, erasure)
        if ber < best[1]:
            best = (codebook, ber)
    return best


PAPER_BER = {"1/2": 1.16e-2, "1/3": 1.06e-3, "1/5": 2.84e-5}  # the paper's, k = 12, mu = 3


def round_floors() -> list[tuple[str, str, float]]:
    """(rate, code, BER of one round on BEC(0.2)) at R = 1/2, 1/3 and 1/5 (2 minutes)."""
    rows = [
        (r, f"best linear ({n}, 3)", best_linear_code(n, 3, 0.2)[1])
        for r, n in (("1/2", 6), ("1/3", 9))
    ]
    # (15, 3): the [7, 3] simplex code twice and one more column (not searched: C(21, 15) codes)
    G = simplex_generator(3, 15)
    rows.append(
        ("1/5", "simplex x 2 + 1 column (15, 3)", bitwise_map_ber(message_bits(3) @ G % 2, 0.2))
    )
    return rows
