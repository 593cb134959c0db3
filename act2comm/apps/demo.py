"""``act2comm demo``: a picture of communication through actions, one message going through.

    act2comm demo --ckpt-path PATH [--output demo.gif] [--seed 0] [--fps 4]

The drawing is :mod:`act2comm.viz.trace`.
"""

from __future__ import annotations

from pathlib import Path

from act2comm.errors import ConfigError
from act2comm.viz.trace import animate, bits_text, send_one


def add_arguments(parser) -> None:
    parser.add_argument("--ckpt-path", required=True, help="a checkpoint (a run's or the zoo's)")
    parser.add_argument("--output", default="demo.gif", help="the animation: .gif or .mp4")
    parser.add_argument("--seed", type=int, default=0, help="draws the message and the channel")
    parser.add_argument("--fps", type=int, default=4, help="frames (steps) per second")


def run(args) -> int:
    if Path(args.output).suffix not in (".gif", ".mp4"):
        raise ConfigError(f"--output must end in .gif or .mp4, got {args.output}")
    from act2comm.schemes.neural import load_coder

    scheme = load_coder(args.ckpt_path)[0]
    trace = send_one(scheme, args.seed)
    path = animate(trace, scheme.mdp, args.output, args.fps)
    print(f"sent {bits_text(trace.bits)}, decoded {bits_text(trace.decoded)}; wrote {path}")
    return 0
