"""The process's settings that every entry point shares: torch's threads for a job, and
Lightning's rank-zero messages without its noise."""

from __future__ import annotations

import logging
import os


class _LightningNoise(logging.Filter):
    """Drops Lightning's advert for its cloud logger and its "`Trainer.fit` stopped:
    `max_steps=N` reached" (N counts optimizer steps, several per iteration; the run's own
    "done: iterations = ..." line says where it ended)."""

    NOISE = ("💡 Tip:", "`Trainer.fit` stopped: `max_steps=")

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(self.NOISE)


def quiet_lightning() -> None:
    """Install :class:`_LightningNoise` where Lightning's rank-zero messages are logged."""
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _LightningNoise) for f in logger.filters):
            logger.addFilter(_LightningNoise())


def threads_for(requested: int | None, jobs: int = 1) -> int:
    """torch threads for one job: ``requested``, else ``OMP_NUM_THREADS`` if set, else the
    cores this process may use divided among ``jobs`` jobs running at once (a joblib sweep
    or CPU DDP), at least one."""
    if requested is not None:
        return int(requested)
    if os.environ.get("OMP_NUM_THREADS", "").isdigit() and int(os.environ["OMP_NUM_THREADS"]):
        return int(os.environ["OMP_NUM_THREADS"])
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // max(1, jobs))
