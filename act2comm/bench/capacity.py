"""Time a C(V) curve per environment and solver: ``act2comm bench capacity``.

Each (MDP, solver) curve is timed ``--repeats`` times; the table shows the median and the
JSON keeps every run. The two solvers' curves are compared point by point.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from act2comm.envs import make_env
from act2comm.mdp import TabularMDP
from act2comm.theory import SOLVERS, capacity_curve


def cases() -> list[TabularMDP]:
    return [
        make_env("lucky_wheel"),
        make_env("catch_ball", p=0.0),
        make_env("catch_ball", p=0.2),
        make_env("erratic_robot"),
        make_env("random", n_states=100, n_actions=4),
    ]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", type=int, default=50, help="levels per C(V) curve")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per curve")
    parser.add_argument("--output", default="results/bench/capacity.json")


def run(args) -> dict:
    rows = []
    for mdp in cases():
        curves = {}
        for solver in SOLVERS:
            seconds = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                curves[solver] = capacity_curve(mdp, args.points, solver)
                seconds.append(time.perf_counter() - t0)
            rows.append(
                {
                    "mdp": mdp.name,
                    "states": mdp.n_states,
                    "actions": mdp.n_actions,
                    "solver": solver,
                    "points": args.points,
                    "seconds": seconds,
                    "median_s": statistics.median(seconds),
                }
            )
        diff = max(
            abs(a.capacity_bits - b.capacity_bits) for a, b in zip(*curves.values(), strict=True)
        )
        for row in rows[-len(SOLVERS) :]:
            row["max_solver_diff_bits"] = diff
    print(
        f"{'MDP':<34} {'S x X':>8} {'solver':>9} {'curve s':>9} {'ms/point':>9} {'|dC| bits':>10}"
    )
    for row in rows:
        print(
            f"{row['mdp']:<34} {row['states']:>4}x{row['actions']:<3} {row['solver']:>9} "
            f"{row['median_s']:9.2f} {1e3 * row['median_s'] / row['points']:9.1f} "
            f"{row['max_solver_diff_bits']:10.1e}"
        )
    return {
        "benchmark": "capacity",
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "rows": rows,
    }
