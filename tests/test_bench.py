"""The benchmarks run and write what they print (their timings are not asserted)."""

import json

import pytest

from act2comm.cli import main


def test_decode_benchmark_writes_its_rows(tmp_path, capsys):
    out = tmp_path / "decode.json"
    args = ["decode", "--envs", "wheel", "--repeats", "1", "--map-batch", "8", "--tree-batch", "2"]
    assert main(["bench", *args, "--output", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    kinds = {(r["code"], r["decoder"], r["batch"]) for r in rows}
    assert kinds == {
        ("Markov", "neural", 1),
        ("Markov", "neural", 4096),
        ("Markov", "ml+ml_bitwise", 8),
        ("feedback", "neural", 1),
        ("feedback", "neural", 4096),
        ("feedback", "ml+ml_bitwise", 2),
        ("random code", "ml+ml_bitwise", 8),
    }
    assert all(r["decode_s"] > 0 for r in rows)
    assert "paper (A5000 GPU" in capsys.readouterr().out


@pytest.mark.slow  # seven processes, each starting torch
def test_decode_lengths_times_every_decoder_of_both_encoders(tmp_path):
    out = tmp_path / "lengths.json"
    args = ["decode", "--lengths", "--ks", "12", "--widths", "1", "2", "--batch", "4"]
    assert main(["bench", *args, "--repeats", "1", "--output", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    kinds = {(r["decoder"], r["width"], r["attention"]) for r in rows}
    assert kinds == {("posterior matching", None, None)} | {
        (decoder, width, attention)
        for attention in ("prefix", "causal")
        for decoder, width in (("neural", None), ("beam", 1), ("beam", 2))
    }
    assert all(r["decode_s"] > 0 and r["peak_rss_bytes"] > 0 for r in rows)


def test_decode_compare_times_both_forms_and_finds_the_same_bits(tmp_path):
    out = tmp_path / "compare.json"
    args = ["decode", "--compare", "--points", "wheel", "--repeats", "1", "--output", str(out)]
    assert main(["bench", *args]) == 0
    result = json.loads(out.read_text())
    assert result["gemm_gflops"] > 0
    rows = result["rows"]
    assert {r["scheme"] for r in rows} == {"random code (codebook MAP)", "posterior matching"}
    for r in rows:
        assert r["bits_differing"] == {"ml": 0, "ml_bitwise": 0}
        assert r["speedup"] == r["msg_per_s"] / r["reference_msg_per_s"] > 0


@pytest.mark.slow  # eight trainings, up to 32 rounds each
def test_train_lengths_times_both_encoders_at_every_length(tmp_path):
    out = tmp_path / "lengths.json"
    args = ["train", "--lengths", "--batch-sizes", "4", "--iterations", "1", "--repeats", "1"]
    assert main(["bench", *args, "--output", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["k"], r["attention"]) for r in rows] == [
        (k, a) for k in (12, 24, 36, 128) for a in ("prefix", "causal")
    ]
    assert all(r["s_per_iteration"] > 0 for r in rows)


def test_train_compare_writes_its_fields(tmp_path):
    out = tmp_path / "train.json"
    args = [
        "train",
        "--compare",
        "--experiments",
        "wheel",
        "--batch-sizes",
        "8",
        "--iterations",
        "1",
        "--repeats",
        "1",
        "--output",
        str(out),
    ]
    assert main(["bench", *args]) == 0
    result = json.loads(out.read_text())
    assert result["gemm_gflops"] > 0
    assert {r["encoder_loss"] for r in result["rows"]} == {"critic", "search"}
    for r in result["rows"]:
        assert r["speedup"] == pytest.approx(r["eager_s_per_iteration"] / r["s_per_iteration"])
        assert r["share_of_gemm"] == pytest.approx(
            r["gflop_per_iteration"] / r["s_per_iteration"] / result["gemm_gflops"]
        )


@pytest.mark.slow  # a process per form, each starting torch
def test_search_benchmark_times_the_forms_and_marks_the_one_runs_use(tmp_path):
    out = tmp_path / "search.json"
    args = ["search", "--cases", "random 16x20, 4 next", "FrozenLake 8x8", "--repeats", "1"]
    assert main(["bench", *args, "--output", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    forms = {(r["case"], r["form"]): r["used_by_runs"] for r in rows}
    assert forms == {
        ("random 16x20, 4 next", "dense"): True,
        ("random 16x20, 4 next", "full"): False,
        ("FrozenLake 8x8", "dense"): False,
        ("FrozenLake 8x8", "edges"): True,
        ("FrozenLake 8x8", "full"): False,
    }
    assert all(r["median_s"] > 0 and r["peak_rss_mib"] > 0 for r in rows)


@pytest.mark.slow  # ten processes, each starting torch
def test_complexity_benchmark_has_the_papers_five_settings_beside_its_numbers(tmp_path):
    out = tmp_path / "complexity.json"
    args = ["complexity", "--networks", "paper", "recipe", "--repeats", "1", "--batch", "4"]
    assert main(["bench", *args, "--output", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    settings = [(5, 16), (20, 16), (40, 16), (5, 64), (5, 256)]
    assert [(r["actions"], r["states"]) for r in rows] == settings * 2
    assert all(r["encoder_flops"] > 0 and r["decode_ms_batch_4"] > 0 for r in rows)
    assert rows[0]["paper"]["enc_k"] == 32.244
