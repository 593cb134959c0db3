"""Keep freed memory in the process: the one allocator setting the entry points make.

glibc's malloc serves every block above its mmap threshold (128 KiB, rising to at most
32 MiB) with a fresh ``mmap`` and gives it back to the system when it is freed, so the next
tensor of that size page-faults every page in again. The coder's tensors are of that size
(a decoder layer's activations for the s_in = 20 critic neighbours at batch 1024 are
42 MB), and on this project's machines the faults dominated: a ReLU over 81920 x 128
float32 took 280 ns a row with a fresh output and 38 ns into a reused one. With
``M_MMAP_MAX = 0`` every block comes from the heap, and a trim threshold of 2 GiB keeps
what is freed for the next allocation (the process keeps its peak memory until it exits).
The numbers a run computes do not change; ``docs/benchmarks.md`` gives what it saves.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4  # glibc's mallopt parameters (malloc.h)
KEEP_BYTES = 2**31 - 1  # mallopt takes an int


def keep_freed_memory(enabled: bool = True) -> bool:
    """Set (or, with ``enabled=False``, restore glibc's defaults for) the two parameters;
    returns whether glibc took them (False off glibc, where nothing is changed)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mmap_max, trim = (0, KEEP_BYTES) if enabled else (65536, 128 * 1024)
    return bool(mallopt(M_MMAP_MAX, mmap_max)) and bool(mallopt(M_TRIM_THRESHOLD, trim))
