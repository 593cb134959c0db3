"""Figures (matplotlib, headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from act2comm.config import REWARD_SLACK  # noqa: E402
from act2comm.mdp import slug  # noqa: E402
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

# The paper's published trade-off points (k = 12), (env prefix, reward, rate, BER);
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
MARKERS = {  # one per scheme; an act2comm point carries its kind where the caller names it
    "act2comm learned": "o",
    "act2comm fixed_code": "s",
    "act2comm paper_critic": "D",
    "act2comm": "o",
    "random_code": "^",
    "posterior_matching": "*",
}
CURVE_STYLE = {"random_code": "--", "posterior_matching": ":", "act2comm learned": "-"}
HEADLINE = {"act2comm": "neural"}  # the decoder drawn; the baselines: bitwise MAP (min BER)
RATES = {1 / 2: "C0", 1 / 3: "C1", 1 / 4: "C2", 1 / 5: "C3"}
TARGET_COLORS = {1e-2: "C4", 1e-3: "C5", 1e-4: "C6"}  # view 2's target BERs
BER_FLOOR = 1e-6


def point(report: dict) -> dict | None:
    """The point an evaluation report draws, or None where it lacks the decoder drawn for its
    scheme (the neural decoder for act2comm, else the bitwise MAP where it was run): its
    label (scheme and kind), rate, reward, the reward level asked for, the BER to draw with
    its 95% upper end, and whether that is only a bound (no error seen)."""
    decoders = report.get("decoders", {report["decoder"]: report})
    rule = HEADLINE.get(report["scheme"], "ml_bitwise")
    if rule not in decoders:
        if report["scheme"] in HEADLINE:
            return None
        rule = report["decoder"]
    r, bound = decoders[rule], decoders[rule]["ber"] == 0
    return {
        "label": " ".join(filter(None, (report["scheme"], report.get("kind")))),
        "scheme": report["scheme"],
        "rate": report["rate"],
        "reward": report["reward"],
        "min_reward": report.get("min_reward"),
        "ber": max(r["ber_ci95"][1] if bound else r["ber"], BER_FLOOR),
        "ber_hi": r["ber_ci95"][1],
        "bound": bound,
        "curve": bool(report.get("curve")),  # one of a grid over the reward levels
    }


def paper_ber(env_name: str, level: float | None, rate: float) -> float | None:
    """The paper's BER at this MDP (its name, e.g. ``catch_ball(p=0.2)``), reward level and
    rate, from its trade-off table, or None where it has none."""
    for env, v, r, ber in PAPER_POINTS:
        if env_name.startswith(env) and level == v and abs(rate - r) < 1e-9:
            return ber
    return None


def rate_color(rate: float) -> str:
    return next((c for r, c in RATES.items() if abs(r - rate) < 1e-9), "C7")


def _draw(ax, x: float, y: float, p: dict, color: str) -> None:
    """Marker by scheme; hollow where the BER is a zero-error bound."""
    ax.plot(
        x,
        y,
        marker=MARKERS.get(p["label"], "o"),
        ls="none",
        color=color,
        ms=7,
        mfc="none" if p["bound"] else color,
    )


def _curves(ax, pts: list[dict]) -> None:
    """View 1: the points of a grid over the reward levels (``curve``) joined per scheme
    and rate, through measured BERs only (a zero-error bound stays a hollow marker)."""
    groups: dict[tuple, list[dict]] = {}
    for p in pts:
        if p["curve"] and not p["bound"]:
            groups.setdefault((p["label"], p["rate"]), []).append(p)
    for (label, rate), group in groups.items():
        group.sort(key=lambda p: p["reward"])
        ax.plot(
            [p["reward"] for p in group],
            [p["ber"] for p in group],
            ls=CURVE_STYLE.get(label, "-"),
            color=rate_color(rate),
            lw=1,
        )


def _envelope(ax, pts: list[dict], target: float) -> None:
    """View 2: per scheme, the best reward reached at each rate with BER <= target (the
    upper end of its interval)."""
    best: dict[str, dict[float, dict]] = {}
    for p in pts:
        if p["ber_hi"] <= target:
            at = best.setdefault(p["label"], {})
            if p["rate"] not in at or p["reward"] > at[p["rate"]]["reward"]:
                at[p["rate"]] = p
    for label, at in best.items():
        rates = sorted(at)
        ax.plot(
            rates,
            [at[r]["reward"] for r in rates],
            color=TARGET_COLORS[target],
            lw=1,
            ls=CURVE_STYLE.get(label, "-"),
        )
        for r in rates:
            _draw(ax, r, at[r]["reward"], at[r], TARGET_COLORS[target])


def _legend(fig, ax_handles: list, labels: set[str]) -> None:
    """The schemes under the figure; each view's colours in its own axes."""
    handles = [
        plt.Line2D([], [], marker=m, ls=CURVE_STYLE.get(name, "none"), color="gray", label=name)
        for name, m in MARKERS.items()
        if name in labels
    ]
    handles += [
        plt.Line2D(
            [],
            [],
            marker="o",
            ls="none",
            mfc="none",
            color="gray",
            label="hollow: no error seen, 95% upper end",
        ),
        plt.Line2D([], [], marker="x", ls="none", color="k", label="the paper"),
        plt.Line2D([], [], color="k", lw=1.2, label="C(V): no rate beyond"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=9)
    for ax, entries in ax_handles:
        ax.legend(
            handles=[plt.Line2D([], [], color=c, lw=3, label=n) for n, c in entries],
            fontsize=8,
            loc="best",
        )


def plot_evaluations(
    reports: list[dict], mdp, out_dir: str | Path, k: int | None = None
) -> list[Path]:
    """For one environment, the paper's three views (Sec. 6), each point one scheme (marker)
    with its headline decoder (:func:`point`), with C(V) as the limit and the paper's points:

    1. BER vs reward, colour by rate; a grid's levels (``curve`` reports) joined by a line;
    2. reward vs rate at target BERs: per scheme and target, the best reward reached at each
       rate with the BER's upper end below the target, against the curve (C(V), V), beyond
       which no rate is reachable;
    3. BER vs rate at target rewards: per reward level V asked for (``min_reward``; an
       unconstrained run counts as "any"), the points that reached V - 0.02, with C(V)
       marked.

    Zero-error points sit at their interval's upper end, drawn hollow: they are bounds. A
    ``k`` (other than the paper's 12) is named in the title and the file name."""
    from act2comm.theory import capacity, capacity_curve

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    curve = capacity_curve(mdp, 40)
    paper = [p for p in PAPER_POINTS if mdp.name.startswith(p[0])]
    pts = [p for r in reports if (p := point(r))]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), dpi=110)
    for p in pts:  # view 1
        _draw(axes[0], p["reward"], p["ber"], p, rate_color(p["rate"]))
    _curves(axes[0], pts)
    for target in TARGET_COLORS:  # view 2
        _envelope(axes[1], pts, target)
    axes[1].plot([c.capacity_bits for c in curve], [c.min_reward for c in curve], "k-", lw=1.2)
    levels = sorted({p["min_reward"] for p in pts}, key=lambda v: -1e9 if v is None else v)
    shade = {v: plt.cm.viridis(i / max(1, len(levels) - 1)) for i, v in enumerate(levels)}
    for p in pts:  # view 3: grouped by the reward level asked for, if reached
        level = p["min_reward"]
        if level is None or p["reward"] >= level - REWARD_SLACK:
            _draw(axes[2], p["rate"], p["ber"], p, shade[level])
    for level in levels:
        c_bits = curve[0].capacity_bits if level is None else capacity(mdp, level).capacity_bits
        axes[2].axvline(c_bits, color=shade[level], ls=":", lw=1)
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
    rates = sorted({p["rate"] for p in pts}, reverse=True)
    _legend(
        fig,
        [
            (axes[0], [(f"R = {r:.3g}", rate_color(r)) for r in rates]),
            (axes[1], [(f"BER <= {t:g}", c) for t, c in TARGET_COLORS.items()]),
            (axes[2], [(_level_name(v), shade[v]) for v in levels]),
        ],
        {p["label"] for p in pts},
    )
    fig.suptitle(mdp.name if k is None else f"{mdp.name}, k = {k}")
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    path = out / f"{slug(mdp.name)}{'' if k is None else f'_k{k}'}_tradeoff.png"
    fig.savefig(path)
    plt.close(fig)
    return [path]


def _level_name(level: float | None) -> str:
    return "V: any" if level is None else f"V >= {level:g}"


def plot_by_env(reports: list[dict], out_dir: str | Path) -> list[Path]:
    """:func:`plot_evaluations` for each environment and message length among the reports
    (k = 12, the paper's figures, in ``ENV_tradeoff.png``; another k in ``ENV_kK_tradeoff.png``)."""
    from act2comm.envs import env_from_config

    groups: dict[tuple, list[dict]] = {}
    for r in reports:
        groups.setdefault((r["env"], r["k"]), []).append(r)
    return [
        path
        for (_, k), group in groups.items()
        for path in plot_evaluations(
            group, env_from_config(group[0]["config"]["env"]), out_dir, None if k == 12 else k
        )
    ]


def run_scalars(tb_dir: Path, tags: Sequence[str]) -> dict[str, list[tuple[int, float]]]:
    """Each tag's (iteration, value) points from a run's TensorBoard event files (a resumed
    run's later files override the steps they repeat)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    found: dict[str, dict[int, float]] = {tag: {} for tag in tags}
    for events in sorted(Path(tb_dir).rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        for tag in set(tags) & set(acc.Tags()["scalars"]):
            found[tag].update({e.step: e.value for e in acc.Scalars(tag)})
    return {tag: sorted(points.items()) for tag, points in found.items()}


def plot_run(run_dir: str | Path, env_name: str, level: float | None, rate: float) -> Path:
    """A run's validation BER and reward against iterations (from its event files), with its
    reward level V (and V - REWARD_SLACK, where ``best.ckpt`` counts it met) and the paper's
    BER at the point where it has one: ``RUN/curves.png``."""
    run_dir = Path(run_dir)
    curves = run_scalars(run_dir / "tb", ("val/ber", "val/reward"))
    fig, (ber_ax, reward_ax) = plt.subplots(1, 2, figsize=(10, 3.6))
    if curves["val/ber"]:
        steps, ber = zip(*curves["val/ber"], strict=True)
        ber_ax.plot(steps, [max(b, BER_FLOOR) for b in ber], "o-", ms=3, label="validation BER")
    paper = paper_ber(env_name, level, rate)
    if paper is not None:
        ber_ax.axhline(max(paper, BER_FLOOR), color="k", ls="--", label="the paper")
    ber_ax.set_yscale("log")
    ber_ax.set_ylabel("BER")
    if curves["val/reward"]:
        steps, reward = zip(*curves["val/reward"], strict=True)
        reward_ax.plot(steps, reward, "o-", ms=3, color="C1", label="validation reward")
    if level is not None:
        reward_ax.axhline(level, color="k", ls="--", label=f"V = {level:g}")
        reward_ax.axhline(level - REWARD_SLACK, color="k", ls=":", label="V - 0.02 (met)")
    reward_ax.set_ylabel("reward per step")
    for ax in (ber_ax, reward_ax):
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{run_dir.name}: {env_name}, R = {rate:.3g}", fontsize=10)
    fig.tight_layout()
    path = run_dir / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_compare(point: dict, rows: list[dict], path: Path) -> None:
    """``act2comm compare``'s figure: each scheme's BER with its 95% interval (log scale;
    where none erred, the point sits a decade below the lowest upper end)."""
    fig, ax = plt.subplots(figsize=(1.6 + 1.4 * len(rows), 3.2))
    floor = min([r["ber_ci95"][1] for r in rows] + [1.0]) / 10
    for i, r in enumerate(rows):
        lo, hi = r["ber_ci95"]
        y = max(r["ber"], floor)
        ax.errorbar(i, y, yerr=[[y - max(lo, floor)], [hi - y]], fmt="o", capsize=4)
        ax.annotate(f"{r['ber']:.2g}", (i, y), textcoords="offset points", xytext=(6, 0))
    ax.set_yscale("log")
    ax.set_xticks(range(len(rows)), [r["label"] for r in rows], rotation=15, fontsize=8)
    ax.set_ylabel("BER (95% interval)")
    ax.set_title(
        f"{point['env']}, V = {point['min_reward']:g}, R = {point['rate']}, "
        f"{point['messages']} messages",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
