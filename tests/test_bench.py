"""The benchmarks run and write what they print (their timings are not asserted)."""

import json

from act2comm.bench.__main__ import main


def test_decode_benchmark_writes_its_rows(tmp_path, capsys):
    out = tmp_path / "decode.json"
    args = ["decode", "--envs", "wheel", "--repeats", "1", "--map-batch", "8", "--tree-batch", "2"]
    assert main([*args, "--output", str(out)]) == 0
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
