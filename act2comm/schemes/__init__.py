"""Schemes: a way to send k bits through the MDP and to decode them from the states.

A scheme has ``spec`` (CodeSpec), ``mdp``, ``channel`` (EASChannel), ``target`` (the policy
pi it plays towards, (S, X)), ``decoders`` (the rules it offers), ``transmit(bits, slots,
gen) -> Transmission`` and ``decode(states, rules) -> {rule: bits}`` (:class:`Scheme`). The
trained coder (``neural``), the random code and posterior matching implement it; the exact
MAP decoders (``map_decoder``) serve all three."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch

from act2comm.channel import EASChannel
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import Transmission
from act2comm.mdp import TabularMDP


class Scheme(Protocol):
    spec: CodeSpec
    mdp: TabularMDP
    channel: EASChannel
    target: np.ndarray
    decoders: tuple[str, ...]

    def transmit(
        self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator
    ) -> Transmission: ...

    def decode(self, states: torch.Tensor, rules) -> dict[str, torch.Tensor]: ...
