"""``act2comm study``: C(V) of every environment of the paper, as JSON and a plot each
(``make capacity`` writes the committed ``results/capacity/``)."""

from __future__ import annotations

from act2comm.envs import make_env
from act2comm.mdp import MDPError
from act2comm.theory import SOLVERS
from act2comm.zoo.study import run_capacity_study

PAPER_ENVS = (
    ("lucky_wheel", {}),
    ("catch_ball", {"p": 0.0}),
    ("catch_ball", {"p": 0.2}),
    ("erratic_robot", {}),
)


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="results/capacity", help="output folder")
    parser.add_argument("--points", type=int, default=50, help="levels per curve")
    parser.add_argument("--solver", choices=SOLVERS, default="cvxpy")


def run(args) -> int:
    if args.points < 2:
        raise MDPError(f"--points needs N >= 2, got {args.points}")
    for name, kw in PAPER_ENVS:
        report = run_capacity_study(make_env(name, **kw), args.out, args.points, args.solver)
        print(
            f"{report['env']}: V* = {report['max_reward']:.4f}, "
            f"C = {report['capacity_bits']:.4f} bits/step -> {args.out}"
        )
    return 0
