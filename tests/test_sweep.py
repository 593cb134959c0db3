"""A 2x2 Hydra sweep with the joblib launcher, collected into trade-off figures."""

import json

from act2comm.cli import main
from tests.helpers.runs import TINY_TRAINING, run_python


def test_a_joblib_sweep_goes_to_its_tradeoff_figure(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    proc = run_python(
        "train.py",
        "-m",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        *TINY_TRAINING,
        "model.control.lam=0,2",
        "code.rate=1/2,1/3",
        f"hydra.sweep.dir={sweep}",
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    copies = tmp_path / "copies"
    argv = [str(sweep), "--n-messages", "200", "--batch-size", "200", "--copy-to", str(copies)]
    assert main(["sweep", *argv]) == 0
    reports = [json.loads((sweep / str(n) / "evaluation.json").read_text()) for n in range(4)]
    assert [json.loads((copies / f"{n}.json").read_text()) for n in range(4)] == reports
    points = {(r["lam"], r["rate"]) for r in reports}
    assert points == {(0.0, 0.5), (0.0, 1 / 3), (2.0, 0.5), (2.0, 1 / 3)}
    assert {r["checkpoint"]["chosen_by"].split(":")[0] for r in reports} == {"best.ckpt"}
    assert {r["seed"] for r in reports} == {0} and {r["config"]["seed"] for r in reports} == {0}
    assert (sweep / "lucky_wheel_p0.2_tradeoff.png").stat().st_size > 20_000
    assert "model.control.lam=2 code.rate=1/3" in capsys.readouterr().out
