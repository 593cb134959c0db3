"""The evaluation report: the measurements (from the accumulators' results, with C(V) at
the reward reached), what defines the point and where the numbers come from (git sha,
versions, the settings), and the table printed from it."""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path

import torch

import act2comm
from act2comm.theory import capacity, solve_optimum

CAPACITY_TOL = 1e-6  # bits: the C(V) solvers' accuracy; a smaller C(V) is reported as 0


def capacity_at(mdp, reward: float) -> float:
    """C(V) at the reward reached (capped at the optimum V*), in bits per step; 0 below the
    solvers' accuracy."""
    cap = capacity(mdp, min(reward, solve_optimum(mdp).value)).capacity_bits
    return 0.0 if cap < CAPACITY_TOL else cap


def measurements(
    *,
    decoders: dict[str, dict],
    map_gain: dict,
    reward: dict,
    policy_mse: float,
    played_mse: float,
    mdp,
    k: int,
    n: int,
    rate: float,
    n_messages: int,
    slots: int,
    messages_per_slot: int,
    burn_in: int,
    target_errors: int | None,
    target_unit: str,
    seconds: float,
    mode: str,
) -> dict:
    """What was measured: ``decoders`` {rule: BER and BLER with intervals}, the first rule
    heading the report; ``reward`` {reward, reward_ci95}; the rest as named."""
    headline = next(iter(decoders))
    cap = capacity_at(mdp, reward["reward"])
    return {
        **decoders[headline],
        "decoder": headline,
        "decoders": decoders,
        "map_gain": map_gain,
        "reward": reward["reward"],
        "reward_ci95": reward["reward_ci95"],
        "rate": rate,
        "k": k,
        "n": n,
        "capacity_bits_at_reward": cap,
        "rate_over_capacity": rate / cap if cap > 0 else None,  # None: C(V) = 0
        "policy_mse": policy_mse,
        "played_mse": played_mse,
        "n_messages": n_messages,
        "n_bits": n_messages * k,
        "slots": slots,
        "messages_per_slot": messages_per_slot,
        "burn_in_messages": burn_in,  # per slot, sent before counting
        "target_errors": target_errors,
        "target_unit": target_unit if target_errors is not None else None,
        "messages_per_second": n_messages / seconds,  # encode + every decoder run
        "mode": mode,
    }


def provenance(
    *,
    seed: int,
    env: str,
    scheme: str,
    lam,
    mu: int,
    feedback,
    target: str,
    min_reward,
    config: dict,
    checkpoint_sha256: str | None = None,
) -> dict:
    """What defines the evaluated point, and where the numbers come from: ``config`` is the
    settings as run (a checkpoint's own, or a baseline's env and code), recorded whole."""
    return {
        "seed": seed,
        "env": env,
        "checkpoint_sha256": checkpoint_sha256,
        "scheme": scheme,
        "lam": lam,
        "mu": mu,
        "feedback": feedback,
        "target": target,
        "min_reward": min_reward,
        "git_sha": git_sha(),
        "versions": versions(),
        "config": config,
    }


def versions() -> dict:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lightning": _version("lightning"),
        "act2comm": act2comm.__version__,
    }


def git_sha() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            check=True,
            timeout=10,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _version(package: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


# --- the table ---------------------------------------------------------------------------


def format_interval(value: float, ci: list, fmt: str = ".3e") -> str:
    """A value and its 95% interval: ``1.234e-03  [1.1e-03, 1.4e-03]`` in ``fmt``."""
    return f"{value:{fmt}}  [{ci[0]:{fmt}}, {ci[1]:{fmt}}]"


def _ratio(value: float | None) -> str:
    if value is None:
        return "n/a (C(V) = 0 at this reward)"
    return f"{value:.3f}" + ("  (above 1: above capacity)" if value > 1 else "")


def _sampling(report: dict) -> str:
    """How the messages were sent (older reports lack the slot fields)."""
    if "slots" not in report:
        return f"{report['n_messages']} ({report['mode']})"
    return (
        f"{report['n_messages']} ({report['mode']}: {report['slots']} slots x "
        f"{report['messages_per_slot']}, after {report['burn_in_messages']} burn-in each)"
    )


def format_table(report: dict) -> str:
    rows = [
        ("env", report["env"]),
        ("rate R = k/n", f"{report['rate']:.4g} ({report['k']}/{report['n']})"),
        ("messages", _sampling(report)),
    ]
    for rule, r in report["decoders"].items():  # the requested decoder first
        rows += [
            (f"BER ({rule})", format_interval(r["ber"], r["ber_ci95"])),
            (f"BLER ({rule})", format_interval(r["bler"], r["bler_ci95"])),
        ]
    for name, gain in report["map_gain"].items():
        if not name.endswith("_ci95"):
            rows.append(
                (name.replace("_", " "), format_interval(gain, report["map_gain"][name + "_ci95"]))
            )
    rows += [
        ("reward", format_interval(report["reward"], report["reward_ci95"], ".4f")),
        ("C(V) at that reward", f"{report['capacity_bits_at_reward']:.4f} bits/step"),
        ("R / C(V)", _ratio(report["rate_over_capacity"])),
        ("policy MSE (f_U vs pi)", f"{report['policy_mse']:.4g}"),
        ("played MSE (visit-weighted)", f"{report['played_mse']:.4g}"),
        ("messages / s", f"{report['messages_per_second']:.0f}"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
