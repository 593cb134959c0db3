"""BER and BLER as torchmetrics ``Metric``s (SPEC 2): messages are the units of a batch."""

from __future__ import annotations

import torch
from torchmetrics import Metric


class BitErrorRate(Metric):
    """Bit errors / message bits."""

    full_state_update = False

    def __init__(self):
        super().__init__()
        self.add_state("errors", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")
        self.add_state("bits", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def update(self, decoded: torch.Tensor, sent: torch.Tensor) -> None:
        self.errors += (decoded != sent).sum()
        self.bits += sent.numel()

    def compute(self) -> torch.Tensor:
        return self.errors.float() / self.bits.clamp(min=1)


class BlockErrorRate(Metric):
    """Messages with any bit wrong / messages."""

    full_state_update = False

    def __init__(self):
        super().__init__()
        self.add_state("errors", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")
        self.add_state("messages", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def update(self, decoded: torch.Tensor, sent: torch.Tensor) -> None:
        self.errors += (decoded != sent).any(dim=-1).sum()
        self.messages += sent.shape[0]

    def compute(self) -> torch.Tensor:
        return self.errors.float() / self.messages.clamp(min=1)
