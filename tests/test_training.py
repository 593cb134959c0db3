"""Training end to end: it learns, it is reproducible, and a killed run resumes."""

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import torch

from act2comm.training.run import compose_config
from tests.helpers.runs import (
    ROOT,
    console_messages,
    run_apps,
    run_python,
    tiny_checkpoint,
    train_in_process,
)

SMALL = [
    "env=lucky_wheel",
    "data.batch_size=64",
    "data.val_messages=128",
    "data.val_batch_size=64",
    "model.loss.s_in=2",
    "trainer.enable_progress_bar=false",
    "trainer.threads=1",  # tests run two trainings at once on 2 cores
]


def train(*overrides: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "train.py", *overrides],
        cwd=ROOT,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kw,
    )


def finish(proc: subprocess.Popen) -> str:
    """Wait for a training process; it must succeed. Returns its stdout."""
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return out


def tensorboard_scalars(run_dir: Path) -> dict:
    """Every scalar curve of a run as TensorBoard shows it (purged events dropped)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir / "tb" / "version_0"), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


def assert_same_run(a: Path, b: Path, curves: bool = True, ignore: tuple = ()) -> None:
    """Two run folders end in the same state: every tensor of the checkpoint (weights,
    optimizers with Lookahead's slow weights, slots, generators), the loops' counters, and
    the logged curves; dict keys in ``ignore`` are not compared."""
    x = torch.load(a / "checkpoints" / "last.ckpt", weights_only=True)
    y = torch.load(b / "checkpoints" / "last.ckpt", weights_only=True)

    def same(u, v, where):
        if torch.is_tensor(u):
            assert torch.equal(u, v), where
        elif isinstance(u, dict):
            assert u.keys() - set(ignore) == v.keys() - set(ignore), where
            for key in u.keys() - set(ignore):
                same(u[key], v[key], f"{where}.{key}")
        elif isinstance(u, list | tuple):
            assert len(u) == len(v), where
            for i, (p, q) in enumerate(zip(u, v, strict=True)):
                same(p, q, f"{where}[{i}]")
        else:
            assert u == v, where

    for key in ("state_dict", "optimizer_states", "MessageDataModule", "lam_now", "global_step"):
        same(x[key], y[key], key)
    files = [sorted(p.name for p in (r / "checkpoints").iterdir()) for r in (a, b)]
    assert files[0] == files[1] == ["best.ckpt", "last.ckpt"], files  # no best-v1.ckpt
    best = [torch.load(r / "checkpoints" / "best.ckpt", weights_only=True) for r in (a, b)]
    assert best[0]["validation"] == best[1]["validation"]  # the same validation chose it
    same(
        x["loops"]["fit_loop"]["epoch_loop.batch_progress"],
        y["loops"]["fit_loop"]["epoch_loop.batch_progress"],
        "batch_progress",
    )
    if curves:
        sa, sb = tensorboard_scalars(a), tensorboard_scalars(b)
        train_and_val = [t for t in sa if not t.startswith("hp/")]
        assert train_and_val and all(sa[t] == sb[t] for t in train_and_val)


def kill_after_checkpoint(run_dir: Path, proc: subprocess.Popen, at_least: int) -> int:
    """SIGKILL ``proc`` once its last.ckpt holds at least ``at_least`` iterations."""
    last = run_dir / "checkpoints" / "last.ckpt"
    deadline, done = time.time() + 300, 0
    while done < at_least and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
        if last.exists():
            done = int(torch.load(last, weights_only=True)["state_dict"]["iteration"])
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert done >= at_least, proc.stderr.read()
    return done


@pytest.mark.slow
@pytest.mark.parametrize(
    "config",
    [
        [*SMALL, "val_every=4", "seed=3"],
        [
            "+experiment=paper/ball_p02",
            "data.batch_size=32",
            "data.val_messages=64",
            "data.val_batch_size=64",
            "model.loss.s_in=2",
            "val_every=4",
            "trainer.enable_progress_bar=false",
            "trainer.threads=1",
        ],
    ],
    ids=["wheel", "ball_p02"],
)
def test_a_killed_run_resumed_from_its_checkpoint_alone_ends_bit_identical(tmp_path, config):
    """kill -9 between validations (last.ckpt every batch here), resume with ckpt_path= alone:
    the same final state and curves as the run never stopped."""
    whole = train(*config, "iterations=12", f"hydra.run.dir={tmp_path / 'whole'}")
    killed = train(
        *config, "iterations=12", "checkpoint_minutes=1e-6", f"hydra.run.dir={tmp_path / 'cut'}"
    )
    done = kill_after_checkpoint(tmp_path / "cut", killed, at_least=5)
    assert done < 12
    resumed = train(f"ckpt_path={tmp_path / 'cut' / 'checkpoints' / 'last.ckpt'}")
    assert f"run folder {tmp_path / 'cut'}" in finish(resumed)  # the run's own folder
    finish(whole)
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


@pytest.mark.slow
@pytest.mark.parametrize("at", [5, 4], ids=["plain_iteration", "validating_iteration"])
def test_a_run_killed_right_after_its_checkpoint_callback_resumes_with_every_curve_point(
    tmp_path, at
):
    """The kill lands where Lightning has yet to log iteration ``at``'s metrics (and run its
    validation, at 4): a last.ckpt of that iteration written there left the resumed run
    without those points (the resume purges the events after it and skips its validation)."""
    config = [*SMALL, "val_every=4", "seed=3", "iterations=8"]
    whole = train(*config, f"hydra.run.dir={tmp_path / 'whole'}")
    killed = subprocess.run(
        [
            sys.executable,
            "tests/helpers/killed_at.py",
            *config,
            "checkpoint_minutes=1e-6",
            f"hydra.run.dir={tmp_path / 'cut'}",
        ],
        cwd=ROOT,
        env={**os.environ, "KILL_AT": str(at)},
        capture_output=True,
        text=True,
    )
    assert killed.returncode == 9, killed.stderr
    finish(train(f"ckpt_path={tmp_path / 'cut' / 'checkpoints' / 'last.ckpt'}"))
    finish(whole)
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


def test_a_finished_run_extended_to_more_iterations_is_the_longer_run(tmp_path):
    """... also after its folder was moved: best.ckpt still counts the validations run
    before the move (Lightning's ModelCheckpoint forgets them when the dirpath changed)."""
    train_in_process(tmp_path / "whole", *SMALL, "iterations=8", "val_every=2")
    train_in_process(tmp_path / "short", *SMALL, "iterations=4", "val_every=2")
    shutil.move(tmp_path / "short", tmp_path / "ext")
    last = tmp_path / "ext" / "checkpoints" / "last.ckpt"
    train_in_process(tmp_path / "ext", f"ckpt_path={last}", "iterations=8")
    assert_same_run(tmp_path / "whole", tmp_path / "ext")


def test_a_finished_run_given_a_decoder_only_tail_is_the_run_with_that_limit(tmp_path):
    """model.tail.encoder_iterations (and tail_optimizer) may be set on resume where it does not
    reach into the iterations already run; one that does is refused. tail_optimizer=fresh:
    the decoder's optimizer counts only the tail's steps."""
    tail = ["model.tail.encoder_iterations=4", "model.tail.optimizer=fresh", "iterations=8"]
    train_in_process(tmp_path / "whole", *SMALL, *tail, "val_every=4")
    train_in_process(tmp_path / "ext", *SMALL, "iterations=4", "val_every=4")
    last = f"ckpt_path={tmp_path / 'ext' / 'checkpoints' / 'last.ckpt'}"
    early = run_python("train.py", last, "model.tail.encoder_iterations=3", "iterations=8")
    assert early.returncode == 2 and "contradicts" in early.stderr  # the refusal's exit code
    train_in_process(tmp_path / "ext", last, *tail)
    # initial_lr: the key LambdaLR adds to a param group when built, which the optimizer
    # state of a run first built without schedulers does not hold; the rates ("lr") match
    assert_same_run(tmp_path / "whole", tmp_path / "ext", curves=False, ignore=("initial_lr",))
    ckpt = torch.load(tmp_path / "whole" / "checkpoints" / "last.ckpt", weights_only=True)
    decoder = ckpt["optimizer_states"][2]  # 4 tail iterations of 2 decoder steps
    assert decoder["inner_steps"] == 8 and len(decoder["inner"]["state"]) > 0
    # the curves the decoder-only phase logs (Lightning repeats a step metric's last value
    # in the steps that do not log it, so the encoder's curves differ after the resume)
    whole_tb, ext_tb = (
        tensorboard_scalars(tmp_path / "whole"),
        tensorboard_scalars(tmp_path / "ext"),
    )
    for tag in ("train/decoder_loss", "train/ber", "train/reward", "val/ber", "val/reward"):
        assert whole_tb[tag] == ext_tb[tag] and len(whole_tb[tag]) in (2, 8), tag


@pytest.mark.slow
def test_sigterm_stops_after_the_iteration_saves_and_resumes_exactly(tmp_path):
    """SIGTERM after the first validation (iteration 10) of a run planned for 300 iterations;
    the resume, cut to the 30 iterations of the run it is compared with, ends as that run."""
    whole = train(*SMALL, "iterations=30", "val_every=10", f"hydra.run.dir={tmp_path / 'whole'}")
    stopped = train(*SMALL, "iterations=300", "val_every=10", f"hydra.run.dir={tmp_path / 'cut'}")
    kill_after = tmp_path / "cut" / "checkpoints" / "best.ckpt"
    while not kill_after.exists() and stopped.poll() is None:
        time.sleep(0.05)
    stopped.send_signal(signal.SIGTERM)
    out, err = stopped.communicate(timeout=300)
    assert stopped.returncode == 130, err
    assert "; resume with: python train.py ckpt_path=" in err
    last = tmp_path / "cut" / "checkpoints" / "last.ckpt"
    assert 10 <= int(torch.load(last, weights_only=True)["state_dict"]["iteration"]) < 30
    finish(train(f"ckpt_path={last}", "iterations=30"))
    finish(whole)
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


def test_short_training_on_the_noiseless_ball_learns(tmp_path, capfd):
    """Catch the Ball p = 0, R = 1/5, lambda = 0: validation BER falls far below 0.5."""
    with console_messages() as logged:
        metrics = train_in_process(
            tmp_path,
            "env=catch_ball",
            "env.p=0",
            "code.rate=1/5",
            "model.control.lam=0",
            "iterations=40",
            "val_every=40",
            "data.batch_size=256",
            "data.val_messages=1024",
            "data.val_batch_size=512",
            "model.loss.s_in=5",
            "model.optim.lr_encoder=3e-3",
            "model.optim.lr_decoder=3e-3",
            "model.optim.lr_critic=3e-3",
            "trainer.enable_progress_bar=false",
        )
    out, err = capfd.readouterr()
    out += "\n".join(logged)  # what the app's console prints of the log
    assert metrics["val/ber"] < 0.2, metrics
    assert "Tip:" not in out + err and "max_steps=" not in out + err  # Lightning's noise
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))  # TensorBoard scalars


def test_same_seed_same_run(tmp_path):
    finals = []
    for name in ("a", "b"):
        proc = train(
            *SMALL, "iterations=3", "val_every=3", "seed=7", f"hydra.run.dir={tmp_path / name}"
        )
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        ckpt = torch.load(tmp_path / name / "checkpoints" / "last.ckpt", weights_only=True)
        finals.append((out.split("done: ")[1].split("; run folder")[0], ckpt["state_dict"]))
    assert finals[0][0] == finals[1][0]  # the same printed validation metrics
    for key, value in finals[0][1].items():
        assert torch.equal(value, finals[1][1][key]), key


def test_a_nonfinite_loss_stops_the_run_after_saving(tmp_path):
    from types import SimpleNamespace

    import pytest

    from act2comm.errors import Act2CommError
    from act2comm.training.run import build, compose_config

    module, _ = build(compose_config())
    saved = []
    module._trainer = SimpleNamespace(
        default_root_dir=str(tmp_path),
        save_checkpoint=lambda path, **kw: saved.append(path),
        strategy=SimpleNamespace(reduce_boolean_decision=lambda decision, all: decision),
    )
    with pytest.raises(Act2CommError, match="encoder loss is nan at iteration 0"):
        module._step(None, torch.tensor(float("nan")), "encoder")
    assert saved == [f"{tmp_path}/nonfinite.ckpt"]


def test_cosine_schedule_and_what_tensorboard_gets(tmp_path):
    """The cosine schedule ends each rate at its floor; TensorBoard gets the f_U and message
    figures and the HParams summary with the final metrics."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ckpt = tiny_checkpoint(
        tmp_path,
        "iterations=4",
        "val_every=4",
        "model.optim.schedule=cosine",
        "model.optim.min_ratio=0.1",
    )
    state = torch.load(ckpt, weights_only=True)
    lrs = [o["inner"]["param_groups"][0]["lr"] for o in state["optimizer_states"]]
    assert lrs == [pytest.approx(1e-4)] * 3  # 0.1 of 1e-3 after the whole budget
    assert len(state["lr_schedulers"]) == 3
    images, scalars, plugins = set(), set(), set()
    for events in (tmp_path / "tb").rglob("events.out.tfevents.*"):
        acc = EventAccumulator(str(events))
        acc.Reload()
        images |= set(acc.Tags()["images"])
        scalars |= set(acc.Tags()["scalars"])
        if "hp/ber" in acc.Tags()["scalars"]:
            plugins |= set(acc.PluginTagToContent("hparams"))
    assert {"val/policy", "val/message"} <= images
    assert {"hp/ber", "hp/bler", "hp/reward", "hp/rate"} <= scalars
    assert "_hparams_/session_start_info" in plugins


@pytest.mark.slow
def test_ddp_on_two_cpu_processes_keeps_ranks_in_step(tmp_path):
    """gloo DDP: identical parameters on both ranks after training, different messages per
    rank, and the torchmetrics BER equal to the BER pooled over both ranks' messages."""
    import json

    out = tmp_path / "ddp.json"
    proc = subprocess.run(
        [
            sys.executable,
            "tests/helpers/ddp_check.py",
            str(out),
            "iterations=3",
            "data.batch_size=64",
            "model.loss.s_in=2",
            "trainer.enable_progress_bar=false",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(out.read_text())
    (sum0, sq0, msg0, _), (sum1, sq1, msg1, _) = result["ranks"]
    assert (sum0, sq0) == (sum1, sq1)  # the same weights, bit for bit
    assert msg0 != msg1  # each rank drew its own messages
    assert result["torchmetrics_ber"] == pytest.approx(result["pooled_ber"], rel=1e-6)
    assert result["rank_bers"][0] != result["rank_bers"][1]


@pytest.mark.slow
def test_the_train_app_runs_ddp_on_two_cpu_processes(tmp_path):
    """python train.py trainer=ddp: the second process starts in the run folder the first
    has begun (no "already holds a run"), the validation reward is reduced over the ranks,
    both checkpoints are written and the processes exit cleanly."""
    out = finish(
        train(*SMALL, "trainer=ddp", "iterations=2", "val_every=2", f"hydra.run.dir={tmp_path}")
    )
    assert "done: iterations = 2" in out
    assert {p.name for p in (tmp_path / "checkpoints").iterdir()} == {"best.ckpt", "last.ckpt"}


def test_the_final_unlogged_validation_leaves_the_run_s_own_validation_record():
    """The validation that ends a run off val_every reports the final weights (val/* in the
    callback metrics) and leaves the module's last validation and best-met record, what a
    later decoder-only tail decides on, as the run's own validations left them."""
    import lightning as L

    from act2comm.training.run import build, compose_config, validate_unlogged

    module, data = build(compose_config(*SMALL, "model.tail.start=best_met"))
    trainer = L.Trainer(
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    last = {"iteration": 4, "ber": 0.25, "reward": 0.0, "reward_level": None}
    last |= {"meets_reward": True, "score": 0.25}
    module.validation, module.tail.best = dict(last), {"iteration": 4, "ber": 0.25}
    validate_unlogged(trainer, module, data)
    assert 0.0 <= float(trainer.callback_metrics["val/ber"]) <= 1.0
    assert module.validation == last and module.tail.best == {"iteration": 4, "ber": 0.25}


@pytest.mark.slow
def test_a_finished_ddp_run_extended_to_more_iterations_is_the_longer_run(tmp_path):
    """A DDP run whose budget ends off val_every validates once more before its last save;
    extended with ckpt_path= and a larger budget it is the DDP run that had it from the
    start (every rank's streams as they were)."""
    ddp = [*SMALL, "trainer=ddp", "val_every=4"]
    whole = train(*ddp, "iterations=6", f"hydra.run.dir={tmp_path / 'whole'}")
    finish(train(*ddp, "iterations=3", f"hydra.run.dir={tmp_path / 'ext'}"))
    finish(train(f"ckpt_path={tmp_path / 'ext' / 'checkpoints' / 'last.ckpt'}", "iterations=6"))
    finish(whole)
    assert_same_run(tmp_path / "whole", tmp_path / "ext")


@pytest.mark.slow
def test_a_ddp_run_whose_second_process_alone_gets_sigterm_stops_and_resumes_exactly(tmp_path):
    """Every rank stops (and saves, a save ending in a barrier) when one rank is asked to (a
    rank that stopped alone left the other waiting in the next collective), and the resume
    ends as the run never stopped: each rank resumes its own slots and channel noise."""
    run = [*SMALL, "trainer=ddp", "val_every=10"]
    whole = train(*run, "iterations=30", f"hydra.run.dir={tmp_path / 'whole'}")
    stopped = train(*run, "iterations=300", f"hydra.run.dir={tmp_path / 'cut'}")
    first_validation, deadline = tmp_path / "cut" / "checkpoints" / "best.ckpt", time.time() + 300
    while not first_validation.exists() and stopped.poll() is None and time.time() < deadline:
        time.sleep(0.05)  # at iteration 10
    ranks = subprocess.run(
        ["pgrep", "-P", str(stopped.pid)], capture_output=True, text=True
    ).stdout.split()
    assert len(ranks) == 1, ranks  # rank 1: the process rank 0 started
    os.kill(int(ranks[0]), signal.SIGTERM)
    try:
        _, err = stopped.communicate(timeout=300)
    except subprocess.TimeoutExpired:  # a rank left waiting never ends by itself
        for pid in (int(ranks[0]), stopped.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        raise
    assert stopped.returncode == 130, err
    last = tmp_path / "cut" / "checkpoints" / "last.ckpt"
    assert 10 <= int(torch.load(last, weights_only=True)["state_dict"]["iteration"]) < 30
    finish(train(f"ckpt_path={last}", "iterations=30"))
    finish(whole)
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


def test_a_gymnasium_frozen_lake_trains_and_evaluates(tmp_path):
    from act2comm.evaluation.report import format_table
    from act2comm.evaluation.runs import run_checkpoint

    ckpt = tiny_checkpoint(tmp_path, "env=gym", "env.id=FrozenLake-v1", "code.rate=1/5")
    # evaluate.py ckpt_path=... n_messages=200, the rest its defaults (conf/evaluate.yaml)
    report = run_checkpoint(str(ckpt), 200, 4096, 0, "continuous", "neural")
    assert "gym:FrozenLake-v1" in format_table(report)


def test_the_union_bound_search_trains_without_a_critic(tmp_path):
    """encoder_loss=search: no critic steps (1 + decoder_steps optimizer steps per
    iteration, decoder_steps alone after encoder_iterations), the bound J falls, the code
    learns, and no scheduler steps without its optimizer (PyTorch warns if one does)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        metrics = train_in_process(
            tmp_path,
            *SMALL,
            "code.k=6",
            "model.loss.encoder=search",
            "model.optim.decoder_steps=3",
            "model.optim.lr_encoder=3e-3",
            "model.optim.lr_decoder=3e-3",
            "data.batch_size=128",
            "iterations=40",
            "model.tail.encoder_iterations=32",
            "val_every=40",
        )
    warned = [str(w.message) for w in caught]
    assert not [w for w in warned if "lr_scheduler.step()" in w], warned
    assert metrics["val/ber"] < 0.2, metrics
    ckpt = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=True)
    assert ckpt["global_step"] == 32 * 4 + 8 * 3 and int(ckpt["state_dict"]["iteration"]) == 40
    scalars = {}
    for events in (tmp_path / "tb").rglob("events.out.tfevents.*"):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        scalars |= {tag: [e.value for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}
    assert "train/critic_loss" not in scalars
    J = scalars["train/J"]
    assert sum(J[-5:]) < 0.2 * sum(J[:5])


def test_after_encoder_iterations_only_the_decoder_trains(tmp_path):
    def run(name, *extra):
        train_in_process(tmp_path / name, *SMALL, "val_every=3", *extra)
        return torch.load(tmp_path / name / "checkpoints" / "last.ckpt", weights_only=True)

    first = run("a", "iterations=3")
    later = run("b", "iterations=6", "model.tail.encoder_iterations=3")
    assert later["global_step"] == 3 * (2 + 1 + 2) + 3 * 2  # s_in = 2 critic steps, then none
    lrs = [o["inner"]["param_groups"][0]["lr"] for o in later["optimizer_states"]]
    assert lrs == [1e-3, 1e-3, pytest.approx(5e-5)]  # the decoder's decays to lr_min_ratio
    weights = first["state_dict"]
    for key, value in later["state_dict"].items():
        if key.startswith(("encoder.", "critic.")):  # frozen after iteration 3
            assert torch.equal(value, weights[key]), key
    assert any(
        not torch.equal(v, weights[k])
        for k, v in later["state_dict"].items()
        if k.startswith("decoder.")
    )


def test_encoder_init_simplex_plays_the_code_and_the_decoder_learns_it(tmp_path):
    """model.init.code=simplex with model.tail.encoder_iterations=0: every played action is the
    simplex code's, and the decoder alone learns to decode it."""
    from act2comm.coder.build import problem_from_config
    from act2comm.coder.system import message_blocks, transmit
    from act2comm.coder.warm_start import codewords, simplex_code
    from act2comm.schemes.stored import stored_config
    from act2comm.training.module import Act2CommModule

    with console_messages() as logged:
        metrics = train_in_process(
            tmp_path,
            *SMALL,
            "code.k=6",
            "model.init.code=simplex",
            "model.tail.encoder_iterations=0",
            "model.init.steps=100",
            "model.optim.lr_encoder=3e-3",
            "model.optim.lr_decoder=3e-3",
            "model.optim.decoder_steps=4",
            "data.batch_size=128",
            "iterations=60",
            "val_every=60",
        )
    assert "model.init.code=simplex: 100.0000% of the codeword entries agree" in "\n".join(logged)
    assert metrics["val/ber"] < 0.1, metrics
    ckpt = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=True)
    config = stored_config(ckpt)
    module = Act2CommModule(config, problem_from_config(config.env, config.code))
    module.load_state_dict(ckpt["state_dict"])
    gen = torch.Generator().manual_seed(3)
    bits = torch.randint(0, 2, (512, 6), generator=gen)
    s0 = torch.randint(0, module.mdp.n_states, (512,), generator=gen)
    sent = transmit(module.encoder, module.channel, message_blocks(bits, module.spec), s0, gen)
    starts = sent.states[:, :: module.spec.steps_per_round][:, : module.spec.rounds]
    code = simplex_code(module.spec, 3)
    assert torch.equal(sent.actions, codewords(bits, starts, code, module.spec)[:, 0])


BAD_INIT = ["model.init.code=hamming", "model.init.steps=0", "env=catch_ball"]


@pytest.fixture(scope="module")
def bad_init_runs(tmp_path_factory):
    """train.py with each of BAD_INIT, the three command lines run in one process."""
    commands = []
    for override in BAD_INIT:
        small = [o for o in SMALL if not o.startswith("env=")] + ["env=lucky_wheel"] * (
            not override.startswith("env=")
        )
        commands.append(
            [
                "train.py",
                *small,
                "model.init.code=simplex",
                override,
                "iterations=1",
                f"hydra.run.dir={tmp_path_factory.mktemp('bad_init')}",
            ]
        )
    return dict(zip(BAD_INIT, run_apps(*commands), strict=True))


@pytest.mark.parametrize("override", BAD_INIT)
def test_encoder_init_bad_config_is_one_error_line(bad_init_runs, override):
    proc = bad_init_runs[override]
    err = proc.stderr
    assert proc.returncode == 2, err
    assert err.strip().splitlines()[-1].startswith("error: model.")


def test_best_ckpt_is_the_lowest_validation_ber_among_those_that_meet_the_reward(tmp_path):
    """val/select: the validation BER where the reward meets code.min_reward within 0.02,
    1 + BER where it does not; best.ckpt holds the lowest, and the evaluator says so."""
    from act2comm.evaluation.runs import run_checkpoint
    from act2comm.training.module import selection

    assert selection(3, 0.1, 1.49, 1.5)["score"] == 0.1  # within 0.02 of V
    assert selection(3, 0.1, 1.47, 1.5) == {
        "iteration": 3,
        "ber": 0.1,
        "reward": 1.47,
        "reward_level": 1.5,
        "meets_reward": False,
        "score": 1.1,
    }
    assert selection(3, 0.1, -5.0, None)["score"] == 0.1  # no level: the BER
    train_in_process(
        tmp_path,
        *SMALL,
        "code.target=capacity",
        "code.min_reward=1.5",
        "model.control.lam=1",
        "iterations=8",
        "val_every=2",
    )
    scores = [value for _, value in tensorboard_scalars(tmp_path)["val/select"]]
    rewards = [value for _, value in tensorboard_scalars(tmp_path)["val/reward"]]
    bers = [value for _, value in tensorboard_scalars(tmp_path)["val/ber"]]
    assert len(scores) == 4
    for score, reward, ber in zip(scores, rewards, bers, strict=True):
        assert score == pytest.approx(ber if reward >= 1.48 else 1 + ber, abs=1e-6)
    best = torch.load(tmp_path / "checkpoints" / "best.ckpt", weights_only=True)["validation"]
    assert best["score"] == pytest.approx(min(scores), abs=1e-6)
    assert best["iteration"] == 2 * (1 + scores.index(min(scores)))
    report = run_checkpoint(
        str(tmp_path / "checkpoints" / "best.ckpt"), 64, 64, 5, "continuous", "neural"
    )
    assert report["checkpoint"]["validation"] == best
    assert report["checkpoint"]["chosen_by"].startswith("best.ckpt: the lowest validation BER")
    last = run_checkpoint(
        str(tmp_path / "checkpoints" / "last.ckpt"), 64, 64, 5, "continuous", "neural"
    )
    assert last["checkpoint"]["validation"]["iteration"] == 8
    assert last["checkpoint"]["chosen_by"].startswith("the weights the checkpoint holds")


def test_a_searched_code_run_stops_at_the_first_validation_below_stop_below(tmp_path, capfd):
    """model.init.code=random_code with model.init.search fits the searched code (here the trade-off
    recipe's form on the Lucky Wheel: mu = 6, one code per start state, start_pairs); with
    callbacks.stop_below above every possible val/select (1 + BER < 2) the run ends at its
    first validation. The expected wall time is printed after iterations 3-5 and again after
    that validation, counting the minutes the search and fit took."""
    with console_messages() as logged:
        metrics = train_in_process(
            tmp_path,
            *SMALL,
            "code.target=capacity",
            "code.min_reward=1.5",
            "code.rate=1/5",
            "model.init.code=random_code",
            "model.init.search=40",
            "model.init.restarts=2",
            "model.init.draws=2",
            "model.init.steps=5",
            "model.loss.encoder=search",
            "model.search.anchor=1",
            "model.search.messages=2",
            "callbacks.stop_below=2.0",
            "model.net.start_feedback=true",
            "model.init.by_start=true",
            "code.mu=6",
            "model.net.decoder_input=start_pairs",
            "iterations=12",
            "val_every=6",
        )
    out, err = capfd.readouterr()
    out += "\n".join(logged)  # what the app's console prints of the log
    assert "flips), then one per start state, then fitting" in out + err
    assert metrics["iterations"] == 6  # the app's "done: ... iterations = 6"
    estimates = [line for line in (out + err).splitlines() if "expected wall time" in line]
    assert len(estimates) == 2, out + err
    assert "7 iterations at" in estimates[0] and "rate of iterations 3-5" in estimates[0]
    assert "6 iterations at" in estimates[1] and "rate of iterations 3-6" in estimates[1]
    assert len(tensorboard_scalars(tmp_path)["val/select"]) == 1
    last = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=True)
    assert int(last["state_dict"]["iteration"]) == 6
    assert last["state_dict"]["decoder.head.weight"].shape == (64, 128)  # 2^mu x 2^(mu+1)


def test_validation_slots_send_the_evaluator_s_burn_in_before_they_count():
    """Validation, like the evaluator, counts the long-run regime: its slots first send
    the burn-in messages of the target policy, so they no longer all start in s_0."""
    from types import SimpleNamespace

    from act2comm.training.run import build, compose_config

    config = compose_config(
        "env=erratic_robot",
        "code.target=capacity",
        "code.min_reward=0.45",
        "code.rate=1/2",
        "data.val_batch_size=256",
    )
    module, data = build(config)
    module._trainer = SimpleNamespace(datamodule=data)
    assert module._val_burn_in() == module.mdp.burn_in_messages(module.target.numpy(), 24) == 2
    module.on_validation_epoch_start()
    assert data.val_slots.shape == (256,)
    assert (data.val_slots != module.mdp.initial_state).float().mean() > 0.2


def test_ddp_ranks_validate_with_their_own_noise_and_an_even_share_of_the_messages():
    """Under DDP each rank validates its share of the messages from slots of its own; the
    ranks' validation noise is independent (rank 0's is a single process's), and a set of
    validation messages that does not split evenly is refused (Lightning's sampler would
    count some twice). The ranks' channel streams are offset at fit only: the validation
    that ends a run off ``val_every`` used to offset rank 1's again before last.ckpt saved
    it, so extending that run drew other noise than the longer run."""
    from types import SimpleNamespace

    from act2comm.errors import ConfigError
    from act2comm.training.run import build, compose_config

    module, data = build(compose_config("env=lucky_wheel", "data.val_messages=64"))
    first = []
    for rank in (0, 1, 0):
        data.trainer = SimpleNamespace(global_rank=rank, world_size=2)
        data.start_validation(module.encoder, 0)
        first.append(torch.rand(4, generator=data.val_generator))
    assert torch.equal(first[0], first[2]) and not torch.equal(first[0], first[1])
    data.trainer = None
    data.start_validation(module.encoder, 0)  # one process: rank 0's stream
    assert torch.equal(torch.rand(4, generator=data.val_generator), first[0])
    data.trainer = SimpleNamespace(global_rank=0, world_size=3)
    with pytest.raises(ConfigError, match="multiple of the 3 DDP processes"):
        data.setup("fit")
    data.trainer = SimpleNamespace(global_rank=1, world_size=2)
    before = data.channel_generator.get_state()
    data.setup("validate")  # the final validation of a run: the streams it saves stay as they were
    assert torch.equal(data.channel_generator.get_state(), before)
    data.setup("fit")
    assert not torch.equal(data.channel_generator.get_state(), before)


def test_a_ddp_rank_resumes_its_own_streams_and_a_new_rank_moves_off_rank_0_s():
    """A checkpoint of two ranks: each rank loads its own slots and channel generator; a third
    rank (a resume on more processes) gets rank 0's slots and a stream offset from rank 0's,
    unlike the others'."""
    from types import SimpleNamespace

    from act2comm.training.run import build, compose_config

    _, data = build(compose_config("env=lucky_wheel", "data.batch_size=8"))
    gens = [torch.Generator().manual_seed(s) for s in (1, 2)]
    slots = torch.tensor([[0] * 8, [1] * 8])
    state = {
        "slots": slots[0],
        "iterations_done": 5,
        "channel_generator": gens[0].get_state(),
        "rank_slots": slots,
        "rank_channel_generators": torch.stack([g.get_state() for g in gens]),
    }
    draws = []
    for rank, own in ((0, 0), (1, 1), (2, 0)):  # the slots each rank resumes with
        data.trainer = SimpleNamespace(global_rank=rank, world_size=3)
        data.load_state_dict(state)
        assert data.iterations_done == 5
        assert torch.equal(data.slots, slots[own])
        draws.append(torch.rand(4, generator=data.channel_generator))
    for rank, seed in ((0, 1), (1, 2)):
        assert torch.equal(
            draws[rank], torch.rand(4, generator=torch.Generator().manual_seed(seed))
        )
    assert not torch.equal(draws[2], draws[0]) and not torch.equal(draws[2], draws[1])


def test_a_moved_run_folder_keeps_its_best_score(tmp_path):
    """Lightning drops the best score when the checkpoint's dirpath is not this run's (and
    then overwrites best.ckpt with the next validation, however bad); BestCheckpoint keeps
    it where the folder holds best.ckpt, and says so where it does not."""
    from act2comm.training.callbacks import BestCheckpoint

    moved = tmp_path / "moved" / "checkpoints"
    moved.mkdir(parents=True)
    saved = {
        "dirpath": str(tmp_path / "old" / "checkpoints"),
        "best_model_score": torch.tensor(0.0185),
        "best_model_path": str(tmp_path / "old" / "checkpoints" / "best.ckpt"),
        "kth_best_model_path": str(tmp_path / "old" / "checkpoints" / "best.ckpt"),
        "kth_value": torch.tensor(0.0185),
        "best_k_models": {str(tmp_path / "old" / "checkpoints" / "best.ckpt"): 0.0185},
        "last_model_path": str(tmp_path / "old" / "checkpoints" / "last.ckpt"),
    }
    gone = BestCheckpoint(dirpath=moved, filename="best", monitor="val/select", save_last=True)
    with pytest.warns(UserWarning, match="counts only the validations from this resume on"):
        gone.load_state_dict(saved)
    assert gone.best_model_score is None and gone.best_model_path == ""
    (moved / "best.ckpt").write_bytes(b"")
    kept = BestCheckpoint(dirpath=moved, filename="best", monitor="val/select", save_last=True)
    kept.load_state_dict(saved)
    assert float(kept.best_model_score) == pytest.approx(0.0185)
    assert kept.best_model_path == str(moved / "best.ckpt")
    assert kept.last_model_path == str(moved / "last.ckpt")


def test_the_tail_starts_from_the_best_code_that_met_the_reward_level():
    """model.tail.start=best_met: validations that meet V keep the best networks; where the last
    one before the tail missed V, the tail starts from them with a fresh decoder optimizer;
    where it met V, nothing moves."""
    from act2comm.training.lookahead import Lookahead
    from act2comm.training.run import build, compose_config

    config = compose_config(
        "env=catch_ball",
        "code.k=6",
        "code.rate=1/2",
        "code.target=capacity",
        "code.min_reward=1.0",
        "model.tail.start=best_met",
        "model.tail.encoder_iterations=4",
    )
    module, _ = build(config)
    nets = (module.encoder, module.decoder)

    def weights():
        return [{k: v.clone() for k, v in net.state_dict().items()} for net in nets]

    def same(xs, ys):
        return all(torch.equal(x[k], y[k]) for x, y in zip(xs, ys, strict=True) for k in x)

    def move():
        with torch.no_grad():
            for net in nets:
                for p in net.parameters():
                    p.add_(0.5)

    met = {"iteration": 2, "ber": 0.1, "reward": 1.01, "meets_reward": True}
    module.validation = met
    module.tail.keep(module.validation, *nets)
    kept = weights()
    move()
    module.validation = {**met, "iteration": 3, "ber": 0.2}  # met, but worse: not kept
    module.tail.keep(module.validation, *nets)
    module.validation = {**met, "iteration": 4, "ber": 0.05, "reward": 0.9, "meets_reward": False}
    module.tail.keep(module.validation, *nets)  # better, but missed V: not kept
    assert module.tail.best["iteration"] == 2
    opt = Lookahead(torch.optim.Adam(module.decoder.parameters()))
    opt.slow = [p.detach().clone() for p in module.decoder.parameters()]
    module.tail.restore(module.validation, *nets, opt)
    assert same(weights(), kept)
    assert opt.slow is None  # the decoder's optimizer starts anew
    module.validation = {**met, "iteration": 4}  # the last validation met V
    move()
    before = weights()
    module.tail.restore(module.validation, *nets, opt)
    assert same(weights(), before)


def test_an_encoder_with_start_feedback_learns_a_code_per_start_state():
    """start_feedback puts the message's start state into C^(1), so even the first round's
    rules can depend on the round's start: fitted to a code whose rules differ by start
    state, the encoder plays it from every start, and the same code read from start 0 alone
    is not what it plays."""
    from act2comm.coder.system import message_blocks, transmit
    from act2comm.coder.warm_start import codewords, fit_to_code
    from act2comm.training.run import build, compose_config

    config = compose_config(
        "env=lucky_wheel",
        "code.k=6",
        "code.rate=1/2",
        "model.net.start_feedback=true",
        "model.net.state_repr=onehot",
    )
    module, _ = build(config)
    spec, enc = module.spec, module.encoder
    code = torch.randint(0, 2, (1, 3, 8, 3, 6), generator=torch.Generator().manual_seed(0))
    code = code.expand(spec.rounds, -1, -1, -1, -1).clone()
    adam = torch.optim.Adam(enc.parameters(), lr=3e-3)
    agreement = fit_to_code(enc, module.channel, code, 400, 256, 1, adam, 3e-3)
    assert agreement > 0.97
    gen = torch.Generator().manual_seed(2)
    bits = torch.randint(0, 2, (512, 6), generator=gen)
    s0 = torch.randint(0, 3, (512,), generator=gen)
    sent = transmit(enc, module.channel, message_blocks(bits, spec), s0, gen)
    torch.testing.assert_close(sent.feedback[:, 0], enc.first_feedback(s0))
    starts = sent.states[:, :: spec.steps_per_round][:, : spec.rounds]
    rows, steps = torch.arange(512)[:, None], torch.arange(spec.n)[None]

    def agree(rules):  # the share of played actions that are the rules' at the state met
        return float((sent.actions == rules[rows, sent.states[:, :-1], steps]).float().mean())

    assert agree(codewords(bits, starts, code, spec)) > 0.97
    assert agree(codewords(bits, torch.zeros_like(starts), code, spec)) < 0.8


@pytest.mark.parametrize(
    "env, mu, per_start, decoder_input",
    [
        ("lucky_wheel", 6, True, "start_pairs"),
        ("catch_ball", 3, False, "pairs"),
        ("erratic_robot", 3, False, "pairs"),
    ],
)
def test_the_tradeoff_recipe_takes_codes_per_start_at_mu_6_on_an_mdp_of_few_states(
    env, mu, per_start, decoder_input
):
    """${small_mdp:...}: the Lucky Wheel's 3 states get mu = 6 and codes per start state, the
    larger MDPs mu = 3 and one round code; an explicit override still wins."""
    config = compose_config("+experiment=tradeoff", f"env={env}", "code.rate=1/4")
    model = config.model
    assert config.code.mu == mu
    assert model.init.by_start is model.net.start_feedback is per_start
    assert model.net.decoder_input == decoder_input
    assert model.init.restarts == (2 if per_start else 8)
    assert compose_config("+experiment=tradeoff", f"env={env}", "code.mu=4").code.mu == 4


@pytest.mark.parametrize(
    "env, steps",
    [
        (("env=erratic_robot",), 1000),  # 5 actions: the paper's MDPs keep their fit
        (("env=random", "env.n_states=6", "env.n_actions=10"), 1000),
        (("env=random", "env.n_states=6", "env.n_actions=11"), 2000),
    ],
)
def test_the_tradeoff_recipe_fits_twice_as_long_above_ten_actions(env, steps):
    """${many_actions:...}: 2000 fit steps above 10 actions, 1000 up to it; an explicit
    override still wins."""
    config = compose_config("+experiment=tradeoff", *env, "code.rate=1/4")
    assert config.model.init.steps == steps
    again = compose_config("+experiment=tradeoff", *env, "model.init.steps=7")
    assert again.model.init.steps == 7


@pytest.mark.parametrize("states, mu", [(128, 3), (129, 2)])
def test_the_chained_experiment_takes_two_bit_blocks_above_128_states(states, mu):
    """${many_states:...}: mu = 2 above 128 states, 3 up to it; tail-biting and its encoder."""
    env = ("env=random", f"env.n_states={states}", "env.n_actions=2", "env.n_next=2")
    config = compose_config("+experiment=chained", *env, "code.rate=1/4")
    assert config.code.mu == mu
    assert config.model.init.chain and config.model.net.previous_block
    assert not config.model.net.feedback and config.model.tail.encoder_iterations == 0


def test_a_stop_signal_before_any_save_lets_one_iteration_finish_and_be_saved(tmp_path):
    """A signal before the first iteration (or after the last save) must not end the run
    with a resume command naming a checkpoint that is missing or older than the stop."""
    import signal as signals

    import pytest

    from act2comm.training.callbacks import RunCheckpoint, RunStopped

    class Trainer:  # the parts of Lightning's Trainer a save uses
        saved = 0

        def __init__(self):
            self._checkpoint_connector = self.strategy = self

        def dump_checkpoint(self, weights_only):
            return {"state": 1}

        def save_checkpoint(self, checkpoint, path):
            self.saved += 1

        def barrier(self, name):
            pass

        def reduce_boolean_decision(self, decision, all=True):
            return decision

    callback, trainer = RunCheckpoint(tmp_path / "last.ckpt", None), Trainer()
    callback._on_signal(signals.SIGTERM, None)  # before the first batch
    callback.on_train_batch_start(trainer, None, None, 0)  # runs: nothing saved yet
    callback.on_train_batch_end(trainer, None, None, None, 0)
    assert trainer.saved == 0  # taken, written once the iteration is logged
    with pytest.raises(RunStopped):
        callback.on_train_batch_start(trainer, None, None, 1)
    assert trainer.saved == 1


def test_a_fitted_code_that_meets_the_reward_is_where_a_tail_can_start():
    """model.tail.start=best_met: the encoder fitted to a searched code of exact reward at
    the level, every sampled entry agreeing, is kept before any validation; the tail
    restores it where the last validation missed the level, and a validation that meets the
    level replaces it. A fit that missed an entry, or a code below the level, is not kept."""
    from act2comm.config import TailConfig
    from act2comm.training.strategies import DecoderTail

    class Opt:
        def reset(self):
            self.was_reset = True

    encoder, decoder, opt = torch.nn.Linear(2, 2), torch.nn.Linear(2, 1), Opt()
    for reward, agreement in ((0.9, 1.0), (1.1, 0.999)):
        tail = DecoderTail(TailConfig(encoder_iterations=4, start="best_met"))
        tail.keep_fitted(reward, 1.0, agreement, encoder, decoder)
        assert not tail.best
    tail = DecoderTail(TailConfig(encoder_iterations=4, start="best_met"))
    tail.keep_fitted(1.1, 1.0, 1.0, encoder, decoder)
    fitted = encoder.weight.detach().clone()
    with torch.no_grad():
        encoder.weight.add_(1.0)  # the encoder's steps move the code
    tail.restore({"meets_reward": False, "reward": 0.8}, encoder, decoder, opt)
    assert torch.equal(encoder.weight, fitted) and opt.was_reset
    tail.keep({"meets_reward": True, "ber": 0.01, "iteration": 50, "reward": 1.0}, encoder, decoder)
    assert tail.best["iteration"] == 50
