import numpy as np
import pytest

from act2comm.envs import env_from_config, make_env
from act2comm.mdp import MDPError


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
