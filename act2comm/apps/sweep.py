"""``act2comm sweep DIR``: evaluate every job of a Hydra sweep and draw the trade-off views of
each environment in it (:mod:`act2comm.zoo.sweep`); exit code 1 where a job could not be
evaluated."""

from __future__ import annotations

from pathlib import Path

from act2comm.zoo.sweep import collect


def add_arguments(parser) -> None:
    parser.add_argument("dir", help="a sweep folder (multirun/DATE/TIME)")
    parser.add_argument("--n-messages", type=int, default=20000)
    parser.add_argument("--batch-size", type=int, default=4096)
    parser.add_argument("--decoder", default="neural")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--copy-to", type=Path, help="also write each report to DIR/JOB.json")


def run(args) -> int:
    sweep_dir = Path(args.dir)
    reports, broken = collect(
        sweep_dir, args.n_messages, args.batch_size, args.decoder, args.seed, args.copy_to
    )
    from act2comm.viz.plots import plot_by_env

    for path in plot_by_env(reports, sweep_dir) if reports else ():
        print(f"wrote {path}")
    if broken:
        print(f"{len(broken)} of {len(broken) + len(reports)} jobs could not be evaluated")
        return 1
    return 0
