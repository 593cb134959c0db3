"""The average-reward optimum V* as a linear program over occupation measures (Sec. 4).

``max_{w in W} sum_{s,x} w(s,x) r(s,x)``; for a communicating MDP its value is the optimal
long-run average reward from every state (SPEC 2b), and a deterministic optimal policy
plays, in each occupied state, an action that the optimal w uses, and in each unoccupied
state an action that moves toward the occupied states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from act2comm.mdp import MDPError, TabularMDP
from act2comm.theory.polytope import occupation_constraints


@dataclass(frozen=True)
class Optimum:
    value: float  # V*, the optimal long-run average reward
    policy: np.ndarray  # (S,) int: an optimal deterministic policy
    occupation: np.ndarray  # (S, X): an optimal occupation measure w*


class LinearOracle:
    """``argmax_{w in W, r.w >= min_reward} c.w``, a vertex of the polytope.

    HiGHS through scipy's ``linprog`` rather than cvxpy: the Frank-Wolfe solver calls it once
    per iteration, where cvxpy's per-call compilation would dominate, and cvxpy's HiGHS
    interface prints a banner on stdout that would corrupt ``--json`` output.
    """

    def __init__(self, mdp: TabularMDP, min_reward: float | None = None):
        self.mdp = mdp
        self.A_eq, self.b_eq = occupation_constraints(mdp)
        self.A_ub = None if min_reward is None else -mdp.r.reshape(1, -1)
        self.b_ub = None if min_reward is None else np.array([-min_reward])

    def __call__(self, c: np.ndarray) -> np.ndarray:
        res = linprog(-c.reshape(-1), A_ub=self.A_ub, b_ub=self.b_ub, A_eq=self.A_eq,
                      b_eq=self.b_eq, bounds=(0, None), method="highs")  # fmt: skip
        if res.status != 0:
            raise MDPError(f"{self.mdp.name}: occupation-measure LP failed: {res.message}")
        return np.clip(res.x, 0.0, None).reshape(self.mdp.n_states, self.mdp.n_actions)


def solve_optimum(mdp: TabularMDP, tol: float = 1e-10) -> Optimum:
    """V* and an optimal deterministic policy (LP over the polytope W)."""
    mdp.check_communicating()
    w = LinearOracle(mdp)(mdp.r)  # max_{w in W} sum w r
    value = float((w * mdp.r).sum())  # G = sum w r, eq. (2-2)
    occupied = w.sum(axis=1) > tol
    policy = np.where(occupied, w.argmax(axis=1), -1)
    # Unoccupied states: breadth-first toward the occupied set, so the chain enters it
    # with probability 1 (the occupied set is closed under any action w uses).
    reached = occupied.copy()
    while not reached.all():
        # P(next state in reached | s, x) for every unreached s
        into = mdp.T[:, :, reached].sum(axis=2)
        frontier = (~reached) & (into.max(axis=1) > 0)
        if not frontier.any():  # not communicating: the rest cannot reach the optimum
            rest = ~reached
            policy[rest] = mdp.r[rest].argmax(axis=1)
            break
        policy[frontier] = into[frontier].argmax(axis=1)
        reached |= frontier
    return Optimum(value=value, policy=policy.astype(int), occupation=w)
