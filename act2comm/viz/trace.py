"""One message going through, drawn: :func:`send_one` sends a random message step by step
through the plug-in Transmitter and Receiver (:mod:`act2comm.schemes.plugin`); each frame of
:func:`animate` draws the environment in its current state (the wheel, the ball grid, the
robot map; any other MDP as a row of states), the action just taken, the states the receiver
has seen and, at the end, the bits it decoded next to those sent. ``.gif`` is written with
Pillow, ``.mp4`` with ffmpeg. :func:`trace_figure` is the same message as one still figure
(TensorBoard logs it at every validation; ``act2comm demo`` writes the animation).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from act2comm.viz.plots import plt


@dataclass
class Trace:
    bits: list[int]
    states: list[int]  # s_0 ... s_n
    actions: list[int]  # x_1 ... x_n
    decoded: list[int]


def send_one(scheme, seed: int = 0) -> Trace:
    """One random message through the plug-in Transmitter and Receiver, the environment
    stepped by sampling T (as a user's step loop would)."""
    from act2comm.schemes.plugin import Receiver, Transmitter

    rng = np.random.default_rng(seed)
    mdp = scheme.mdp
    bits = rng.integers(0, 2, scheme.spec.k).tolist()
    tx, rx = Transmitter(scheme), Receiver(scheme)
    state = mdp.initial_state
    tx.start(bits, state)
    rx.start(state)
    states, actions = [state], []
    for _ in range(tx.n):
        actions.append(tx.act(state))
        state = int(rng.choice(mdp.n_states, p=mdp.T[state, actions[-1]]))
        rx.observe(state)
        states.append(state)
    return Trace(bits, states, actions, rx.decode())


# --- the environments, drawn ---------------------------------------------------------------


def _wheel(ax, s: int) -> None:
    colors, rewards = ("#7fc97f", "#f0027f", "#bbbbbb"), (5, -5, 0)
    for region in range(3):
        wedge = plt.matplotlib.patches.Wedge(
            (0, 0), 1, 90 - 120 * (region + 1), 90 - 120 * region, fc=colors[region], ec="k"
        )
        ax.add_patch(wedge)
        angle = np.deg2rad(90 - 120 * region - 60)
        ax.text(0.6 * np.cos(angle), 0.6 * np.sin(angle), f"{rewards[region]:+d}", ha="center")
    angle = np.deg2rad(90 - 120 * s - 60)
    ax.annotate(
        "",
        (0.9 * np.cos(angle), 0.9 * np.sin(angle)),
        (0, 0),
        arrowprops={"arrowstyle": "-|>", "lw": 3},
    )
    ax.set_xlim(-1.1, 1.1)
    ax.set_ylim(-1.1, 1.1)


def _grid(ax, size: int) -> None:
    for i in range(size + 1):
        ax.plot([0, size], [i, i], "k-", lw=0.5)
        ax.plot([i, i], [0, size], "k-", lw=0.5)
    ax.set_xlim(-0.1, size + 0.1)
    ax.set_ylim(-0.1, size + 0.1)


def _ball(ax, s: int) -> None:
    b, y, c = s // 9, (s % 9) // 3, s % 3
    _grid(ax, 3)
    ax.add_patch(plt.Rectangle((b + 0.1, 0.05), 0.8, 0.2, fc="#386cb0"))  # the board
    ax.add_patch(plt.Circle((c + 0.5, 2.5 - y), 0.25, fc="#fdc086", ec="k"))  # the ball


def _robot(ax, s: int) -> None:
    from act2comm.envs import ROBOT_BOMBS, ROBOT_GOODS

    _grid(ax, 4)
    for row, col in ROBOT_BOMBS:
        ax.text(col + 0.5, 3.5 - row, "bomb", ha="center", va="center", color="#d62728")
    ax.text(ROBOT_GOODS[1] + 0.5, 3.5 - ROBOT_GOODS[0], "goods", ha="center", color="#2ca02c")
    ax.add_patch(plt.Circle((s % 4 + 0.5, 3.5 - s // 4), 0.3, fc="#386cb0", alpha=0.8))


def _any(ax, s: int, n_states: int) -> None:
    for i in range(n_states):
        ax.add_patch(plt.Rectangle((i, 0), 0.9, 0.9, fc="#386cb0" if i == s else "#eeeeee"))
    ax.set_xlim(-0.1, n_states)
    ax.set_ylim(-1, 2)


def draw_state(ax, mdp, s: int) -> None:
    ax.clear()
    ax.set_aspect("equal")
    ax.axis("off")
    name = mdp.name
    if name.startswith("lucky_wheel"):
        _wheel(ax, s)
    elif name.startswith("catch_ball"):
        _ball(ax, s)
    elif name.startswith("erratic_robot"):
        _robot(ax, s)
    else:
        _any(ax, s, mdp.n_states)


def _name(names, i: int) -> str:
    return names[i] if names else str(i)


def bits_text(bits: list[int]) -> str:
    return "".join(map(str, bits))


def _caption(ax, trace: Trace, mdp, t: int) -> None:
    """The text panel at step t (0: before the first action)."""
    ax.clear()
    ax.axis("off")
    n = len(trace.actions)
    lines = [f"message  {bits_text(trace.bits)}", f"step     {t} / {n}"]
    if t > 0:
        lines.append(f"action   {_name(mdp.action_names, trace.actions[t - 1])}")
    lines.append(f"receiver sees {len(trace.states[: t + 1])} states:")
    seen = [_name(mdp.state_names, s) for s in trace.states[: t + 1]]
    shown = seen[-16:]  # the last 16, four to a line
    lines += [" ".join(shown[i : i + 4]) for i in range(0, len(shown), 4)]
    if t == n:
        wrong = sum(a != b for a, b in zip(trace.bits, trace.decoded, strict=True))
        lines += [f"decoded  {bits_text(trace.decoded)}", f"bit errors: {wrong}"]
    ax.text(0, 1, "\n".join(lines), va="top", family="monospace", fontsize=9)


def animate(trace: Trace, mdp, path: str | Path, fps: int = 4) -> Path:
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    path = Path(path)
    fig, (env_ax, text_ax) = plt.subplots(1, 2, figsize=(8, 4), dpi=80)
    frames = len(trace.actions) + 1

    def frame(t: int):
        draw_state(env_ax, mdp, trace.states[t])
        env_ax.set_title(mdp.name, fontsize=10)
        _caption(text_ax, trace, mdp, t)

    anim = FuncAnimation(fig, frame, frames=frames)
    writer = FFMpegWriter(fps=fps) if path.suffix == ".mp4" else PillowWriter(fps=fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=writer)
    plt.close(fig)
    return path


def trace_figure(trace: Trace, mdp):
    """The whole message in one figure: the states over time, the actions, sent vs decoded."""
    fig, ax = plt.subplots(figsize=(8, 3), dpi=90)
    t = np.arange(len(trace.states))
    ax.step(t, trace.states, where="post", color="#386cb0")
    for i, x in enumerate(trace.actions):
        ax.text(
            i + 0.5,
            trace.states[i] + 0.15,
            _name(mdp.action_names, x)[:5],
            fontsize=6,
            ha="center",
            rotation=90,
        )
    ax.set_xlabel("step t")
    ax.set_ylabel("state s_t")
    wrong = sum(a != b for a, b in zip(trace.bits, trace.decoded, strict=True))
    ax.set_title(
        f"sent {bits_text(trace.bits)}   decoded {bits_text(trace.decoded)}   ({wrong} bit errors)",
        fontsize=9,
        family="monospace",
    )
    fig.tight_layout()
    return fig
