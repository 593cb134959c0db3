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
