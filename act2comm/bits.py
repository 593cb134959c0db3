"""Bit strings as integers and back, most significant bit first (every layer's helper)."""

from __future__ import annotations

import torch


def bit_weights(n_bits: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """2^(n-1) ... 1: the place values of n bits, most significant first."""
    return 2 ** torch.arange(n_bits - 1, -1, -1, device=device)


def all_values(n_bits: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """The bits of every value 0 .. 2^n - 1, most significant first: (2^n, n)."""
    values = torch.arange(2**n_bits, device=device)[:, None]
    return (values // bit_weights(n_bits, device)) % 2
