"""The ``act2comm`` command line (also ``python -m act2comm.cli``): one program, one
subcommand per tool, ``act2comm COMMAND --help`` for each.

Each command is a module of :mod:`act2comm.apps` with ``add_arguments(parser)`` and
``run(args) -> int``, named in ``COMMANDS`` and imported only when chosen, so that
``act2comm capacity`` does not load torch and Lightning. ``train`` and ``evaluate`` are the
Hydra apps (``act2comm-train``, ``act2comm-evaluate``, ``python train.py``, ``python
evaluate.py``): their arguments are Hydra overrides, handed on unparsed.

Bad input (a bad argument, an unreadable or malformed MDP file, an unknown env, V > V*, ...)
gives one line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import os
import sys

from act2comm.apps.common import ArgumentParser, exit_on_error
from act2comm.runtime.allocator import keep_freed_memory

COMMANDS = {  # name: (module with add_arguments and run, what it does)
    "capacity": ("act2comm.apps.capacity", "the optimum V* and the capacity-reward curve C(V)"),
    "study": ("act2comm.apps.study", "C(V) of every environment of the paper, JSON + PNG"),
    "train": ("act2comm.apps.train", "train Act2Comm (Hydra, conf/train.yaml)"),
    "evaluate": ("act2comm.apps.evaluate", "evaluate a checkpoint or a baseline (Hydra)"),
    "demo": ("act2comm.apps.demo", "one message through a checkpoint's coder, animated"),
    "plots": ("act2comm.apps.plots", "the trade-off views of a folder of evaluation JSONs"),
    "reproduce": ("act2comm.apps.reproduce", "train and evaluate one row of the zoo"),
    "results": ("act2comm.apps.results", "results/README.md, zoo.json and figures from the zoo"),
    "sweep": ("act2comm.apps.sweep", "evaluate every run of a Hydra sweep, draw its trade-off"),
    "bench": ("act2comm.apps.bench", "the benchmarks: capacity, decode, forms, train, target"),
    "erasure": ("act2comm.apps.erasure", "the best block code of a wheel round (2 minutes)"),
    "compare": ("act2comm.apps.compare", "learned, posterior matching, random code at one point"),
    "rounds": ("act2comm.apps.rounds", "the searched round code at several mu, exact block MAP"),
}
HYDRA_APPS = ("train", "evaluate")  # their arguments are Hydra's


def build_parser(chosen: str | None = None) -> ArgumentParser:
    """Every command, with its help line; only ``chosen``'s module is imported, to add its
    arguments."""
    parser = ArgumentParser(
        prog="act2comm",
        description="Communication through actions in MDPs (Act2Comm): the capacity-reward "
        "trade-off, training, evaluation and the project's tools. act2comm COMMAND --help "
        "for each command's arguments.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, what) in COMMANDS.items():
        command = sub.add_parser(name, help=what, description=what)
        if name == chosen:
            importlib.import_module(module).add_arguments(command)
    return parser


def hand_to_hydra(name: str, argv: list[str]):
    """``act2comm train ARGS`` is ``python -m act2comm.apps.train ARGS``: this process becomes
    that one (``exec``), so that Hydra sees ARGS as its command line, and DDP's workers,
    started again from that command line, are the same app."""
    sys.stdout.flush()
    sys.stderr.flush()
    python = sys.executable
    os.execv(python, [python, "-m", COMMANDS[name][0], *argv])


@exit_on_error(keep_memory=False)  # kept before the command runs, unless it keeps its own
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    chosen = argv[0] if argv and argv[0] in COMMANDS else None
    if chosen in HYDRA_APPS:
        hand_to_hydra(chosen, argv[1:])
    args = build_parser(chosen).parse_args(argv)
    module = importlib.import_module(COMMANDS[args.command][0])
    if not getattr(module, "OWN_ALLOCATOR", False):
        keep_freed_memory()
    return module.run(args)


if __name__ == "__main__":
    sys.exit(main())
