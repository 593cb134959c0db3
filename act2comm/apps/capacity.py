"""``act2comm capacity``: the optimum V* and the capacity-reward curve C(V) of one MDP.

    act2comm capacity --env catch_ball --p 0 --min-reward 1.5   # C(V) at V = 1.5
    act2comm capacity --env erratic_robot --curve 20 --json     # 20 levels up to V*
    act2comm capacity --mdp my_mdp.npz --solver gradient --plot cv.png
    act2comm capacity --env gym:FrozenLake-v1 --option map_name=8x8 --min-reward 0.01

Bad input (unreadable or malformed MDP file, non-stochastic T, unknown env, V > V*) gives one
line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import json

import yaml

from act2comm.envs import env_from_config, env_names
from act2comm.mdp import MDPError, TabularMDP
from act2comm.theory import SOLVERS, capacity_curve
from act2comm.zoo.study import capacity_report, plot_report


def add_arguments(parser) -> None:
    add_env_arguments(parser)
    parser.add_argument(
        "--min-reward",
        type=float,
        action="append",
        default=[],
        metavar="V",
        help="reward level V (repeatable)",
    )
    parser.add_argument(
        "--curve",
        type=int,
        metavar="N",
        help="N levels from the unconstrained optimum's reward up to V*",
    )
    parser.add_argument("--solver", choices=SOLVERS, default="cvxpy")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE.png", help="draw C(V) (a 50-point curve if no V)")


def add_env_arguments(parser, required: bool = True) -> None:
    """--env or --mdp, with --p and --option: the MDP of :func:`load_env`."""
    src = parser.add_mutually_exclusive_group(required=required)
    src.add_argument("--env", help=f"a registered environment ({', '.join(env_names())}) or gym:ID")
    src.add_argument("--mdp", help="an MDP file (.npz, .json or .yaml with T, r)")
    parser.add_argument("--p", type=float, help="the environment's slip probability p")
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the environment, repeatable: gymnasium.make's options for gym:ID "
        "(map_name=8x8, is_slippery=false), n_states=64 for random (values read as YAML)",
    )


def env_config(args) -> dict:
    """The MDP that --env or --mdp, --p and --option name, as a ``conf/env`` config."""
    if args.mdp is not None:
        if args.p is not None or args.option:
            raise MDPError("--p and --option apply to --env, not to --mdp")
        return {"name": "file", "path": args.mdp}
    if args.env == "file":
        raise MDPError("use --mdp FILE for an MDP file")
    options = dict(_option(text) for text in args.option)
    return {"name": args.env, **options, **({} if args.p is None else {"p": args.p})}


def load_env(args) -> TabularMDP:
    return env_from_config(env_config(args))


def _option(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` as (KEY, VALUE read as YAML: 8x8 a string, false a bool, 64 an int)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise MDPError(f"--option takes KEY=VALUE, got {text!r}")
    return key, yaml.safe_load(value)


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


def run(args) -> int:
    if args.curve is not None and args.curve < 2:
        raise MDPError(f"--curve needs N >= 2, got {args.curve}")
    out = run_capacity(args)
    if args.json:
        print(json.dumps(out))
    else:
        _print_table(out)
    return 0
