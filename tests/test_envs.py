import numpy as np
import pytest

from act2comm.envs import env_from_config, make_env
from act2comm.mdp import MDPError
from act2comm.theory import solve_optimum


def test_lucky_wheel_dynamics():
    m = make_env("lucky_wheel", p=0.2)
    assert m.T[0, 0, 1] == pytest.approx(0.8) and m.T[0, 0, 0] == pytest.approx(0.2)
    assert m.T[0, 1, 2] == pytest.approx(0.8)  # anti-clockwise from 0 is region 2
    np.testing.assert_array_equal(m.r[:, 0], [5, -5, 0])
    np.testing.assert_array_equal(m.r[:, 0], m.r[:, 1])


def test_catch_ball_dynamics():
    m = make_env("catch_ball", p=0.2)
    s = 9 * 1 + 3 * 0 + 1
    assert m.initial_state == s
    # right from b=1, ball (0, 1) falls to (1, 1): board 2 w.p. 0.8, stays w.p. 0.2
    assert m.T[s, 2, 9 * 2 + 3 * 1 + 1] == pytest.approx(0.8)
    assert m.T[s, 2, 9 * 1 + 3 * 1 + 1] == pytest.approx(0.2)
    # left from b=0 always fails; from y=2 a new ball appears uniformly at y=0
    s = 9 * 0 + 3 * 2 + 0
    assert m.r[s, 0] == 5 and m.r[9 * 1 + 3 * 2 + 0, 0] == -5
    np.testing.assert_allclose(m.T[s, 0, [0, 1, 2]], [1 / 3] * 3)


def test_erratic_robot_dynamics():
    m = make_env("erratic_robot", p=0.2)
    # right from (0,0): (0,1) w.p. 0.8, (0,2) w.p. 0.2
    assert m.T[0, 1, 1] == pytest.approx(0.8) and m.T[0, 1, 2] == pytest.approx(0.2)
    # right from (0,2): the overshoot is stopped by the border -> (0,3) w.p. 1
    assert m.T[2, 1, 3] == pytest.approx(1.0)
    # left from (0,0) stays; goods (3,3) restarts at (0,0) whatever the action
    assert m.T[0, 0, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(m.T[15, :, 0], 1.0)
    assert m.r[15, 0] == 5 and {m.r[s, 0] for s in (5, 7, 11, 12)} == {-2}


def test_registry_and_config(tmp_path):
    assert make_env("catch_ball", p=0).name == "catch_ball(p=0)"
    with pytest.raises(MDPError, match="unknown environment"):
        make_env("nope")
    with pytest.raises(MDPError, match="bad parameters"):
        make_env("lucky_wheel", q=1)
    with pytest.raises(MDPError, match="probability"):
        make_env("erratic_robot", p=1.5)
    assert env_from_config({"name": "lucky_wheel", "p": 0.1}).T[0, 0, 0] == pytest.approx(0.1)


def test_gymnasium_frozen_lake_becomes_a_never_ending_mdp():
    """FrozenLake 4x4 slippery, checked by hand: a move goes the intended way or to either
    side with 1/3 each; holes (5, 7, 11, 12) and the goal (15) restart at the start, state 0;
    the reward 1 is earned on the step into the goal."""
    mdp = make_env("gym:FrozenLake-v1", is_slippery=True)
    assert (mdp.n_states, mdp.n_actions, mdp.initial_state) == (16, 4, 0)
    left, down, right, up = range(4)
    assert mdp.T[0, left] == pytest.approx(np.eye(16)[0] * 2 / 3 + np.eye(16)[4] / 3)
    assert mdp.T[14, right] == pytest.approx((np.eye(16)[15] + np.eye(16)[10] + np.eye(16)[14]) / 3)
    assert mdp.r[14, right] == pytest.approx(1 / 3) and mdp.r[14, left] == 0.0
    for terminal in (5, 7, 11, 12, 15):
        assert np.array_equal(mdp.T[terminal], np.tile(np.eye(16)[0], (4, 1)))
        assert not mdp.r[terminal].any()
    # without slip the best cycle is 6 moves to the goal and one restart step: V* = 1/7
    assert solve_optimum(make_env("gym:FrozenLake-v1", is_slippery=False)).value == pytest.approx(
        1 / 7
    )


def test_gym_environments_need_a_tabular_model():
    with pytest.raises(MDPError, match="cannot make 'Nope-v0'"):
        make_env("gym:Nope-v0")
    with pytest.raises(MDPError, match="no tabular model"):
        make_env("gym:CartPole-v1")
    assert (
        env_from_config(
            {"name": "gym", "id": "FrozenLake-v1", "kwargs": {"map_name": "8x8"}}
        ).n_states
        == 64
    )
