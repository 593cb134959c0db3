"""Evaluate a checkpoint: ``python evaluate.py ckpt_path=PATH`` (Hydra, conf/evaluate.yaml)."""

import json
from pathlib import Path

import hydra
from omegaconf import DictConfig

from act2comm.app import exit_on_error
from act2comm.evaluation.evaluate import format_table, run


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
@exit_on_error
def main(cfg: DictConfig) -> None:
    report = run(
        cfg.ckpt_path,
        int(cfg.n_messages),
        int(cfg.batch_size),
        int(cfg.seed),
        cfg.mode,
        cfg.decoder,
    )
    print(format_table(report))
    out = Path(cfg.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
