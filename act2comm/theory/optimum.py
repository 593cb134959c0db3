"""The average-reward optimum V* as a linear program over occupation measures (Sec. 4).

``max_{w in W} sum_{s,x} w(s,x) r(s,x)``; for a communicating MDP its value is the optimal
long-run average reward from every state, and a deterministic optimal policy
plays, in each occupied state, an action that the optimal w uses, and in each unoccupied
state an action that moves toward the occupied states.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse as sp

from act2comm.mdp import MDPError, TabularMDP
from act2comm.theory.polytope import occupation_constraints


@dataclass(frozen=True)
class Optimum:
    value: float  # V*, the optimal long-run average reward
    policy: np.ndarray  # (S,) int: an optimal deterministic policy
    occupation: np.ndarray  # (S, X): an optimal occupation measure w*
    face: np.ndarray  # (S, X) bool: pairs with zero reduced cost; {w in W: r.w = V*} is
    # exactly {w in W: w = 0 off the face}, since r.w = V* - sum_{s,x} w(s,x) rc(s,x), rc >= 0


class LinearOracle:
    """``argmax c.w`` over W, W ∩ {r.w >= min_reward} or W on a face: a vertex (HiGHS simplex).

    Called through highspy rather than cvxpy: the Frank-Wolfe solver calls it once per
    iteration with a new cost vector only, and a kept HiGHS model re-solves that from the last
    basis in a few pivots (about 50x faster than a fresh solve at 100 states).
    """

    def __init__(
        self, mdp: TabularMDP, min_reward: float | None = None, face: np.ndarray | None = None
    ):
        self.mdp = mdp
        A_eq, b_eq = occupation_constraints(mdp)
        lower, upper = b_eq.copy(), b_eq.copy()
        if min_reward is not None:  # r.w >= V
            A_eq = np.vstack([A_eq, mdp.r.reshape(1, -1)])
            lower = np.append(lower, min_reward)
            upper = np.append(upper, np.inf)
        A = sp.csc_matrix(A_eq)
        n = A.shape[1]
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, A.shape[0]
        lp.col_cost_ = np.zeros(n)
        lp.col_lower_ = np.zeros(n)
        # w(s, x) >= 0, and w(s, x) = 0 off the optimal face if one is given
        lp.col_upper_ = np.where(
            np.ones(n, bool) if face is None else face.reshape(-1), highspy.kHighsInf, 0.0
        )
        lp.row_lower_ = lower
        lp.row_upper_ = np.where(np.isinf(upper), highspy.kHighsInf, upper)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_ = A.indptr, A.indices
        lp.a_matrix_.value_ = A.data
        self.highs = _quiet_highs()
        self.highs.passModel(lp)
        self.highs.changeObjectiveSense(highspy.ObjSense.kMaximize)
        self.cols = np.arange(n, dtype=np.int32)

    def __call__(self, c: np.ndarray) -> np.ndarray:
        self.highs.changeColsCost(len(self.cols), self.cols, c.reshape(-1).astype(float))
        self.highs.run()
        status = self.highs.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            raise MDPError(
                f"{self.mdp.name}: occupation-measure LP: {self.highs.modelStatusToString(status)}"
            )
        x = np.asarray(self.highs.getSolution().col_value)
        return np.clip(x, 0.0, None).reshape(self.mdp.n_states, self.mdp.n_actions)

    def reduced_costs(self) -> np.ndarray:
        """|reduced cost| of each (s, x) at the last solution (the LP dual)."""
        rc = np.abs(np.asarray(self.highs.getSolution().col_dual))
        return rc.reshape(self.mdp.n_states, self.mdp.n_actions)


def _quiet_highs() -> highspy.Highs:
    """A HiGHS instance with logging off. Its first construction in a process prints a banner
    on the C-level stdout (which would corrupt ``--json`` output), so stdout is muted then."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            highs = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    highs.setOptionValue("output_flag", False)
    highs.setOptionValue("presolve", "off")
    highs.setOptionValue("simplex_strategy", 4)
    return highs


def solve_optimum(mdp: TabularMDP, tol: float = 1e-10) -> Optimum:
    """V* and an optimal deterministic policy (LP over the polytope W)."""
    mdp.check_communicating()
    lp = LinearOracle(mdp)
    w = lp(mdp.r)  # max_{w in W} sum w r
    face = lp.reduced_costs() <= 1e-9 * (1.0 + np.abs(mdp.r).max())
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
    return Optimum(value=value, policy=policy.astype(int), occupation=w, face=face)
