"""Checkpoint evaluation: honest intervals, the report, refusals of bad input."""

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from act2comm.config import CodeConfig, validate
from act2comm.errors import Act2CommError
from act2comm.evaluation.runs import run_checkpoint as run
from act2comm.evaluation.stats import ber_interval, clopper_pearson, mean_interval
from tests.helpers.runs import run_apps, run_python, tiny_checkpoint


def test_clopper_pearson():
    lo, hi = clopper_pearson(0, 1000)
    assert lo == 0 and hi == pytest.approx(1 - 0.025 ** (1 / 1000))
    lo, hi = clopper_pearson(50, 1000)
    assert lo < 0.05 < hi and hi - lo < 0.03
    assert clopper_pearson(10, 10)[1] == 1.0


def test_ber_interval_counts_messages_not_bits():
    assert ber_interval(np.zeros(600, int), 12) == (0.0, 3 / 600)  # rule of three
    clustered = np.zeros(1000, int)
    clustered[:10] = 12  # 120 bit errors in 10 messages
    spread = np.zeros(1000, int)
    spread[:120] = 1  # 120 bit errors in 120 messages
    wide = np.subtract(*ber_interval(clustered, 12)[::-1])
    narrow = np.subtract(*ber_interval(spread, 12)[::-1])
    assert wide > 2 * narrow  # clustered errors are worth fewer independent units
    lo, hi = ber_interval(spread, 12)
    assert lo < 120 / 12000 < hi


def test_mean_interval():
    lo, hi = mean_interval(np.random.default_rng(0).normal(1.0, 1.0, 400))
    assert lo < 1.0 < hi and hi - lo < 0.3


@pytest.fixture
def checkpoint(wheel_checkpoint):
    return wheel_checkpoint


def test_report_fields_and_reproducibility(checkpoint):
    a = run(str(checkpoint), 3000, 1000, seed=1, mode="continuous", decoder="neural")
    for key in (
        "ber",
        "ber_ci95",
        "bler",
        "bler_ci95",
        "reward",
        "reward_ci95",
        "rate",
        "k",
        "n",
        "capacity_bits_at_reward",
        "rate_over_capacity",
        "policy_mse",
        "played_mse",
        "n_messages",
        "n_bits",
        "decoder",
        "env",
        "messages_per_second",
        "scheme",
        "lam",
        "mu",
        "feedback",
        "target",
        "min_reward",
        "seed",
        "git_sha",
        "versions",
        "checkpoint_sha256",
        "config",
    ):
        assert key in a, key
    assert a["n_messages"] == 3000 and a["n_bits"] == 36000 and a["k"] == 12 and a["n"] == 36
    assert a["ber_ci95"][0] <= a["ber"] <= a["ber_ci95"][1]
    assert a["bler_ci95"][0] <= a["bler"] <= a["bler_ci95"][1]
    b = run(str(checkpoint), 3000, 1000, seed=1, mode="continuous", decoder="neural")
    same = ("ber", "bler", "reward", "ber_ci95", "policy_mse", "played_mse")
    assert all(a[k] == b[k] for k in same)
    json.dumps(a)  # JSON-ready


def test_evaluate_py_prints_the_table_and_writes_json(checkpoint, tmp_path):
    proc = run_python(
        "evaluate.py",
        f"ckpt_path={checkpoint}",
        "n_messages=2000",
        "batch_size=1000",
        f"output={tmp_path / 'e.json'}",
        f"hydra.run.dir={tmp_path}",
    )
    assert proc.returncode == 0, proc.stderr
    assert "BER" in proc.stdout and "C(V) at that reward" in proc.stdout
    assert json.loads((tmp_path / "e.json").read_text())["n_messages"] == 2000


class _Payload:
    def __reduce__(self):
        return (os.system, ("echo pwned > /tmp/act2comm_pwned",))


def test_bad_inputs_are_refused(checkpoint, tmp_path):
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes(checkpoint.read_bytes()[:2000])
    foreign = tmp_path / "foreign.ckpt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    payload = tmp_path / "payload.ckpt"
    payload.write_bytes(pickle.dumps(_Payload()))
    cases = [
        (tmp_path / "missing.ckpt", "no such checkpoint"),
        (truncated, "cannot read"),
        (foreign, "not an act2comm checkpoint"),
        (payload, "refused by the safe loader"),
    ]
    for path, match in cases:
        with pytest.raises(Act2CommError, match=match):
            run(str(path), 100, 100, seed=0, mode="continuous", decoder="neural")
    assert not Path("/tmp/act2comm_pwned").exists()
    with pytest.raises(Act2CommError, match="n_messages"):
        run(str(checkpoint), 0, 100, seed=0, mode="continuous", decoder="neural")
    with pytest.raises(Act2CommError, match="decoder must be one of"):
        run(str(checkpoint), 100, 100, seed=0, mode="continuous", decoder="magic")
    altered = dict(torch.load(checkpoint, weights_only=True))
    altered["hyper_parameters"]["config"]["code"]["rate"] = "1/2"  # weights are for R = 1/3
    torch.save(altered, tmp_path / "altered.ckpt")
    with pytest.raises(Act2CommError, match="weights do not fit"):
        run(str(tmp_path / "altered.ckpt"), 100, 100, seed=0, mode="continuous", decoder="ml")
    k18 = tiny_checkpoint(tmp_path / "k18", "code.k=18", "code.rate=1/2")
    with pytest.raises(Act2CommError, match="k = 18 > 16; decoder=beam .* at any k$"):
        run(str(k18), 100, 100, seed=0, mode="continuous", decoder="ml")
    report = run(str(k18), 64, 64, seed=0, mode="continuous", decoder="beam", beam_width=2)
    assert report["decoders"].keys() == {"beam", "beam_bitwise", "neural"}
    assert report["beam_width"] == 2 and "bler_neural_minus_beam" in report["map_gain"]
    refused = [
        [f"ckpt_path={payload}"],
        [f"ckpt_path={checkpoint}", "env=catch_ball"],  # trained on the wheel
        [f"ckpt_path={checkpoint}", "code.rate=1/5"],  # trained at R = 1/3
        [f"ckpt_path={checkpoint}", "n_messages=0"],
    ]
    procs = run_apps(*[["evaluate.py", *args, f"hydra.run.dir={tmp_path}"] for args in refused])
    for args, proc in zip(refused, procs, strict=True):
        assert proc.returncode == 2 and proc.stderr.startswith("error: "), (args, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1
    assert "not the requested env.name=catch_ball" in procs[1].stderr


def test_random_code_map_decoder_is_exact_and_meets_the_reward():
    from act2comm.coder.spec import CodeSpec
    from act2comm.envs import make_env
    from act2comm.evaluation.evaluate import evaluate
    from act2comm.schemes.random_code import RandomCode
    from act2comm.theory import capacity

    mdp = make_env("erratic_robot")
    spec = CodeSpec.create(6, 3, "1/5")
    code = RandomCode(mdp, spec, capacity(mdp, 0.45).policy, seed=3)
    gen = torch.Generator().manual_seed(0)
    bits = torch.randint(0, 2, (5, 6), generator=gen)
    sent = code.transmit(bits, torch.zeros(5, dtype=torch.long), gen)
    states, U = sent.states, sent.U
    assert torch.equal(code.decode(states)["ml"], bits)  # noiseless enough at R = 1/5
    ll = code.decoder.log_likelihood(states)
    for b in range(5):  # brute force: the product of T along the path, for every codeword
        for m in (0, 17, 63):
            p = np.prod(
                [
                    mdp.T[states[b, t], code.codebook[m, states[b, t], t], states[b, t + 1]]
                    for t in range(spec.n)
                ]
            )
            assert np.log(p) == pytest.approx(ll[b, m].item()) if p > 0 else ll[b, m] == -np.inf
        sent = int((bits[b] * code.weights).sum())
        assert ll[b, sent] > -np.inf and torch.equal(U[b], code.codebook[sent])
    report = evaluate(code, 4000, 1000, seed=1, decoders=("ml", "ml_bitwise"))
    assert abs(report["reward"] - 0.45) < 0.05  # pi*_V keeps the reward at V
    assert report["ber_ci95"][1] < 0.05


def _check_map_report(report):
    """ml and ml_bitwise beside neural on the same messages, and their paired gains."""
    rules = report["decoders"]
    assert set(rules) == {"neural", "ml", "ml_bitwise"}
    assert report["ber"] == rules[report["decoder"]]["ber"]
    gain = report["map_gain"]
    # block MAP minimises BLER, bitwise MAP minimises BER: beyond noise, never worse
    assert gain["bler_neural_minus_ml_ci95"][1] >= 0
    assert gain["ber_neural_minus_ml_bitwise_ci95"][1] >= 0
    assert gain["bler_neural_minus_ml"] == pytest.approx(
        rules["neural"]["bler"] - rules["ml"]["bler"]
    )
    assert rules["ml"]["bler"] <= rules["neural"]["bler"]
    assert rules["ml_bitwise"]["ber"] <= rules["neural"]["ber"]


def test_map_decoding_of_a_markov_code_beats_its_neural_decoder(tmp_path):
    ckpt = str(tiny_checkpoint(tmp_path / "markov", "model.net.feedback=false"))
    neural = run(ckpt, 2000, 1000, seed=4, mode="continuous", decoder="neural")
    report = run(ckpt, 2000, 1000, seed=4, mode="continuous", decoder="ml")
    assert report["decoder"] == "ml" and report["reward"] == neural["reward"]  # same messages
    assert report["decoders"]["neural"]["ber"] == neural["ber"]
    _check_map_report(report)
    bitwise = run(ckpt, 2000, 1000, seed=4, mode="continuous", decoder="ml_bitwise")
    assert bitwise["decoders"] == report["decoders"]  # tie-breaking is per rule


def test_map_decoding_of_a_feedback_code_beats_its_neural_decoder(checkpoint):
    report = run(str(checkpoint), 300, 100, seed=0, mode="continuous", decoder="ml_bitwise")
    assert report["decoder"] == "ml_bitwise" and report["n_messages"] == 300
    _check_map_report(report)


def test_a_causal_coder_is_read_back_causal_and_decoded_by_map(tmp_path):
    """``model.net.encoder_attention=causal`` travels in the checkpoint: the coder read back
    is causal, and exact MAP (the prefix tree, which runs the encoder on prefixes) is at
    least as good as its neural decoder on the same messages."""
    from act2comm.schemes.neural import load_coder

    ckpt = tiny_checkpoint(tmp_path / "causal", "model.net.encoder_attention=causal")
    assert load_coder(ckpt)[0].encoder.causal
    report = run(str(ckpt), 300, 100, seed=0, mode="continuous", decoder="ml_bitwise")
    _check_map_report(report)


def test_map_refuses_long_messages():
    from act2comm.evaluation.runs import run_baseline

    env, code = {"name": "lucky_wheel", "p": 0.2}, CodeConfig(k=18, mu=3, rate="1/3")
    with pytest.raises(Act2CommError, match="k = 18 > 16; scheme=posterior_matching form=int"):
        run_baseline("random_code", env, code, 100, 100, seed=0, mode="continuous")


def test_plugin_step_by_step_agrees_with_the_batched_coder(checkpoint):
    from act2comm.coder.system import labels_to_bits, message_blocks, transmit
    from act2comm.schemes.neural import load_coder
    from act2comm.schemes.plugin import Receiver, Transmitter

    module, _ = load_coder(checkpoint)  # the scheme: its encoder, decoder, channel, spec
    gen = torch.Generator().manual_seed(5)
    bits = torch.randint(0, 2, (8, 12), generator=gen)
    sent = transmit(
        module.encoder,
        module.channel,
        message_blocks(bits, module.spec),
        torch.zeros(8, dtype=torch.long),
        gen,
    )
    batched = labels_to_bits(module.decoder(sent.states).argmax(-1), module.spec)
    scheme = module
    tx, rx = Transmitter(scheme), Receiver(scheme)
    for b in range(8):
        states = sent.states[b].tolist()
        tx.start(bits[b], states[0])
        rx.start(states[0])
        for t in range(tx.n):  # the environment answers with the states the batch saw
            assert tx.act(states[t]) == sent.actions[b, t].item()
            rx.observe(states[t + 1])
        assert rx.decode() == batched[b].tolist()
    with pytest.raises(Act2CommError, match="message is sent"):
        tx.act(0)
    with pytest.raises(Act2CommError, match="12 bits"):
        tx.start([0, 1], 0)


def test_plugin_runs_the_random_code_like_the_evaluator():
    from act2comm.coder.spec import CodeSpec
    from act2comm.envs import make_env
    from act2comm.schemes.plugin import Receiver, Transmitter
    from act2comm.schemes.random_code import RandomCode

    mdp = make_env("lucky_wheel")
    code = RandomCode(
        mdp,
        CodeSpec.create(6, 3, "1/3"),
        np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions),
        seed=1,
    )
    gen = torch.Generator().manual_seed(3)
    bits = torch.randint(0, 2, (20, 6), generator=gen)
    sent = code.transmit(bits, torch.zeros(20, dtype=torch.long), gen)
    batched = RandomCode(
        mdp, code.spec, np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions), seed=1
    ).decode(sent.states)
    tx, rx = Transmitter(code), Receiver(code, "ml")
    for b in range(20):
        states = sent.states[b].tolist()
        tx.start(bits[b], states[0])
        rx.start(states[0])
        for t in range(tx.n):
            assert tx.act(states[t]) == sent.actions[b, t].item()
            rx.observe(states[t + 1])
        assert rx.decode() == batched["ml"][b].tolist()
    with pytest.raises(Act2CommError, match="decoder must be one of"):
        Receiver(code, "neural")


def test_plots_from_a_folder_of_evaluations(tmp_path, capsys):
    from act2comm.cli import main
    from act2comm.evaluation.runs import run_baseline

    env = {"name": "catch_ball", "p": 0.0, "reward": 5.0}
    for seed, k in ((0, 6), (1, 6), (2, 12)):
        code = CodeConfig(k=k, mu=3, rate="1/5", target="capacity", min_reward=1.5)
        report = run_baseline("random_code", env, code, 500, 500, seed=seed, mode="continuous")
        (tmp_path / f"e{seed}.json").write_text(json.dumps(report))
    (tmp_path / "other.json").write_text('{"not": "a report"}')
    assert main(["plots", str(tmp_path)]) == 0
    # a figure per message length; the paper's k = 12 keeps the plain name
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "catch_ball_p0_k6_tradeoff.png",
        "catch_ball_p0_tradeoff.png",
    ]
    assert (tmp_path / "catch_ball_p0_k6_tradeoff.png").stat().st_size > 20_000
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit) as exit_:
        main(["plots", str(empty)])
    assert exit_.value.code == 2 and capsys.readouterr().err.startswith("error: no evaluation")


def test_a_point_is_labelled_by_its_scheme_and_kind_and_draws_its_headline_decoder():
    from act2comm.viz.plots import MARKERS, point

    report = {
        "scheme": "act2comm",
        "kind": "learned",
        "decoder": "neural",
        "ber": 0.01,
        "ber_ci95": [0.009, 0.011],
        "rate": 0.25,
        "reward": 0.8,
        "min_reward": 0.8,
    }
    drawn = point(report)
    assert drawn["label"] == "act2comm learned" and drawn["label"] in MARKERS
    assert MARKERS[drawn["label"]] != MARKERS["act2comm paper_critic"]
    assert point({**report, "kind": None})["label"] == "act2comm"
    zero = {"ber": 0.0, "ber_ci95": [0.0, 3e-4]}
    ml = {**report, "decoder": "ml_bitwise", "decoders": {"ml_bitwise": zero}}
    assert point(ml) is None  # an act2comm point is its neural decoder's
    baseline = {**ml, "scheme": "random_code", "kind": None}
    assert point(baseline)["ber"] == 3e-4 and point(baseline)["bound"]  # the upper end


def test_requested_settings_name_what_the_command_line_set():
    from act2comm.apps.evaluate import requested_settings
    from act2comm.evaluation.runs import check_requested

    config = {"env": {"name": "catch_ball", "p": 0.2}, "code": {"k": 12, "rate": "1/3"}}
    wanted = requested_settings(config, ["env=catch_ball", "code.rate=1/3", "seed=2"])
    assert wanted == {"env.name": "catch_ball", "env.p": 0.2, "code.rate": "1/3"}
    trained = {"env": {"name": "catch_ball", "p": 0.2}, "code": {"k": 12, "rate": 1 / 3}}
    check_requested(validate(trained), wanted)  # 1/3 and 0.333... are the same rate
    with pytest.raises(Act2CommError, match="trained with env.p=0.0"):
        check_requested(validate({**trained, "env": {"name": "catch_ball", "p": 0.0}}), wanted)


def test_the_reward_is_the_long_run_reward_of_the_policy_whatever_the_message_count():
    """The random code at Erratic Robot V = 0.45 plays pi*_V: its long-run reward is V(pi)
    exactly. With one message per slot the start-up deficit would show (burn_in=0)."""
    from act2comm.coder.spec import CodeSpec
    from act2comm.envs import make_env
    from act2comm.evaluation.evaluate import evaluate
    from act2comm.schemes.random_code import RandomCode
    from act2comm.theory import capacity

    mdp = make_env("erratic_robot")
    policy = capacity(mdp, 0.45).policy
    exact = mdp.average_reward(policy)
    code = RandomCode(mdp, CodeSpec.create(12, 3, "1/2"), policy, seed=3)  # 4096 codewords
    report = evaluate(code, 3000, 4096, seed=1, decoders=("ml",))
    assert report["slots"] == 3000 and report["messages_per_slot"] == 1
    assert report["burn_in_messages"] == 2  # 38 steps of the lazy chain, n = 24
    assert abs(report["reward"] - exact) < 0.01
    assert report["reward_ci95"][0] < exact < report["reward_ci95"][1]
    cold = evaluate(code, 3000, 4096, seed=1, decoders=("ml",), burn_in=0)
    assert cold["reward"] < exact - 0.05  # what the count of messages per slot used to cost
    reset = evaluate(code, 600, 600, seed=1, mode="reset", decoders=("ml",))
    assert reset["burn_in_messages"] == 0 and reset["mode"] == "reset"


def test_target_errors_stops_at_the_error_count_or_the_message_limit():
    from act2comm.coder.spec import CodeSpec
    from act2comm.envs import make_env
    from act2comm.evaluation.evaluate import evaluate
    from act2comm.schemes.random_code import RandomCode

    mdp = make_env("lucky_wheel")
    code = RandomCode(mdp, CodeSpec.create(6, 3, "1/2"), np.full((3, 2), 0.5), seed=0)
    hit = evaluate(code, 10**6, 100, seed=0, decoders=("ml",), target_errors=50)
    bit_errors = round(hit["ber"] * hit["n_bits"])
    assert bit_errors >= 50 and bit_errors - 50 < 100 * 6  # stopped within one batch
    assert hit["n_messages"] % 100 == 0 and hit["target_errors"] == 50
    capped = evaluate(
        code, 10**6, 100, seed=0, decoders=("ml",), target_errors=10**6, max_messages=300
    )
    assert capped["n_messages"] == 300
    blocks = evaluate(
        code, 10**6, 100, seed=0, decoders=("ml",), target_errors=20, target_unit="block"
    )
    assert round(blocks["bler"] * blocks["n_messages"]) >= 20


def test_burn_in_takes_a_checkpoint_s_float32_policy():
    """A checkpoint keeps pi in float32, whose rows sum to 1 only within 3e-8."""
    from act2comm.envs import make_env
    from act2comm.theory import capacity

    mdp = make_env("erratic_robot")
    pi = capacity(mdp, 0.45).policy
    assert mdp.burn_in_messages(pi.astype(np.float32), 24) == mdp.burn_in_messages(pi, 24) == 2
