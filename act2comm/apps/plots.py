"""``act2comm plots DIR [--out DIR]``: the trade-off views (:mod:`act2comm.viz.plots`) of
every environment found among DIR's evaluation JSONs."""

from __future__ import annotations

import json
from pathlib import Path

from act2comm.errors import Act2CommError


def add_arguments(parser) -> None:
    parser.add_argument("dir", help="a folder searched for evaluation JSONs")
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


def run(args) -> int:
    from act2comm.viz.plots import plot_by_env

    reports = evaluation_reports(args.dir)
    if not reports:
        raise Act2CommError(f"no evaluation JSON under {args.dir}")
    for path in plot_by_env(reports, args.out or args.dir):
        print(f"wrote {path}")
    return 0
