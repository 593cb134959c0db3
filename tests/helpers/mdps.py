"""A grid-world generator the paper never saw, and an independent V* solver."""

from __future__ import annotations

import numpy as np

from act2comm.mdp import TabularMDP


def grid_world(rows: int, cols: int, slip: float, terminals: dict, walls=(), starts=((0, 0),)):
    """A slippery grid world whose terminal cells restart the episode.

    Actions left/right/up/down move with probability 1 - slip, else to a random neighbour
    direction; walls and the border block. Every step costs -0.1; a terminal cell pays its
    reward and, whatever the action, moves to a uniformly chosen start cell.
    """
    cells = [(i, j) for i in range(rows) for j in range(cols) if (i, j) not in walls]
    index = {c: k for k, c in enumerate(cells)}
    moves = ((0, -1), (0, 1), (-1, 0), (1, 0))
    S = len(cells)
    T = np.zeros((S, 4, S))
    r = np.full((S, 4), -0.1)
    for c, s in index.items():
        if c in terminals:
            r[s, :] = terminals[c]
            for start in starts:
                T[s, :, index[start]] += 1.0 / len(starts)
            continue
        for x in range(4):
            for y, (di, dj) in enumerate(moves):
                p = 1.0 - slip if y == x else slip / 3
                target = (c[0] + di, c[1] + dj)
                T[s, x, index.get(target, s)] += p
    return TabularMDP(T, r, initial_state=index[starts[0]], name=f"grid{rows}x{cols}")


def value_iteration_gain(mdp: TabularMDP, tol: float = 1e-11, max_iter: int = 200000) -> float:
    """V* by relative value iteration on the aperiodic transform 0.5 I + 0.5 T (same gains);
    independent of the LP. Valid for communicating MDPs (constant optimal gain)."""
    S = mdp.n_states
    T = 0.5 * mdp.T + 0.5 * np.eye(S)[:, None, :]
    h = np.zeros(S)
    for _ in range(max_iter):
        q = mdp.r + T @ h
        new = q.max(axis=1)
        diff = new - h
        if diff.max() - diff.min() < tol:
            return float(0.5 * (diff.max() + diff.min()))
        h = new - new[0]
    raise RuntimeError("relative value iteration did not converge")
