"""Capacity of the action-state channel and the capacity-reward trade-off C(V).

Theorem 1: C = max_pi I(X; S+ | S) over stationary policies. Theorem 2: with a reward
constraint, C(V) = max { I(w, T) : w in W, sum_{s,x} w(s,x) r(s,x) >= V }, a convex program
over occupation measures. Two independent solvers:

* ``cvxpy``: I(w, T) in DCP form, a linear term minus a sum of relative entropies, solved by
  Clarabel (exponential cone; SCS as fall-back);
* ``gradient``: the paper's gradient method, the closed-form gradient of Lemma 2 inside a
  pairwise Frank-Wolfe loop over W ∩ {r.w >= V} whose linear oracle is an LP (HiGHS).

Both return C(V) in bits per step, w*, pi*(x|s) = w*(s,x) / sum_x w*(s,x) and the Lemma 2
upper bound ``max_{v in W_V} l(v, w*)``, a certificate that ``C(V) <= upper_bound_bits``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from act2comm.mdp import MDPError, TabularMDP
from act2comm.theory.optimum import LinearOracle, solve_optimum
from act2comm.theory.polytope import occupation_constraints, policy_from_occupation

LN2 = float(np.log(2.0))
SOLVERS = ("cvxpy", "gradient")


class InfeasibleRewardError(MDPError):
    """The requested reward level V exceeds the optimum V*."""


@dataclass(frozen=True)
class CapacityPoint:
    min_reward: float | None  # V (None: unconstrained, Theorem 1)
    capacity_bits: float  # C(V) = I(w*, T) / ln 2, bits per step
    reward: float  # long-run reward of pi* from the initial state (Cesaro limit)
    policy: np.ndarray  # (S, X) pi*_V
    occupation: np.ndarray  # (S, X) w*
    upper_bound_bits: float  # Lemma 2 certificate: C(V) <= this
    solver: str

    def to_json(self) -> dict:
        return {
            "min_reward": self.min_reward,
            "capacity_bits": self.capacity_bits,
            "reward": self.reward,
            "upper_bound_bits": self.upper_bound_bits,
            "solver": self.solver,
            "policy": np.round(self.policy, 12).tolist(),
        }


# --- I(w, T) and its gradient -----------------------------------------------------------------


def _xlogx_T(T: np.ndarray) -> np.ndarray:
    """sum_s' T(s'|s,x) log T(s'|s,x), with 0 log 0 = 0 (the linear part of I)."""
    return np.where(T > 0, T * np.log(np.where(T > 0, T, 1.0)), 0.0).sum(axis=2)


def mutual_information(w: np.ndarray, T: np.ndarray) -> float:
    """I(w, T) of Theorem 2 in bits: sum w(s,x) T(s'|s,x) log[T(s'|s,x) w(s) / q(s,s')]."""
    w = np.clip(w, 0.0, None)
    q = np.einsum("sx,sxt->st", w, T)  # q(s,s') = sum_x T(s'|s,x) w(s,x)
    ws = w.sum(axis=1, keepdims=True)  # w(s) = sum_x w(s,x)
    pos = q > 0
    # I = sum w * sum T log T - sum_{s,s'} q log(q / w(s))  (proof of Theorem 2, eq. prop-2)
    rel = np.where(pos, q * np.log(np.where(pos, q, 1.0) / np.where(pos, ws, 1.0)), 0.0)
    return float(((w * _xlogx_T(T)).sum() - rel.sum()) / LN2)


def mi_gradient(
    w: np.ndarray, T: np.ndarray, lin: np.ndarray | None = None, floor: float = 1e-300
) -> np.ndarray:
    """Lemma 2: dI/dw(s,x) = sum_s' T(s'|s,x) log[T(s'|s,x) w(s) / q(s,s')], in nats.

    Unoccupied states take the gradient at the uniform conditional (a valid tangent: Lemma 2
    holds for any w_n); q is floored so a never-seen next state gives a large finite slope.
    ``lin`` is ``sum_s' T log T``, precomputed by callers in a loop.
    """
    X = w.shape[1]
    w = np.clip(w, 0.0, None)
    ws = w.sum(axis=1, keepdims=True)
    cond = np.where(ws > 0, w / np.where(ws > 0, ws, 1.0), 1.0 / X)  # pi(x|s)
    p_next = np.einsum("sx,sxt->st", cond, T)  # P_w(s'|s), proof of Lemma 2
    log_p = np.log(np.maximum(p_next, floor))
    return (_xlogx_T(T) if lin is None else lin) - np.einsum("sxt,st->sx", T, log_p)


# --- solvers ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RewardSet:
    """W_V = W ∩ {r.w >= V} in the form solvers use: ``level`` V for r.w >= V, or, at
    V = V*, the LP's optimal ``face`` (the pairs w may use). {r.w >= V*} has no interior,
    which interior-point solvers cannot handle and where any slack buys spurious bits (C(V)
    is steep near V*); the face describes the same set exactly (Optimum.face)."""

    level: float | None = None
    face: np.ndarray | None = None


def reward_set(mdp: TabularMDP, min_reward: float | None) -> RewardSet:
    """W_V for a reward level (the whole W for None); V > V* is infeasible."""
    if min_reward is None:
        return RewardSet()
    v = float(min_reward)
    if not np.isfinite(v):
        raise MDPError(f"min_reward must be finite, got {min_reward}")
    opt = solve_optimum(mdp)
    tol = 1e-9 * (1.0 + abs(opt.value))  # V* itself is known to the LP's tolerance
    if v > opt.value + tol:
        raise InfeasibleRewardError(
            f"{mdp.name}: reward level V = {v:g} is infeasible, above the optimum "
            f"V* = {opt.value:.6g}"
        )
    return RewardSet(face=opt.face) if v >= opt.value - tol else RewardSet(level=v)


def capacity(
    mdp: TabularMDP, min_reward: float | None = None, solver: str = "cvxpy", **kw
) -> CapacityPoint:
    """C(V) (Theorem 2; Theorem 1 when ``min_reward`` is None) with the chosen solver."""
    if solver not in SOLVERS:
        raise MDPError(f"unknown capacity solver {solver!r} (use {' or '.join(SOLVERS)})")
    feasible = reward_set(mdp, min_reward)
    w = (_solve_cvxpy if solver == "cvxpy" else _solve_frank_wolfe)(mdp, feasible, **kw)
    return _point(mdp, min_reward, w, feasible, solver)


def capacity_curve(mdp: TabularMDP, n_points: int, solver: str = "cvxpy") -> list[CapacityPoint]:
    """C(V) at ``n_points`` levels from the reward of the unconstrained capacity-achieving
    policy up to V*; below the first level C(V) = C."""
    if n_points < 2:
        raise MDPError(f"a curve needs at least 2 points, got {n_points}")
    free = capacity(mdp, None, solver)
    v_star = solve_optimum(mdp).value
    levels = np.linspace(min(free.reward, v_star), v_star, n_points)
    # the first level is met by the unconstrained maximiser itself: C(V_0) = C
    first = dataclasses.replace(free, min_reward=float(levels[0]))
    return [first] + [capacity(mdp, float(v), solver) for v in levels[1:]]


def _point(mdp, min_reward, w, v, solver) -> CapacityPoint:
    w = np.clip(w, 0.0, None)
    w = w / w.sum()
    policy = policy_from_occupation(w)
    bound = _tangent_bound(mdp, w, v)
    return CapacityPoint(
        min_reward=None if min_reward is None else float(min_reward),
        capacity_bits=mutual_information(w, mdp.T),
        reward=mdp.average_reward(policy),
        policy=policy,
        occupation=w,
        upper_bound_bits=bound,
        solver=solver,
    )


def _tangent_bound(mdp: TabularMDP, w: np.ndarray, v: RewardSet) -> float:
    """max_{u in W_V} l(u, w) (Lemma 2 (ii)): an upper bound on C(V), in bits."""
    oracle = LinearOracle(mdp, v.level, v.face)
    g = mi_gradient(w, mdp.T)
    return float((g * oracle(g)).sum() / LN2)


def _solve_cvxpy(mdp: TabularMDP, v: RewardSet) -> np.ndarray:
    """Theorem 2 in DCP form: max c.w - sum_{s,s'} rel_entr(q(s,s'), w(s)) over W_V."""
    S, X = mdp.n_states, mdp.n_actions
    A_eq, b_eq = occupation_constraints(mdp)
    # rows (s, s') with some T(s'|s, x) > 0; columns are the flat w index s * X + x
    s_idx, s2_idx = np.nonzero(mdp.T.max(axis=1) > 0)
    cols = s_idx[:, None] * X + np.arange(X)[None, :]
    rows = np.repeat(np.arange(len(s_idx))[:, None], X, axis=1)
    shape = (len(s_idx), S * X)
    M = sp.csr_matrix((mdp.T[s_idx, :, s2_idx].reshape(-1), (rows.ravel(), cols.ravel())), shape)
    E = sp.csr_matrix((np.ones(rows.size), (rows.ravel(), cols.ravel())), shape)
    w = cp.Variable(S * X, nonneg=True)
    # I(w,T) = sum_{s,x} w(s,x) sum_s' T log T - sum_{s,s'} q log(q / w(s))  (Theorem 2)
    objective = _xlogx_T(mdp.T).reshape(-1) @ w - cp.sum(cp.rel_entr(M @ w, E @ w))
    cons = [A_eq @ w == b_eq]
    if v.level is not None:
        cons.append(mdp.r.reshape(-1) @ w >= v.level)
    if v.face is not None:
        cons.append(w[np.flatnonzero(~v.face.reshape(-1))] == 0)
    prob = cp.Problem(cp.Maximize(objective), cons)
    for solver in (cp.CLARABEL, cp.SCS):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "may be inaccurate": checked just below
                prob.solve(solver=solver)
        except cp.SolverError:
            continue
        if w.value is not None and _feasible(mdp, w.value, v, A_eq, b_eq):
            return w.value.reshape(S, X)
    raise MDPError(
        f"{mdp.name}: the capacity program could not be solved accurately "
        f"({prob.status}); try --solver gradient"
    )


def _feasible(mdp, w, v, A_eq, b_eq, tol: float = 1e-7) -> bool:
    """Is a solver's answer in W_V to ``tol``? (Interior-point output is checked, not trusted.)"""
    w = np.clip(w, 0.0, None)
    ok = np.abs(A_eq @ w - b_eq).max() <= tol
    ok &= v.level is None or mdp.r.reshape(-1) @ w >= v.level - tol
    ok &= v.face is None or w.reshape(v.face.shape)[~v.face].max(initial=0.0) <= tol
    return bool(ok)


def _solve_frank_wolfe(
    mdp: TabularMDP, v: RewardSet, tol: float = 1e-5, max_iter: int = 20000
) -> np.ndarray:
    """The paper's gradient method: pairwise Frank-Wolfe with the Lemma 2 gradient.

    Stops when the duality gap ``max_u grad.(u - w)`` -- exactly the Lemma 2 bound minus I(w),
    since I is 1-homogeneous -- is below ``tol`` nats.
    """
    T, lin = mdp.T, _xlogx_T(mdp.T)
    oracle = LinearOracle(mdp, v.level, v.face)
    # start at the vertex of W_V that the tangent at the uniform policy points to, so every
    # atom of the active set is a vertex (pairwise FW's linear rate needs that)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions)
    w = oracle(mi_gradient(mdp.occupation_measure(uniform), T, lin))
    # active set: atom key -> (atom, weight); vertices are keyed by their rounded bytes
    active = {b"start": (w.copy(), 1.0)}
    for _ in range(max_iter):
        g = mi_gradient(w, T, lin)  # Lemma 2
        s = oracle(g)
        if (g * (s - w)).sum() <= tol:
            break
        away = min(active, key=lambda key: (g * active[key][0]).sum())
        a, a_weight = active[away]
        d = s - a
        step = _line_search(w, d, T, lin, a_weight)
        if step <= 0:
            break
        w = w + step * d
        active[away] = (a, a_weight - step)
        key = np.round(s, 12).tobytes()
        active[key] = (s, active.get(key, (s, 0.0))[1] + step)
        active = {k: aw for k, aw in active.items() if aw[1] > 1e-15}
    return w


def _line_search(w, d, T, lin, max_step: float) -> float:
    """argmax_{0 <= t <= max_step} I(w + t d): bisection on the concave slope grad.d."""

    def slope(t: float) -> float:
        return float((mi_gradient(w + t * d, T, lin) * d).sum())

    if slope(max_step) >= 0:
        return max_step
    lo, hi = 0.0, max_step
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        if slope(mid) > 0:
            lo = mid
        else:
            hi = mid
    return lo
