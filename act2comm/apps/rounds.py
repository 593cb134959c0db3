"""``act2comm rounds``: the recipe's searched round code itself at several block sizes mu, and
with ``--chain`` the chained code searched from it (coder/chained.py), decoded by exact block
MAP over all 2^k codewords: what a longer round, or rounds keyed by the block before, are worth
before any network is fitted to them (docs/tradeoff.md). The search runs on T's support at any
size (the edge form of coder/support.py, which training keeps for MDPs above 32 states)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from act2comm.apps.capacity import add_env_arguments, load_env
from act2comm.channel import action_dtype
from act2comm.coder.chained import chain_value, searched_chained_codes
from act2comm.coder.spec import CodeSpec
from act2comm.coder.support import Edges
from act2comm.coder.target import aimed_level, target_policy
from act2comm.coder.warm_start import code_value, codewords, searched_round_code
from act2comm.config import ConfigError
from act2comm.evaluation.evaluate import evaluate
from act2comm.schemes.map_decoder import all_messages, check_enumerable
from act2comm.schemes.random_code import Codebook


def add_arguments(parser) -> None:
    add_env_arguments(parser)
    parser.add_argument("--min-reward", type=float, required=True, metavar="V", help="level V")
    parser.add_argument("--rate", default="1/3", help="R = k / n (a fraction or a decimal)")
    parser.add_argument("--k", type=int, default=12, help="message bits")
    parser.add_argument("--mu", type=int, nargs="+", default=[3, 6], help="bits a round")
    parser.add_argument("--restarts", type=int, default=2, help="searches per mu")
    parser.add_argument(
        "--chain",
        type=int,
        nargs="?",
        const=1,
        default=0,
        metavar="M",
        help="also the chained codes keyed by 1 .. M blocks before (M = 1 without a value), "
        "each searched from the one below, from each round code",
    )
    parser.add_argument(
        "--aim",
        type=float,
        default=None,
        metavar="A",
        help="the search aims at V + A (default: model.init.aim's rule, min(0.01, (V* - V) / 4))",
    )
    parser.add_argument("--messages", type=int, default=20480)
    parser.add_argument("--seed", type=int, default=7, help="the evaluation's seed")
    parser.add_argument("--output", default="results/rounds/rounds.json")


def round_code_schemes(
    mdp, spec: CodeSpec, level: float, restarts: int, chain: int = 0, aim: float | None = None
) -> list[tuple[Codebook, dict]]:
    """The recipe's search (coder/warm_start.py: 8 draws from pi*_V, greedy flips, the best of
    ``restarts``, aimed at :func:`aimed_level` as a run aims it, or at V + ``aim``) on T's
    edges; its round code, and the chained codes keyed by 1 .. ``chain`` blocks before, each
    searched from the one below (coder/chained.py, as ``model.init.chain`` searches them),
    each written out as the codebook of all 2^k messages with what its search found."""
    pi = target_policy(mdp, "capacity", level)
    T, r, aim = Edges.of(torch.tensor(mdp.T)), torch.tensor(mdp.r), aimed_level(mdp, level, aim)
    start = time.perf_counter()
    code = searched_round_code(
        spec, torch.tensor(pi), T, r, aim, 8, 3000, restarts, mdp.initial_state, seed=0
    )  # (l, S_start, V, S, n_round): one round code, the same for every start
    J, reward = code_value(code[0, 0], T, r, mdp.initial_state)
    seconds = time.perf_counter() - start
    row = {"chained": False, "memory": 0, "J": J, "exact_reward": reward, "search_s": seconds}
    found = [(code, row)]
    start = time.perf_counter()
    chained = searched_chained_codes(code, mdp, spec, aim, torch.tensor(pi), 8, 3000, 0, chain)
    for memory, code in enumerate(chained, 1):
        seconds = time.perf_counter() - start  # after the shorter code's search
        J, reward = chain_value(code[0, 0], T, r, mdp.initial_state)
        row = {"chained": True, "memory": memory, "J": J, "exact_reward": reward}
        found.append((code, {**row, "search_s": seconds}))
        start = time.perf_counter()
    messages = all_messages(spec.k)
    starts = torch.zeros(len(messages), spec.rounds, dtype=torch.long)
    dtype = torch.from_numpy(np.empty(0, action_dtype(mdp.n_actions))).dtype
    books = [codewords(messages, starts, c, spec).to(dtype) for c, _ in found]  # (2^k, S, n)
    return [(Codebook(mdp, spec, b, pi, 0), f) for b, (_, f) in zip(books, found, strict=True)]


def run(args) -> int:
    check_enumerable(args.k)
    if args.chain < 0:
        raise ConfigError(f"--chain must be at least 0, got {args.chain}")
    if args.aim is not None and args.aim < 0:
        raise ConfigError(f"--aim must be at least 0, got {args.aim}")
    if args.chain and any(args.k // mu < args.chain + 1 for mu in args.mu):
        raise ConfigError(
            f"--chain {args.chain} needs more rounds than blocks before: k / mu >= "
            f"{args.chain + 1} for every --mu"
        )
    mdp, rows = load_env(args), []
    for mu in args.mu:
        spec = CodeSpec.create(args.k, mu, args.rate)
        for scheme, found in round_code_schemes(
            mdp, spec, args.min_reward, args.restarts, args.chain, args.aim
        ):
            report = evaluate(scheme, args.messages, 1024, args.seed, "continuous", ("ml",))
            rows.append({"mu": mu, "steps_per_round": spec.steps_per_round, **found, **report})
            lo, hi = report["ber_ci95"]
            print(
                f"mu = {mu} ({spec.steps_per_round} steps a round)"
                + (f", chained (memory {found['memory']})" if found["chained"] else "")
                + f": search {found['search_s']:.0f} s, "
                f"J = {found['J']:.3g}, block MAP BER {report['ber']:.3g} [{lo:.2g}, {hi:.2g}] "
                f"on {args.messages} messages at reward {report['reward']:.4g}"
            )
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    point = {"mdp": mdp.name, "V": args.min_reward, "rate": args.rate, "k": args.k, "aim": args.aim}
    out.write_text(json.dumps({**point, "rows": rows}, indent=1, default=str) + "\n")
    print(f"wrote {out}")
    return 0
