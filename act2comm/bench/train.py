"""Time Act2Comm training iterations: ``python -m act2comm.bench train``.

For each experiment and batch size: iterations/s and environment steps/s (median of
``--repeats`` timed runs of ``--iterations`` iterations each, after one warm-up iteration),
the floating-point work of one iteration (torch's FlopCounterMode: matmuls and attention,
forward and backward) and the rate achieved, next to what this machine's float32 matrix
multiply reaches.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import lightning as L
import torch
from torch.utils.flop_counter import FlopCounterMode

from act2comm.training.module import optimizer_steps
from act2comm.training.run import build, compose_config

EXPERIMENTS = ("wheel", "robot_p02")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS))
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1024, 4096])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", default="results/bench/train.json")


def _fit(module, data, iterations: int) -> float:
    steps = optimizer_steps(module.cfg, iterations)
    trainer = L.Trainer(
        accelerator="cpu",
        devices=1,
        max_steps=steps,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
    )
    t0 = time.perf_counter()
    trainer.fit(module, data)
    return time.perf_counter() - t0


def matmul_gflops(size: int = 1024, repeats: int = 20) -> float:
    """float32 GEMM rate of this machine, as torch runs it (GFLOP/s, best of several)."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * size**3 / best / 1e9


def run(args) -> dict:
    peak = matmul_gflops()
    rows = []
    for experiment in args.experiments:
        for batch in args.batch_sizes:
            config = compose_config(f"+experiment={experiment}", f"data.batch_size={batch}")
            module, data = build(config)
            with FlopCounterMode(display=False) as counter:
                _fit(module, data, 1)
            flops = counter.get_total_flops()
            seconds = [
                _fit(module, data, args.iterations) / args.iterations for _ in range(args.repeats)
            ]
            s = statistics.median(seconds)
            n = module.spec.n
            env_steps = batch * n * (1 + int(module.cfg["s_in"]) + 2)  # main, neighbours, 2 dec.
            rows.append(
                {
                    "experiment": experiment,
                    "batch_size": batch,
                    "n": n,
                    "seconds_per_iteration": seconds,
                    "median_s": s,
                    "iterations_per_s": 1 / s,
                    "env_steps_per_s": env_steps / s,
                    "gflop_per_iteration": flops / 1e9,
                    "achieved_gflops": flops / 1e9 / s,
                }
            )
    print(f"float32 matmul (1024^3) on this machine: {peak:.1f} GFLOP/s")
    print(
        f"{'experiment':<11} {'batch':>6} {'s/iter':>8} {'iter/s':>7} {'env steps/s':>12} "
        f"{'GFLOP/iter':>10} {'GFLOP/s':>8} {'of GEMM':>8}"
    )
    for r in rows:
        print(
            f"{r['experiment']:<11} {r['batch_size']:>6} {r['median_s']:8.3f} "
            f"{r['iterations_per_s']:7.2f} {r['env_steps_per_s']:12.3g} "
            f"{r['gflop_per_iteration']:10.2f} {r['achieved_gflops']:8.2f} "
            f"{r['achieved_gflops'] / peak:8.1%}"
        )
    return {
        "benchmark": "train",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "matmul_gflops": peak,
        "rows": rows,
    }
