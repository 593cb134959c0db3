"""Time Act2Comm training iterations: ``act2comm bench train``.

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

from act2comm.config import ENCODER_ATTENTIONS, check_device
from act2comm.errors import ConfigError
from act2comm.runtime.allocator import keep_freed_memory
from act2comm.training.module import optimizer_steps
from act2comm.training.run import build, compose_config

EXPERIMENTS = ("wheel", "robot_p02")
ENCODER_LOSSES = {  # --compare: the paper's critic, and the search encoder as the trade-off
    # recipe runs it
    "critic": ("model.loss.encoder=critic",),
    "search": ("model.loss.encoder=search", "model.search.messages=4", "model.search.anchor=1.0"),
}
NO_WARM_START = "model.init.code=null"  # robot_p02 is the trade-off recipe: its warm start
# (the code search and the fit) runs once before the first iteration and is not timed here


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS))
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1024, 4096])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--output",
        default=None,
        help="default: results/bench/train.json, with --compare results/bench/train_compare.json",
    )
    parser.add_argument(
        "--compare",
        action="store_true",
        help="the eager reference against the fast path, in one process",
    )
    parser.add_argument(
        "--accelerator",
        default="cpu",
        choices=("cpu", "gpu"),
        help="where the networks run (gpu: one CUDA GPU, the channel on the CPU); not with "
        "--compare",
    )
    parser.add_argument(
        "--lengths",
        action="store_true",
        help="the trade-off recipe's iteration at the wheel (lambda = 0, R = 1/3) for "
        "k = 12, 24, 36, 128, with the prefix and the causal encoder",
    )
    parser.add_argument(
        "--encoder-losses",
        nargs="+",
        default=list(ENCODER_LOSSES),
        choices=list(ENCODER_LOSSES),
        help="with --compare",
    )


def _fit(module, data, iterations: int, accelerator: str = "cpu") -> float:
    steps = optimizer_steps(module.settings, iterations)
    trainer = L.Trainer(
        accelerator=accelerator,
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
    _synchronize(accelerator)
    return time.perf_counter() - t0


def _synchronize(accelerator: str) -> None:
    if accelerator == "gpu":  # the GPU's queued work, inside the time
        torch.cuda.synchronize()


def matmul_gflops(size: int = 1024, repeats: int = 20, accelerator: str = "cpu") -> float:
    """float32 GEMM rate of this machine (or its GPU), as torch runs it (GFLOP/s, best of
    several; 4096^3 on a GPU)."""
    size = 4096 if accelerator == "gpu" else size
    device = "cuda" if accelerator == "gpu" else "cpu"
    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    best = float("inf")
    for _ in range(repeats):
        _synchronize(accelerator)
        t0 = time.perf_counter()
        a @ b
        _synchronize(accelerator)
        best = min(best, time.perf_counter() - t0)
    return 2 * size**3 / best / 1e9


def run(args) -> dict:
    which = "_lengths" if args.lengths else "_compare" * args.compare
    args.output = args.output or f"results/bench/train{which}.json"
    if args.lengths:
        return lengths(args)
    if args.compare:
        if args.accelerator != "cpu":
            raise ConfigError("--compare times the CPU paths: leave out --accelerator")
        return compare(args)
    gpu = args.accelerator == "gpu"
    if gpu:
        check_device("cuda", "--accelerator gpu")
    peak = matmul_gflops(accelerator=args.accelerator)
    rows = []
    for experiment in args.experiments:
        for batch in args.batch_sizes:
            config = compose_config(
                f"+experiment={experiment}", f"data.batch_size={batch}", NO_WARM_START
            )
            module, data = build(config)
            with FlopCounterMode(display=False) as counter:
                _fit(module, data, 1, args.accelerator)
            flops = counter.get_total_flops()
            seconds = [
                _fit(module, data, args.iterations, args.accelerator) / args.iterations
                for _ in range(args.repeats)
            ]
            s = statistics.median(seconds)
            n = module.spec.n
            env_steps = batch * n * (1 + module.settings.loss.s_in + 2)  # main, neighbours, 2 dec.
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
    where = torch.cuda.get_device_name() if gpu else "this machine"
    print(f"float32 matmul ({4096 if gpu else 1024}^3) on {where}: {peak:.1f} GFLOP/s")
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
        "accelerator": torch.cuda.get_device_name() if gpu else "cpu",
        "threads": torch.get_num_threads(),
        "matmul_gflops": peak,
        "rows": rows,
    }


def _seconds_per_iteration(overrides: tuple, iterations: int, repeats: int) -> list[float]:
    module, data = build(compose_config(*overrides))
    _fit(module, data, 1)  # warm-up
    return [_fit(module, data, iterations) / iterations for _ in range(repeats)]


def compare(args) -> dict:
    """``--compare``: each configuration with the eager reference (``model.net.fast_path=false``)
    first, with glibc's allocator as it starts, as the reference ran; then, with freed memory
    kept (:mod:`act2comm.runtime.allocator`), the reference again and the fast path. The GEMM
    rate is measured in the same run, after them; ``share_of_gemm`` is the fast path's FLOP
    rate over it."""
    configs = []
    for experiment in args.experiments:
        for loss in args.encoder_losses:
            for batch in args.batch_sizes:
                base = (f"+experiment={experiment}", f"data.batch_size={batch}", NO_WARM_START)
                configs.append((experiment, batch, loss, base + ENCODER_LOSSES[loss]))
    eager = "model.net.fast_path=false"
    default = [
        _seconds_per_iteration((*c[3], eager), args.iterations, args.repeats) for c in configs
    ]
    kept = keep_freed_memory()
    rows = []
    for (experiment, batch, loss, overrides), eager_default in zip(configs, default, strict=True):
        eager_kept = _seconds_per_iteration((*overrides, eager), args.iterations, args.repeats)
        fast = _seconds_per_iteration(overrides, args.iterations, args.repeats)
        module, data = build(compose_config(*overrides))
        with FlopCounterMode(display=False) as counter:
            _fit(module, data, 1)
        s, ref = statistics.median(fast), statistics.median(eager_default)
        rows.append(
            {
                "experiment": experiment,
                "batch": batch,
                "encoder_loss": loss,
                "s_per_iteration": s,
                "eager_s_per_iteration": ref,
                "eager_kept_s_per_iteration": statistics.median(eager_kept),
                "speedup": ref / s,
                "gflop_per_iteration": counter.get_total_flops() / 1e9,
                "runs": {"fast": fast, "eager": eager_default, "eager_kept": eager_kept},
            }
        )
    peak = matmul_gflops()
    for r in rows:
        r["share_of_gemm"] = r["gflop_per_iteration"] / r["s_per_iteration"] / peak
    print(
        f"float32 matmul (1024^3) on this machine, same run: {peak:.1f} GFLOP/s; "
        f"freed memory kept for the last two columns: {kept}"
    )
    print(
        f"{'experiment':<10} {'loss':<7} {'batch':>5} {'eager s/it':>10} {'kept s/it':>9} "
        f"{'fast s/it':>9} {'speedup':>8} {'GFLOP/it':>8} {'of GEMM':>8}"
    )
    for r in rows:
        print(
            f"{r['experiment']:<10} {r['encoder_loss']:<7} {r['batch']:>5} "
            f"{r['eager_s_per_iteration']:10.3f} {r['eager_kept_s_per_iteration']:9.3f} "
            f"{r['s_per_iteration']:9.3f} {r['speedup']:7.2f}x {r['gflop_per_iteration']:8.2f} "
            f"{r['share_of_gemm']:8.1%}"
        )
    print(f"(medians of {args.repeats} runs of {args.iterations} iterations, one warm-up)")
    return {
        "benchmark": "train --compare",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "allocator_kept": kept,
        "gemm_gflops": peak,
        "rows": rows,
    }


LENGTHS = {12: 3, 24: 3, 36: 3, 128: 4}  # k: mu (mu divides k)
RECIPE_AT_LAMBDA_0 = (  # the zoo's lambda = 0 rows, less the warm start (not timed)
    "+experiment=tradeoff",
    "env=lucky_wheel",
    "code.rate=1/3",
    "code.min_reward=null",
    "model.control.lam=0",
    "model.control.update=none",
    NO_WARM_START,
)


def lengths(args) -> dict:
    """``--lengths``: seconds per iteration of the recipe at each k (batch: the first of
    ``--batch-sizes``), the paper's prefix encoder against the causal one."""
    batch, rows = args.batch_sizes[0], []
    for k, mu in LENGTHS.items():
        for attention in ENCODER_ATTENTIONS:
            overrides = (
                *RECIPE_AT_LAMBDA_0,
                f"code.k={k}",
                f"code.mu={mu}",
                f"data.batch_size={batch}",
                f"model.net.encoder_attention={attention}",
            )
            seconds = _seconds_per_iteration(overrides, args.iterations, args.repeats)
            rows.append(
                {
                    "k": k,
                    "mu": mu,
                    "attention": attention,
                    "batch": batch,
                    "runs": seconds,
                    "s_per_iteration": statistics.median(seconds),
                }
            )
    peak = matmul_gflops()
    print(f"float32 matmul (1024^3) on this machine, same run: {peak:.1f} GFLOP/s")
    print(f"the recipe at the wheel, lambda = 0, R = 1/3, batch {batch}")
    print(f"{'k':>4} {'mu':>3} {'rounds':>6} {'prefix s/it':>11} {'causal s/it':>11} {'ratio':>6}")
    for prefix, causal in zip(rows[::2], rows[1::2], strict=True):
        a, b = prefix["s_per_iteration"], causal["s_per_iteration"]
        print(
            f"{prefix['k']:>4} {prefix['mu']:>3} {prefix['k'] // prefix['mu']:>6} "
            f"{a:11.3f} {b:11.3f} {a / b:5.2f}x"
        )
    print(f"(medians of {args.repeats} runs of {args.iterations} iterations, one warm-up)")
    return {
        "benchmark": "train --lengths",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "gemm_gflops": peak,
        "rows": rows,
    }
