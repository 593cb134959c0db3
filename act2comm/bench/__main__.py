"""``python -m act2comm.bench capacity|decode|train|target [options]``: a table, and JSON to a
file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from act2comm.bench import capacity, decode, target, train
from act2comm.errors import Act2CommError
from act2comm.runtime.allocator import keep_freed_memory
from act2comm.runtime.process import quiet_lightning

BENCHMARKS = {"capacity": capacity, "decode": decode, "train": train, "target": target}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m act2comm.bench")
    sub = parser.add_subparsers(dest="name", required=True)
    for name, module in BENCHMARKS.items():
        module.add_arguments(sub.add_parser(name, help=module.__doc__.splitlines()[0]))
    args = parser.parse_args(argv)
    quiet_lightning()
    if not (args.name == "target" or getattr(args, "compare", False)):
        keep_freed_memory()  # as every entry point runs; the comparisons set it themselves
    try:
        result = BENCHMARKS[args.name].run(args)
    except Act2CommError as e:  # bad input: one line, exit code 2
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
