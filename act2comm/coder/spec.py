"""The communication problem's sizes: k bits in n = k/R steps, l = k/mu rounds."""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from act2comm.errors import ConfigError


def parse_rate(rate) -> Fraction:
    """A rate given as a fraction (``1/3``) or a decimal (``0.5``), kept exact."""
    try:
        value = Fraction(str(rate).strip())
    except (ValueError, ZeroDivisionError):
        raise ConfigError(
            f"code.rate must be a fraction like 1/3 or a decimal, got {rate!r}"
        ) from None
    if not 0 < value <= 1:
        raise ConfigError(f"code.rate must be in (0, 1], got {rate}")
    return value


@dataclass(frozen=True)
class CodeSpec:
    """``k`` message bits, block length ``mu``, rate ``R = k / n``.

    l = k / mu coding rounds (message blocks b_1 ... b_l) of mu / R steps each (Sec. 5 (2)).
    """

    k: int
    mu: int
    rate: Fraction

    @classmethod
    def create(cls, k: int, mu: int, rate) -> CodeSpec:
        k, mu, r = int(k), int(mu), parse_rate(rate)
        if k < 1 or mu < 1:
            raise ConfigError(f"code.k and code.mu must be positive, got k={k}, mu={mu}")
        if k % mu:
            divisors = ", ".join(str(d) for d in range(1, k + 1) if k % d == 0)
            raise ConfigError(
                f"code.k = {k} is not a multiple of code.mu = {mu} (code.mu can be {divisors})"
            )
        steps = mu / r
        if steps.denominator != 1:
            whole = [n for n in (math.floor(steps), math.ceil(steps)) if n >= mu]
            nearest = " or ".join(f"{Fraction(mu, n)} ({n} steps)" for n in whole)
            raise ConfigError(
                f"mu / R = {mu} / ({r}) = {steps} steps per round is not an integer: the "
                f"nearest rates with whole rounds at code.mu = {mu} are {nearest}"
            )
        return cls(k, mu, r)

    @property
    def n(self) -> int:
        """Code length: time steps per message."""
        return int(self.k / self.rate)

    @property
    def rounds(self) -> int:
        """l, the number of coding rounds (message blocks)."""
        return self.k // self.mu

    @property
    def steps_per_round(self) -> int:
        """mu / R."""
        return int(self.mu / self.rate)

    @property
    def n_symbols(self) -> int:
        """2^mu, the values of one message block."""
        return 2**self.mu
