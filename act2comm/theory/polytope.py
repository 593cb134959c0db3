"""The polytope W of occupation measures (paper, Sec. 4, eqs. (Q-def1)-(Q-def2)).

An occupation measure is stored flat, ``w[s * X + x] = w(s, x)``; ``W`` is
``{w >= 0 : A_eq w = b_eq}``.
"""

from __future__ import annotations

import numpy as np

from act2comm.mdp import TabularMDP


def occupation_constraints(mdp: TabularMDP) -> tuple[np.ndarray, np.ndarray]:
    """``(A_eq, b_eq)`` of W: flow balance for every state, total mass 1, and no mass on the
    states no policy reaches from s_0 (ours: for a communicating MDP there are none; for
    another, V* and C(V) are then those of a controller that starts in s_0, not of the best
    start state)."""
    S, X = mdp.n_states, mdp.n_actions
    # eq. (Q-def1): sum_x w(s,x) - sum_{s',x'} w(s',x') T(s|s',x') = 0 for every s
    balance = np.kron(np.eye(S), np.ones((1, X))) - mdp.T.reshape(S * X, S).T
    # eq. (Q-def2): sum_{s,x} w(s,x) = 1 (w >= 0 is a bound)
    unreached = np.flatnonzero(~np.repeat(mdp.reachable_states(), X))
    off = np.eye(S * X)[unreached]  # w(s, x) = 0 for s unreachable from s_0
    A_eq = np.vstack([balance, np.ones((1, S * X)), off])
    b_eq = np.zeros(S + 1 + len(unreached))
    b_eq[S] = 1.0
    return A_eq, b_eq


def policy_from_occupation(w: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """pi(x|s) = w(s,x) / sum_x' w(s,x') (paper, Sec. 4); uniform where s is unoccupied."""
    w = np.clip(w, 0.0, None)
    mass = w.sum(axis=1, keepdims=True)
    uniform = np.full_like(w, 1.0 / w.shape[1])
    return np.where(mass > tol, w / np.where(mass > tol, mass, 1.0), uniform)
