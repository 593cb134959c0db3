"""The code is general: MDPs the paper never used, given as .npz files, against independent
solvers (relative value iteration for V*; the two C(V) solvers against each other)."""

import numpy as np
import pytest

from act2comm.envs import random_mdp
from act2comm.mdp import TabularMDP, load_mdp, save_mdp
from act2comm.theory import capacity, solve_optimum
from tests.helpers.mdps import grid_world, value_iteration_gain

CASES = {
    "random_5x2_dense": lambda: random_mdp(5, 2, 5, seed=1),
    "random_12x3_sparse": lambda: random_mdp(12, 3, 2, seed=2),
    "random_30x4_sparse": lambda: random_mdp(30, 4, 3, seed=3),
    "random_20x2_dense": lambda: random_mdp(20, 2, 20, seed=4),
    "grid_3x4_restart": lambda: grid_world(3, 4, 0.2, {(0, 3): 1.0, (1, 3): -1.0}, walls=[(1, 1)]),
    "grid_4x4_two_starts": lambda: grid_world(
        4, 4, 0.1, {(3, 3): 2.0, (2, 1): -3.0}, starts=((0, 0), (0, 3))
    ),
}


@pytest.fixture(params=sorted(CASES))
def npz_mdp(request, tmp_path) -> TabularMDP:
    path = tmp_path / f"{request.param}.npz"
    save_mdp(CASES[request.param](), path)
    return load_mdp(path)


def test_optimum_agrees_with_value_iteration(npz_mdp):
    opt = solve_optimum(npz_mdp)
    assert opt.value == pytest.approx(value_iteration_gain(npz_mdp), abs=1e-6)
    assert npz_mdp.average_reward(opt.policy) == pytest.approx(opt.value, abs=1e-8)


@pytest.mark.solver
def test_capacity_solvers_agree(npz_mdp):
    v_star = solve_optimum(npz_mdp).value
    free = capacity(npz_mdp, None, "cvxpy")
    for v in (None, 0.5 * (free.reward + v_star), v_star):
        a, b = capacity(npz_mdp, v, "cvxpy"), capacity(npz_mdp, v, "gradient")
        assert a.capacity_bits == pytest.approx(b.capacity_bits, abs=1e-4)
        # each is below the other's Lemma 2 certificate, up to the interior-point solver's
        # feasibility tolerance (C(V) is steep near V*, so 1e-9 of slack is worth ~1e-6 bits)
        assert a.capacity_bits <= b.upper_bound_bits + 1e-5
        assert b.capacity_bits <= a.upper_bound_bits + 1e-5
        if v is not None:
            assert min(a.reward, b.reward) >= v - 1e-6


def test_capacity_of_a_known_channel():
    """One state, a binary symmetric channel in disguise: C = 1 - h(0.1) bits."""
    eps = 0.1
    T = np.array([[[1 - eps, eps], [eps, 1 - eps]], [[1 - eps, eps], [eps, 1 - eps]]])
    mdp = TabularMDP(T, np.array([[1.0, 0.0], [1.0, 0.0]]))
    h = -(eps * np.log2(eps) + (1 - eps) * np.log2(1 - eps))
    for solver in ("cvxpy", "gradient"):
        assert capacity(mdp, None, solver).capacity_bits == pytest.approx(1 - h, abs=1e-6)
