"""The entry points, run as a user runs them: config errors, the capacity study."""

import json

import numpy as np
import pytest
import torch

from act2comm.errors import ConfigError
from act2comm.mdp import MDPError
from act2comm.training.run import build, compose_config
from tests.helpers.runs import run_apps, run_python

run = run_python


config = compose_config


def test_study_writes_every_environment(tmp_path):
    proc = run("-m", "act2comm.cli", "study", "--out", str(tmp_path), "--points", "3")
    assert proc.returncode == 0, proc.stderr
    for stem in ("lucky_wheel_p0.2", "catch_ball_p0", "catch_ball_p0.2", "erratic_robot_p0.2"):
        doc = json.loads((tmp_path / f"{stem}.json").read_text())
        assert len(doc["points"]) == 3
        assert (tmp_path / f"{stem}.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["code.k=13"], "multiple of code.mu"),
        (["code.rate=0.3333"], "not an integer"),
        (["model.control.lam=-1"], "model.control.lam"),
        (["model.loss.gamma=0"], "model.loss.gamma"),
        (["model.loss.sigma_w2=-0.1"], "model.loss.sigma_w2"),
        (["model.control.of=path"], "model.control.of"),
        (["model.control.update=sometimes"], "model.control.update"),
        (["model.control.update=dual", "model.control.lam=0"], "needs model.control.lam > 0"),
        (["iterations=0"], "iterations"),
        (["code.target=[[0.5,0.5]]"], "shape"),
        (["code.target=[[0.5,0.6],[0.5,0.5],[1,0]]"], "sums to"),
        (["env.name=nope"], "unknown environment"),
        (["env=file", "env.path=/nonexistent.npz"], "no such file"),
        (["data.mode=sometimes"], "data.mode"),
        (["model.net.state_repr=vector"], "no state vectors"),
    ],
)
def test_config_errors_fail_before_training(overrides, match):
    with pytest.raises((ConfigError, MDPError), match=match):
        build(config(*overrides))


def test_the_played_control_loss_sees_what_the_codeword_frequencies_miss():
    """Rows that play each action half the time (f_U = pi) on a path that meets only their
    1-entries: the paper's L_cont is ~0, the played one is (1 - 1/2)^2 = 0.25."""
    half = "[[0.5,0.5],[0.5,0.5],[0.5,0.5]]"
    n = 36
    sign = torch.tensor([1.0, -1.0]).repeat(n // 2)  # +, -, +, - ...
    Z = 10 * torch.stack([sign, -sign, -sign])[None]  # (1, S = 3, n): row 1 is 1 at odd t
    states = torch.tensor([0, 1] * (n // 2) + [0])[None]  # s_t = 0 at even t, 1 at odd t
    losses = {}
    for on in ("codeword", "played"):
        module, _ = build(config(f"code.target={half}", f"model.control.of={on}"))
        losses[on] = module.control(Z, states, module.target).item()
    assert losses["codeword"] < 1e-6
    assert abs(losses["played"] - 0.25) < 1e-6


def test_dual_lambda_follows_the_reward_and_survives_a_checkpoint():
    target = "code.target=capacity code.min_reward=1.5".split()
    module, _ = build(
        config(
            *target, "model.control.lam=10", "model.control.update=dual", "model.control.warmup=5"
        )
    )
    lam = module.lam  # the LambdaSchedule strategy (training/strategies.py)
    assert abs(lam.reward_goal - 1.5) < 1e-3  # V(pi*_V) = V on the binding constraint
    lam.step(3, 0.5)  # in the warm-up: lambda stays
    assert lam.value == 10 and abs(lam(3) - 6) < 1e-12  # ramped: 3 of 5 warm-up iterations
    lam.step(6, lam.reward_goal - 1.0)  # one unit short: lambda * e^(dual_lr)
    assert abs(lam.value - 10 * np.exp(0.5)) < 1e-9 and lam(6) == lam.value
    lam.step(6, lam.reward_goal + 2.0)  # two units above: lambda * e^(-1)
    assert abs(lam.value - 10 * np.exp(-0.5)) < 1e-9
    saved = {}
    module.on_save_checkpoint(saved)
    fresh, _ = build(config(*target, "model.control.lam=10", "model.control.update=dual"))
    fresh.on_load_checkpoint(saved)
    assert fresh.lam.value == lam.value
    fixed, _ = build(config(*target, "model.control.lam=10"))  # the paper's fixed lambda
    fixed.lam.step(6, 0.0)
    assert fixed.lam.value == 10


def test_target_policy_file(tmp_path):
    path = tmp_path / "pi_bar.json"
    path.write_text(json.dumps([[0.7, 0.3], [0.3, 0.7], [0.7, 0.3]]))  # the paper's pi_bar
    module, _ = build(config(f"code.target={path}"))
    np.testing.assert_allclose(module.target.numpy(), [[0.7, 0.3], [0.3, 0.7], [0.7, 0.3]])


def test_train_py_reports_config_errors_in_one_line(tmp_path):
    proc, nope = run_apps(
        ["train.py", "code.k=13", f"hydra.run.dir={tmp_path}"],
        ["train.py", "+experiment=nope", f"hydra.run.dir={tmp_path}"],
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "error: code.k = 13 is not a multiple of code.mu = 3"
    ]
    assert nope.returncode != 0 and "Traceback" not in nope.stderr
