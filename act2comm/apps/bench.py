"""``act2comm bench NAME [options]`` (``make bench``; NAME: capacity, complexity, decode, forms,
search, train, target): a table, and JSON to a file (``--output``). Each benchmark is a module
of :mod:`act2comm.bench` with its own ``add_arguments`` and ``run``."""

from __future__ import annotations

import json
from pathlib import Path

from act2comm.bench import capacity, complexity, decode, forms, search, target, train
from act2comm.runtime.allocator import keep_freed_memory
from act2comm.runtime.process import quiet_lightning

BENCHMARKS = {
    "capacity": capacity,
    "complexity": complexity,
    "decode": decode,
    "forms": forms,
    "search": search,
    "train": train,
    "target": target,
}
OWN_ALLOCATOR = True  # the comparisons time the allocator's default as well: run() decides


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="name", required=True)
    for name, module in BENCHMARKS.items():
        module.add_arguments(sub.add_parser(name, help=module.__doc__.splitlines()[0]))


def run(args) -> int:
    quiet_lightning()
    if not (args.name == "target" or getattr(args, "compare", False)):
        keep_freed_memory()  # as every command runs; the comparisons set it themselves
    result = BENCHMARKS[args.name].run(args)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}")
    return 0
