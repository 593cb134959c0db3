"""What the compiled loops (numba: the channel's rollout, the attention of coder/attention.py,
the exact decoders' kernels in schemes/kernels.py) share: they run on as many threads as
torch does.

numba starts its pool of threads at the first parallel call, as many as
``NUMBA_NUM_THREADS`` (all cores by default), and ``set_num_threads`` only limits how many
take part. With OpenMP's pool, the ones left out still spin after every call: a job given
one thread (``trainer.threads=1``, two jobs on two cores) kept a second core half busy and
ran several times slower. So the pool is started at torch's thread count.
"""

from __future__ import annotations

import numba
import torch
from numba.np.ufunc import parallel


def threads() -> int:
    """Set numba's threads for the next call to torch's, within the pool numba started (at
    the first call: torch's count, at most ``NUMBA_NUM_THREADS``)."""
    n = max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS))
    if not parallel._is_initialized:  # numba's own: the pool starts with NUM_THREADS threads
        parallel.NUM_THREADS = numba.config.NUMBA_NUM_THREADS = n
    n = min(n, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(n)
    return n
