"""The capacity study: V*, C and a C(V) curve for one MDP, as JSON and a plot.

``act2comm capacity`` prints it; ``act2comm study`` (``make train``) writes it for the paper's
environments to ``results/capacity/``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from act2comm.mdp import TabularMDP, slug
from act2comm.theory import CapacityPoint, capacity, capacity_curve, solve_optimum
from act2comm.viz.plots import plot_capacity_curve


def capacity_report(
    mdp: TabularMDP,
    min_rewards: Iterable[float] = (),
    curve: int | None = None,
    solver: str = "cvxpy",
) -> tuple[dict, list[CapacityPoint]]:
    """V*, the unconstrained C (Theorem 1) and C(V) (Theorem 2) at the requested levels:
    a JSON-ready report and the points themselves."""
    opt = solve_optimum(mdp)
    free = capacity(mdp, None, solver)
    points = [capacity(mdp, v, solver) for v in min_rewards]
    if curve is not None:
        points += capacity_curve(mdp, curve, solver)
    report = {
        "env": mdp.name,
        "n_states": mdp.n_states,
        "n_actions": mdp.n_actions,
        "communicating": mdp.is_communicating(),
        "solver": solver,
        "max_reward": opt.value,
        "optimal_policy": opt.policy.tolist(),
        "capacity_bits": free.capacity_bits,
        "capacity_reward": free.reward,
        "capacity_policy": free.to_json()["policy"],
        "points": [p.to_json() for p in points],
    }
    return report, points


def plot_report(report: dict, points: list[CapacityPoint], path: str | Path) -> Path:
    return plot_capacity_curve(
        points, report["max_reward"], report["capacity_bits"], report["env"], path
    )


def run_capacity_study(mdp: TabularMDP, out_dir: str | Path, n_points: int, solver: str) -> dict:
    """Write ``<slug>.json`` and ``<slug>.png`` (the C(V) curve) under ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report, points = capacity_report(mdp, curve=n_points, solver=solver)
    stem = slug(mdp.name)
    plot_report(report, points, out / f"{stem}.png")
    (out / f"{stem}.json").write_text(json.dumps(report, indent=1) + "\n")
    return report
