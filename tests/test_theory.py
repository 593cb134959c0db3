import numpy as np
import pytest

from act2comm.envs import make_env
from act2comm.theory import (
    InfeasibleRewardError,
    capacity,
    capacity_curve,
    mi_gradient,
    mutual_information,
    solve_optimum,
)

PAPER_ENVS = [
    ("lucky_wheel", {}, 2.5, 0.8),
    ("catch_ball", {"p": 0.0}, 5 / 3, 1.2716),
    ("catch_ball", {"p": 0.2}, 1.5329, 0.8128),
    ("erratic_robot", {}, 0.7530, 2.0183),
]
IDS = ["wheel", "ball_p0", "ball_p02", "robot"]


@pytest.mark.parametrize("name, kw, v_star, cap", PAPER_ENVS, ids=IDS)
def test_optimum_matches_spec_and_its_policy_earns_it_from_every_state(name, kw, v_star, cap):
    mdp = make_env(name, **kw)
    opt = solve_optimum(mdp)
    assert opt.value == pytest.approx(v_star, abs=1e-3)
    for start in range(mdp.n_states):  # deterministic and gain-optimal from every start
        from act2comm.mdp import TabularMDP

        m = TabularMDP(mdp.T, mdp.r, initial_state=start)
        assert m.average_reward(opt.policy) == pytest.approx(opt.value, abs=1e-9)


@pytest.mark.parametrize("name, kw, v_star, cap", PAPER_ENVS, ids=IDS)
def test_unconstrained_capacity_matches_spec(name, kw, v_star, cap):
    c = capacity(make_env(name, **kw))
    assert c.capacity_bits == pytest.approx(cap, abs=1e-4)
    assert c.capacity_bits <= c.upper_bound_bits + 1e-7  # Lemma 2 certificate


def test_wheel_capacity_is_the_erasure_channel_value():
    for solver in ("cvxpy", "gradient"):
        assert capacity(make_env("lucky_wheel"), solver=solver).capacity_bits == pytest.approx(
            0.8, abs=1e-6
        )


def test_mutual_information_matches_theorem_1_definition():
    """I(w, T) (Theorem 2) equals I(X; S+|S) computed from p(x, s+, s) = rho pi T (Thm 1)."""
    mdp = make_env("erratic_robot")
    rng = np.random.default_rng(0)
    pi = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    rho = mdp.state_distribution(pi)
    joint = rho[:, None, None] * pi[:, :, None] * mdp.T  # p(s, x, s+)
    p_next_given_s = joint.sum(axis=1) / rho[:, None]  # p(s+|s)
    ratio = np.where(joint > 0, mdp.T / np.where(joint > 0, p_next_given_s[:, None, :], 1), 1)
    direct = float((joint * np.log2(ratio)).sum())
    assert mutual_information(mdp.occupation_measure(pi), mdp.T) == pytest.approx(direct, abs=1e-12)


def test_lemma_2_gradient_is_a_tangent():
    mdp = make_env("catch_ball", p=0.2)
    rng = np.random.default_rng(1)
    w = mdp.occupation_measure(rng.dirichlet(np.ones(3), size=27))
    g = mi_gradient(w, mdp.T)
    # (i) l(w, w) = I(w) (1-homogeneity), (ii) l(u, w) >= I(u), and it is the gradient
    assert (g * w).sum() / np.log(2) == pytest.approx(mutual_information(w, mdp.T), abs=1e-12)
    for _ in range(5):
        u = mdp.occupation_measure(rng.dirichlet(np.ones(3), size=27))
        assert (g * u).sum() / np.log(2) >= mutual_information(u, mdp.T) - 1e-12
    d = rng.normal(size=w.shape) * w
    eps = 1e-6
    fd = (mutual_information(w + eps * d, mdp.T) - mutual_information(w - eps * d, mdp.T)) / 2 / eps
    assert (g * d).sum() / np.log(2) == pytest.approx(fd, rel=1e-5)


@pytest.mark.solver
@pytest.mark.parametrize("name, kw, v_star, cap", PAPER_ENVS, ids=IDS)
def test_two_solvers_agree_and_meet_the_reward(name, kw, v_star, cap):
    mdp = make_env(name, **kw)
    v_star = solve_optimum(mdp).value
    for frac in (0.3, 0.8, 1.0):
        v = frac * v_star
        a, b = capacity(mdp, v, "cvxpy"), capacity(mdp, v, "gradient")
        assert a.capacity_bits == pytest.approx(b.capacity_bits, abs=1e-4), v
        assert a.capacity_bits >= 0 and np.isfinite(a.capacity_bits)
        for p in (a, b):
            assert p.reward >= v - 1e-6
            np.testing.assert_allclose(p.policy.sum(axis=1), 1.0)


def test_capacity_at_the_optimum_boundary():
    # Catch the Ball p = 0: several optimal actions in some states -> C(V*) > 0
    ball = make_env("catch_ball", p=0.0)
    v_star = solve_optimum(ball).value
    for solver in ("cvxpy", "gradient"):
        assert capacity(ball, v_star, solver).capacity_bits > 0.5
    # the wheel has a unique optimal policy: C(V*) = 0, and no -inf or failure
    wheel = make_env("lucky_wheel")
    assert capacity(wheel, 2.5, "gradient").capacity_bits == pytest.approx(0, abs=1e-5)
    with pytest.raises(InfeasibleRewardError, match="infeasible"):
        capacity(wheel, 2.5 + 1e-6)


@pytest.mark.solver
@pytest.mark.parametrize("solver", ["cvxpy", "gradient"])
def test_curve_is_non_increasing_and_concave(solver):
    mdp = make_env("erratic_robot")
    pts = capacity_curve(mdp, 12, solver)
    v = np.array([p.min_reward for p in pts])
    c = np.array([p.capacity_bits for p in pts])
    assert v[-1] == pytest.approx(solve_optimum(mdp).value)
    assert np.all(np.diff(c) <= 1e-6)  # non-increasing
    assert np.all(np.diff(c, 2) <= 1e-5)  # concave (Lemma 1); the grid is uniform
    assert c[0] == pytest.approx(capacity(mdp).capacity_bits, abs=1e-5)


def test_erasure_code_ber_by_hand():
    from act2comm.theory.erasure_codes import best_linear_code, bitwise_map_ber, message_bits

    e = 0.2
    uncoded = message_bits(3)  # each bit sent once: lost (then guessed) with probability e
    assert abs(bitwise_map_ber(uncoded, e) - 0.5 * e) < 1e-12
    repeated = np.repeat(uncoded, 3, axis=1)  # each bit three times: lost if all three are
    assert abs(bitwise_map_ber(repeated, e) - 0.5 * e**3) < 1e-12
    codebook, ber = best_linear_code(3, 1, e)  # the only (3, 1) code that uses every position
    np.testing.assert_array_equal(codebook, [[0, 0, 0], [1, 1, 1]])
    assert abs(ber - 0.5 * e**3) < 1e-12


def test_the_simplex_generator_is_the_best_linear_code_at_mu_3():
    from act2comm.theory.erasure_codes import (
        best_linear_code,
        bitwise_map_ber,
        message_bits,
        simplex_generator,
    )

    for k, n in ((3, 3), (3, 6), (3, 10), (4, 5), (2, 7)):
        G = simplex_generator(k, n)
        assert G.shape == (k, n) and np.linalg.matrix_rank(G) == k
        assert {tuple(c) for c in G.T} <= {tuple(c) for c in message_bits(k)[1:]}
    np.testing.assert_array_equal(simplex_generator(3, 3), np.eye(3))  # systematic first
    ber = bitwise_map_ber(message_bits(3) @ simplex_generator(3, 6) % 2, 0.2)
    assert ber == pytest.approx(best_linear_code(6, 3, 0.2)[1], abs=1e-12)  # exhaustive
    with pytest.raises(ValueError):
        simplex_generator(3, 2)
