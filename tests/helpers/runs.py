"""Runs for the tests: training in this process (:func:`train_in_process`), and the
command line as a user types it (:func:`run_python`; :func:`run_apps` for many command lines
of the apps in one process)."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import random
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]

TINY_TRAINING = [  # the wheel for 2 iterations at a tiny size
    "env=lucky_wheel",
    "iterations=2",
    "val_every=2",
    "data.batch_size=64",
    "data.val_messages=64",
    "data.val_batch_size=64",
    "model.loss.s_in=2",
    "trainer.enable_progress_bar=false",
]


def run_python(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``python ARGS`` in the repository root, as a user would, capturing its output."""
    return subprocess.run(
        [sys.executable, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )


def run_apps(*commands: list[str], timeout: float = 600) -> list[subprocess.CompletedProcess]:
    """Run command lines of ``train.py`` / ``evaluate.py`` (each ``["train.py", arg, ...]``)
    one after the other in one fresh Python process (``tests/helpers/entry_driver.py``), each
    as a user types it; one result per command line: its exit code and output, as
    :func:`run_python` gives them. One process instead of one each saves their start-up."""
    cases = [[script, [str(a) for a in args], {}] for script, *args in commands]
    proc = subprocess.run(
        [sys.executable, "tests/helpers/entry_driver.py"],
        input=json.dumps(cases),
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return [
        subprocess.CompletedProcess(command, r["code"], r["stdout"], r["stderr"])
        for command, r in zip(commands, json.loads(proc.stdout), strict=True)
    ]


def train_in_process(out_dir: str | Path, *overrides: str) -> dict:
    """What ``python train.py OVERRIDES hydra.run.dir=OUT_DIR`` trains, in this process:
    conf/train.yaml with the overrides, trained into the run folder ``out_dir``; returns
    :func:`~act2comm.training.run.train`'s metrics (the app's ``done: ...`` line). With
    ``ckpt_path=`` the run resumes, the overrides checked against the config of no
    overrides as the app does; ``out_dir`` is then the checkpoint's own run folder.

    A ConfigError is raised, not turned into exit code 2 (the command line's tests run the
    app). What training sets for the whole process (torch's threads, the global seeds and
    ``PL_GLOBAL_SEED``, warning filters) is put back afterwards, so later tests start as
    they would have."""
    from omegaconf import OmegaConf

    from act2comm.training.run import compose_config, train

    config = OmegaConf.create(compose_config(*overrides))
    resume = any(o.startswith("ckpt_path=") for o in overrides)
    default = OmegaConf.create(compose_config()) if resume else None
    with _process_state_kept(), warnings.catch_warnings():
        # as the app does: a deprecation inside Lightning's use of torch's pytree
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        return train(config, Path(out_dir), default)


def fit_quietly(module, data, iterations: int, **trainer_args):
    """``iterations`` Act2Comm iterations of a built module and data on the CPU, with no
    logger, checkpoints, progress bar or summary; returns the trainer."""
    import lightning as L

    from act2comm.training.module import optimizer_steps

    trainer = L.Trainer(
        accelerator="cpu",
        max_steps=optimizer_steps(module.settings, iterations),
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        **trainer_args,
    )
    trainer.fit(module, data)
    return trainer


def tiny_checkpoint(out_dir: Path, *overrides: str) -> Path:
    """Train the wheel for 2 iterations at a tiny size (in this process); returns its
    last.ckpt."""
    train_in_process(out_dir, *TINY_TRAINING, *overrides)
    return out_dir / "checkpoints" / "last.ckpt"


@contextlib.contextmanager
def console_messages():
    """The log messages of INFO and above during the block, as the list the block gets: what
    the app's console shows of the log (Lightning's own handler prints its INFO records),
    its rank-zero lines once the app's filter has dropped their noise."""
    messages: list[str] = []
    seen: set[int] = set()

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if id(record) not in seen:  # a record reaching both Lightning's logger and root
                seen.add(id(record))
                messages.append(record.getMessage())

    handler = Collect(logging.INFO)
    root = logging.getLogger()
    # Lightning's loggers stop propagating where the root logger had no handler at import
    loggers = [root, logging.getLogger("lightning.pytorch"), logging.getLogger("lightning.fabric")]
    level = root.level
    root.setLevel(logging.INFO)
    for logger in loggers:
        logger.addHandler(handler)
    try:
        yield messages
    finally:
        for logger in loggers:
            logger.removeHandler(handler)
        root.setLevel(level)


@contextlib.contextmanager
def _process_state_kept():
    threads, environ = torch.get_num_threads(), dict(os.environ)
    rngs = random.getstate(), np.random.get_state(), torch.random.get_rng_state()
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        os.environ.clear()
        os.environ.update(environ)
        random.setstate(rngs[0])
        np.random.set_state(rngs[1])
        torch.random.set_rng_state(rngs[2])
