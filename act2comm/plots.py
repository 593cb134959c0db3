"""Figures (matplotlib, headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from act2comm.config import REWARD_SLACK  # noqa: E402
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
MARKERS = {  # act2comm points carry their kind where the caller names it (results.kind)
    "act2comm-neural": "o",
    "act2comm-ml": "s",
    "act2comm-ml_bitwise": "D",
    "act2comm learned-neural": "o",
    "act2comm learned-ml": "s",
    "act2comm learned-ml_bitwise": "D",
    "act2comm fixed_code-neural": "p",
    "act2comm fixed_code-ml": "<",
    "act2comm fixed_code-ml_bitwise": ">",
    "act2comm paper_critic-neural": "h",
    "act2comm paper_critic-ml": "8",
    "act2comm paper_critic-ml_bitwise": "d",
    "random_code-ml": "^",
    "random_code-ml_bitwise": "P",
    "posterior_matching-ml": "*",
    "posterior_matching-ml_bitwise": "X",
}
BER_FLOOR = 1e-6
TARGET_BERS = (1e-2, 1e-3, 1e-4)


def points(report: dict) -> list[dict]:
    """One point per decoder of an evaluation report: its scheme label (with the report's
    ``kind`` where it has one), rate, reward, the BER to draw with its 95% upper end, and
    whether it is only a bound (no error seen)."""
    out = []
    scheme = " ".join(filter(None, (report["scheme"], report.get("kind"))))
    for rule, r in report.get("decoders", {report["decoder"]: report}).items():
        bound = r["ber"] == 0
        out.append(
            {
                "label": f"{scheme}-{rule}",
                "rate": report["rate"],
                "reward": report["reward"],
                "min_reward": report.get("min_reward"),
                "capacity": report["capacity_bits_at_reward"],
                "ber": max(r["ber_ci95"][1] if bound else r["ber"], BER_FLOOR),
                "ber_hi": r["ber_ci95"][1],
                "bound": bound,
            }
        )
    return out


def _draw(ax, x: float, y: float, p: dict, color: str) -> None:
    """Marker by scheme; a hollow downward triangle for a zero-error bound."""
    marker = "v" if p["bound"] else MARKERS.get(p["label"], "o")
    ax.plot(x, y, marker=marker, ls="none", color=color, ms=7, mfc="none" if p["bound"] else color)


def _level_name(level: float | None) -> str:
    return "V: any" if level is None else f"V >= {level:g}"


def _legend(fig, colors: dict[str, str], labels: set[str]) -> None:
    handles = [
        plt.Line2D([], [], marker=m, ls="none", color="gray", label=name)
        for name, m in MARKERS.items()
        if name in labels
    ]
    handles += [
        plt.Line2D(
            [], [], marker="v", ls="none", mfc="none", color="gray", label="no error: 95% bound"
        ),
        plt.Line2D([], [], marker="x", ls="none", color="k", label="paper (SPEC 3)"),
        plt.Line2D([], [], color="k", lw=1.2, label="C(V): no rate beyond"),
    ]
    handles += [plt.Line2D([], [], color=c, lw=4, label=name) for name, c in colors.items()]
    fig.legend(handles=handles, loc="lower center", ncol=7, fontsize=8)


def plot_evaluations(reports: list[dict], mdp, out_dir: str | Path) -> list[Path]:
    """For one environment, the paper's three views (Sec. 6), each point one scheme and
    decoder, with C(V) as the limit and the paper's points (SPEC 3) for reference:

    1. BER vs reward, colour by rate;
    2. reward vs rate at target BERs: at each target, the points whose BER interval lies
       below it, against the curve (C(V), V), beyond which no rate is reachable;
    3. BER vs rate at target rewards: per reward level V asked for (``min_reward``; an
       unconstrained run counts as "any"), the points that reached V - 0.02, with C(V)
       marked.

    Zero-error points sit at their interval's upper end, drawn as hollow downward triangles:
    they are bounds."""
    from act2comm.study import slug
    from act2comm.theory import capacity, capacity_curve

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    curve = capacity_curve(mdp, 40)
    paper = [p for p in PAPER_POINTS if mdp.name.startswith(p[0])]
    pts = [p for r in reports for p in points(r)]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6), dpi=110)
    colors: dict[str, str] = {}

    def color(name: str) -> str:
        return colors.setdefault(name, f"C{len(colors)}")

    for p in pts:  # view 1
        _draw(axes[0], p["reward"], p["ber"], p, color(f"R = {p['rate']:.3g}"))
    for target in TARGET_BERS:  # view 2
        for p in pts:
            if p["ber_hi"] <= target:
                _draw(axes[1], p["rate"], p["reward"], p, color(f"BER <= {target:g}"))
    axes[1].plot([c.capacity_bits for c in curve], [c.min_reward for c in curve], "k-", lw=1.2)
    for p in pts:  # view 3: grouped by the reward level asked for, if reached
        level = p["min_reward"]
        if level is None or p["reward"] >= level - REWARD_SLACK:
            _draw(axes[2], p["rate"], p["ber"], p, color(_level_name(level)))
    for level in {p["min_reward"] for p in pts}:
        c_bits = curve[0].capacity_bits if level is None else capacity(mdp, level).capacity_bits
        axes[2].axvline(c_bits, color=color(_level_name(level)), ls=":", lw=1)
    for _, v, rate, ber in paper:
        axes[0].plot(v, max(ber, BER_FLOOR), "kx", ms=8)
        axes[1].plot(rate, v, "kx", ms=8)
        axes[2].plot(rate, max(ber, BER_FLOOR), "kx", ms=8)
    titles = [
        ("BER vs reward", "reward per step", "BER"),
        ("reward vs rate at target BERs", "rate R (bits per step)", "reward per step"),
        ("BER vs rate at target rewards (dotted: C(V))", "rate R (bits per step)", "BER"),
    ]
    for ax, (title, x, y) in zip(axes, titles, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.grid(alpha=0.3)
    for ax in (axes[0], axes[2]):
        ax.set_yscale("log")
    _legend(fig, colors, {p["label"] for p in pts})
    fig.suptitle(mdp.name)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    path = out / f"{slug(mdp.name)}_tradeoff.png"
    fig.savefig(path)
    plt.close(fig)
    return [path]


def plot_by_env(reports: list[dict], out_dir: str | Path) -> list[Path]:
    """:func:`plot_evaluations` for each environment among the reports."""
    from act2comm.envs import env_from_config

    by_env: dict[str, list[dict]] = {}
    for r in reports:
        by_env.setdefault(r["env"], []).append(r)
    return [
        path
        for group in by_env.values()
        for path in plot_evaluations(group, env_from_config(group[0]["config"]["env"]), out_dir)
    ]


def main(argv: list[str] | None = None) -> int:
    """``python -m act2comm.plots DIR [--out DIR]``: the trade-off views of every
    environment found among DIR's evaluation JSONs."""
    import argparse
    import json

    from act2comm.app import exit_on_error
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
        for path in plot_by_env(reports, args.out or args.dir):
            print(f"wrote {path}")
        return 0

    return run()


if __name__ == "__main__":
    raise SystemExit(main())
