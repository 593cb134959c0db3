"""Entry point: ``python train.py [env=NAME] [overrides]`` (Hydra, conf/train.yaml)."""

import hydra
from omegaconf import DictConfig

from act2comm.app import exit_on_error
from act2comm.envs import env_from_config
from act2comm.study import run_capacity_study


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
@exit_on_error
def main(cfg: DictConfig) -> None:
    report = run_capacity_study(
        env_from_config(cfg.env), cfg.study.output_dir, cfg.study.curve_points, cfg.study.solver
    )
    print(
        f"{report['env']}: V* = {report['max_reward']:.4f}, C = {report['capacity_bits']:.4f} "
        f"bits/step -> {cfg.study.output_dir}"
    )


if __name__ == "__main__":
    main()
