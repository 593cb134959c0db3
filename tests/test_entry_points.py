"""The entry points, run as a user runs them: config errors, the capacity study."""

import json

import numpy as np
import pytest
import torch
import yaml

from act2comm.errors import ConfigError
from act2comm.mdp import MDPError
from act2comm.training.run import build, compose_config
from tests.helpers.runs import ROOT, run_apps, run_python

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
        "error: code.k = 13 is not a multiple of code.mu = 3 (code.mu can be 1, 13)"
    ]
    assert nope.returncode != 0 and "Traceback" not in nope.stderr


def _folders(root):
    return {p for p in root.rglob("*") if p.is_dir()} if root.exists() else set()


def test_a_refused_run_leaves_no_folder_and_a_named_one_stays(tmp_path):
    """A run refused before it began removes the run folder Hydra made for it (and its
    empty date folder); a folder named on the command line that existed is left alone."""
    outputs = ROOT / "outputs"
    before = _folders(outputs)
    kept = tmp_path / "mine"
    kept.mkdir()
    default, named, evaluation = run_apps(
        ["train.py", "code.rate=4/5"],
        ["train.py", "code.rate=4/5", f"hydra.run.dir={kept}"],
        ["evaluate.py", "ckpt_path=/no/such.ckpt"],
    )
    assert [r.returncode for r in (default, named, evaluation)] == [2, 2, 2]
    assert "the nearest rates with whole rounds at code.mu = 3 are 1 (3 steps) or 3/4" in (
        default.stderr
    )
    assert _folders(outputs) <= before
    assert kept.is_dir()


def test_the_run_folder_keeps_the_console_and_a_visible_config(tmp_path):
    """train.log holds what the console showed (the rate against C(V), the expected time,
    the summary with its thread count); config.yaml is the resolved config."""
    (run,) = run_apps(
        [
            "train.py",
            "iterations=8",
            "val_every=8",
            "trainer.threads=1",
            f"hydra.run.dir={tmp_path / 'run'}",
        ]
    )
    assert run.returncode == 0, run.stderr[-2000:]
    log = (tmp_path / "run" / "train.log").read_text()
    for line in ("rate: R = 1/3 against C(V)", "expected wall time:", "done: iterations = 8"):
        assert line in log
    assert "on 1 thread;" in log and "\r" not in log and "\x1b[" not in log
    config = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert config["iterations"] == 8 and config["env"]["name"] == "lucky_wheel"


def test_a_rate_above_capacity_warns_with_the_ratio(tmp_path):
    (run,) = run_apps(
        [
            "train.py",
            "env=catch_ball",
            "env.p=0.2",
            "code.rate=3/4",
            "code.min_reward=0.8",
            "code.target=capacity",
            "iterations=1",
            "val_every=1",
            "trainer.threads=1",
            f"hydra.run.dir={tmp_path}/r",
        ]
    )
    assert run.returncode == 0, run.stderr[-2000:]
    warned = [line for line in run.stderr.splitlines() if line.startswith("warning: R = 3/4")]
    assert len(warned) == 1 and "C(V) = 0.6226" in warned[0] and "1.205" in warned[0]


def test_unknown_choices_name_the_valid_ones():
    env, experiment, trainer = run_apps(
        ["train.py", "env=lucky_weel"],
        ["train.py", "+experiment=tradeof"],
        ["evaluate.py", "env=catchball"],
    )
    assert env.stderr.strip().splitlines() == [
        "error: env=lucky_weel is not a choice (did you mean env=lucky_wheel?); the choices of "
        "env: catch_ball, erratic_robot, file, gym, lucky_wheel, random"
    ]
    assert "did you mean experiment=tradeoff?" in experiment.stderr
    assert "the choices of experiment: ball_p0, ball_p02" in experiment.stderr
    assert "did you mean env=catch_ball?" in trainer.stderr
    assert all(r.returncode == 2 for r in (env, experiment, trainer))


def test_help_lists_only_the_groups_the_app_uses():
    train, evaluate = run_python("train.py", "--help"), run_python("evaluate.py", "--help")

    def groups(text):
        listed = text.split("== Config ==")[0].splitlines()
        return {line.split(":")[0] for line in listed if ": " in line}

    assert groups(train.stdout) == {"env", "experiment", "experiment/paper", "trainer"}
    assert groups(evaluate.stdout) == {"env", "baselines"}
    assert "trainer: cpu, ddp, gpu" in train.stdout


def test_a_closed_pipe_ends_quietly():
    import subprocess
    import sys

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "act2comm.cli",
            "capacity",
            "--env",
            "lucky_wheel",
            "--curve",
            "400",
            "--json",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.read(1)
    proc.stdout.close()  # as `| head -c 1` does
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and "Traceback" not in err and "BrokenPipe" not in err
