"""``act2comm reproduce ROW [--seed N]`` (``make reproduce ROW=…``): re-run one row of
results/README.md (:mod:`act2comm.zoo.reproduce`: train, then evaluate three ways, into
``checkpoints/ROW[_sN]/``)."""

from __future__ import annotations

from pathlib import Path

from act2comm.errors import ConfigError
from act2comm.zoo.reproduce import (
    EVALUATIONS,
    ROOT,
    ROWS,
    evaluate,
    evaluated_checkpoint,
    load_rows,
    reproduce,
    row_dir_name,
)


def add_arguments(parser) -> None:
    parser.add_argument("row", help="a row of conf/rows.yaml")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--zoo", default=str(ROOT / "checkpoints"))
    parser.add_argument("--runs", default=str(ROOT / "outputs" / "reproduce"))
    parser.add_argument("--rows", default=str(ROWS), help="the rows file")
    parser.add_argument(
        "--evaluate-only",
        nargs="*",
        choices=EVALUATIONS,
        help="re-run these evaluations (all if none named) of the zoo checkpoint, no training",
    )


def run(args) -> int:
    rows = load_rows(Path(args.rows))
    if args.row not in rows:
        raise ConfigError(f"no row {args.row!r}; the rows are: {', '.join(rows)}")
    if args.evaluate_only is not None:
        out = Path(args.zoo) / row_dir_name(args.row, args.seed)
        if not evaluated_checkpoint(out).is_file():
            raise ConfigError(f"no checkpoint {evaluated_checkpoint(out)} to evaluate")
        scratch = Path(args.runs) / out.name / "eval"
        evaluate(rows[args.row], out, scratch, args.evaluate_only or EVALUATIONS)
        print(f"wrote {out}")
        return 0
    out = reproduce(args.row, rows[args.row], args.seed, Path(args.zoo), Path(args.runs))
    print(f"wrote {out}")
    return 0
