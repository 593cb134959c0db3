"""The critic network (Sec. 5 (5a)): a belief map Z -> the frozen decoder's logits.

It stands in for quantizer + channel + decoder, so the encoder can be trained through it.
Its architecture is not given by the paper (only its size, 7.6k parameters at the robot
configuration); ours is one MLP shared by the coding rounds, mapping each round's z^(tau)
to that block's logits, which comes close in size.
"""

from __future__ import annotations

import torch
from torch import nn

from act2comm.coder.spec import CodeSpec


class Critic(nn.Module):
    def __init__(self, spec: CodeSpec, n_states: int, hidden: int = 48):
        super().__init__()
        self.spec = spec
        self.net = nn.Sequential(
            nn.Linear(n_states * spec.steps_per_round, hidden),
            nn.ReLU(),
            nn.Linear(hidden, spec.n_symbols),
        )

    def forward(self, Z: torch.Tensor) -> torch.Tensor:
        """Z (N, S, n) -> predicted logits M_hat_c (N, l, 2^mu)."""
        N, S, _ = Z.shape
        z = Z.reshape(N, S, self.spec.rounds, self.spec.steps_per_round).transpose(1, 2)
        return self.net(z.reshape(N, self.spec.rounds, -1))
