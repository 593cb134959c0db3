"""The thin entry points, run as a user runs them."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, check=False
    )


def test_train_runs_the_capacity_study(tmp_path):
    proc = run(
        "train.py",
        "env=catch_ball",
        "env.p=0",
        "study.curve_points=4",
        f"study.output_dir={tmp_path}",
        f"hydra.run.dir={tmp_path / 'run'}",
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "catch_ball_p0.json").read_text())
    assert abs(doc["max_reward"] - 5 / 3) < 1e-6 and len(doc["points"]) == 4
    assert (tmp_path / "catch_ball_p0.png").stat().st_size > 10_000


def test_train_config_errors_are_one_line(tmp_path):
    proc = run("train.py", "env=lucky_wheel", "env.p=2", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: p must be a probability in [0, 1], got 2.0"]
    proc = run(
        "train.py", "env=file", f"env.path={tmp_path / 'none.npz'}", f"hydra.run.dir={tmp_path}"
    )
    assert (
        proc.returncode == 2 and proc.stderr.startswith("error: ") and "no such file" in proc.stderr
    )


def test_evaluate_refuses_until_it_is_built():
    proc = run("evaluate.py")
    assert proc.returncode == 2 and proc.stderr.startswith("error: ")
