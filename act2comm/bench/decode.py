"""Time sending and decoding messages: ``act2comm bench decode``.

For Lucky Wheel and Erratic Robot at k = 12, mu = 3, R = 1/3 (the paper's complexity
setting, App. F), Markov and feedback codes: the latency per message of encoding (encoder,
quantizer and the EAS channel, round by round) and of neural decoding at batch 1 and at batch
4096, and the messages/s of exact MAP decoding (block and bitwise from one posterior: the
codebook for a Markov code, the prefix tree for a feedback code) and of the random code's MAP
decoder. Medians of ``--repeats`` runs. The networks are freshly initialised: the work per
message does not depend on the weights -- except in the prefix tree, which drops candidates of
likelihood 0 and so runs at a speed that depends on the code; an evaluation report's
``messages_per_second`` gives it for a trained checkpoint.
"""

from __future__ import annotations

import argparse
import platform
import resource
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from multiprocessing import get_context

import torch

from act2comm.bench.reference import ReferencePosteriorMatching, ReferenceRandomCode
from act2comm.bench.train import LENGTHS, matmul_gflops
from act2comm.coder.build import problem_from_config
from act2comm.config import ENCODER_ATTENTIONS
from act2comm.runtime.allocator import keep_freed_memory
from act2comm.schemes.map_decoder import BEAM_DECODERS, MAP_DECODERS
from act2comm.schemes.neural import NeuralScheme
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.schemes.random_code import RandomCode
from act2comm.training.run import build, compose_config

ENVS = {"wheel": "env=lucky_wheel", "robot": "env=erratic_robot"}
PAPER_MS = {"encode": 6.691, "decode": 2.613}  # A5000 GPU, Erratic Robot, k = 12, R = 1/3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--map-batch", type=int, default=1024, help="codebook MAP batch")
    parser.add_argument("--tree-batch", type=int, default=64, help="prefix-tree MAP batch")
    parser.add_argument(
        "--output",
        default=None,
        help="default: results/bench/decode.json, with --compare results/bench/decode_compare.json",
    )
    parser.add_argument(
        "--compare", action="store_true", help="the fast decoders against their reference forms"
    )
    parser.add_argument("--points", nargs="+", default=list(POINTS), choices=list(POINTS))
    parser.add_argument(
        "--lengths",
        action="store_true",
        help="k = 12, 24, 36, 128 at the wheel (lambda = 0, R = 1/3): posterior matching, "
        "the beam at two widths and the neural decoder, each in a fresh process",
    )
    parser.add_argument("--ks", nargs="+", type=int, default=list(LENGTHS), choices=list(LENGTHS))
    parser.add_argument("--widths", nargs=2, type=int, default=[8, 64])
    parser.add_argument("--batch", type=int, default=256, help="--lengths: every row's batch")
    parser.add_argument(
        "--attention",
        nargs="+",
        default=list(ENCODER_ATTENTIONS),
        choices=list(ENCODER_ATTENTIONS),
        help="--lengths: the encoders (model.net.encoder_attention) of the neural and beam rows",
    )


def _median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _scheme(env: str, feedback: bool) -> NeuralScheme:
    config = compose_config(
        ENVS[env], "code.k=12", "code.rate=1/3", f"model.net.feedback={feedback}"
    )
    module, _ = build(config)
    return module.eval().scheme()


def _time_scheme(scheme, batch: int, repeats: int, rules) -> tuple[float, float]:
    """Seconds per message to send ``batch`` messages, and to decode them with ``rules``."""
    gen = torch.Generator().manual_seed(0)
    bits = torch.randint(0, 2, (batch, scheme.spec.k), generator=gen)
    slots = torch.zeros(batch, dtype=torch.long)
    sent = scheme.transmit(bits, slots, gen)
    send = _median_seconds(lambda: scheme.transmit(bits, slots, gen), repeats)
    decode = _median_seconds(lambda: scheme.decode(sent.states, rules), repeats)
    return send / batch, decode / batch


def run(args) -> dict:
    suffix = "_compare" if args.compare else "_lengths" if args.lengths else ""
    args.output = args.output or f"results/bench/decode{suffix}.json"
    if args.compare:
        return compare(args)
    if args.lengths:
        return lengths(args)
    rows = []
    for env in args.envs:
        for feedback in (False, True):
            scheme = _scheme(env, feedback)
            code = "feedback" if feedback else "Markov"
            t0 = time.perf_counter()
            _ = scheme.map_decoder  # a Markov code enumerates its codebook here
            setup = time.perf_counter() - t0
            for batch in (1, 4096):
                send, decode = _time_scheme(scheme, batch, args.repeats, ("neural",))
                rows.append((env, code, "neural", batch, send, decode, 0.0))
            batch = args.tree_batch if feedback else args.map_batch
            _, decode = _time_scheme(scheme, batch, args.repeats, MAP_DECODERS)
            rows.append((env, code, "ml+ml_bitwise", batch, None, decode, setup))
        baseline = RandomCode(scheme.mdp, scheme.spec, scheme.target, seed=0)
        send, decode = _time_scheme(baseline, args.map_batch, args.repeats, MAP_DECODERS)
        rows.append((env, "random code", "ml+ml_bitwise", args.map_batch, send, decode, 0.0))
    peak = matmul_gflops()
    print(f"float32 matmul (1024^3) on this machine, same run: {peak:.1f} GFLOP/s")
    keys = ("env", "code", "decoder", "batch", "send_s", "decode_s", "setup_s")
    rows = [dict(zip(keys, r, strict=True)) for r in rows]
    print(f"paper (A5000 GPU, robot, k=12, R=1/3): encode {PAPER_MS['encode']} ms, ", end="")
    print(f"decode {PAPER_MS['decode']} ms per message")
    print(
        f"{'env':<6} {'code':<12} {'decoder':<14} {'batch':>5} {'send ms/msg':>11} "
        f"{'decode ms/msg':>13} {'decode msg/s':>12} {'setup s':>7}"
    )
    for r in rows:
        send = "" if r["send_s"] is None else f"{1e3 * r['send_s']:.4g}"
        print(
            f"{r['env']:<6} {r['code']:<12} {r['decoder']:<14} {r['batch']:>5} {send:>11} "
            f"{1e3 * r['decode_s']:13.4g} {1 / r['decode_s']:12.4g} {r['setup_s']:7.2f}"
        )
    return {
        "benchmark": "decode",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "paper_ms_per_message": PAPER_MS,
        "matmul_gflops": peak,
        "rows": rows,
    }


# --- ``--compare``: the fast decoders against their reference forms, in one run -----------

POINTS = {  # trade-off points of the paper's figures, k = 12, the target pi*_V
    "wheel": ("env=lucky_wheel", "code.rate=1/3", "code.min_reward=1.5"),
    "ball_p02": ("env=catch_ball", "env.p=0.2", "code.rate=1/4", "code.min_reward=0.8"),
    "robot": ("env=erratic_robot", "code.rate=1/5", "code.min_reward=0.45"),
}
SCHEMES = {  # name: (fast, reference, batch)
    "random code (codebook MAP)": (RandomCode, ReferenceRandomCode, 1024),
    "posterior matching": (
        partial(PosteriorMatching, form="table"),
        ReferencePosteriorMatching,
        256,
    ),
}


def _send_and_decode(scheme, bits, slots) -> dict:
    """Send ``bits`` from ``slots`` and decode them by both MAP rules: the decoded bits.
    Posterior matching's receiver works while the messages are sent, so sending is part of
    what is timed, for both schemes."""
    sent = scheme.transmit(bits, slots, torch.Generator().manual_seed(1))
    return scheme.decode(sent.states, MAP_DECODERS)


def _messages_per_second(make, bits, slots, repeats: int) -> float:
    scheme = make()
    return len(bits) / _median_seconds(lambda: _send_and_decode(scheme, bits, slots), repeats)


def compare(args) -> dict:
    """Reference first with glibc's allocator as it starts (how the reference ran), then,
    with freed memory kept (:mod:`act2comm.runtime.allocator`), the reference again and the fast
    forms; the decoded bits of reference and fast forms are compared."""
    cases = []
    for point in args.points:
        config = compose_config(*POINTS[point], "code.k=12", "code.target=capacity")
        p = build(config)[0].problem
        for name, (fast, reference, batch) in SCHEMES.items():
            gen = torch.Generator().manual_seed(0)
            bits = torch.randint(0, 2, (batch, 12), generator=gen)
            slots = torch.full((batch,), p.mdp.initial_state, dtype=torch.long)
            makes = [lambda c=c, p=p: c(p.mdp, p.spec, p.target, 0) for c in (reference, fast)]
            cases.append((point, name, bits, slots, makes))
    default = [_messages_per_second(c[4][0], c[2], c[3], args.repeats) for c in cases]
    kept = keep_freed_memory()
    rows = []
    for (point, name, bits, slots, (ref, fast)), ref_default in zip(cases, default, strict=True):
        ref_kept = _messages_per_second(ref, bits, slots, args.repeats)
        new = _messages_per_second(fast, bits, slots, args.repeats)
        ref_bits, new_bits = (_send_and_decode(make(), bits, slots) for make in (ref, fast))
        rows.append(
            {
                "point": point,
                "scheme": name,
                "batch": len(bits),
                "reference_msg_per_s": ref_default,
                "reference_kept_msg_per_s": ref_kept,
                "msg_per_s": new,
                "speedup": new / ref_default,
                "speedup_same_allocator": new / ref_kept,
                "bits_differing": {r: int((ref_bits[r] != new_bits[r]).sum()) for r in ref_bits},
            }
        )
    peak = matmul_gflops()  # beside the table, as bench train gives it
    print(
        f"float32 matmul (1024^3) on this machine, same run: {peak:.1f} GFLOP/s; "
        f"freed memory kept for the second and third columns: {kept}"
    )
    print(
        f"{'point':<9} {'scheme':<27} {'batch':>5} {'reference':>10} {'ref, kept':>10} "
        f"{'fast':>9} {'speedup':>8} {'same alloc':>10}  bits differing"
    )
    for r in rows:
        print(
            f"{r['point']:<9} {r['scheme']:<27} {r['batch']:>5} {r['reference_msg_per_s']:10.0f} "
            f"{r['reference_kept_msg_per_s']:10.0f} {r['msg_per_s']:9.0f} {r['speedup']:7.1f}x "
            f"{r['speedup_same_allocator']:9.1f}x  {r['bits_differing']}"
        )
    print(
        "(messages/s, sent and decoded by block and bitwise MAP, medians of "
        f"{args.repeats}; bits differing: the fast forms against the reference)"
    )
    return {
        "benchmark": "decode --compare",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "allocator_kept": kept,
        "gemm_gflops": peak,
        "rows": rows,
    }


# --- ``--lengths``: long messages, every decoder on the same batch --------------------------


def _length_row(
    k: int, decoder: str, width: int, attention: str, batch: int, repeats: int, threads: int
):
    """One row, run in a fresh process so that its peak RSS is its own: seconds per message
    to send and to decode (posterior matching's receiver works while it sends: its decode
    time is the sending), and the process's peak RSS."""
    torch.set_num_threads(threads)
    overrides = ("+experiment=wheel", f"code.k={k}", f"code.mu={LENGTHS[k]}")
    if decoder == "posterior matching":
        config = compose_config(*overrides, "code.target=capacity")
        p = problem_from_config(config.env, config.code)
        scheme, rules = (
            PosteriorMatching(p.mdp, p.spec, p.target, 0, form="intervals"),
            MAP_DECODERS,
        )
    else:
        attend = f"model.net.encoder_attention={attention}"
        scheme = build(compose_config(*overrides, attend))[0].eval().scheme()
        scheme.beam_width, rules = width, BEAM_DECODERS if decoder == "beam" else ("neural",)
    send, decode = _time_scheme(scheme, batch, repeats, rules)
    if decoder == "posterior matching":
        send, decode = None, send + decode
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {
        "k": k,
        "mu": LENGTHS[k],
        "decoder": decoder,
        "width": width,
        "attention": attention,
        "batch": batch,
        "send_s": send,
        "decode_s": decode,
        "peak_rss_bytes": peak,
    }


def lengths(args) -> dict:
    """Each row in its own process (spawned: nothing inherited), one after another."""
    jobs = []
    for k in args.ks:
        jobs.append((k, "posterior matching", None, None))
        for attention in args.attention:
            jobs.append((k, "neural", None, attention))
            jobs += [(k, "beam", w, attention) for w in args.widths]
    rows = []
    for k, decoder, width, attention in jobs:
        with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
            job = (k, decoder, width, attention, args.batch, args.repeats, torch.get_num_threads())
            rows.append(pool.submit(_length_row, *job).result())
    peak = matmul_gflops()
    print(f"float32 matmul (1024^3) on this machine, same run: {peak:.1f} GFLOP/s")
    print(f"wheel, lambda = 0, R = 1/3, batch {args.batch}, freshly initialised networks")
    print(
        f"{'k':>4} {'mu':>3} {'decoder':<19} {'W':>4} {'encoder':>7} {'send ms/msg':>11} "
        f"{'decode msg/s':>12} {'peak RSS MB':>11}"
    )
    for r in rows:
        send = "" if r["send_s"] is None else f"{1e3 * r['send_s']:.3g}"
        width = "" if r["width"] is None else r["width"]
        print(
            f"{r['k']:>4} {r['mu']:>3} {r['decoder']:<19} {width:>4} {r['attention'] or '':>7} "
            f"{send:>11} "
            f"{1 / r['decode_s']:12.4g} {r['peak_rss_bytes'] / 2**20:11.0f}"
        )
    print("(posterior matching: sent and decoded together, its receiver runs as it sends)")
    return {
        "benchmark": "decode --lengths",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "matmul_gflops": peak,
        "rows": rows,
    }
