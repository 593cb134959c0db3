"""The random-coding baseline: decision rules drawn i.i.d. per (t, s) from a target
policy pi, decoded by exact MAP over all 2^k codewords (block or bitwise MAP).

With pi = pi*_V of Theorem 2 the long-run reward is V by construction; this is the classical
achievability scheme of information theory on the EAS channel.
"""

from __future__ import annotations

import numpy as np
import torch

from act2comm.bits import bit_weights
from act2comm.channel import EASChannel, action_dtype
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import Transmission
from act2comm.mdp import TabularMDP
from act2comm.schemes.map_decoder import MAP_DECODERS, CodebookDecoder, check_enumerable

LONG_MESSAGES = "scheme=posterior_matching form=intervals sends and decodes any k"


class Codebook:
    """A codebook U_m in X^{S x n} for every message m (2^k, S, n), shared by sender and
    receiver and decoded by exact MAP; ``target``: the policy pi it aims at (its MSEs)."""

    decoders = MAP_DECODERS

    def __init__(self, mdp: TabularMDP, spec: CodeSpec, codebook: torch.Tensor, target, seed: int):
        self.mdp, self.spec, self.channel = mdp, spec, EASChannel(mdp)
        self.target = np.asarray(target, dtype=float)
        self.decoder = CodebookDecoder(mdp, codebook, spec.k, seed)
        self.codebook, self.weights = codebook, bit_weights(spec.k)

    def transmit(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        """Play each message's codeword U_m from ``slots``."""
        U = self.codebook[(bits * self.weights).sum(1)]
        states, actions = self.channel.rollout(slots, U, gen)
        return Transmission(None, U, states, actions, None)

    def round_rules(self, bits: torch.Tensor, states: list, actions: list) -> torch.Tensor:
        """Round tau = len(actions) / steps of U_m (the plug-in transmitter): (S, steps)."""
        steps = self.spec.steps_per_round
        t = len(actions) // steps * steps
        return self.codebook[int((bits * self.weights).sum())][:, t : t + steps]

    def decode(self, states: torch.Tensor, rules=MAP_DECODERS) -> dict[str, torch.Tensor]:
        return self.decoder.decode(states, rules)


class RandomCode(Codebook):
    """The codebook drawn i.i.d. per (m, s, t) from the target policy pi."""

    def __init__(self, mdp: TabularMDP, spec: CodeSpec, policy: np.ndarray, seed: int):
        check_enumerable(spec.k, instead=LONG_MESSAGES)  # before drawing 2^k codewords
        gen = torch.Generator().manual_seed(seed)
        M, S, n = 2**spec.k, mdp.n_states, spec.n
        pi = torch.tensor(np.asarray(policy, dtype=float), dtype=torch.float64)
        dtype = torch.from_numpy(np.empty(0, action_dtype(mdp.n_actions))).dtype
        codebook = torch.empty(M, S, n, dtype=dtype)
        for s in range(S):  # a state's row at a time: the same draws as all rows at once
            draws = torch.multinomial(pi[s : s + 1], M * n, replacement=True, generator=gen)
            codebook[:, s] = draws.reshape(M, n)
        super().__init__(mdp, spec, codebook, policy, seed)
