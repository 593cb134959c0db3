"""Posterior matching's two forms on the same messages: ``act2comm bench forms``.

For each point and k, the table form (all 2^k posteriors, the reference) and the interval
form (schemes/intervals.py) send the same bits from the same states with the same channel
noise (one generator state, replayed for each form) and their shared randomness seeded
alike; both decode by block and bitwise MAP. Counted: messages whose actions differ
anywhere (a rounding tie between equal posteriors that the forms order each its own way
sends a message along another path; ``--order index`` lays messages out by index, where no
such tie is read), messages decoded differently by each rule, and each
form's BER with its interval and messages/s.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from act2comm.coder.build import problem_from_config
from act2comm.evaluation.stats import ber_interval
from act2comm.schemes.map_decoder import MAP_DECODERS
from act2comm.schemes.posterior_matching import FORMS, ORDERS, PosteriorMatching
from act2comm.training.run import compose_config

POINTS = {  # the target pi*_V (capacity-achieving at V; the wheel at lambda = 0: no level)
    "wheel": ("env=lucky_wheel", "code.rate=1/3"),
    "ball_p02": ("env=catch_ball", "env.p=0.2", "code.rate=1/4", "code.min_reward=0.8"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", nargs="+", default=list(POINTS), choices=list(POINTS))
    parser.add_argument("--ks", nargs="+", type=int, default=[12, 18])
    parser.add_argument("--messages", type=int, default=20000)
    parser.add_argument(
        "--batch", type=int, default=128, help="the table form takes <= 146 at k = 18"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--order", default="posterior", choices=ORDERS)
    parser.add_argument("--output", default="results/bench/forms.json")


def compare_point(point: str, k: int, messages: int, batch: int, seed: int, order: str) -> dict:
    config = compose_config(*POINTS[point], f"code.k={k}", "code.target=capacity")
    p = problem_from_config(config.env, config.code)
    schemes = {f: PosteriorMatching(p.mdp, p.spec, p.target, seed, order, f) for f in FORMS}
    gen = torch.Generator().manual_seed(seed)
    seconds = dict.fromkeys(FORMS, 0.0)
    errors = {(form, rule): [] for form in FORMS for rule in MAP_DECODERS}
    paths = decoded = 0
    differ = dict.fromkeys(MAP_DECODERS, 0)
    for start in range(0, messages, batch):
        size = min(batch, messages - start)
        bits = torch.randint(0, 2, (size, k), generator=gen)
        slots = torch.full((size,), p.mdp.initial_state, dtype=torch.long)
        noise, sent, out = gen.get_state(), {}, {}
        for form, scheme in schemes.items():
            replay = torch.Generator()
            replay.set_state(noise)
            t0 = time.perf_counter()
            sent[form] = scheme.transmit(bits, slots, replay)
            out[form] = scheme.decode(sent[form].states, MAP_DECODERS)
            seconds[form] += time.perf_counter() - t0
            for rule in MAP_DECODERS:
                errors[form, rule].append((out[form][rule] != bits).sum(1).numpy())
        gen.set_state(replay.get_state())  # on, past the noise both forms drew
        paths += int((sent["table"].actions != sent["intervals"].actions).any(1).sum())
        for rule in MAP_DECODERS:
            differ[rule] += int((out["table"][rule] != out["intervals"][rule]).any(1).sum())
        decoded += size
    ber = {}
    for (form, rule), e in errors.items():
        e = np.concatenate(e)
        ber[f"{form}/{rule}"] = {
            "ber": float(e.sum() / (len(e) * k)),
            "ci95": list(ber_interval(e, k)),
        }
    return {
        "point": point,
        "k": k,
        "order": order,
        "messages": decoded,
        "batch": batch,
        "messages_on_other_paths": paths,
        "messages_decoded_differently": differ,
        "ber": ber,
        "msg_per_s": {form: decoded / s for form, s in seconds.items()},
    }


def run(args) -> dict:
    print(
        f"{'point':<9} {'k':>3} {'messages':>8} {'other path':>10} {'ml differ':>9} "
        f"{'bitwise differ':>14}  BER (bitwise MAP) table | intervals"
        "        msg/s table | intervals"
    )
    rows = []
    for point in args.points:
        for k in args.ks:  # each row printed as it is done (k = 18 takes minutes)
            rows.append(compare_point(point, k, args.messages, args.batch, args.seed, args.order))
            _print_row(rows[-1])
    return {
        "benchmark": "forms",
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
        "seed": args.seed,
        "rows": rows,
    }


def _print_row(r: dict) -> None:
    t, i = r["ber"]["table/ml_bitwise"], r["ber"]["intervals/ml_bitwise"]
    print(
        f"{r['point']:<9} {r['k']:>3} {r['messages']:>8} {r['messages_on_other_paths']:>10} "
        f"{r['messages_decoded_differently']['ml']:>9} "
        f"{r['messages_decoded_differently']['ml_bitwise']:>14}  "
        f"{t['ber']:.3g} [{t['ci95'][0]:.2g}, {t['ci95'][1]:.2g}] | "
        f"{i['ber']:.3g} [{i['ci95'][0]:.2g}, {i['ci95'][1]:.2g}]  "
        f"{r['msg_per_s']['table']:.0f} | {r['msg_per_s']['intervals']:.0f}",
        flush=True,
    )
