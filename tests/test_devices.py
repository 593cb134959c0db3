"""Networks on a GPU, the channel on the CPU (``trainer=gpu``, ``evaluate.py device=cuda``).

These machines have no GPU, so the CPU tests stand in for it: they run with torch's default
device set to ``meta`` wherever the networks work (a training iteration, a validation, a
checkpoint's scheme sending and decoding). A tensor created there without naming its device
is a meta tensor, and the first operation that mixes it with a real one fails, as a CPU
tensor mixed with a GPU one would on a GPU. What runs on the CPU by design (the channel and
its generators, the warm start's code search, the MAP decoders' kernels, Lightning's own
logging) names its device or runs with the CPU as the default. The test marked ``cuda``
trains and evaluates on a real GPU where one is visible.
"""

from __future__ import annotations

import functools
import subprocess
import sys

import pytest
import torch

import act2comm.training.module as module_file
from act2comm.evaluation.evaluate import evaluate
from act2comm.schemes.map_decoder import (
    CodebookDecoder,
    MapDecoder,
    PrefixTree,
    PrefixTreeDecoder,
)
from act2comm.schemes.neural import NeuralScheme
from act2comm.training.run import build, compose_config
from tests.helpers.runs import ROOT, fit_quietly, run_apps

SMALL = (
    "data.batch_size=16",
    "data.val_messages=32",
    "data.val_batch_size=16",
    "model.loss.s_in=2",
)


def on(device: str, f):
    @functools.wraps(f)
    def run(*args, **kwargs):
        with torch.device(device):
            return f(*args, **kwargs)

    return run


def train_on_meta(monkeypatch, *overrides: str) -> None:
    """Two iterations and two validations, the networks' work with meta as default device."""
    module, data = build(compose_config(*overrides, *SMALL))
    work = ("on_fit_start", "training_step", "on_validation_epoch_start", "validation_step")
    for name in work + ("on_validation_epoch_end",):
        monkeypatch.setattr(module, name, on("meta", getattr(module, name)))
    for name in ("log", "log_dict", "manual_backward"):  # Lightning's, not ours
        monkeypatch.setattr(module, name, on("cpu", getattr(module, name)))
    monkeypatch.setattr(module_file, "warm_start_code", on("cpu", module_file.warm_start_code))
    fit_quietly(
        module, data, 2, val_check_interval=1, check_val_every_n_epoch=None, num_sanity_val_steps=0
    )
    assert int(module.iteration) == 2 and module.validated_at == 2


@pytest.mark.parametrize(
    "overrides",
    [
        ("+experiment=wheel", "model.net.fast_path=true"),
        ("+experiment=wheel", "model.loss.encoder=search", "model.search.messages=4"),
        ("+experiment=wheel", "model.init.code=simplex", "model.net.feedback=false"),
        (
            "+experiment=robot_p02",
            "model.init.steps=2",
            "model.init.draws=2",
            "model.search.messages=2",
            "model.tail.encoder_iterations=1",
            "model.optim.schedule=cosine",
        ),
        ("+experiment=paper/ball_p02", "model.net.decoder_input=pairs"),
    ],
    ids=["critic", "search", "simplex_markov", "robot_recipe_tail", "ball_pairs"],
)
def test_an_iteration_creates_its_tensors_where_the_networks_are(monkeypatch, overrides):
    train_on_meta(monkeypatch, *overrides)


def test_the_check_catches_a_tensor_left_on_the_default_device(monkeypatch):
    """The stand-in can fail: noise drawn without naming its device breaks the iteration."""
    from act2comm.training.data import MessageDataModule

    def careless(self, *shape, device="cpu"):
        return torch.randn(*shape, generator=self.channel_generator)

    monkeypatch.setattr(MessageDataModule, "randn", careless)
    with pytest.raises((RuntimeError, NotImplementedError)):
        train_on_meta(monkeypatch, "+experiment=wheel")


@pytest.mark.parametrize("feedback", [True, False], ids=["prefix_tree", "codebook"])
def test_a_scheme_takes_and_gives_cpu_tensors_whatever_its_networks_device(monkeypatch, feedback):
    """The evaluator's loop on the CPU, the scheme's networks' work on the default device
    meta: the neural decoder and the exact MAP decoder agree with a plain CPU run."""
    config = compose_config("+experiment=wheel", f"model.net.feedback={str(feedback).lower()}")
    module, _ = build(config)
    scheme = module.scheme(seed=1)
    plain = evaluate(scheme, 64, 32, 1, "continuous", ("neural", "ml"), burn_in=1)
    for name in ("transmit", "decode", "round_rules", "codebook"):
        monkeypatch.setattr(NeuralScheme, name, on("meta", getattr(NeuralScheme, name)))
    for cls in (MapDecoder, CodebookDecoder, PrefixTreeDecoder):  # the exact decoders: CPU
        for name in ("__init__", "decode"):
            monkeypatch.setattr(cls, name, on("cpu", getattr(cls, name)))
    monkeypatch.setattr(PrefixTree, "_grow", on("meta", PrefixTree._grow))
    scheme = module.scheme(seed=1)
    checked = evaluate(scheme, 64, 32, 1, "continuous", ("neural", "ml"), burn_in=1)
    assert checked["decoders"] == plain["decoders"] and checked["reward"] == plain["reward"]


def test_a_gpu_run_without_a_gpu_is_one_error_line(tmp_path):
    """trainer=gpu and device=cuda on a machine whose torch sees no GPU: exit 2, one line."""
    if torch.cuda.is_available():
        pytest.skip("a GPU is visible")
    runs = run_apps(
        [
            "train.py",
            "+experiment=wheel",
            "trainer=gpu",
            "iterations=1",
            f"hydra.run.dir={tmp_path / 'train'}",
        ],
        [
            "evaluate.py",
            f"ckpt_path={ROOT / 'checkpoints/wheel_r13/last.ckpt'}",
            "device=cuda",
            "n_messages=8",
            f"hydra.run.dir={tmp_path / 'eval'}",
        ],
    )
    for out in runs:
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "CUDA GPU" in lines[0]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU visible")
def test_trainer_gpu_trains_and_evaluates_on_the_gpu(tmp_path):
    """Four iterations with the networks on the GPU, then the checkpoint evaluated there and
    on the CPU: the same code read by both decoders' devices."""
    run = tmp_path / "run"
    train = subprocess.run(
        [
            sys.executable,
            "train.py",
            "+experiment=wheel",
            "trainer=gpu",
            "iterations=4",
            "val_every=2",
            *SMALL,
            "trainer.enable_progress_bar=false",
            f"hydra.run.dir={run}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert train.returncode == 0, train.stderr
    from act2comm.evaluation.runs import run_checkpoint

    ckpt = str(run / "checkpoints" / "last.ckpt")
    gpu = run_checkpoint(ckpt, 256, 64, 0, "continuous", "neural", device="cuda")
    cpu = run_checkpoint(ckpt, 256, 64, 0, "continuous", "neural", device="cpu")
    assert abs(gpu["ber"] - cpu["ber"]) <= 0.05 and gpu["n_messages"] == cpu["n_messages"]
