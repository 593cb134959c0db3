"""One zoo row end to end at a tiny size: train, evaluate three ways, regenerate the table."""

import json

import torch
import yaml

from act2comm.cli import main
from act2comm.config import validate
from act2comm.zoo.reproduce import evaluations, load_rows, random_code_args
from tests.helpers.runs import TINY_TRAINING

TINY = [*TINY_TRAINING, "code.k=6"]


def test_a_row_is_trained_evaluated_and_tabulated(tmp_path):
    rows = tmp_path / "rows.yaml"
    doc = {
        "defaults": {"messages": 300, "map": True, "map_messages": 30, "random_code_messages": 300},
        "rows": {"tiny": {"what": "a tiny wheel", "train": TINY, "budget": [], "paper": 1.06e-3}},
    }
    rows.write_text(yaml.safe_dump(doc))
    zoo = tmp_path / "zoo"
    args = ["tiny", "--rows", str(rows), "--zoo", str(zoo), "--runs", str(tmp_path / "runs")]
    assert main(["reproduce", *args]) == 0
    folder = zoo / "tiny"
    train = json.loads((folder / "train.json").read_text())
    assert train["iterations"] == 2 and train["command"].startswith("python train.py env=")
    assert [p["iteration"] for p in train["learning_curve"]] == [2]
    ml = json.loads((folder / "evaluation_ml.json").read_text())
    assert set(ml["decoders"]) == {"ml", "neural", "ml_bitwise"} and ml["n_messages"] == 30
    random = json.loads((folder / "random_code.json").read_text())
    assert random["scheme"] == "random_code" and random["k"] == 6 and random["rate"] == 1 / 3
    out = tmp_path / "results"
    assert main(["results", "--zoo", str(zoo), "--out", str(out), "--rows", str(rows)]) == 0
    text = (out / "README.md").read_text()
    assert "| tiny | 0 | 0.00106 |" in text
    neural = json.loads((folder / "evaluation.json").read_text())
    assert sorted(p.name for p in folder.glob("*.ckpt")) == ["best.ckpt"]  # no last.ckpt
    slim = torch.load(folder / "best.ckpt", weights_only=True)
    full = torch.load(tmp_path / "runs" / "tiny" / "checkpoints" / "best.ckpt", weights_only=True)
    assert "optimizer_states" not in slim and "optimizer_states" in full
    assert all(torch.equal(slim["state_dict"][k], v) for k, v in full["state_dict"].items())
    assert slim["validation"] == full["validation"] and slim["callbacks"] == full["callbacks"]
    assert neural["checkpoint"]["path"] == str(folder / "best.ckpt")
    assert neural["checkpoint"]["chosen_by"].startswith("best.ckpt: the lowest validation BER")
    (entry,) = json.loads((out / "zoo.json").read_text())
    assert entry["name"] == "tiny" and entry["kind"] == "paper_critic"
    assert entry["env"] == "lucky_wheel" and entry["p"] == 0.2 and entry["min_reward"] is None
    assert entry["checkpoint"].endswith("tiny/best.ckpt") and entry["encoder_init"] is None
    assert entry["ber"] == neural["ber"] and entry["n_messages"] == 300
    assert entry["iterations"] == 2 and entry["wall_minutes"] >= 0
    assert (out / "figures" / "lucky_wheel_p0.2_k6_tradeoff.png").exists()  # a figure per k
    assert [p.name for p in (out / "figures").glob("learning_curves*.png")] == [
        "learning_curves_lucky_wheel_p0.2_k6_r0.333.png"
    ]


def test_random_code_runs_at_the_rows_reward_level():
    config = {
        "env": {"name": "catch_ball", "p": 0.0, "reward": 5.0},
        "code": {"k": 12, "mu": 3, "rate": "1/5", "target": "capacity", "min_reward": 1.5},
    }
    args = random_code_args(validate(config), 1000)
    assert "code.min_reward=1.5" in args and "env.p=0.0" in args and "n_messages=1000" in args
    config["code"]["target"] = "optimal"  # lambda = 0 rows: the unconstrained capacity policy
    assert "code.min_reward=null" in random_code_args(validate(config), 1000)


def test_long_messages_are_evaluated_by_the_beam_and_without_the_random_code(tmp_path):
    row = load_rows()["wheel_r12_search"]
    config = {"env": {"name": "lucky_wheel"}, "code": {"k": 16, "mu": 4}}
    short = evaluations(row, validate(config), tmp_path / "best.ckpt")
    assert set(short) == {"evaluation.json", "evaluation_ml.json", "random_code.json"}
    assert "decoder=ml" in short["evaluation_ml.json"]
    config["code"]["k"] = 20  # one past the exact decoders' limit
    long = evaluations(row, validate(config), tmp_path / "best.ckpt")
    assert set(long) == {"evaluation.json", "evaluation_ml.json"}
    assert "decoder=beam" in long["evaluation_ml.json"]
    assert f"n_messages={row['map_messages']}" in long["evaluation_ml.json"]


def test_an_unknown_row_is_refused(capsys):
    import pytest

    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "nope"])
    assert exit_.value.code == 2 and "no row 'nope'" in capsys.readouterr().err


def test_the_table_says_whether_a_reward_level_was_met():
    from act2comm.zoo.results import _target

    assert _target({"min_reward": None, "reward": 0.1}) == "—"
    assert _target({"min_reward": 1.5, "reward": 1.485}) == "1.5, met"  # within 0.02
    assert _target({"min_reward": 1.5, "reward": 1.6}) == "1.5, met"  # above is fine
    assert _target({"min_reward": 0.45, "reward": 0.369}) == "0.45, short by 0.08"


def test_the_seed_spread_counts_the_seeds_at_or_below_the_paper():
    from act2comm.zoo.results import spread

    def seed(ber, hi):
        return {"row": "r", "spec": {"paper": 1e-3}, "neural": {"ber": ber, "ber_ci95": [0, hi]}}

    text = spread([seed(8e-4, 9e-4), seed(1.5e-3, 2e-3), seed(9e-4, 1e-3)])
    assert "| r | 3 | 0.001 | 0.0008 | 0.00107 | 0.0015 | 2 of 3 |" in text
    assert spread([seed(8e-4, 9e-4)]) == ""  # one seed: no spread


def test_a_resumed_run_s_learning_curve_does_not_count_the_pause(tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    from act2comm.zoo.reproduce import learning_curve

    for version, (steps, t0) in enumerate((([50, 100, 150], 0.0), ([150, 200, 250], 5000.0))):
        writer = SummaryWriter(str(tmp_path / f"version_{version}"))
        for j, step in enumerate(steps):
            writer.add_scalar("val/ber", 1.0 / step, step, walltime=t0 + 10.0 * j)
        writer.close()
    curve = learning_curve(tmp_path)
    assert [p["iteration"] for p in curve] == [50, 100, 150, 200, 250]
    assert [p["wall_s"] for p in curve] == [0.0, 10.0, 30.0, 40.0, 50.0]


def test_the_table_says_which_checkpoints_the_zoo_keeps(tmp_path):
    from act2comm.zoo.results import zoo_checkpoint

    for name in ("kept", "old", "kept_s1"):
        (tmp_path / name).mkdir()
    (tmp_path / "kept" / "best.ckpt").write_bytes(b"")

    def entry(folder, spec):
        return {"folder": tmp_path / folder, "spec": spec}

    assert zoo_checkpoint(entry("kept", {})) == "`best.ckpt`"
    assert zoo_checkpoint(entry("old", {"superseded_by": "new"})) == "— (superseded by new)"
    assert zoo_checkpoint(entry("kept_s1", {})) == "— (seed 0 kept)"


def test_every_superseded_row_names_a_row_at_its_point():
    """conf/rows.yaml: superseded_by names a row that exists and is not superseded itself;
    the committed zoo keeps no checkpoint of a superseded row."""
    from act2comm.zoo.reproduce import ROOT, load_rows, row_dir_name

    rows = load_rows()
    zoo = ROOT / "checkpoints"
    for name, row in rows.items():
        newer = row.get("superseded_by")
        if newer:
            assert newer in rows and not rows[newer].get("superseded_by"), name
            assert not list((zoo / row_dir_name(name, 0)).glob("*.ckpt")), name
