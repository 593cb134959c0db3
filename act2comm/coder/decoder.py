"""The Act2Comm decoder (Sec. 5 (3c), App. E): observed states -> block logits (l, 2^mu).

The states of each coding round form one input row; a linear layer, positional encoding and
L_r transformer layers give D_{L_r}, and a linear head the logits of each block.

Input: by default each step contributes its transition (s_t, s_{t+1}) -- the
receiver sees the whole sequence s_0 ... s_n, s_0 being where the last message ended. This
departs from the paper's literal states-only input, kept as ``decoder_input="states"``.
"""

from __future__ import annotations

import torch
from torch import nn

from act2comm.coder.layers import PositionalEncoding, StateFeatures, transformer
from act2comm.coder.spec import CodeSpec
from act2comm.errors import ConfigError

DECODER_INPUTS = ("transitions", "states")


class Decoder(nn.Module):
    def __init__(
        self,
        spec: CodeSpec,
        features: StateFeatures,
        d: int = 32,
        layers: int = 4,
        heads: int = 4,
        decoder_input: str = "transitions",
    ):
        super().__init__()
        if decoder_input not in DECODER_INPUTS:
            raise ConfigError(f"model.decoder_input must be one of {DECODER_INPUTS}")
        self.spec, self.features, self.transitions = spec, features, decoder_input == "transitions"
        per_step = features.state_dim * (2 if self.transitions else 1)
        self.embed = nn.Linear(spec.steps_per_round * per_step, d)
        self.position = PositionalEncoding(d, spec.rounds)
        self.transformer = transformer(d, layers, heads)
        self.head = nn.Linear(d, spec.n_symbols)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """states (N, n + 1), s_0 ... s_n -> logits M_hat (N, l, 2^mu)."""
        f = self.features.states
        x = (
            torch.cat([f(states[:, :-1]), f(states[:, 1:])], -1)
            if self.transitions
            else f(states[:, 1:])
        )
        x = x.reshape(states.shape[0], self.spec.rounds, -1)  # one row per coding round
        return self.head(self.transformer(self.position(self.embed(x))))
