"""``python train.py`` composes the config (Hydra) and calls :func:`train`.

A run lives in one folder: ``.hydra/`` (Hydra's record), ``checkpoints/`` (``last.ckpt``,
``best.ckpt``) and ``tb/version_0`` (TensorBoard). ``python train.py ckpt_path=PATH
[iterations=N]`` resumes it from the checkpoint alone -- its own config, its own folder --
and ends bit-identical to the same run never stopped.
"""

from __future__ import annotations

import atexit
from dataclasses import asdict
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch.callbacks import EarlyStopping
from lightning.pytorch.loggers import TensorBoardLogger
from lightning.pytorch.utilities import rank_zero_info, rank_zero_only
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from act2comm.coder.build import problem_from_config, rate_against_capacity, warn_above_capacity
from act2comm.config import (
    CONF_DIR,
    TrainConfig,
    composition_error,
    validate,
)
from act2comm.errors import ConfigError
from act2comm.runtime.process import quiet_lightning, threads_for
from act2comm.runtime.run_folder import RECORDS
from act2comm.training.callbacks import (
    BestCheckpoint,
    IterationProgressBar,
    MessageFigure,
    PolicyFigure,
    RunCheckpoint,
    RunStopped,
    WallTimeEstimate,
)
from act2comm.training.checkpoint import run_config
from act2comm.training.data import MessageDataModule
from act2comm.training.memory import check_memory, describe, gib, resident_bytes
from act2comm.training.module import Act2CommModule, optimizer_steps


def compose_config(*overrides: str) -> TrainConfig:
    """conf/train.yaml with Hydra overrides, validated, outside a Hydra app (benchmarks,
    tests): a fresh run's typed config; what Hydra refuses is a ConfigError, as in the app."""
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        try:
            composed = plain_config(compose("train", overrides=list(overrides)))
        except (HydraException, OmegaConfBaseException) as e:
            raise ConfigError(composition_error(e, TrainConfig)) from None
    return validate(composed)


def plain_config(cfg: DictConfig) -> dict:
    """The run's config as plain containers (checkpoints load with weights_only=True)."""
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("hydra", None)
    return config


def build(
    config: TrainConfig, iterations_done: int = 0
) -> tuple[Act2CommModule, MessageDataModule]:
    """The module and the data of a validated config (a ConfigError before any training)."""
    L.seed_everything(config.seed, verbose=False)
    problem = problem_from_config(config.env, config.code)  # the target pi: solved once
    ratio, line = rate_against_capacity(problem.mdp, problem.spec, config.code.min_reward)
    rank_zero_info(line)
    if rank_zero_only.rank == 0:
        warn_above_capacity(ratio, line)
    parts = check_memory(problem, config)
    rank_zero_info(
        f"memory: about {gib(sum(parts.values()))} at most ({describe(parts)}), beyond the "
        f"{gib(resident_bytes())} this process holds now"
    )
    module = Act2CommModule(config, problem)
    data = config.data
    datamodule = MessageDataModule(
        problem.channel,
        k=problem.spec.k,
        batch_size=data.batch_size,
        initial_state=problem.mdp.initial_state,
        seed=config.seed,
        mode=data.mode,
        val_messages=data.val_messages,
        val_batch_size=data.val_batch_size,
        iterations_done=iterations_done,
    )
    check_capacity(problem.mdp)
    return module, datamodule


def check_capacity(mdp) -> None:
    """Refuse an MDP whose capacity is 0 bits per step before training: every action leads
    to the same next-state distribution in every state reachable from s_0, so the states
    carry no trace of the actions and no message can be sent."""
    T = mdp.T[mdp.reachable_states()]
    if np.abs(T - T[:, :1]).max() <= 1e-12:
        raise ConfigError(
            f"{mdp.name}: every action has the same next-state distribution in every state "
            "reachable from the initial state, so its capacity is 0: no message can be sent"
        )


def train(
    cfg: DictConfig, out_dir: str | Path, default: DictConfig | None = None, jobs: int = 1
) -> dict:
    """Train Act2Comm for ``iterations`` iterations in the run folder ``out_dir``; returns the
    last validation metrics (on DDP's rank 0; other ranks get an empty dict).

    With ``ckpt_path`` the run resumes from that checkpoint with the config stored in it;
    ``default`` (the config with no overrides) tells which settings the command line
    changed, and those must be resumable (:data:`~act2comm.config.RESUMABLE`).
    ``jobs``: the jobs a sweep runs at once, sharing the cores when ``trainer.threads`` is
    null."""
    quiet_lightning()
    atexit.unregister(end_process_group)  # once, however many runs a process trains
    atexit.register(end_process_group)
    defaults = plain_config(default) if default is not None else None
    composed = plain_config(cfg)
    config, done = run_config(composed, defaults)
    devices = config.trainer.devices
    if config.trainer.accelerator == "cpu" and isinstance(devices, int):
        jobs *= devices  # CPU DDP: the processes share the cores too
    torch.set_num_threads(threads_for(config.trainer.threads, jobs))
    module, datamodule = build(config, done)
    out = Path(out_dir)
    check_run_folder(out, resuming=bool(config.ckpt_path))
    trainer = make_trainer(config, out, done)
    try:  # the checkpoint was read safely above; Lightning reads it again, as safely
        trainer.fit(module, datamodule, ckpt_path=config.ckpt_path, weights_only=True)
    except RunStopped:  # Ctrl-C or SIGTERM: last.ckpt is saved
        return {"iterations": int(module.iteration), "stopped": 1.0}
    if module.validated_at != int(module.iteration):  # the budget ended off val_every
        validate_unlogged(trainer, module, datamodule)
    trainer.save_checkpoint(out / "checkpoints" / "last.ckpt", weights_only=False)
    if not trainer.is_global_zero:  # DDP: rank 0 reports
        return {}
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
    metrics["iterations"] = int(module.iteration)
    log_hparams(trainer.logger, config, metrics, float(module.spec.rate))
    return metrics


def end_process_group() -> None:
    """Destroy DDP's process group while the interpreter is still whole. Lightning does so
    at exit for NCCL only; a gloo group (DDP on CPU cores) left to the interpreter's teardown
    can abort the process after a finished run ("terminate called without an active
    exception", exit code -6)."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()


def validate_unlogged(trainer: L.Trainer, module, datamodule) -> None:
    """Validate the final weights for the report and ``hp/*``, leaving the run as it was: no
    curve points, and (outside fit, :meth:`Act2CommModule.on_validation_epoch_end`) the
    module's last and best-met validations those of the run's own. A run extended later
    (``ckpt_path=... iterations=N``) then is exactly the run that had N from the start."""
    loggers, trainer.loggers = trainer.loggers, []
    try:
        trainer.validate(module, datamodule, verbose=False)
    finally:
        trainer.loggers = loggers


def check_run_folder(out: Path, resuming: bool) -> None:
    """A fresh run starts only in a folder that holds no run (its records aside: ``.hydra``,
    ``config.yaml``, ``train.log``): it would overwrite that run's ``last.ckpt`` and keep its
    ``best.ckpt``. Only the first process checks: under DDP the others start in the folder
    the first one has begun to fill."""
    if resuming or not out.is_dir() or rank_zero_only.rank > 0:
        return
    held = [p.name for p in out.iterdir() if p.name not in (*RECORDS, "train.log")]
    if held:
        raise ConfigError(
            f"the run folder {out} already holds a run ({', '.join(sorted(held))}): resume it "
            f"with ckpt_path={out / 'checkpoints' / 'last.ckpt'} or choose another "
            "hydra.run.dir"
        )


def make_trainer(config: TrainConfig, out: Path, done: int) -> L.Trainer:
    """Lightning's Trainer for a run folder; ``done``: the iterations a resumed run has
    (its TensorBoard events from there on, left by a killed run, are purged)."""
    trainer_args = {k: v for k, v in asdict(config.trainer).items() if k != "threads"}
    logger = TensorBoardLogger(
        out,
        name=config.logger.name,
        version=0,
        default_hp_metric=False,
        purge_step=done + 1 if done else None,  # events are logged at the iteration done
    )
    checkpoints = out / "checkpoints"
    try:
        return L.Trainer(
            **trainer_args,
            default_root_dir=out,
            max_steps=optimizer_steps(config.model, config.iterations),
            val_check_interval=config.val_every,
            check_val_every_n_epoch=None,
            num_sanity_val_steps=0,
            logger=logger,
            callbacks=[
                BestCheckpoint(
                    dirpath=checkpoints,
                    filename="best",
                    **asdict(config.callbacks.checkpoint),
                ),
                RunCheckpoint(checkpoints / "last.ckpt", config.checkpoint_minutes),
                PolicyFigure(),
                MessageFigure(),
                WallTimeEstimate(),
            ]
            + stop_when_reached(config.callbacks.stop_below)
            + ([IterationProgressBar()] if config.trainer.enable_progress_bar else []),
        )
    except (MisconfigurationException, ValueError, TypeError) as e:
        first = str(e).strip().splitlines()[0]
        raise ConfigError(f"trainer: {first}") from None


def stop_when_reached(level: float | None) -> list:
    """``callbacks.stop_below`` (ours): end training at the first validation whose
    ``val/select`` is below it (e.g. 1e-9: no bit error on the validation messages at a met
    reward level); null: run every iteration."""
    if level is None:
        return []
    return [EarlyStopping("val/select", mode="min", patience=10**9, stopping_threshold=level)]


def hparams(config: TrainConfig) -> dict:
    """The run's settings for TensorBoard's HParams view; Lightning's logger flattens the
    groups into scalars (``model/control/lam``)."""
    groups = ("seed", "iterations", "env", "code", "model", "data")
    return {name: getattr(config, name) for name in groups}


def log_hparams(logger, config: TrainConfig, metrics: dict, rate: float) -> None:
    """The settings with the final validation BER, BLER, reward and the rate, so a sweep
    compares at a glance."""
    final = {f"hp/{k[4:]}": v for k, v in metrics.items() if k.startswith("val/")}
    logger.log_hyperparams(hparams(config), {**final, "hp/rate": rate})
    logger.finalize("success")  # written after fit and validate: flush and close the events
