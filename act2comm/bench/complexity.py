"""The paper's complexity table (App. F): ``act2comm bench complexity``.

For its five (|A|, |S|) settings -- (5, 16), (20, 16), (40, 16), (5, 64), (5, 256) -- at
k = 12, mu = 3, R = 1/3, on a random MDP of that size (``env=random``; the paper does not say
which MDP its larger settings used), for the paper's networks (the default config) and the
trade-off recipe's (``+experiment=tradeoff``): the encoder's and decoder's parameters, their
forward FLOPs per message (torch's FlopCounterMode: matrix products only, as the paper counts),
and the time per message to send (encoder, quantizer and the EAS channel, round by round)
and to decode, at batch 1 and 1024. Each case runs in a fresh process, one thread; medians of
``--repeats`` runs. The networks are freshly initialised: the work per message does not depend
on the weights.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

SETTINGS = [(5, 16), (20, 16), (40, 16), (5, 64), (5, 256)]  # (|A|, |S|)
PAPER = {  # App. F, A5000 GPU: encoder and decoder parameters (k), MFLOPs, ms per message
    (5, 16): (32.244, 50.536, 0.3164, 0.1989, 6.691, 2.613),
    (20, 16): (32.244, 50.536, 0.3164, 0.1989, 6.691, 2.613),
    (40, 16): (32.244, 50.536, 0.3164, 0.1989, 6.691, 2.613),
    (5, 64): (46.51, 50.536, 0.4546, 0.1989, 6.69, 2.613),
    (5, 256): (103.52, 50.536, 1.007, 0.1989, 7.04, 2.613),
}
NETWORKS = {"paper": [], "recipe": ["+experiment=tradeoff"]}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--networks", nargs="+", default=list(NETWORKS), choices=list(NETWORKS))
    parser.add_argument("--batch", type=int, default=1024, help="the larger batch timed")
    parser.add_argument("--output", default="results/bench/complexity.json")


def _flops(fn) -> int:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def _case(actions: int, states: int, networks: str, batch: int, repeats: int) -> dict:
    """In a fresh process: one (|A|, |S|) setting with one set of networks."""
    import torch

    from act2comm.bench.decode import _time_scheme
    from act2comm.envs import make_env
    from act2comm.mdp import save_mdp
    from act2comm.training.run import build, compose_config

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mdp.npz"
        save_mdp(make_env("random", n_states=states, n_actions=actions, seed=0), path)
        config = compose_config(
            *NETWORKS[networks],
            "env=file",
            f"env.path={path}",
            "code.k=12",
            "code.mu=3",
            "code.rate=1/3",
            "trainer.enable_progress_bar=false",
        )
        module, _ = build(config)
    scheme = module.eval().scheme()
    gen = torch.Generator().manual_seed(0)
    bits = torch.randint(0, 2, (1, 12), generator=gen)
    slots = torch.zeros(1, dtype=torch.long)
    with torch.no_grad():
        sent = scheme.transmit(bits, slots, gen)
        encode_flops = _flops(lambda: scheme.transmit(bits, slots, gen))
        decode_flops = _flops(lambda: scheme.decode(sent.states, ("neural",)))
    row = {
        "actions": actions,
        "states": states,
        "networks": networks,
        "encoder_params": sum(p.numel() for p in scheme.encoder.parameters()),
        "decoder_params": sum(p.numel() for p in scheme.decoder.parameters()),
        "encoder_flops": encode_flops,
        "decoder_flops": decode_flops,
        "paper": dict(
            zip(
                ("enc_k", "dec_k", "enc_mflops", "dec_mflops", "enc_ms", "dec_ms"),
                PAPER[(actions, states)],
                strict=True,
            )
        ),
    }
    for size in (1, batch):
        send, decode = _time_scheme(scheme, size, repeats, ("neural",))
        row[f"send_ms_batch_{size}"], row[f"decode_ms_batch_{size}"] = 1e3 * send, 1e3 * decode
    return row


def run(args) -> dict:
    rows = []
    for networks in args.networks:
        for actions, states in SETTINGS:
            with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                job = pool.submit(_case, actions, states, networks, args.batch, args.repeats)
                rows.append(job.result())
    b = args.batch
    print(
        f"{'nets':<7}{'|A|,|S|':>8} {'enc k':>7} {'dec k':>8} {'enc MFLOP':>10} {'dec MFLOP':>10}"
        f" {'send ms @1':>11} {'dec ms @1':>10} {f'send ms @{b}':>13} {f'dec ms @{b}':>12}"
    )
    for row in rows:
        print(
            f"{row['networks']:<7}{row['actions']:>3},{row['states']:<4} "
            f"{row['encoder_params'] / 1e3:7.1f} {row['decoder_params'] / 1e3:8.1f} "
            f"{row['encoder_flops'] / 1e6:10.3f} {row['decoder_flops'] / 1e6:10.3f} "
            f"{row['send_ms_batch_1']:11.2f} {row['decode_ms_batch_1']:10.2f} "
            f"{row[f'send_ms_batch_{b}']:13.4f} {row[f'decode_ms_batch_{b}']:12.4f}"
        )
    print(
        "paper (A5000 GPU, batch not stated): encoder 32.2-103.5k parameters, 0.32-1.01 MFLOPs, "
        "6.7-7.0 ms; decoder 50.5k, 0.199 MFLOPs, 2.6 ms"
    )
    return {
        "benchmark": "complexity",
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "rows": rows,
    }
