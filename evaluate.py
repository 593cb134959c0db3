"""Evaluate a checkpoint or a baseline scheme: ``python evaluate.py ckpt_path=PATH`` or
``python evaluate.py scheme=random_code env=... code.k=...`` (Hydra, conf/evaluate.yaml)."""

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from act2comm.app import exit_on_error
from act2comm.errors import ConfigError
from act2comm.evaluation.evaluate import (
    format_table,
    requested_settings,
    run_baseline,
    run_checkpoint,
)


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
@exit_on_error
def main(cfg: DictConfig) -> None:
    common = (int(cfg.n_messages), int(cfg.batch_size), int(cfg.seed), cfg.mode)
    config = OmegaConf.to_container(cfg, resolve=True)
    if cfg.scheme in ("random_code", "posterior_matching"):
        code = {"env": config["env"], "code": config["code"]}
        report = run_baseline(cfg.scheme, code, *common, cfg.decoder or "ml", cfg.order)
    elif cfg.scheme == "act2comm":
        if cfg.ckpt_path is None:
            raise ConfigError("scheme=act2comm needs ckpt_path=PATH")
        requested = requested_settings(config, HydraConfig.get().overrides.task)
        report = run_checkpoint(cfg.ckpt_path, *common, cfg.decoder or "neural", requested)
    else:
        raise ConfigError(
            f"scheme must be act2comm, random_code or posterior_matching, got {cfg.scheme!r}"
        )
    print(format_table(report))
    out = Path(cfg.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
