"""Evaluate a checkpoint or a baseline scheme (``act2comm-evaluate``, ``act2comm evaluate`` or
``python evaluate.py``): ``ckpt_path=PATH`` or ``scheme=random_code env=... code.k=...``
(Hydra, conf/evaluate.yaml)."""

import json

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from act2comm.apps.common import exit_on_error, hydra_exit_codes
from act2comm.config import CONF_DIR, EvaluateConfig, validate
from act2comm.errors import ConfigError
from act2comm.evaluation.evaluate import (
    format_table,
    requested_settings,
    run_baseline,
    run_checkpoint,
)
from act2comm.runtime.files import prepare_output, write_atomic
from act2comm.runtime.process import threads_for


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="evaluate")
@exit_on_error
def main(cfg: DictConfig) -> None:
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("hydra", None)
    config = validate(config, EvaluateConfig)
    out = prepare_output(cfg.output or f"{HydraConfig.get().runtime.output_dir}/evaluation.json")
    # (before any work: an unwritable output is found now)
    torch.set_num_threads(threads_for(cfg.threads))
    common = (cfg.n_messages, cfg.batch_size, cfg.seed, cfg.mode)
    sampling = {k: config[k] for k in ("burn_in", "target_errors", "max_messages", "target_unit")}
    sampling["progress"] = cfg.progress
    if cfg.scheme in ("random_code", "posterior_matching"):
        code = {"env": config["env"], "code": config["code"]}
        decoder = cfg.decoder or "ml"
        report = run_baseline(cfg.scheme, code, *common, decoder, cfg.order, **sampling)
    elif cfg.scheme == "act2comm":
        if cfg.ckpt_path is None:
            raise ConfigError("scheme=act2comm needs ckpt_path=PATH")
        requested = requested_settings(config, HydraConfig.get().overrides.task)
        decoder = cfg.decoder or "neural"
        report = run_checkpoint(cfg.ckpt_path, *common, decoder, requested, cfg.device, **sampling)
    else:
        raise ConfigError(
            f"scheme must be act2comm, random_code or posterior_matching, got {cfg.scheme!r}"
        )
    print(format_table(report))
    write_atomic(out, json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")


def run() -> None:
    """The console script ``act2comm-evaluate`` and ``python evaluate.py``."""
    with hydra_exit_codes(EvaluateConfig):
        main()


if __name__ == "__main__":  # act2comm evaluate
    run()
