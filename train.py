"""Train Act2Comm: ``python train.py +experiment=ball_p02 [overrides]`` (Hydra, conf/train.yaml)."""

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from act2comm.app import exit_on_error
from act2comm.training.run import train


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
@exit_on_error
def main(cfg: DictConfig) -> None:
    out = HydraConfig.get().runtime.output_dir
    metrics = train(cfg, out)
    if metrics:  # rank 0 of a DDP run, or the only process
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in sorted(metrics.items()))
        print(f"done: {shown}; run folder {out}")


if __name__ == "__main__":
    main()
