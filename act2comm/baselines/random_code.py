"""The random-coding baseline (SPEC 4): decision rules drawn i.i.d. per (t, s) from a target
policy pi, decoded by exact maximum a posteriori over all 2^k codewords.

With pi = pi*_V of Theorem 2 the long-run reward is V by construction; this is the classical
achievability scheme of information theory on the EAS channel.
"""

from __future__ import annotations

import numpy as np
import torch

from act2comm.channel import EASChannel
from act2comm.coder.spec import CodeSpec
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP

MAX_K = 16


class RandomCode:
    """A codebook U_m in X^{S x n} for every message m, shared by sender and receiver."""

    def __init__(self, mdp: TabularMDP, spec: CodeSpec, policy: np.ndarray, seed: int):
        if spec.k > MAX_K:
            raise ConfigError(f"random_code decodes over all 2^k codewords: k = {spec.k} > {MAX_K}")
        self.mdp, self.spec, self.channel = mdp, spec, EASChannel(mdp)
        self.target = np.asarray(policy, dtype=float)
        gen = torch.Generator().manual_seed(seed)
        M, S, n = 2**spec.k, mdp.n_states, spec.n
        pi = torch.tensor(self.target, dtype=torch.float64)
        draws = torch.multinomial(pi, M * n, replacement=True, generator=gen)  # (S, M n)
        self.codebook = draws.reshape(S, M, n).permute(1, 0, 2).contiguous()  # (M, S, n)
        with np.errstate(divide="ignore"):
            self.log_T = torch.tensor(np.log(mdp.T), dtype=torch.float64)  # -inf where 0
        self.weights = 2 ** torch.arange(spec.k - 1, -1, -1)

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        """log P(s_1 .. s_n | s_0, U_m) for every codeword m: (B, n + 1) -> (B, M)."""
        total = torch.zeros(states.shape[0], self.codebook.shape[0], dtype=torch.float64)
        rows = torch.arange(self.mdp.n_states)[:, None]
        for t in range(self.spec.n):
            # L[s, s', m] = log T(s' | s, U_m[s, t]): one table per step, then a row per message
            L = self.log_T[rows, self.codebook[:, :, t].T].permute(0, 2, 1)
            total += L[states[:, t], states[:, t + 1]]
        return total

    def send(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        """Play each message's codeword from ``slots``; decode by block MAP (uniform prior,
        ties broken at random). Returns states, actions, codewords and the decoded bits."""
        m = (bits * self.weights).sum(1)
        U = self.codebook[m]
        states, actions = self.channel.rollout(slots, U, gen)
        ll = self.log_likelihood(states)
        noise = torch.rand(ll.shape, generator=gen, dtype=torch.float64)  # random tie-break
        best = torch.where(ll == ll.max(1, keepdim=True).values, noise, -1.0).argmax(1)
        decoded = (best[:, None] // self.weights) % 2
        return states, actions, U, decoded
