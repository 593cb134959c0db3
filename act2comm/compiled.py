"""What the compiled loops (numba: the channel's rollout, the exact decoders' kernels in
schemes/kernels.py) share: they run on as many threads as torch does."""

from __future__ import annotations

import numba
import torch


def threads() -> int:
    """Set numba's threads for the next call to torch's, within what numba started with."""
    n = max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n
