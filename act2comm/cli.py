"""The ``act2comm`` command line: ``act2comm capacity`` computes V* and C(V); ``act2comm
study`` writes the C(V) curves of the paper's environments; ``act2comm TOOL ...`` runs the
project's other tools (``TOOLS``: the same as ``python -m act2comm.TOOL ...``). Training and
evaluation are ``act2comm-train`` and ``act2comm-evaluate``.

Bad input (unreadable or malformed MDP file, non-stochastic T, unknown env, V > V*) gives one
line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from act2comm.apps.common import exit_on_error
from act2comm.envs import env_names, make_env
from act2comm.mdp import MDPError, TabularMDP
from act2comm.theory import SOLVERS, capacity_curve
from act2comm.zoo.study import capacity_report, plot_report, run_capacity_study

TOOLS = {  # name: (module with main(argv), what it does)
    "plots": ("act2comm.viz.plots", "the trade-off views of a folder of evaluation JSONs"),
    "demo": ("act2comm.apps.demo", "one message through a checkpoint's coder, animated"),
    "reproduce": ("act2comm.zoo.reproduce", "train and evaluate one row of the zoo"),
    "results": ("act2comm.zoo.results", "results/README.md, zoo.json and figures from the zoo"),
    "sweep": ("act2comm.zoo.sweep", "evaluate every run of a Hydra sweep"),
    "bench": ("act2comm.bench.__main__", "the benchmarks: capacity, decode, train"),
}


def run_tool(name: str, argv: list[str]) -> int:
    """Hand ``argv`` to the tool's own ``main``; imported only when asked for, so that
    ``act2comm capacity`` does not load torch and Lightning."""
    return importlib.import_module(TOOLS[name][0]).main(argv)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        raise MDPError(message)


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="act2comm",
        description="act2comm capacity computes V* and C(V); act2comm study writes the C(V) "
        "curves of the paper's environments; the other commands are the project's tools "
        "(act2comm TOOL --help). Training and evaluation: act2comm-train, act2comm-evaluate.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    cap = sub.add_parser("capacity", help="the optimum V* and the capacity-reward curve C(V)")
    src = cap.add_mutually_exclusive_group(required=True)
    src.add_argument("--env", help=f"a registered environment ({', '.join(env_names())}) or gym:ID")
    src.add_argument("--mdp", help="an MDP file (.npz, .json or .yaml with T, r)")
    cap.add_argument("--p", type=float, help="the environment's slip probability p")
    cap.add_argument(
        "--min-reward",
        type=float,
        action="append",
        default=[],
        metavar="V",
        help="reward level V (repeatable)",
    )
    cap.add_argument(
        "--curve",
        type=int,
        metavar="N",
        help="N levels from the unconstrained optimum's reward up to V*",
    )
    cap.add_argument("--solver", choices=SOLVERS, default="cvxpy")
    cap.add_argument("--json", action="store_true", help="print one JSON object")
    cap.add_argument("--plot", metavar="FILE.png", help="draw C(V) (a 50-point curve if no V)")
    study = sub.add_parser("study", help="C(V) of every environment of the paper, JSON + PNG")
    study.add_argument("--out", default="results/capacity", help="output folder")
    study.add_argument("--points", type=int, default=50, help="levels per curve")
    study.add_argument("--solver", choices=SOLVERS, default="cvxpy")
    for name, (_, what) in TOOLS.items():  # listed in --help; run_tool parses their arguments
        sub.add_parser(name, help=what, add_help=False)
    return parser


PAPER_ENVS = (
    ("lucky_wheel", {}),
    ("catch_ball", {"p": 0.0}),
    ("catch_ball", {"p": 0.2}),
    ("erratic_robot", {}),
)


def run_study(args) -> None:
    if args.points < 2:
        raise MDPError(f"--points needs N >= 2, got {args.points}")
    for name, kw in PAPER_ENVS:
        report = run_capacity_study(make_env(name, **kw), args.out, args.points, args.solver)
        print(
            f"{report['env']}: V* = {report['max_reward']:.4f}, "
            f"C = {report['capacity_bits']:.4f} bits/step -> {args.out}"
        )


def load_env(args) -> TabularMDP:
    if args.mdp is not None:
        if args.p is not None:
            raise MDPError("--p applies to --env, not to --mdp")
        return make_env("file", path=args.mdp)
    if args.env == "file":
        raise MDPError("use --mdp FILE for an MDP file")
    return make_env(args.env, **({} if args.p is None else {"p": args.p}))


def run_capacity(args) -> dict:
    mdp = load_env(args)
    report, points = capacity_report(mdp, args.min_reward, args.curve, args.solver)
    if args.plot:  # nothing asked for: draw a 50-point curve
        plot_report(report, points or capacity_curve(mdp, 50, args.solver), args.plot)
    return report


def _print_table(out: dict) -> None:
    print(
        f"{out['env']}: |S| = {out['n_states']}, |X| = {out['n_actions']}, "
        f"communicating: {out['communicating']}"
    )
    print(
        f"V* = {out['max_reward']:.6f}   C = {out['capacity_bits']:.6f} bits/step "
        f"(at reward {out['capacity_reward']:.6f})"
    )
    if out["points"]:
        print(f"{'V':>12} {'C(V) bits':>12} {'reward':>12} {'upper bound':>12}")
        for p in out["points"]:
            print(
                f"{p['min_reward']:12.6f} {p['capacity_bits']:12.6f} {p['reward']:12.6f} "
                f"{p['upper_bound_bits']:12.6f}"
            )


@exit_on_error
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in TOOLS:
        return run_tool(argv[0], argv[1:])
    args = _build_parser().parse_args(argv)
    if args.command == "study":
        run_study(args)
        return 0
    if args.curve is not None and args.curve < 2:
        raise MDPError(f"--curve needs N >= 2, got {args.curve}")
    out = run_capacity(args)
    if args.json:
        print(json.dumps(out))
    else:
        _print_table(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
