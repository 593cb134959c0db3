"""The entry points, run as a user runs them: config errors, the capacity study."""

import json

import numpy as np
import pytest
from conftest import run_python

from act2comm.errors import ConfigError
from act2comm.mdp import MDPError
from act2comm.training.run import build, compose_config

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
        (["model.lam=-1"], "model.lam"),
        (["model.gamma=0"], "model.gamma"),
        (["model.sigma_w2=-0.1"], "model.sigma_w2"),
        (["iterations=0"], "iterations"),
        (["code.target=[[0.5,0.5]]"], "shape"),
        (["code.target=[[0.5,0.6],[0.5,0.5],[1,0]]"], "sums to"),
        (["env.name=nope"], "unknown environment"),
        (["env=file", "env.path=/nonexistent.npz"], "no such file"),
        (["data.mode=sometimes"], "data.mode"),
        (["model.state_repr=vector"], "no state vectors"),
    ],
)
def test_config_errors_fail_before_training(overrides, match):
    with pytest.raises((ConfigError, MDPError), match=match):
        build(config(*overrides))


def test_target_policy_file(tmp_path):
    path = tmp_path / "pi_bar.json"
    path.write_text(json.dumps([[0.7, 0.3], [0.3, 0.7], [0.7, 0.3]]))  # the paper's pi_bar
    module, _ = build(config(f"code.target={path}"))
    np.testing.assert_allclose(module.target.numpy(), [[0.7, 0.3], [0.3, 0.7], [0.7, 0.3]])


def test_train_py_reports_config_errors_in_one_line(tmp_path):
    proc = run("train.py", "code.k=13", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "error: code.k = 13 is not a multiple of code.mu = 3"
    ]
    proc = run("train.py", "+experiment=nope", f"hydra.run.dir={tmp_path}")
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
