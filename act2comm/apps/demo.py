"""A picture of communication through actions: one message going through.

    python -m act2comm.apps.demo ckpt_path=PATH [output=demo.gif] [seed=0] [fps=4]

The drawing is :mod:`act2comm.viz.trace`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from act2comm.viz.trace import animate, bits_text, send_one


def _arguments(argv: list[str]) -> dict[str, str]:
    from act2comm.errors import ConfigError

    known = {"ckpt_path": None, "output": "demo.gif", "seed": "0", "fps": "4"}
    for arg in argv:
        key, eq, value = arg.partition("=")
        if not eq or key not in known:
            raise ConfigError(f"arguments are key=value with keys {', '.join(known)}; got {arg!r}")
        known[key] = value
    if known["ckpt_path"] is None:
        raise ConfigError("ckpt_path=PATH is required")
    if Path(known["output"]).suffix not in (".gif", ".mp4"):
        raise ConfigError(f"output must end in .gif or .mp4, got {known['output']}")
    return known


def main(argv: list[str] | None = None) -> int:
    from act2comm.apps.common import exit_on_error

    @exit_on_error
    def run() -> int:
        from act2comm.schemes.neural import load_coder

        args = _arguments(sys.argv[1:] if argv is None else argv)
        scheme = load_coder(args["ckpt_path"])[0]
        trace = send_one(scheme, int(args["seed"]))
        path = animate(trace, scheme.mdp, args["output"], int(args["fps"]))
        print(f"sent {bits_text(trace.bits)}, decoded {bits_text(trace.decoded)}; wrote {path}")
        return 0

    return run()


if __name__ == "__main__":
    raise SystemExit(main())
