"""BER and BLER as torchmetrics ``Metric``s: messages are the units of a batch."""

from __future__ import annotations

import torch
from torchmetrics import Metric


class _ErrorRate(Metric):
    """errors / units, summed over updates (and over ranks)."""

    full_state_update = False

    def __init__(self):
        super().__init__()
        self.add_state("errors", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")
        self.add_state("units", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def count(self, wrong: torch.Tensor) -> tuple[torch.Tensor, int]:
        raise NotImplementedError

    def update(self, decoded: torch.Tensor, sent: torch.Tensor) -> None:
        errors, units = self.count(decoded != sent)
        self.errors += errors
        self.units += units

    def compute(self) -> torch.Tensor:
        return self.errors.float() / self.units.clamp(min=1)


class BitErrorRate(_ErrorRate):
    """Bit errors / message bits."""

    def count(self, wrong):
        return wrong.sum(), wrong.numel()


class BlockErrorRate(_ErrorRate):
    """Messages with any bit wrong / messages."""

    def count(self, wrong):
        return wrong.any(dim=-1).sum(), wrong.shape[0]
