"""Train Act2Comm (``act2comm-train``, ``act2comm train`` or ``python train.py``):
``+experiment=ball_p02 [overrides]`` (Hydra, conf/train.yaml); resume a run with
``ckpt_path=RUN/checkpoints/last.ckpt [iterations=N]``."""

import sys
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from lightning.pytorch.utilities import rank_zero_only
from omegaconf import DictConfig, OmegaConf

from act2comm.apps.common import exit_on_error, hydra_exit_codes
from act2comm.config import CONF_DIR, TrainConfig, less_named
from act2comm.runtime.run_folder import note_existing_run_dirs, run_folder
from act2comm.training.checkpoint import resume_arguments
from act2comm.training.run import plain_config, train


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
@exit_on_error
def main(cfg: DictConfig) -> None:
    hc = HydraConfig.get()
    jobs = hc.launcher.get("n_jobs", 1) if hc.mode.name == "MULTIRUN" else 1
    default = None  # resuming: the config with no overrides, less the settings named
    if cfg.ckpt_path:
        plain = OmegaConf.to_container(hydra.compose("train"), resolve=True)
        default = OmegaConf.create(less_named(plain, list(hc.overrides.task)))
    with run_folder(plain_config(cfg), "train", rank_zero_only.rank):
        finish(train(cfg, hc.runtime.output_dir, default, jobs=jobs if jobs > 0 else 10**6))


def finish(metrics: dict) -> None:
    """The run's last lines: how to resume a stopped run, or the summary."""
    hc = HydraConfig.get()
    if metrics.pop("stopped", None):  # Ctrl-C or SIGTERM
        last = f"{hc.runtime.output_dir}/checkpoints/last.ckpt"
        done = int(metrics["iterations"])
        print(
            f"stopped at iteration {done}; resume with: {command()} ckpt_path={last}",
            file=sys.stderr,
        )
        sys.exit(130)
    if metrics:  # rank 0 of a DDP run, or the only process
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in sorted(metrics.items()))
        threads = torch.get_num_threads()  # the numbers depend on it (docs/training.md)
        on = f"{threads} thread" + ("s" if threads > 1 else "")
        print(f"done: {shown}; on {on}; run folder {hc.runtime.output_dir}")


def command() -> str:
    """How this app was started: ``python train.py``, ``act2comm-train`` or ``act2comm train``
    (which runs this module as ``python -m act2comm.apps.train``)."""
    if __name__ == "__main__":
        return "act2comm train"
    name = Path(sys.argv[0]).name
    return f"python {name}" if name.endswith(".py") else name


def run() -> None:
    """The console script ``act2comm-train`` and ``python train.py``."""
    sys.argv[1:] = resume_arguments(sys.argv[1:])  # a resumed run writes into its own folder
    note_existing_run_dirs(sys.argv[1:])
    with hydra_exit_codes(TrainConfig):
        main()


if __name__ == "__main__":  # act2comm train
    run()
