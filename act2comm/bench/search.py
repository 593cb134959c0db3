"""Time one evaluation of the code search's gains per MDP and form: ``act2comm bench search``.

An evaluation is what each greedy step of the search costs (coder/warm_start.py): the
round-start distribution, then J and the long-run reward with their exact changes for every
entry. Each (MDP, form) runs in a fresh process, ``--repeats`` times on one code drawn
uniformly (mu = 3, 9 steps a round: the recipe's R = 1/3 on a large MDP); the table shows the
median and the process's peak RSS, the JSON every run. ``dense`` is coder/bound.py's form,
``edges`` and ``full`` coder/support.py's; the form a run uses is marked.
"""

from __future__ import annotations

import argparse
import platform
import resource
import statistics
from concurrent.futures import ProcessPoolExecutor
from fractions import Fraction
from multiprocessing import get_context

CASES = {  # name: make_env's arguments; "4 next": 4 successors a row (docs/large_mdps.md)
    "Taxi-v4": ("gym", {"id": "Taxi-v4"}),
    "FrozenLake 8x8": ("gym", {"id": "FrozenLake-v1", "kwargs": {"map_name": "8x8"}}),
    "random 64x5, 4 next": ("random", {"n_states": 64, "n_actions": 5, "n_next": 4}),
    "random 256x5, 4 next": ("random", {"n_states": 256, "n_actions": 5, "n_next": 4}),
    "random 16x20, 4 next": ("random", {"n_states": 16, "n_actions": 20, "n_next": 4}),
    "random 16x40, 4 next": ("random", {"n_states": 16, "n_actions": 40, "n_next": 4}),
    "random 256x5, 8 next": ("random", {"n_states": 256, "n_actions": 5, "n_next": 8}),
    "random 256x5, dense": ("random", {"n_states": 256, "n_actions": 5}),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=3, help="timed evaluations per form")
    parser.add_argument("--cases", nargs="*", choices=list(CASES), default=list(CASES))
    parser.add_argument("--output", default="results/bench/search.json")


def _time_form(name: str, form: str, repeats: int) -> dict:
    """In a fresh process: the seconds of ``repeats`` evaluations, the peak RSS."""
    import torch

    from act2comm.coder.spec import CodeSpec
    from act2comm.coder.support import Edges, Full, search_form
    from act2comm.coder.warm_start import evaluation_seconds
    from act2comm.envs import make_env

    torch.set_num_threads(1)
    env, kwargs = CASES[name]
    mdp = make_env(env, **kwargs)
    T = torch.tensor(mdp.T)
    kernels = {"dense": T, "edges": Edges.of(T), "full": Full.of(T)}[form]
    spec = CodeSpec.create(3, 3, Fraction(1, 3))
    r = torch.tensor(mdp.r)
    seconds = [evaluation_seconds(spec, kernels, r, mdp.initial_state) for _ in range(repeats)]
    picked = search_form(T)
    used = "dense" if not isinstance(picked, Edges) else type(picked).__name__.lower()
    return {
        "mdp": mdp.name,
        "case": name,
        "states": mdp.n_states,
        "actions": mdp.n_actions,
        "edges": len(Edges.of(T).src),
        "form": form,
        "used_by_runs": form == used,
        "seconds": seconds,
        "median_s": statistics.median(seconds),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def run(args) -> dict:
    from act2comm.coder.support import PAPER_STATES

    rows = []
    for name in args.cases:
        states = CASES[name][1].get("n_states", PAPER_STATES + 1)  # gym's: above it
        # at most PAPER_STATES states a run keeps the dense form: the edge form is not timed
        forms = ["dense", "full"] if states <= PAPER_STATES else ["dense", "edges", "full"]
        for form in forms:
            with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                rows.append(pool.submit(_time_form, name, form, args.repeats).result())
    print(f"{'MDP':<22} {'S x X':>8} {'edges':>7} {'form':>6} {'eval s':>8} {'peak MiB':>9}")
    for row in rows:
        mark = " *" if row["used_by_runs"] else ""
        print(
            f"{row['case']:<22} {row['states']:>4}x{row['actions']:<3} {row['edges']:>7} "
            f"{row['form']:>6} {row['median_s']:8.3f} {row['peak_rss_mib']:9.0f}{mark}"
        )
    print("* the form a run uses (coder/support.py: search_form)")
    return {
        "benchmark": "search",
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "rows": rows,
    }
