"""Confidence intervals for BER, BLER and reward.

Bit errors cluster within a message, so messages are the independent units: BLER gets the
exact Clopper-Pearson interval; BER's interval is a bootstrap over messages (resampling the
per-message error counts); with no error at all the upper end is the rule-of-three bound
3 / messages, which bounds the BER too. Reward: the slots are independent chains, so the
interval is a t-interval over the slots' average rewards.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import beta, t


def clopper_pearson(errors: int, trials: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval for errors / trials."""
    a = 1.0 - level
    lo = 0.0 if errors == 0 else float(beta.ppf(a / 2, errors, trials - errors + 1))
    hi = 1.0 if errors == trials else float(beta.ppf(1 - a / 2, errors + 1, trials - errors))
    return lo, hi


def ber_interval(
    errors_per_message: np.ndarray,
    bits_per_message: int,
    level: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float]:
    """Bootstrap interval over messages; (0, 3 / messages) when no bit is wrong."""
    e = np.asarray(errors_per_message, dtype=np.int64)
    N = len(e)
    if e.sum() == 0:
        return 0.0, 3.0 / N  # rule of three on messages
    # resampling N messages = a multinomial draw over the histogram of error counts
    values, counts = np.unique(e, return_counts=True)
    draws = np.random.default_rng(seed).multinomial(N, counts / N, size=resamples)
    ber = draws @ values / (N * bits_per_message)
    a = 1.0 - level
    return float(np.quantile(ber, a / 2)), float(np.quantile(ber, 1 - a / 2))


def mean_interval(samples: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Student-t interval for the mean of independent samples."""
    x = np.asarray(samples, dtype=float)
    if len(x) < 2:
        return float("-inf"), float("inf")
    half = t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))
    return float(x.mean() - half), float(x.mean() + half)
