"""Every bad input to train.py and evaluate.py is refused with one ``error: ...`` line and exit
code 2: no traceback, no silent wrong answer. All command lines run in one process
(tests/helpers/entry_driver.py), each exactly as typed by a user."""

import json
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch

from act2comm.schemes.stored import slim_checkpoint
from tests.helpers.runs import ROOT, TINY_TRAINING, tiny_checkpoint


class Payload:
    """Unpickling this runs code: it creates the file ``marker``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _mdp_files(d):
    files = {}
    T = np.full((3, 2, 3), 1 / 3)
    T[:, 1] = np.eye(3)[[1, 2, 0]]
    r = np.zeros((3, 2))
    base = {"T": T.tolist(), "r": r.tolist()}
    for name, doc in {
        "ragged_names": {**base, "state_names": [["a", "b"], ["c"], "d"]},
        "strings": {**base, "T": [[[str(p) for p in row] for row in s] for s in T.tolist()]},
        "booleans": {**base, "r": [[True, False]] * 3},
    }.items():
        files[name] = d / f"{name}.json"
        files[name].write_text(json.dumps(doc))
    files["complex"] = d / "complex.npz"
    np.savez(files["complex"], T=T.astype(complex), r=r)
    lines = ['a: &a ["x","x","x","x","x","x","x","x","x"]']
    for i in range(1, 9):
        lines.append(f"{chr(97 + i)}: &{chr(97 + i)} [" + ",".join([f"*{chr(96 + i)}"] * 9) + "]")
    files["anchors"] = d / "anchors.yaml"
    files["anchors"].write_text("\n".join(lines) + "\nT: *i\nr: *i\n")
    S = 2000  # a valid ring of 2000 states: too big for the default batch in memory
    big = np.zeros((S, 2, S))
    big[np.arange(S), 0, (np.arange(S) + 1) % S] = 1.0
    big[np.arange(S), 1, np.arange(S)] = 1.0
    files["big"] = d / "big.npz"
    np.savez(files["big"], T=big, r=np.zeros((S, 2)))
    files["blind"] = d / "blind.npz"  # every action moves alike: capacity 0
    np.savez(files["blind"], T=np.full((3, 2, 3), 1 / 3), r=r)
    return files


def _checkpoints(d, good):
    state = torch.load(good, weights_only=True)
    files = {"good": good}
    files["corrupt"] = d / "corrupt.ckpt"
    files["corrupt"].write_bytes(good.read_bytes()[:300])
    files["foreign"] = d / "foreign.ckpt"
    torch.save({"weights": torch.zeros(3)}, files["foreign"])
    files["payload"] = d / "payload.ckpt"
    with open(files["payload"], "wb") as f:
        pickle.dump({"state_dict": Payload(d / "marker")}, f)
    nan = {**state, "state_dict": dict(state["state_dict"])}
    key = next(k for k, v in nan["state_dict"].items() if v.is_floating_point())
    nan["state_dict"][key] = torch.full_like(nan["state_dict"][key], float("nan"))
    files["nan"] = d / "nan.ckpt"
    torch.save(nan, files["nan"])
    bad = {
        **state,
        "hyper_parameters": {"config": json.loads(json.dumps(state["hyper_parameters"]["config"]))},
    }
    bad["hyper_parameters"]["config"]["model"]["d"] = "wide"
    files["bad_config"] = d / "bad_config.ckpt"
    torch.save(bad, files["bad_config"])
    files["slim"] = d / "slim.ckpt"  # a zoo checkpoint: evaluated, never resumed
    slim_checkpoint(good, files["slim"])
    return files


def _cases(d):
    mdp, ck = _mdp_files(d), _checkpoints(d, tiny_checkpoint(d / "run"))
    train = [
        ["code.k=abc"],
        ["data.batch_size=2.5"],
        ["iterations=abc"],
        ["iterations=0"],
        ["val_every=0"],
        ["seed=-1"],
        ["model.optim.lr_encoder=nan"],
        ["model.optim.lr_decoder=inf"],
        ["model.optim.lr_critic=0"],
        ["model.loss.sigma_w2=nan"],
        ["model.loss.gamma=inf"],
        ["model.net.d=0"],
        ["model.net.heads=3"],
        ["model.net.decoder_d=34"],
        ["model.net.decoder_d=0"],
        ["model.net.d=48", "model.net.heads=3", "code.mu=6"],  # the derived decoder width, 128
        ["model.loss.s_in=0"],
        ["model.net.feedback=maybe"],
        ["model.optim.lookahead_alpha=0"],
        ["model.control.lam=-1"],
        ["model.control.lam_min=0"],
        ["model.search.anchor=-1"],
        ["model.search.messages=0"],
        ["model.init.lr=0"],
        ["model.init.draws=0"],
        ["model.init.search=-1"],
        ["model.init.restarts=0"],
        ["model.net.start_feedback=true", "model.net.feedback=false"],
        ["model.init.by_start=true"],  # needs init_search and start_feedback
        ["model.init.by_start=yes"],
        ["model.net.decoder_input=quads"],
        ["callbacks.stop_below=abc"],
        ["model.init.code=hamming"],
        ["code.mu=0"],
        ["code.rate=abc"],
        ["code.min_reward=nan", "code.target=capacity"],
        ["env.p=2"],
        ["env.p=nan"],
        ["env=gym", "env.kwargs.map_name=8x8"],  # a new key needs a +
        ["data.mode=sometimes"],
        ["trainer.devices=0"],
        ["trainer.threads=0"],
        ["checkpoint_minutes=-1"],
        ["bogus_key=1"],
        ["model.bogus=1"],
        [f"ckpt_path={d / 'missing.ckpt'}"],
        *[[f"ckpt_path={ck[name]}"] for name in ("corrupt", "foreign", "payload", "nan")],
        [f"ckpt_path={ck['bad_config']}"],
        [f"ckpt_path={ck['good']}", "code.rate=1/5"],  # contradicts the checkpoint
        [f"ckpt_path={ck['good']}", "seed=5"],
        [f"ckpt_path={ck['good']}", "iterations=1"],  # it is at iteration 2
        [f"ckpt_path={ck['slim']}", "iterations=4"],  # no optimizer state to go on from
        *[["env=file", f"env.path={mdp[name]}"] for name in mdp if name != "big"],
        ["env=file", f"env.path={mdp['big']}", "data.batch_size=65536"],  # ~600 GiB
    ]
    cases = [
        ["train.py", [*TINY_TRAINING, *args, f"hydra.run.dir={d / f'train{i}'}"], {}]
        for i, args in enumerate(train)
    ]
    # a fresh run into the folder of another run
    cases.append(["train.py", [*TINY_TRAINING, f"hydra.run.dir={d / 'run'}"], {}])
    evaluate = [
        *[[f"ckpt_path={ck[name]}"] for name in ("corrupt", "foreign", "payload", "nan")],
        [f"ckpt_path={ck['bad_config']}"],
        [f"ckpt_path={ck['good']}", "n_messages=abc"],
        [f"ckpt_path={ck['good']}", "n_messages=2.5"],
        [f"ckpt_path={ck['good']}", "batch_size=0"],
        [f"ckpt_path={ck['good']}", "target_errors=0"],
        [f"ckpt_path={ck['good']}", "burn_in=-1"],
        [f"ckpt_path={ck['good']}", "threads=0"],
        [f"ckpt_path={ck['good']}", "mode=sometimes"],
        [f"ckpt_path={ck['good']}", "decoder=psychic"],
        [f"ckpt_path={ck['good']}", "target_unit=word"],
        [f"ckpt_path={ck['good']}", f"output={d / 'corrupt.ckpt' / 'e.json'}"],  # under a file
        [f"ckpt_path={ck['good']}", f"output={d}"],  # a folder
        [f"ckpt_path={ck['good']}", "env=catch_ball"],  # trained on the wheel
        ["scheme=oracle"],
        ["scheme=random_code", "code.k=abc"],
        ["scheme=random_code", "env=file", f"env.path={mdp['anchors']}"],
        ["bogus_key=1"],
    ]
    cases += [
        [
            "evaluate.py",
            ["n_messages=64", "batch_size=64", *args, f"hydra.run.dir={d / f'e{i}'}"],
            {},
        ]
        for i, args in enumerate(evaluate)
    ]
    unsafe = {"TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD": "1"}  # users set it to load old pickles
    cases.append(["train.py", [f"ckpt_path={ck['payload']}"], unsafe])
    cases.append(
        ["evaluate.py", [f"ckpt_path={ck['payload']}", f"hydra.run.dir={d / 'eu'}"], unsafe]
    )
    return cases


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    cases = _cases(d)
    proc = subprocess.run(
        [sys.executable, "tests/helpers/entry_driver.py"],
        input=json.dumps([[c[0], [str(a) for a in c[1]], c[2]] for c in cases]),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=2400,  # a net, not a timing: a loaded 2-core machine took more than 900 s
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads(proc.stdout)
    return d, [(c, r) for c, r in zip(cases, results, strict=True)]


def test_every_bad_input_is_refused_with_one_error_line_and_exit_2(outcomes):
    d, pairs = outcomes
    failures = []
    for (script, args, env), result in pairs:
        shown = " ".join(a for a in args if not a.startswith(("hydra.run.dir", *TINY_TRAINING)))
        lines = [ln for ln in result["stderr"].splitlines() if ln.startswith("error")]
        hydra = "Could not override" in result["stderr"] and "bogus" in shown  # Hydra's words
        ok = result["code"] == 2 and "Traceback" not in result["stderr"] and (lines or hydra)
        if not ok:
            failures.append(
                f"{script} {shown} [{env}] -> {result['code']}: {result['stderr'][-400:]}"
            )
    assert not failures, "\n\n".join(failures)
    assert not (d / "marker").exists()  # the payload never ran


def test_the_errors_name_what_is_wrong(outcomes):
    d, pairs = outcomes
    said = {" ".join(c[1]): r["stderr"] for c, r in pairs}

    def error_for(fragment: str) -> str:
        hits = [err for args, err in said.items() if fragment in args]
        assert hits, fragment
        return hits[0]

    expected = {
        "code.k=abc": "code.k must be an integer, got 'abc'",
        "data.batch_size=2.5": "data.batch_size must be an integer, got 2.5",
        "model.net.heads=3": "model.net.heads must divide model.net.d",
        "model.net.decoder_d=34": "model.net.heads must divide model.net.decoder_d",
        "code.mu=6": "model.net.heads must divide the decoder's width 2^(code.mu + 1) = 128",
        "nan.ckpt": "non-finite weights",
        "payload.ckpt": "refused by the safe loader",
        "code.rate=1/5": "contradicts the checkpoint's code.rate",
        "seed=5": "contradicts the checkpoint's seed",
        "anchors.yaml": "aliases",
        "big.npz": "GiB",
        "blind.npz": "capacity is 0",
        "strings.json": "strings",
        "booleans.json": "booleans",
        "complex.npz": "complex",
        f"hydra.run.dir={d / 'run'}": "already holds a run",
    }
    wrong = {arg: text for arg, text in expected.items() if text not in error_for(arg)}
    assert not wrong, wrong
