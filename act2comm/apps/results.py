"""``act2comm results [--zoo checkpoints] [--out results]`` (``make results``): regenerate
``results/README.md``, ``results/zoo.json`` and the figures from the checkpoint zoo
(:mod:`act2comm.zoo.results`)."""

from __future__ import annotations

from pathlib import Path

from act2comm.zoo.reproduce import ROOT, ROWS, load_rows
from act2comm.zoo.results import write


def add_arguments(parser) -> None:
    parser.add_argument("--zoo", default=str(ROOT / "checkpoints"))
    parser.add_argument("--out", default=str(ROOT / "results"))
    parser.add_argument("--rows", default=str(ROWS), help="the rows file")


def run(args) -> int:
    print(f"wrote {write(Path(args.zoo), Path(args.out), load_rows(Path(args.rows)))}")
    return 0
