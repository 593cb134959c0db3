"""A checkpoint is the run: resumed with its own config (read safely by
:func:`act2comm.schemes.stored.read_checkpoint`)."""

from __future__ import annotations

import copy
import time
from pathlib import Path

from act2comm.config import TrainConfig, as_dict, flatten, same, set_key, validate
from act2comm.errors import Act2CommError, ConfigError
from act2comm.schemes.stored import read_checkpoint, resumable, stored_config

# the settings a resumed run may change; everything else is the checkpoint's own
RESUMABLE = (
    "iterations",
    "ckpt_path",
    "checkpoint_minutes",
    "trainer.threads",
    "trainer.enable_progress_bar",
)


def run_folder(ckpt_path: str | Path) -> Path:
    """The folder of the run a checkpoint belongs to: RUN for RUN/checkpoints/x.ckpt, else
    the checkpoint's own folder."""
    path = Path(ckpt_path).resolve()
    return path.parent.parent if path.parent.name == "checkpoints" else path.parent


TAIL_KEYS = ("model.tail.encoder_iterations", "model.tail.optimizer", "model.tail.start")


def _same_past(key: str, have: dict, asked: dict, done: int) -> bool:
    """The decoder-only tail's settings (``TAIL_KEYS``) may change on resume where the
    iterations run so far are those of both settings: neither ``model.tail.encoder_iterations``
    (null: none) lies before the checkpoint's iteration, so a finished run gains a tail as
    the longer run would have."""
    limits = (have.get(TAIL_KEYS[0]), asked.get(TAIL_KEYS[0]))
    return key in TAIL_KEYS and all(v is None or int(v) >= done for v in limits)


def resumed_config(stored: dict, composed: dict, default: dict, done: int = 0) -> dict:
    """The stored config with the resumable settings of the command line.

    ``composed`` is the command line's config and ``default`` the config with no overrides:
    a setting the command line changed (they differ there) must either be resumable (at the
    checkpoint's iteration ``done``) or agree with the stored value, else the resume is
    refused rather than silently training another run."""
    have, asked, base = flatten(stored), flatten(composed), flatten(default)
    changed = sorted(k for k in asked.keys() | base.keys() if not same(asked.get(k), base.get(k)))
    config = copy.deepcopy(stored)
    for key in changed:
        if key in RESUMABLE or _same_past(key, have, asked, done):
            set_key(config, key, asked.get(key))
        elif not same(asked.get(key), have.get(key)):
            raise ConfigError(
                f"{key}={asked.get(key)} contradicts the checkpoint's {key}={have.get(key)}; "
                f"a resumed run keeps its own config, only {', '.join(RESUMABLE)} may change"
            )
    for key in RESUMABLE:  # settings older checkpoints lack take today's defaults
        if key not in have and key not in changed:
            set_key(config, key, asked.get(key))
    config["ckpt_path"] = composed["ckpt_path"]
    return config


def run_config(config: dict, default: dict | None = None) -> tuple[TrainConfig, int]:
    """The typed config a run trains with (validated here, once) and the iterations it has
    done: ``config`` itself and 0 for a fresh run; with ``ckpt_path``, the checkpoint's own
    config (upgraded, :func:`resumed_config` with ``default``, the config with no overrides,
    or ``config``) and the checkpoint's iteration, which ``iterations`` may not lie below."""
    if not config.get("ckpt_path"):
        return validate(config), 0
    ckpt = read_checkpoint(config["ckpt_path"])
    if not resumable(ckpt):
        raise ConfigError(
            f"ckpt_path: {config['ckpt_path']} holds no optimizer state (a zoo checkpoint, "
            "for evaluation): resume from the run's own checkpoints/last.ckpt"
        )
    done = int(ckpt["state_dict"]["iteration"])
    stored = as_dict(stored_config(ckpt))
    config = validate(resumed_config(stored, config, default or config, done))
    if done > config.iterations:
        raise ConfigError(
            f"the checkpoint is at iteration {done}: iterations must be >= {done}, "
            f"got {config.iterations}"
        )
    return config, done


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
