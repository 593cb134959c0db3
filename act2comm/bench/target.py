"""Time to a target BER: ``act2comm bench target``.

The wall time and the iterations that the lambda = 0 Lucky Wheel recipe at R = 1/3 (the zoo's
``wheel_r13_search`` row: the union-bound search encoder, batch 256) needs until a validation
reads BER below ``--ber`` (2e-3), with the eager reference (``model.net.fast_path=false``, glibc's
allocator as it starts, as the reference ran) and then with the fast path (freed memory
kept, :mod:`act2comm.runtime.allocator`), in one process. Each is a whole run (validations every 50
iterations included) in a folder of its own under a temporary directory.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time

import torch
from omegaconf import OmegaConf

from act2comm.runtime.allocator import keep_freed_memory
from act2comm.training.run import compose_config, train

RECIPE = (  # conf/rows.yaml: wheel_r13_search
    "+experiment=wheel",
    "model.loss.encoder=search",
    "model.loss.bound_gamma=20",
    "model.optim.decoder_steps=4",
    "data.batch_size=256",
    "model.optim.lr_encoder=3e-3",
    "model.optim.lr_decoder=3e-3",
    "trainer.enable_progress_bar=false",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ber", type=float, default=2e-3, help="the target validation BER")
    parser.add_argument("--iterations", type=int, default=1000, help="the budget of each run")
    parser.add_argument("--output", default="results/bench/target.json")


def _run(overrides: tuple, folder: str) -> dict:
    config = OmegaConf.create(compose_config(*overrides))
    t0 = time.perf_counter()
    metrics = train(config, folder)
    return {
        "wall_s": time.perf_counter() - t0,
        "iterations": metrics["iterations"],
        "val_ber": metrics["val/ber"],
    }


def run(args) -> dict:
    overrides = (*RECIPE, f"iterations={args.iterations}", f"callbacks.stop_below={args.ber}")
    with tempfile.TemporaryDirectory() as tmp:
        eager = _run((*overrides, "model.net.fast_path=false"), f"{tmp}/eager")
        kept = keep_freed_memory()
        fast = _run(overrides, f"{tmp}/fast")
    rows = [{"path": "eager", **eager}, {"path": "fast", "allocator_kept": kept, **fast}]
    print(
        f"time to validation BER < {args.ber:g}: Lucky Wheel, lambda = 0, R = 1/3, search "
        f"encoder, batch 256, at most {args.iterations} iterations"
    )
    print(f"{'path':<6} {'wall s':>8} {'iterations':>10} {'val BER':>9}")
    for r in rows:
        print(f"{r['path']:<6} {r['wall_s']:8.1f} {r['iterations']:>10} {r['val_ber']:9.3g}")
    print(f"speedup {eager['wall_s'] / fast['wall_s']:.2f}x")
    return {
        "benchmark": "target",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "target_ber": args.ber,
        "recipe": list(overrides),
        "rows": rows,
        "speedup": eager["wall_s"] / fast["wall_s"],
    }
