import json
import re
import subprocess
import sys

import numpy as np
import pytest

from act2comm.cli import COMMANDS, HYDRA_APPS, main
from act2comm.envs import make_env
from act2comm.mdp import save_mdp


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_robot_curve_json(capsys):
    code, out, err = run(capsys, "capacity", "--env", "erratic_robot", "--curve", "20", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["max_reward"] == pytest.approx(0.753, abs=1e-3)
    assert doc["capacity_bits"] == pytest.approx(2.0183, abs=1e-4)
    c = np.array([p["capacity_bits"] for p in doc["points"]])
    v = np.array([p["min_reward"] for p in doc["points"]])
    assert len(c) == 20 and v[-1] == pytest.approx(doc["max_reward"])
    assert np.all(np.diff(c) <= 1e-6) and np.all(np.diff(c, 2) <= 1e-5)
    assert set(doc["points"][0]) >= {"min_reward", "capacity_bits", "reward", "policy"}


def test_min_reward_and_plot(capsys, tmp_path):
    png = tmp_path / "c.png"
    code, out, _ = run(
        capsys,
        "capacity",
        "--env",
        "catch_ball",
        "--p",
        "0",
        "--min-reward",
        "1.5",
        "--min-reward",
        "1.6",
        "--solver",
        "gradient",
        "--plot",
        str(png),
    )
    assert code == 0 and "1.500000" in out and png.stat().st_size > 10_000
    code, out, _ = run(capsys, "capacity", "--env", "lucky_wheel", "--json")
    assert json.loads(out)["points"] == []


def test_options_reach_the_environment(capsys):
    code, out, _ = run(
        capsys, "capacity", "--env", "gym:FrozenLake-v1", "--option", "map_name=8x8", "--json"
    )
    assert code == 0 and json.loads(out)["n_states"] == 64
    code, out, _ = run(capsys, "capacity", "--env", "random", "--option", "n_states=7", "--json")
    assert code == 0 and json.loads(out)["n_states"] == 7


def test_user_mdp_file(capsys, tmp_path):
    save_mdp(make_env("lucky_wheel"), tmp_path / "w.npz")
    code, out, _ = run(capsys, "capacity", "--mdp", str(tmp_path / "w.npz"), "--json")
    assert code == 0 and json.loads(out)["capacity_bits"] == pytest.approx(0.8, abs=1e-5)


def _bad_files(tmp):
    T = make_env("lucky_wheel").T
    r = make_env("lucky_wheel").r
    files = {}

    def js(name, doc):
        (tmp / name).write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
        files[name] = tmp / name

    def npz(name, **arrays):
        np.savez(tmp / name, **arrays)
        files[name] = tmp / name

    files["missing.npz"] = tmp / "missing.npz"
    files["a_directory.json"] = tmp / "dir.json"
    (tmp / "dir.json").mkdir()
    (tmp / "garbage.npz").write_bytes(b"not a zip file")
    files["garbage.npz"] = tmp / "garbage.npz"
    js("syntax.json", "{not json")
    (tmp / "syntax.yaml").write_text("T: [1, 2\nr: :")
    files["syntax.yaml"] = tmp / "syntax.yaml"
    js("list.json", [1, 2, 3])
    js("no_r.json", {"T": T.tolist()})
    js("extra.json", {"T": T.tolist(), "r": r.tolist(), "gamma": 0.9})
    js("ragged.json", {"T": [[[1.0]], [[0.5, 0.5]]], "r": [[0], [0]]})
    js("strings.json", {"T": [[["a"]]], "r": [[0]]})
    npz("two_d.npz", T=T[:, 0], r=r)
    npz("not_square.npz", T=T[:, :, :2] / T[:, :, :2].sum(-1, keepdims=True), r=r)
    npz("r_shape.npz", T=T, r=r[:, :1])
    npz("nan.npz", T=np.where(T > 0.5, np.nan, T), r=r)
    npz("inf_r.npz", T=T, r=np.full_like(r, np.inf))
    neg = T.copy()
    neg[1, 0] = [1.5, -0.5, 0.0]
    npz("negative.npz", T=neg, r=r)
    npz("not_stochastic.npz", T=T * 0.99, r=r)
    npz("initial_out_of_range.npz", T=T, r=r, initial_state=7)
    npz("initial_not_integer.npz", T=T, r=r, initial_state=0.5)
    (tmp / "mdp.csv").write_text("1,2")
    files["mdp.csv"] = tmp / "mdp.csv"
    return files


def test_malformed_files_are_refused(capsys, tmp_path):
    files = _bad_files(tmp_path)
    assert len(files) >= 20
    for name, path in files.items():
        code, out, err = run(capsys, "capacity", "--mdp", str(path))
        assert code == 2, name
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)
        assert out == "" and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, match",
    [
        (["capacity", "--env", "nope"], "unknown environment"),
        (["capacity", "--env", "lucky_wheel", "--min-reward", "2.6"], "infeasible"),
        (["capacity", "--env", "lucky_wheel", "--p", "1.2"], "probability"),
        (["capacity", "--env", "lucky_wheel", "--curve", "1"], "--curve"),
        (["capacity", "--env", "lucky_wheel", "--min-reward", "x"], "invalid float"),
        (["capacity"], "required"),
        (["capacity", "--env", "lucky_wheel", "--solver", "magic"], "invalid choice"),
        (["capacity", "--env", "gym:FrozenLake-v1", "--option", "map_name"], "KEY=VALUE"),
        (["capacity", "--env", "gym:FrozenLake-v1", "--option", "map_name=9x9"], "9x9"),
        (["capacity", "--env", "lucky_wheel", "--option", "q=1"], "bad parameters"),
        (
            ["rounds", "--env", "lucky_wheel", "--min-reward", "1.5", "--k", "6", "--mu", "3"]
            + ["--chain", "2"],
            "k / mu >= 3",
        ),
        (["rounds", "--env", "lucky_wheel", "--min-reward", "1.5", "--aim", "-1"], "--aim"),
    ],
)
def test_bad_arguments(capsys, argv, match):
    code, out, err = run(capsys, *argv)
    assert code == 2 and err.startswith("error: ") and match in err
    assert len(err.strip().splitlines()) == 1


def test_console_script_exit_code_and_no_traceback(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"T": [[[0.5, 0.6]], [[0.5, 0.5]]], "r": [[0], [0]]}')
    proc = subprocess.run(
        [sys.executable, "-m", "act2comm.cli", "capacity", "--mdp", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "sums to" in proc.stderr
    assert "Traceback" not in proc.stderr


def act2comm(*argv, python=()):
    """``act2comm ARGV`` in a fresh process (``python -m act2comm.cli``)."""
    return subprocess.run(
        [sys.executable, *python, "-m", "act2comm.cli", *argv],
        capture_output=True,
        text=True,
        check=False,
    )


def test_help_lists_every_command_without_loading_torch():
    proc = act2comm("--help", python=("-X", "importtime"))
    assert proc.returncode == 0
    listed = re.findall(r"^    (\w+)", proc.stdout, flags=re.M)
    assert listed == list(COMMANDS)
    assert {"capacity", "study", "train", "evaluate", "demo", "plots", "reproduce"} <= set(listed)
    assert {"results", "sweep", "bench"} <= set(listed)
    assert "torch" not in proc.stderr  # -X importtime: the commands are imported when chosen
    proc = act2comm(
        "capacity", "--env", "lucky_wheel", "--min-reward", "1.5", python=("-X", "importtime")
    )
    assert proc.returncode == 0 and "0.559606" in proc.stdout
    assert not [line for line in proc.stderr.splitlines() if "torch" in line]


@pytest.mark.parametrize("name", [name for name in COMMANDS if name not in HYDRA_APPS])
def test_a_bad_argument_to_any_command_is_one_error_line(capsys, name):
    code, out, err = run(capsys, name, "--no-such-option")
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert out == ""


def test_bad_arguments_in_a_fresh_process_exit_2_in_one_line():
    for argv in (
        ["demo", "--ckpt-path", "x.ckpt", "--fps", "four"],  # argparse's check
        ["demo", "--ckpt-path", "x.ckpt", "--output", "x.png"],  # the command's own
        ["train", "iterations=x"],  # handed to Hydra
        ["nope"],
    ):
        proc = act2comm(*argv)
        assert proc.returncode == 2, (argv, proc.stderr)
        assert proc.stderr.startswith("error: ") and len(proc.stderr.strip().splitlines()) == 1
        assert proc.stdout == ""


def test_the_tools_are_subcommands_with_their_own_arguments(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and all(name in out for name in ("reproduce", "results", "sweep", "bench"))
    code, _, err = run(capsys, "reproduce", "no_such_row")  # the tool's own check, exit 2
    assert code == 2 and err.startswith("error: no row 'no_such_row'")
    code, out, _ = run(capsys, "bench", "--help")
    assert code == 0 and "capacity,complexity,decode,forms,search,train" in out
    proc = act2comm("evaluate", "--help")  # Hydra's own help
    assert proc.returncode == 0 and "powered by Hydra" in proc.stdout


def test_rounds_plays_the_searched_code_and_earns_its_exact_reward(capsys, tmp_path):
    """act2comm rounds: the round code written out as a codebook earns the reward the search
    computed exactly (the evaluation's interval holds it), for each mu asked."""
    out = tmp_path / "rounds.json"
    argv = ["rounds", "--env", "lucky_wheel", "--min-reward", "1.5", "--rate", "1/3", "--k", "6"]
    code, printed, err = run(
        capsys,
        *argv,
        "--mu",
        "2",
        "3",
        "--restarts",
        "1",
        "--messages",
        "4096",
        "--output",
        str(out),
    )
    assert code == 0, err
    rows = json.loads(out.read_text())["rows"]
    assert [row["mu"] for row in rows] == [2, 3] and printed.count("block MAP BER") == 2
    for row in rows:
        lo, hi = row["reward_ci95"]
        assert row["exact_reward"] >= 1.5 and lo <= row["exact_reward"] <= hi
        assert 0 <= row["ber_ci95"][0] <= row["ber"] <= row["ber_ci95"][1] < 0.5


def test_the_round_and_chained_codes_are_written_out_block_by_block():
    """The round code's round tau follows block tau alone; the chained code's follows blocks
    tau - 1 and tau, the first round the last block and the first (tail-biting); keyed by two
    blocks before, round tau follows blocks tau - 2 .. tau round the cycle."""
    import torch

    from act2comm.apps.rounds import round_code_schemes
    from act2comm.coder.spec import CodeSpec
    from act2comm.coder.system import block_labels
    from act2comm.schemes.map_decoder import all_messages

    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(6, 2, "1/2")  # 3 rounds of 4 steps
    schemes = round_code_schemes(mdp, spec, 1.5, 1, chain=2)
    (plain, found), (chained, chain_found), (two, two_found) = schemes
    labels = block_labels(all_messages(6), spec)

    def follows(scheme, tau, *blocks):  # round tau's rules are one function of these blocks
        rules = scheme.codebook.long().reshape(64, mdp.n_states, spec.rounds, -1)[:, :, tau]
        key = sum(labels[:, b] * 4**i for i, b in enumerate(blocks))
        return all(
            torch.equal(rules[key == v], rules[key == v][:1].expand(int((key == v).sum()), -1, -1))
            for v in key.unique()
        )

    assert follows(plain, 0, 0) and follows(plain, 2, 2)
    assert follows(chained, 0, 2, 0) and follows(chained, 1, 0, 1) and follows(chained, 2, 1, 2)
    assert not follows(chained, 0, 0)  # the first round sees the last block
    assert found["exact_reward"] >= 1.5 and chain_found["exact_reward"] >= 1.5
    assert chain_found["J"] <= found["J"]
    assert follows(two, 0, 1, 2, 0) and follows(two, 2, 0, 1, 2) and not follows(two, 0, 2, 0)
    assert two_found["memory"] == 2 and two_found["exact_reward"] >= 1.5
    assert two_found["J"] <= chain_found["J"]


def test_compare_runs_every_scheme_on_the_same_messages(capsys, tmp_path):
    """act2comm compare at a given point: posterior matching and the random code, one table
    with intervals and message counts, one JSON, one figure; both send the same messages."""
    out = tmp_path / "cmp.json"
    argv = ["compare", "--env", "lucky_wheel", "--rate", "1/3", "--min-reward", "1.5"]
    code, printed, err = run(
        capsys,
        *argv,
        "--k",
        "6",
        "--messages",
        "512",
        "--batch-size",
        "256",
        "--output",
        str(out),
    )
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert [r["scheme"] for r in doc["rows"]] == ["posterior_matching", "random_code"]
    assert all(r["n_messages"] == 512 and len(r["ber_ci95"]) == 2 for r in doc["rows"])
    assert "the same 512 messages (seed 1) for every scheme" in printed
    assert (tmp_path / "cmp.png").stat().st_size > 0
    code, _, err = run(capsys, "compare", "--env", "lucky_wheel")
    assert code == 2 and err.startswith("error: compare needs --ckpt PATH, or --env (or --mdp)")


def test_the_compare_table_puts_only_learned_checkpoints_in_the_learned_column(tmp_path):
    from act2comm.apps.compare import markdown

    def row(scheme, ber, **extra):
        return {
            "scheme": scheme,
            "ber": ber,
            "ber_ci95": [0.0, 2 * ber],
            "n_messages": 100,
            **extra,
        }

    point = {"env": "catch_ball(p=0.2)", "k": 12, "rate": "1/4", "min_reward": 0.8}
    configs = {  # the kind is read from the run's config (zoo/results.py's kind)
        "learned": {"model": {"loss": {"encoder": "search"}}},
        "fixed_code": {
            "model": {"init": {"code": "random_code"}, "tail": {"encoder_iterations": 0}}
        },
    }
    for name, made in (("a", "learned"), ("b", "fixed_code")):
        rows = [row("act2comm", 0.004 if made == "learned" else 0.0002, config=configs[made])]
        rows.append(row("posterior_matching", 3e-5, config={}))
        (tmp_path / f"{name}.json").write_text(json.dumps({**point, "rows": rows}))
    table = markdown(tmp_path).splitlines()[2:]
    assert len(table) == 2 and "4.00e-3" in table[0] + table[1]
    assert "2.00e-4" not in "".join(table)  # the fixed code is in no column


def test_a_message_seed_sends_the_same_bits_whatever_the_channel_draws():
    import torch

    from act2comm.coder.spec import CodeSpec
    from act2comm.evaluation.evaluate import SchemeSource
    from act2comm.schemes.random_code import RandomCode

    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(6, 3, "1/3")
    pi = np.full((mdp.n_states, mdp.n_actions), 0.5)
    sent = []
    for channel_seed in (0, 1):
        scheme = RandomCode(mdp, spec, pi, seed=channel_seed)
        gen, bits = torch.Generator().manual_seed(channel_seed), torch.Generator().manual_seed(3)
        source = SchemeSource(scheme, ("ml",), 32, "continuous", gen, bits)
        source.warm_up()
        sent.append(torch.cat([source().bits for _ in range(3)]))
    assert torch.equal(sent[0], sent[1])


def test_plots_of_a_run_folder_draw_its_validation_curves(capsys, tmp_path):
    from tests.helpers.runs import tiny_checkpoint

    run_dir = tiny_checkpoint(tmp_path / "run").parent.parent
    code, printed, err = run(capsys, "plots", str(run_dir))
    assert code == 0, err
    assert (run_dir / "curves.png").stat().st_size > 0 and "curves.png" in printed


def test_the_papers_point_is_found_by_the_mdps_own_name():
    from act2comm.viz.plots import paper_ber

    assert paper_ber(make_env("lucky_wheel").name, 1.5, 1 / 3) == 4.5e-2
    assert paper_ber(make_env("catch_ball", p=0.2).name, 0.8, 1 / 4) == 1.5e-2
    assert paper_ber(make_env("catch_ball", p=0.0).name, 0.8, 1 / 4) is None
    assert paper_ber(make_env("lucky_wheel").name, None, 1 / 3) is None
