"""``python train.py`` composes the config (Hydra) and calls :func:`train`."""

from __future__ import annotations

from pathlib import Path

import lightning as L
from hydra import compose, initialize_config_dir
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger
from omegaconf import DictConfig, OmegaConf

from act2comm.errors import ConfigError
from act2comm.training.callbacks import IterationProgressBar, MessageFigure, PolicyFigure
from act2comm.training.data import MessageDataModule
from act2comm.training.module import Act2CommModule, optimizer_steps

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def compose_config(*overrides: str) -> dict:
    """conf/train.yaml with Hydra overrides, outside a Hydra app (benchmarks, tests)."""
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return plain_config(compose("train", overrides=list(overrides)))


def plain_config(cfg: DictConfig) -> dict:
    """The run's config as plain containers (checkpoints load with weights_only=True)."""
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("hydra", None)
    return config


def build(config: dict) -> tuple[Act2CommModule, MessageDataModule]:
    """Validate the config (ConfigError before any training) and build module and data."""
    if int(config["iterations"]) <= 0:
        raise ConfigError(f"iterations must be > 0, got {config['iterations']}")
    if int(config["val_every"]) <= 0:
        raise ConfigError(f"val_every must be > 0, got {config['val_every']}")
    L.seed_everything(int(config["seed"]), verbose=False)
    module = Act2CommModule(config)
    data = config["data"]
    datamodule = MessageDataModule(
        k=module.spec.k,
        batch_size=int(data["batch_size"]),
        initial_state=module.mdp.initial_state,
        seed=int(config["seed"]),
        mode=data["mode"],
        val_messages=int(data["val_messages"]),
        val_batch_size=int(data["val_batch_size"]),
    )
    return module, datamodule


def train(cfg: DictConfig, out_dir: str | Path) -> dict:
    """Train Act2Comm for ``iterations`` iterations; returns the last validation metrics
    (on DDP's rank 0; other ranks get an empty dict)."""
    config = plain_config(cfg)
    module, datamodule = build(config)
    if config.get("ckpt_path") and not Path(config["ckpt_path"]).is_file():
        raise ConfigError(f"ckpt_path: no such checkpoint {config['ckpt_path']}")
    out = Path(out_dir)
    progress_bar = config["trainer"].get("enable_progress_bar", True)
    trainer = L.Trainer(
        **config["trainer"],
        default_root_dir=out,
        max_steps=optimizer_steps(config["model"], int(config["iterations"])),  # SPEC 2b
        val_check_interval=int(config["val_every"]),
        check_val_every_n_epoch=None,
        num_sanity_val_steps=0,
        logger=TensorBoardLogger(out, name=config["logger"]["name"], default_hp_metric=False),
        callbacks=[
            ModelCheckpoint(
                dirpath=out / "checkpoints", filename="best", **config["callbacks"]["checkpoint"]
            ),
            PolicyFigure(),
            MessageFigure(),
        ]
        + ([IterationProgressBar()] if progress_bar else []),
    )
    trainer.fit(module, datamodule, ckpt_path=config.get("ckpt_path"))
    # the final weights get their own validation and last.ckpt, wherever the budget ended
    # relative to val_every (a resumed run's validation schedule is Lightning's, not ours)
    trainer.validate(module, datamodule, verbose=False)
    trainer.save_checkpoint(out / "checkpoints" / "last.ckpt")
    if not trainer.is_global_zero:  # DDP: rank 0 reports
        return {}
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
    metrics["iterations"] = int(module.iteration)
    log_hparams(trainer.logger, config, metrics, float(module.spec.rate))
    return metrics


def hparams(config: dict) -> dict:
    """The run's settings as flat scalars (``model.lam``), for TensorBoard's HParams view."""
    flat = {"seed": config["seed"], "iterations": config["iterations"]}
    for group in ("env", "code", "model", "data"):
        for key, value in config[group].items():
            flat[f"{group}.{key}"] = (
                value if isinstance(value, int | float | str | bool) else str(value)
            )
    return flat


def log_hparams(logger, config: dict, metrics: dict, rate: float) -> None:
    """The settings with the final validation BER, BLER, reward and the rate, so a sweep
    compares at a glance."""
    final = {f"hp/{k[4:]}": v for k, v in metrics.items() if k.startswith("val/")}
    logger.log_hyperparams(hparams(config), {**final, "hp/rate": rate})
    logger.finalize("success")  # written after fit and validate: flush and close the events
