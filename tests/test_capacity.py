"""C(V) in closed form on a two-state MDP, for both solvers and each helper of capacity.py.

The MDP: the action x in {0, 1} is sent through a binary symmetric channel with crossover p
to the next state, T(s'|s, x) = 1 - p if s' = x, and the reward is r(s, x) = x. Whatever
the state, I(X; S+ | S = s) = f(q_s) with q_s = P(x = 1 | s) and
f(q) = h(q (1 - p) + (1 - q) p) - h(p), strictly concave with its maximum at q = 1/2. The
reward is sum_s rho(s) q_s, so by concavity C(V) = f(max(V, 1/2)), reached by q_s = V in
every state; V* = 1 with C(V*) = 0. The whole file runs in seconds (it is the test
selection of ``make mutants`` for ``theory/capacity.py``).
"""

import importlib

import cvxpy as cp
import numpy as np
import pytest

from act2comm.mdp import MDPError, TabularMDP
from act2comm.theory.capacity import (
    CapacityPoint,
    InfeasibleRewardError,
    RewardSet,
    capacity,
    capacity_curve,
    mi_gradient,
    mutual_information,
    reward_set,
)

P = 0.1
LN2 = np.log(2.0)
cap = importlib.import_module("act2comm.theory.capacity")  # the module (theory exports a function)
SOLVERS = ["cvxpy", "gradient"]


def h(q):
    """Binary entropy in bits."""
    q = np.asarray(q, float)
    return -(q * np.log2(q) + (1 - q) * np.log2(1 - q))


def f(q, p=P):
    """I(X; S+) in bits of the BSC with input P(x = 1) = q."""
    return h(q * (1 - p) + (1 - q) * p) - h(p)


def bsc_mdp(p=P) -> TabularMDP:
    T = np.empty((2, 2, 2))
    T[:, :, :] = p
    T[:, 0, 0] = T[:, 1, 1] = 1 - p
    return TabularMDP(T, np.array([[0.0, 1.0], [0.0, 1.0]]), name="bsc")


def occupation(q0, q1, p=P):
    """w(s, x) of the policy P(x = 1 | s) = q_s on the BSC MDP."""
    pi = np.array([[1 - q0, q0], [1 - q1, q1]])
    return bsc_mdp(p).occupation_measure(pi)


# --- C(V) itself ------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("level", [None, 0.3, 0.5, 0.6, 0.8, 0.95, 1.0])
def test_capacity_is_the_closed_form(solver, level):
    point = capacity(bsc_mdp(), level, solver)
    exact = float(f(max(0.5 if level is None else level, 0.5)))
    assert point.capacity_bits == pytest.approx(exact, abs=2e-6)
    assert point.upper_bound_bits == pytest.approx(exact, abs=1e-4)  # Lemma 2 certificate
    assert point.upper_bound_bits >= point.capacity_bits - 1e-9
    q = max(0.5 if level is None else level, 0.5)
    assert point.policy == pytest.approx(np.array([[1 - q, q], [1 - q, q]]), abs=2e-3)
    assert point.occupation.sum() == pytest.approx(1.0, abs=1e-12)
    assert point.occupation.min() >= 0
    assert point.reward == pytest.approx(q, abs=2e-3)
    assert point.reward >= (level or 0) - 1e-7
    assert point.min_reward == level and point.solver == solver


def test_the_solver_named_is_the_one_that_runs_with_its_options():
    start = capacity(bsc_mdp(), 0.8, "gradient", max_iter=0)  # Frank-Wolfe's first vertex
    assert start.capacity_bits < f(0.8) - 0.1 and start.solver == "gradient"
    with pytest.raises(TypeError):
        capacity(bsc_mdp(), 0.8, "cvxpy", max_iter=0)  # not an option of the cvxpy solver


def test_an_unknown_solver_is_refused():
    with pytest.raises(MDPError, match="unknown capacity solver 'newton' .use cvxpy or gradient"):
        capacity(bsc_mdp(), solver="newton")


def test_the_curve_runs_from_the_free_optimum_to_v_star():
    with pytest.raises(MDPError, match="at least 2 points, got 1"):
        capacity_curve(bsc_mdp(), 1)
    curve = capacity_curve(bsc_mdp(), 5)
    levels = [point.min_reward for point in curve]
    assert levels == pytest.approx(np.linspace(0.5, 1.0, 5), abs=1e-6)
    assert [point.capacity_bits for point in curve] == pytest.approx(f(np.array(levels)), abs=2e-6)
    assert curve[0].solver == "cvxpy" and curve[0].policy == pytest.approx(0.5, abs=1e-4)
    two = capacity_curve(bsc_mdp(), 2, solver="gradient")  # the fewest points allowed
    assert [point.solver for point in two] == ["gradient", "gradient"]
    assert [point.min_reward for point in two] == pytest.approx([0.5, 1.0], abs=1e-6)


def test_a_point_clips_and_normalises_the_solver_s_measure():
    w = occupation(0.8, 0.8) * 2.0
    w[0, 0] = -1e-9  # interior-point round-off
    point = cap._point(bsc_mdp(), None, w, RewardSet(), "cvxpy")
    assert point.occupation.min() == 0.0 and point.occupation.sum() == pytest.approx(1.0)
    assert point.policy.min() >= 0.0


def test_to_json_rounds_the_policy_and_keeps_the_numbers():
    point = capacity(bsc_mdp(), 0.8)
    data = point.to_json()
    assert set(data) == {
        "min_reward",
        "capacity_bits",
        "reward",
        "upper_bound_bits",
        "solver",
        "policy",
    }
    assert data["min_reward"] == 0.8 and data["solver"] == "cvxpy"
    assert data["capacity_bits"] == point.capacity_bits and data["reward"] == point.reward
    assert data["upper_bound_bits"] == point.upper_bound_bits
    assert data["policy"] == np.round(point.policy, 12).tolist()
    assert isinstance(point, CapacityPoint)


# --- W_V ----------------------------------------------------------------------------------------


def test_reward_set_levels_faces_and_refusals():
    mdp = bsc_mdp()
    assert reward_set(mdp, None) == RewardSet()
    below = reward_set(mdp, 0.7)
    assert below.level == 0.7 and below.face is None
    for v in (1.0, 1.0 - 1e-12, 1.0 + 1e-12):  # V* is known to the LP's tolerance
        at = reward_set(mdp, v)
        assert at.level is None and at.face.tolist() == [[False, True], [False, True]]
    assert reward_set(mdp, 1.0 - 1e-6).level == pytest.approx(1.0 - 1e-6)
    assert reward_set(mdp, 1.0 + 1.5e-9).face is not None  # within 1e-9 (1 + |V*|) of V*
    assert reward_set(mdp, 1.0 - 1.5e-9).face is not None
    assert reward_set(mdp, 1.0 - 2.5e-9).level == 1.0 - 2.5e-9
    with pytest.raises(InfeasibleRewardError):
        reward_set(mdp, 1.0 + 2.5e-9)
    with pytest.raises(
        InfeasibleRewardError,
        match=r"bsc: reward level V = 1.01 is infeasible, "
        r"above the optimum V\* = 1$",
    ):
        reward_set(mdp, 1.01)
    with pytest.raises(InfeasibleRewardError):
        reward_set(mdp, 1.0 + 1e-6)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(MDPError, match="min_reward must be finite, got"):
            reward_set(mdp, bad)


def test_feasibility_is_checked_to_its_tolerance():
    from act2comm.theory.polytope import occupation_constraints

    mdp = bsc_mdp()
    A_eq, b_eq = occupation_constraints(mdp)
    w = occupation(0.8, 0.8).reshape(-1)
    level = RewardSet(level=0.8)
    assert cap._feasible(mdp, w, level, A_eq, b_eq)
    assert not cap._feasible(mdp, w, RewardSet(level=0.8 + 2e-7), A_eq, b_eq)
    assert cap._feasible(mdp, w, RewardSet(level=0.8 + 5e-8), A_eq, b_eq)
    assert not cap._feasible(mdp, w + np.array([2e-7, 0, 0, 0]), level, A_eq, b_eq)
    assert cap._feasible(mdp, w + np.array([5e-8, 0, 0, 0]), level, A_eq, b_eq)
    face = RewardSet(face=np.array([[False, True], [False, True]]))
    assert not cap._feasible(mdp, w, face, A_eq, b_eq)  # plays x = 0
    assert cap._feasible(mdp, occupation(1.0, 1.0).reshape(-1), face, A_eq, b_eq)
    assert cap._feasible(mdp, w - np.array([0, 0, 0, 5e-8]), RewardSet(), A_eq, b_eq)
    always_one = occupation(1.0, 1.0).reshape(-1)  # w(s, 0) = 0: negative round-off there
    assert cap._feasible(mdp, always_one - np.array([1e-3, 0, 0, 0]), face, A_eq, b_eq)
    assert not cap._feasible(mdp, w - np.array([0, 0, 0, 2e-7]), RewardSet(), A_eq, b_eq)


# --- I(w, T), Lemma 2 and the tangent bound ---------------------------------------------------


def test_mutual_information_by_formula():
    for q0, q1 in [(0.5, 0.5), (0.9, 0.2), (0.0, 1.0), (1.0, 1.0)]:
        w = occupation(q0, q1)
        exact = w[0].sum() * f(q0) + w[1].sum() * f(q1)
        assert mutual_information(w, bsc_mdp().T) == pytest.approx(exact, abs=1e-12)
    # negative round-off is clipped to 0; an unoccupied state contributes nothing
    w = np.array([[0.3, 0.7], [-1e-3, 0.0]])
    assert mutual_information(w, bsc_mdp().T) == pytest.approx(f(0.7), abs=1e-12)


def test_lemma_2_gradient_by_formula_with_its_floor():
    mdp = bsc_mdp()
    a = 0.9 * (1 - P) + 0.1 * P  # P(s' = 1) under q = 0.9
    neg_entropy = (1 - P) * np.log(1 - P) + P * np.log(P)
    g0 = neg_entropy - (P * np.log(a) + (1 - P) * np.log(1 - a))
    g1 = neg_entropy - ((1 - P) * np.log(a) + P * np.log(1 - a))
    w = occupation(0.9, 0.9)
    expected = np.array([[g0, g1], [g0, g1]])
    assert mi_gradient(w, mdp.T) == pytest.approx(expected, abs=1e-12)
    assert mi_gradient(w, mdp.T, lin=cap._xlogx_T(mdp.T)) == pytest.approx(expected, abs=1e-12)
    assert mi_gradient(w, mdp.T, lin=np.zeros((2, 2))) == pytest.approx(
        expected - neg_entropy, abs=1e-12
    )
    # an unoccupied state takes the gradient at the uniform conditional, P(s' = 1) = 1/2
    w = np.array([[0.1 * 0.5, 0.9 * 0.5], [0.0, -1e-9]])
    assert mi_gradient(w, mdp.T)[1] == pytest.approx([neg_entropy + np.log(2)] * 2, abs=1e-12)
    assert mi_gradient(w, mdp.T)[0] == pytest.approx([g0, g1], abs=1e-12)
    # negative round-off is clipped before the conditional pi(x|s) is formed
    w = np.array([[0.5, -0.1], [0.2, 0.3]])
    assert mi_gradient(w, mdp.T) == pytest.approx(mi_gradient(np.clip(w, 0, None), mdp.T))
    # a never-reached next state: slope -log(floor)
    T = np.zeros((2, 2, 2))
    T[:, 0, 0] = T[:, 1, 1] = 1.0
    w = np.array([[0.5, 0.0], [0.5, 0.0]])  # always x = 0, s' = 1 never seen
    assert mi_gradient(w, T) == pytest.approx(np.array([[0, -np.log(1e-300)]] * 2), rel=1e-12)
    assert mi_gradient(w, T, floor=1e-10) == pytest.approx(
        np.array([[0, -np.log(1e-10)]] * 2), rel=1e-12
    )


def test_the_tangent_bound_by_formula_away_from_the_optimum():
    """At q = 0.9 the tangent l(u, w) = sum u grad(w) is maximised over W by always playing
    x = 0 (g0 > g1), and over W_0.6 by playing x = 1 with probability 0.6 exactly."""
    mdp = bsc_mdp()
    w = occupation(0.9, 0.9)
    g0, g1 = mi_gradient(w, mdp.T)[0]
    assert g0 > g1
    assert cap._tangent_bound(mdp, w, RewardSet()) == pytest.approx(g0 / LN2, abs=1e-9)
    bound = cap._tangent_bound(mdp, w, RewardSet(level=0.6))
    assert bound == pytest.approx((0.4 * g0 + 0.6 * g1) / LN2, abs=1e-9)
    face = RewardSet(face=np.array([[False, True], [False, True]]))
    assert cap._tangent_bound(mdp, w, face) == pytest.approx(g1 / LN2, abs=1e-9)
    assert bound > f(0.6)  # an upper bound on C(0.6), strict away from w*


# --- the solvers' own steps -----------------------------------------------------------------------


def test_frank_wolfe_stops_at_its_gap_and_its_iteration_limit():
    """On the BSC MDP one exact line search reaches C(V); on a random 3-state MDP the gap
    max_u grad.(u - w) bounds the distance to cvxpy's C in nats."""
    mdp = bsc_mdp()
    for rewards, exact in [(RewardSet(), f(0.5)), (RewardSet(level=0.8), f(0.8))]:
        start = cap._solve_frank_wolfe(mdp, rewards, max_iter=0)
        # a vertex of W_V: one action a state, and one state mixing two if r.w >= V binds
        assert np.count_nonzero(start > 1e-12) <= 2 + (rewards.level is not None)
        assert mutual_information(start, mdp.T) < exact - 0.1
        one = cap._solve_frank_wolfe(mdp, rewards, max_iter=1)
        assert mutual_information(one, mdp.T) == pytest.approx(exact, abs=1e-12)
    # with a negative tolerance the gap test never stops it: the zero step at the optimum does
    stalled = cap._solve_frank_wolfe(mdp, RewardSet(), tol=-1.0)
    assert mutual_information(stalled, mdp.T) == pytest.approx(f(0.5), abs=1e-12)
    rng = np.random.default_rng(3)
    mdp = TabularMDP(rng.dirichlet(np.full(3, 0.5), size=(3, 3)), rng.random((3, 3)))
    exact = capacity(mdp).capacity_bits * LN2
    gap = {
        tol: exact
        - mutual_information(cap._solve_frank_wolfe(mdp, RewardSet(), tol=tol), mdp.T) * LN2
        for tol in (1e-1, 1e-3, 1e-9)
    }
    assert 1e-3 < gap[1e-1] <= 1e-1 and 1e-6 < gap[1e-3] <= 1e-3 and abs(gap[1e-9]) < 1e-7
    steps = [
        mutual_information(cap._solve_frank_wolfe(mdp, RewardSet(), max_iter=n), mdp.T)
        for n in (0, 1, 2, 5)
    ]
    assert steps == sorted(steps) and exact / LN2 - steps[-1] > 1e-3  # ascent, not yet there


def test_the_line_search_finds_the_maximum_along_a_direction():
    mdp = bsc_mdp()
    lin = cap._xlogx_T(mdp.T)
    w = occupation(0.9, 0.9)
    d = occupation(0.0, 0.0) - w
    step = cap._line_search(w, d, mdp.T, lin, 1.0)
    grid = np.linspace(0, 1, 20001)
    best = grid[np.argmax([mutual_information(w + t * d, mdp.T) for t in grid])]
    assert step == pytest.approx(best, abs=1e-4)
    assert 0.1 < step < 0.9
    assert cap._line_search(w, d, mdp.T, lin, 0.25) == 0.25  # still climbing at the cap
    assert cap._line_search(w, -d * 0.1, mdp.T, lin, 1.0) == pytest.approx(0.0, abs=1e-12)


def test_cvxpy_falls_back_to_scs_and_refuses_an_inaccurate_answer(monkeypatch):
    solve = cp.Problem.solve
    used = []

    def clarabel_fails(self, solver=None, **kw):
        used.append(solver)
        if solver == cp.CLARABEL:
            raise cp.SolverError("no")
        return solve(self, solver=solver, **kw)

    monkeypatch.setattr(cp.Problem, "solve", clarabel_fails)
    point = capacity(bsc_mdp(), 0.8)
    assert used == [cp.CLARABEL, cp.SCS]
    assert point.capacity_bits == pytest.approx(f(0.8), abs=1e-4)

    monkeypatch.setattr(cap, "_feasible", lambda *a, **k: False)
    with pytest.raises(
        MDPError,
        match=r"bsc: the capacity program could not be solved "
        r"accurately \(optimal\); try --solver gradient",
    ):
        capacity(bsc_mdp(), 0.8)
