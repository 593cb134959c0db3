"""Figures (matplotlib, headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from act2comm.theory import CapacityPoint  # noqa: E402


def plot_capacity_curve(
    points: Sequence[CapacityPoint],
    max_reward: float,
    capacity_bits: float,
    title: str,
    path: str | Path,
) -> Path:
    """C(V) against the reward level V (Theorem 2), with V* and the unconstrained C marked."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pts = sorted(points, key=lambda p: p.min_reward)
    v = [p.min_reward for p in pts]
    c = [p.capacity_bits for p in pts]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    ax.plot(v, c, "o-", ms=3, lw=1.5, label="C(V), Theorem 2")
    ax.axhline(capacity_bits, color="gray", ls=":", lw=1, label=f"C = {capacity_bits:.4f} (Thm. 1)")
    ax.axvline(max_reward, color="C3", ls="--", lw=1, label=f"V* = {max_reward:.4f}")
    ax.fill_between(v, 0, c, alpha=0.12, label="achievable (rate, reward)")
    ax.set_xlabel("reward level V (average reward per step)")
    ax.set_ylabel("C(V) (bits per step)")
    ax.set_title(title)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


# --- evaluation results: the paper's three views ------------------------------------------

# SPEC 3: the paper's published trade-off points (k = 12), (env prefix, reward, rate, BER);
# BER 0 means "zero error" and is drawn at the figure's floor.
PAPER_POINTS = [
    ("lucky_wheel", 1.5, 1 / 3, 4.5e-2),
    ("lucky_wheel", 1.5, 1 / 5, 8e-3),
    ("lucky_wheel", 2.0, 1 / 5, 3.5e-2),
    ("catch_ball(p=0)", 1.5, 1 / 5, 0.0),
    ("catch_ball(p=0)", 1.6, 1 / 5, 1e-4),
    ("catch_ball(p=0)", 1.28, 1 / 3, 0.0),
    ("catch_ball(p=0)", 1.39, 1 / 4, 0.0),
    ("catch_ball(p=0.2)", 0.8, 1 / 4, 1.5e-2),
    ("erratic_robot", 0.45, 1 / 5, 0.0),
    ("erratic_robot", 0.57, 1 / 5, 2e-3),
    ("erratic_robot", 0.23, 1 / 3, 0.0),
    ("erratic_robot", 0.12, 1 / 2, 0.0),
]
MARKERS = {
    "act2comm-neural": "o",
    "act2comm-ml": "s",
    "act2comm-ml_bitwise": "D",
    "random_code": "^",
    "random_code-ml_bitwise": "P",
}
BER_FLOOR = 1e-6


def scheme_label(report: dict) -> str:
    if report["scheme"] == "act2comm":
        return f"act2comm-{report['decoder']}"
    return (
        report["scheme"] if report["decoder"] == "ml" else f"{report['scheme']}-{report['decoder']}"
    )


def _ber_point(report: dict) -> tuple[float, bool]:
    """The BER to draw, and whether it is an upper bound (no error seen)."""
    if report["ber"] == 0:
        return report["ber_ci95"][1], True
    return report["ber"], False


def plot_evaluations(reports: list[dict], mdp, out_dir: str | Path) -> list[Path]:
    """For one environment: BER vs reward per rate, reward vs rate (with C(V) as the limit),
    and BER vs rate at the reward levels reached (with C(V) marked); the paper's points for
    reference. Zero-error points sit at their interval's upper end, drawn as downward
    triangles: they are bounds."""
    from act2comm.study import slug
    from act2comm.theory import capacity_curve

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    curve = capacity_curve(mdp, 40)
    paper = [p for p in PAPER_POINTS if mdp.name.startswith(p[0])]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), dpi=110)
    by_rate = sorted({r["rate"] for r in reports})
    colors = {rate: f"C{i}" for i, rate in enumerate(by_rate)}
    for r in reports:
        ber, bound = _ber_point(r)
        style = dict(
            marker="v" if bound else MARKERS.get(scheme_label(r), "o"),
            ls="none",
            color=colors[r["rate"]],
            ms=7,
            mfc="none" if bound else colors[r["rate"]],
        )
        axes[0].plot(r["reward"], max(ber, BER_FLOOR), **style)
        axes[1].plot(r["rate"], r["reward"], **style)
        axes[2].plot(r["rate"], max(ber, BER_FLOOR), **style)
    for _, v, rate, ber in paper:
        axes[0].plot(v, max(ber, BER_FLOOR), "kx", ms=8)
        axes[1].plot(rate, v, "kx", ms=8)
        axes[2].plot(rate, max(ber, BER_FLOOR), "kx", ms=8)
    axes[1].plot(
        [p.capacity_bits for p in curve],
        [p.min_reward for p in curve],
        "k-",
        lw=1.2,
        label="C(V): no rate beyond",
    )
    for r in reports:
        axes[2].axvline(r["capacity_bits_at_reward"], color=colors[r["rate"]], ls=":", lw=1)
    for ax, (x, y) in zip(
        axes,
        [
            ("reward per step", "BER"),
            ("rate R (bits per step)", "reward per step"),
            ("rate R (bits per step)", "BER"),
        ],
        strict=True,
    ):
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.grid(alpha=0.3)
    for ax in (axes[0], axes[2]):
        ax.set_yscale("log")
    axes[0].set_title("BER vs reward (colour: rate)")
    axes[1].set_title("reward vs rate")
    axes[2].set_title("BER vs rate (dotted: C(V) at the reward)")
    handles = [
        plt.Line2D([], [], marker=m, ls="none", color="gray", label=name)
        for name, m in MARKERS.items()
    ]
    handles += [
        plt.Line2D(
            [],
            [],
            marker="v",
            ls="none",
            mfc="none",
            color="gray",
            label="no error: 95% upper bound",
        ),
        plt.Line2D([], [], marker="x", ls="none", color="k", label="paper (SPEC 3)"),
    ]
    handles += [
        plt.Line2D([], [], color=colors[rate], lw=4, label=f"R = {rate:.3g}") for rate in by_rate
    ]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8)
    fig.suptitle(mdp.name)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    path = out / f"{slug(mdp.name)}_tradeoff.png"
    fig.savefig(path)
    plt.close(fig)
    return [path]


def main(argv: list[str] | None = None) -> int:
    """``python -m act2comm.plots DIR [--out DIR]``: the trade-off views of every
    environment found among DIR's evaluation JSONs."""
    import argparse
    import json

    from act2comm.app import exit_on_error
    from act2comm.envs import env_from_config
    from act2comm.errors import Act2CommError

    @exit_on_error
    def run() -> int:
        parser = argparse.ArgumentParser(prog="python -m act2comm.plots")
        parser.add_argument("dir")
        parser.add_argument("--out", default=None, help="output folder (default: DIR)")
        args = parser.parse_args(argv)
        reports = []
        for path in sorted(Path(args.dir).rglob("*.json")):
            try:
                doc = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(doc, dict) and {"ber", "scheme", "config", "rate"} <= set(doc):
                reports.append(doc)
        if not reports:
            raise Act2CommError(f"no evaluation JSON under {args.dir}")
        by_env: dict[str, list[dict]] = {}
        for r in reports:
            by_env.setdefault(r["env"], []).append(r)
        for group in by_env.values():
            mdp = env_from_config(group[0]["config"]["env"])
            for path in plot_evaluations(group, mdp, args.out or args.dir):
                print(f"wrote {path}")
        return 0

    return run()


if __name__ == "__main__":
    raise SystemExit(main())
