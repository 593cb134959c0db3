"""A checkpoint is the run: resumed with its own config (read safely by
:func:`act2comm.schemes.stored.read_checkpoint`)."""

from __future__ import annotations

import time
from pathlib import Path

from act2comm.config import TrainConfig, run_settings
from act2comm.errors import Act2CommError, ConfigError
from act2comm.schemes.stored import read_checkpoint, resumable, stored_config


def run_folder(ckpt_path: str | Path) -> Path:
    """The folder of the run a checkpoint belongs to: RUN for RUN/checkpoints/x.ckpt, else
    the checkpoint's own folder."""
    path = Path(ckpt_path).resolve()
    return path.parent.parent if path.parent.name == "checkpoints" else path.parent


def run_config(config: dict, default: dict | None = None) -> tuple[TrainConfig, int]:
    """The typed config a run trains with and the iterations it has done: ``config`` and 0
    for a fresh run; with ``ckpt_path``, the checkpoint's own config with the command line's
    resumable settings (:func:`~act2comm.config.run_settings`; ``default``, the config with
    no overrides, tells which settings the command line changed) and its iteration."""
    ckpt = read_checkpoint(config["ckpt_path"]) if config.get("ckpt_path") else None
    if ckpt is not None and not resumable(ckpt):
        raise ConfigError(
            f"ckpt_path: {config['ckpt_path']} holds no optimizer state (a zoo checkpoint, "
            "for evaluation): resume from the run's own checkpoints/last.ckpt"
        )
    stored = None if ckpt is None else stored_config(ckpt)
    done = 0 if ckpt is None else int(ckpt["state_dict"]["iteration"])
    return run_settings(config, stored, default, done), done


def resume_arguments(argv: list[str]) -> list[str]:
    """``ckpt_path=RUN/checkpoints/x.ckpt`` without ``hydra.run.dir``: the run folder is RUN,
    and Hydra's record of this resume goes to ``RUN/.hydra/resumed-TIME`` (the run's own
    ``.hydra`` stays as it was)."""
    paths = [a.split("=", 1)[1] for a in argv if a.startswith("ckpt_path=")]
    if not paths or not Path(paths[-1]).is_file() or not _resumable_file(paths[-1]):
        return argv  # nothing to resume: train reports why, from a folder of its own
    extra = []
    if not any(a.startswith("hydra.run.dir=") for a in argv):
        folder = str(run_folder(paths[-1]))
        extra.append(
            f"hydra.run.dir='{folder}'" if "'" not in folder else f"hydra.run.dir={folder}"
        )
    if not any(a.startswith("hydra.output_subdir=") for a in argv):
        extra.append(f"hydra.output_subdir=.hydra/resumed-{time.strftime('%Y-%m-%d_%H-%M-%S')}")
    return [*argv, *extra]


def _resumable_file(path: str) -> bool:
    """False for a checkpoint that is readable but holds no optimizer state (a zoo file):
    its refusal must not write Hydra's files into the zoo's folder."""
    try:
        return resumable(read_checkpoint(path))
    except Act2CommError:
        return True  # unreadable: train refuses it with the reason
