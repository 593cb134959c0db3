"""Exact MAP decoding of a codebook code over the EAS channel (SPEC 2b: block MAP minimises
BLER, bitwise MAP minimises BER), for any code whose codeword U_m does not depend on the
channel output: the random code and a Markov (no-feedback) Act2Comm encoder."""

from __future__ import annotations

import numpy as np
import torch

from act2comm.coder.system import bit_weights
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP

MAX_K = 16


def check_enumerable(k: int) -> None:
    """Exact MAP enumerates all 2^k messages: refuse k > MAX_K before any work."""
    if k > MAX_K:
        raise ConfigError(f"exact MAP decoding enumerates 2^k codewords: k = {k} > {MAX_K}")


def all_messages(k: int) -> torch.Tensor:
    """The bits of every message m = 0 .. 2^k - 1 (most significant bit first): (2^k, k)."""
    check_enumerable(k)
    return (torch.arange(2**k)[:, None] // bit_weights(k)) % 2


class CodebookDecoder:
    """Scores received state sequences against all 2^k codewords ``codebook`` (M, S, n)."""

    def __init__(self, mdp: TabularMDP, codebook: torch.Tensor, k: int, seed: int = 0):
        self.message_bits = all_messages(k)  # (M, k)
        self.codebook, self.k = codebook, k
        with np.errstate(divide="ignore"):
            self.log_T = torch.tensor(np.log(mdp.T), dtype=torch.float64)  # -inf where 0
        self.rows = torch.arange(mdp.n_states)[:, None]
        self.weights = bit_weights(k)
        # ties are broken with a generator of its own, so MAP and neural decoding of the same
        # checkpoint and seed see the same messages and channel noise
        self.gen = torch.Generator().manual_seed(seed)

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        """log P(s_1 .. s_n | s_0, U_m) for every codeword m: (B, n + 1) -> (B, M)."""
        n = self.codebook.shape[2]
        total = torch.zeros(states.shape[0], self.codebook.shape[0], dtype=torch.float64)
        for t in range(n):
            # L[s, s', m] = log T(s' | s, U_m[s, t]): one table per step, then a row per message
            L = self.log_T[self.rows, self.codebook[:, :, t].T].permute(0, 2, 1)
            total += L[states[:, t], states[:, t + 1]]
        return total

    def block_map(self, ll: torch.Tensor) -> torch.Tensor:
        """The most likely message (uniform prior), ties broken at random: bits (B, k)."""
        noise = torch.rand(ll.shape, generator=self.gen, dtype=torch.float64)
        best = torch.where(ll == ll.max(1, keepdim=True).values, noise, -1.0).argmax(1)
        return self.message_bits[best]

    def bitwise_map(self, ll: torch.Tensor) -> torch.Tensor:
        """Each bit's most likely value under the message posterior: bits (B, k)."""
        one = torch.stack(
            [ll[:, self.message_bits[:, j] == 1].logsumexp(1) for j in range(self.k)], 1
        )
        zero = torch.stack(
            [ll[:, self.message_bits[:, j] == 0].logsumexp(1) for j in range(self.k)], 1
        )
        tie = torch.rand(one.shape, generator=self.gen) < 0.5
        return torch.where(one == zero, tie, one > zero).long()

    def decode(self, states: torch.Tensor, bitwise: bool = False) -> torch.Tensor:
        ll = self.log_likelihood(states)
        return self.bitwise_map(ll) if bitwise else self.block_map(ll)
