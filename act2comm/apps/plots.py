"""``act2comm plots DIR [--out DIR]``: the trade-off views (:mod:`act2comm.viz.plots`) of
every environment found among DIR's evaluation JSONs; ``act2comm plots RUN`` (a training
run's folder): its validation BER and reward against iterations, ``RUN/curves.png``."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from act2comm.errors import Act2CommError


def add_arguments(parser) -> None:
    parser.add_argument("dir", help="a folder searched for evaluation JSONs, or a run folder")
    parser.add_argument("--out", default=None, help="output folder (default: DIR)")


def evaluation_reports(folder: str | Path) -> list[dict]:
    """The evaluation reports among ``folder``'s JSON files (any depth); other files are
    passed over."""
    reports = []
    for path in sorted(Path(folder).rglob("*.json")):
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(doc, dict) and {"ber", "scheme", "config", "rate"} <= set(doc):
            reports.append(doc)
    return reports


def run_figure(run_dir: Path) -> Path:
    """The run's curves, at the point its config names: ``config.yaml``, else the one its
    ``checkpoints/last.ckpt`` stores."""
    from act2comm.coder.spec import parse_rate
    from act2comm.envs import env_from_config
    from act2comm.schemes.stored import read_checkpoint, stored_config
    from act2comm.viz.plots import plot_run

    if (run_dir / "config.yaml").is_file():
        try:
            config = yaml.safe_load((run_dir / "config.yaml").read_text())
            env, code = config["env"], config["code"]
        except (OSError, yaml.YAMLError, KeyError, TypeError) as e:
            raise Act2CommError(f"{run_dir}/config.yaml: not a run config ({e})") from None
        level, rate = code.get("min_reward"), code["rate"]
    else:  # a run started outside the app: its checkpoint's config
        config = stored_config(read_checkpoint(run_dir / "checkpoints" / "last.ckpt"))
        env, level, rate = config.env, config.code.min_reward, config.code.rate
    return plot_run(run_dir, env_from_config(env).name, level, float(parse_rate(rate)))


def run(args) -> int:
    from act2comm.viz.plots import plot_by_env

    if (Path(args.dir) / "tb").is_dir():
        print(f"wrote {run_figure(Path(args.dir))}")
        return 0
    reports = evaluation_reports(args.dir)
    if not reports:
        raise Act2CommError(f"no evaluation JSON under {args.dir}")
    for path in plot_by_env(reports, args.out or args.dir):
        print(f"wrote {path}")
    return 0
