"""The random-coding baseline (SPEC 4): decision rules drawn i.i.d. per (t, s) from a target
policy pi, decoded by exact MAP over all 2^k codewords (block MAP by default, bitwise MAP
with ``bitwise=True``).

With pi = pi*_V of Theorem 2 the long-run reward is V by construction; this is the classical
achievability scheme of information theory on the EAS channel.
"""

from __future__ import annotations

import numpy as np
import torch

from act2comm.channel import EASChannel
from act2comm.coder.spec import CodeSpec
from act2comm.evaluation.map_decoder import CodebookDecoder, check_enumerable
from act2comm.mdp import TabularMDP


class RandomCode:
    """A codebook U_m in X^{S x n} for every message m, shared by sender and receiver."""

    def __init__(
        self, mdp: TabularMDP, spec: CodeSpec, policy: np.ndarray, seed: int, bitwise: bool = False
    ):
        check_enumerable(spec.k)  # before drawing 2^k codewords
        self.mdp, self.spec, self.channel, self.bitwise = mdp, spec, EASChannel(mdp), bitwise
        self.target = np.asarray(policy, dtype=float)
        gen = torch.Generator().manual_seed(seed)
        M, S, n = 2**spec.k, mdp.n_states, spec.n
        pi = torch.tensor(self.target, dtype=torch.float64)
        draws = torch.multinomial(pi, M * n, replacement=True, generator=gen)  # (S, M n)
        codebook = draws.reshape(S, M, n).permute(1, 0, 2).contiguous()  # (M, S, n)
        self.decoder = CodebookDecoder(mdp, codebook, spec.k, seed)
        self.codebook, self.weights = codebook, self.decoder.weights

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        return self.decoder.log_likelihood(states)

    def send(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        """Play each message's codeword from ``slots`` and decode it by exact MAP. Returns
        states, actions, codewords and the decoded bits."""
        U = self.codebook[(bits * self.weights).sum(1)]
        states, actions = self.channel.rollout(slots, U, gen)
        return states, actions, U, self.decoder.decode(states, self.bitwise)
