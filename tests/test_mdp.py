import json
import warnings

import numpy as np
import pytest

from act2comm.envs import make_env
from act2comm.mdp import (
    MDPError,
    NonCommunicatingWarning,
    TabularMDP,
    cesaro_limit,
    load_mdp,
    save_mdp,
)


def test_cesaro_limit_matches_averaged_powers_on_a_periodic_multiclass_chain():
    # 0 -> {1, 2}; {1,2} a period-2 class; 3 absorbing; 4 transient into both classes
    P = np.zeros((5, 5))
    P[0, 1], P[0, 3] = 0.3, 0.7
    P[1, 2] = P[2, 1] = 1.0
    P[3, 3] = 1.0
    P[4, 0], P[4, 4], P[4, 2] = 0.5, 0.25, 0.25
    for start in range(5):
        avg, Pt = np.zeros(5), np.eye(5)[start]
        N = 20000
        for _ in range(N):
            avg += Pt
            Pt = Pt @ P
        np.testing.assert_allclose(cesaro_limit(P, start), avg / N, atol=2e-4)


def test_stay_policy_of_catch_ball_has_several_closed_classes():
    mdp = make_env("catch_ball", p=0.0)
    stay = np.full(mdp.n_states, 1)
    rho = mdp.state_distribution(stay)
    # board stays at column 1 forever: only states with b = 1 are visited
    b = np.arange(27) // 9
    assert rho[b != 1].sum() == 0 and rho.sum() == pytest.approx(1)
    # catches only when the new ball lands in column 1: (5 - 5 - 5)/9 per step
    assert mdp.average_reward(stay) == pytest.approx((5 - 10) / 9)
    other = TabularMDP(mdp.T, mdp.r, initial_state=0)  # board starts at column 0
    assert other.state_distribution(stay)[b != 0].sum() == 0


def test_policy_validation_names_the_row():
    mdp = make_env("lucky_wheel")
    with pytest.raises(MDPError, match="row 1"):
        mdp.policy_matrix(np.array([[1.0, 0.0], [0.6, 0.6], [0.5, 0.5]]))
    with pytest.raises(MDPError, match="shape"):
        mdp.policy_matrix(np.ones((2, 2)) / 2)
    with pytest.raises(MDPError, match="negative"):
        mdp.policy_matrix(np.array([[1.5, -0.5], [0.5, 0.5], [0.5, 0.5]]))
    np.testing.assert_array_equal(mdp.policy_matrix(np.array([1, 0, 1])), [[0, 1], [1, 0], [0, 1]])
    with pytest.raises(MDPError, match="row 2 has a negative"):  # the first negative's row
        mdp.policy_matrix(np.array([[1.0, 0.0], [0.0, 1.0], [1.5, -0.5]]))
    with pytest.raises(MDPError, match=r"outside \[0, 2\)"):  # deterministic: 0 .. X - 1
        mdp.policy_matrix(np.array([0, 2, 1]))
    with pytest.raises(MDPError, match=r"outside \[0, 2\)"):
        mdp.policy_matrix(np.array([0, -1, 1]))
    mdp.policy_matrix(np.array([0, 1, 1]))  # X - 1 is an action
    one_hot = np.array([[1, 0], [0, 1], [1, 0]])  # an integer matrix is a stochastic policy
    np.testing.assert_array_equal(mdp.policy_matrix(one_hot), one_hot)
    with pytest.raises(MDPError, match=r"policy must have shape \(S, X\)"):
        mdp.policy_matrix(np.array([0.0, 1.0, 1.0]))  # a float vector is not a choice of actions
    with pytest.raises(MDPError, match="policy.* not finite"):
        mdp.policy_matrix(np.array([[np.nan, 1.0], [0.5, 0.5], [0.5, 0.5]]))
    with pytest.raises(MDPError, match="policy.* not a numeric array"):
        mdp.policy_matrix([[1.0], [0.5, 0.5], [0.5, 0.5]])


def _valid():
    T = np.zeros((2, 2, 2))
    T[:, 0, 0] = 1.0
    T[:, 1, 1] = 1.0
    return T, np.zeros((2, 2))


def _nan_in_T():
    T, r = _valid()
    T[0, 1, 0] = np.nan
    return T, r


@pytest.mark.parametrize(
    "case, match",
    [
        (lambda: (_valid()[0][:, :, 0], _valid()[1]), "shape"),
        (lambda: (_valid()[0], _valid()[1][:1]), "r must have shape"),
        (_nan_in_T, r"T\[0, 1, 0\] is not finite at \(s, x\) = \(0, 1\)"),
        (lambda: (_valid()[0], np.full((2, 2), np.inf)), "r\\[0, 0\\] is not finite"),
        (lambda: ([[[1.0], [1.0, 0.0]]], [[0.0]]), "not a numeric array"),
    ],
)
def test_construction_rejects_bad_shapes_and_values(case, match):
    T, r = case()
    with pytest.raises(MDPError, match=match):
        TabularMDP(T, r)


def test_construction_names_the_offending_state_action():
    T, r = _valid()
    T[1, 0] = [1.2, -0.2]
    with pytest.raises(MDPError, match=r"negative, at \(s, x\) = \(1, 0\)"):
        TabularMDP(T, r)
    T, r = _valid()
    T[1, 1] = [0.5, 0.5 + 2e-9]
    with pytest.raises(MDPError, match=r"row T\[1, 1, :\] sums to"):
        TabularMDP(T, r)
    T[1, 1] = [0.5, 0.5 + 5e-10]  # within 1e-9
    TabularMDP(T, r)
    with pytest.raises(MDPError, match="initial_state"):
        TabularMDP(*_valid(), initial_state=2)


def test_communicating_check_warns():
    T, r = _valid()  # two absorbing choices: 0 and 1 reachable from each other -> communicating
    assert TabularMDP(T, r).is_communicating()
    T = np.zeros((2, 1, 2))
    T[:, 0] = np.eye(2)  # two absorbing states, no way between them
    mdp = TabularMDP(T, np.zeros((2, 1)))
    with pytest.warns(NonCommunicatingWarning, match=r"C\(V\) are computed over the occupation"):
        assert not mdp.check_communicating()
    T = np.zeros((2, 1, 2))
    T[0, 0] = [0.5, 0.5]  # 1 is reached from 0 but never left: connected, not communicating
    T[1, 0] = [0.0, 1.0]
    with pytest.warns(NonCommunicatingWarning) as caught:
        assert not TabularMDP(T, np.zeros((2, 1))).check_communicating()
    assert caught[0].filename == __file__  # attributed to the caller
    for name, kw in [("lucky_wheel", {}), ("catch_ball", {"p": 0.2}), ("erratic_robot", {})]:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert make_env(name, **kw).check_communicating()


def test_files_round_trip(tmp_path):
    mdp = make_env("erratic_robot")
    save_mdp(mdp, tmp_path / "robot.npz")
    back = load_mdp(tmp_path / "robot.npz")
    np.testing.assert_array_equal(back.T, mdp.T)
    assert back.state_names == mdp.state_names and back.initial_state == 0
    doc = {"T": mdp.T.tolist(), "r": mdp.r.tolist(), "initial_state": 3}
    (tmp_path / "robot.json").write_text(json.dumps(doc))
    assert load_mdp(tmp_path / "robot.json").initial_state == 3
    import yaml

    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(doc))
    np.testing.assert_array_equal(load_mdp(tmp_path / "robot.yaml").r, mdp.r)
