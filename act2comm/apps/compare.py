"""``act2comm compare``: at one point, the learned coder(s), posterior matching and the random
code side by side, on the same messages and seed: one table with 95% intervals and message
counts, one JSON, one figure. The point is a checkpoint's (``--ckpt``, repeatable: every
checkpoint at the same env, k, R and level) or given (``--env``, ``--rate``,
``--min-reward``: the classical schemes only)."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import torch

from act2comm.apps.capacity import add_env_arguments, env_config
from act2comm.config import CodeConfig, upgrade
from act2comm.errors import ConfigError
from act2comm.evaluation.report import format_interval
from act2comm.evaluation.runs import run_baseline, run_checkpoint
from act2comm.runtime.files import prepare_output, write_atomic
from act2comm.schemes.map_decoder import MAX_K
from act2comm.schemes.posterior_matching import MAX_K as TABLE_MAX_K
from act2comm.schemes.stored import read_checkpoint, stored_config
from act2comm.viz.plots import paper_ber, plot_compare
from act2comm.zoo.results import kind


def add_arguments(parser) -> None:
    parser.add_argument(
        "--ckpt",
        action="append",
        default=[],
        metavar="PATH",
        help="a trained checkpoint (repeatable)",
    )
    add_env_arguments(parser, required=False)  # without --ckpt: the MDP
    parser.add_argument("--rate", help="without --ckpt: R = k / n")
    parser.add_argument("--min-reward", type=float, metavar="V", help="without --ckpt: V")
    parser.add_argument("--k", type=int, default=12, help="without --ckpt: message bits")
    parser.add_argument("--messages", type=int, default=20480, help="messages per scheme")
    parser.add_argument("--batch-size", type=int, default=4096)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--output", default="compare.json", help="the JSON")
    parser.add_argument("--figure", help="the figure (default: the JSON's name, .png)")
    parser.add_argument("--table", metavar="DIR", help="print the markdown table of DIR's JSONs")


def the_point(args) -> tuple[dict, CodeConfig]:
    """The env and code every scheme runs at: the checkpoints' (which must agree), or the
    arguments'."""
    if not args.ckpt:
        if (args.env or args.mdp) is None or args.rate is None or args.min_reward is None:
            raise ConfigError(
                "compare needs --ckpt PATH, or --env (or --mdp), --rate and --min-reward"
            )
        env = env_config(args)
        code = CodeConfig(k=args.k, rate=args.rate, target="capacity", min_reward=args.min_reward)
        return env, code
    points = []
    for path in args.ckpt:
        config = stored_config(read_checkpoint(path))
        code = config.code
        points.append(
            (
                config.env,
                CodeConfig(
                    k=code.k,
                    mu=code.mu,
                    rate=code.rate,
                    target="capacity",
                    min_reward=code.min_reward,
                ),
            )
        )
    for env, code in points[1:]:
        if (env, str(code)) != (points[0][0], str(points[0][1])):
            raise ConfigError(f"--ckpt: the checkpoints are at different points: {points}")
    if points[0][1].min_reward is None:
        raise ConfigError("--ckpt: the checkpoint has no reward level (code.min_reward)")
    return points[0]


def run(args) -> int:
    if args.table:
        print(markdown(Path(args.table)))
        return 0
    torch.set_num_threads(args.threads)
    env, code = the_point(args)
    out = prepare_output(args.output)
    figure = Path(args.figure) if args.figure else out.with_suffix(".png")
    common = dict(
        n_messages=args.messages,
        batch_size=args.batch_size,
        seed=args.seed,
        mode="continuous",
        message_seed=args.seed,
        progress=False,
    )
    rows = []
    for path in args.ckpt:
        report = run_checkpoint(path, decoder="neural", **common)
        made = kind(upgrade(report["config"]))  # learned, fixed_code or paper_critic
        rows.append({"label": f"{made} ({Path(path).parent.name})", **report, "kind": made})
    if code.k <= TABLE_MAX_K:
        report = run_baseline("posterior_matching", env, code, decoder="ml", **common)
        rows.append({"scheme": "posterior_matching", "label": "posterior matching", **report})
    if code.k <= MAX_K:
        report = run_baseline("random_code", env, code, decoder="ml", **common)
        rows.append({"scheme": "random_code", "label": "random code", **report})
    point = {
        "env": rows[0]["env"],
        "k": code.k,
        "rate": str(code.rate),
        "min_reward": code.min_reward,
        "seed": args.seed,
        "messages": args.messages,
    }
    print(table(point, rows))
    write_atomic(out, json.dumps({**point, "rows": rows}, indent=1) + "\n")
    plot_compare(point, rows, figure)
    print(f"wrote {out} and {figure}")
    return 0


def table(point: dict, rows: list[dict]) -> str:
    same = len({r["burn_in_messages"] for r in rows}) == 1  # then the counted ones match too
    sent = (
        f"the same {point['messages']} messages (seed {point['seed']}) for every scheme"
        if same
        else f"{point['messages']} messages each from seed {point['seed']}'s message stream "
        "(burn-ins differ)"
    )
    head = (
        f"{point['env']}, V = {point['min_reward']:g}, R = {point['rate']}, k = {point['k']}: "
        f"{sent}, 95% intervals"
    )
    width = max(len(r["label"]) for r in rows)
    lines = [head, f"{'scheme':<{width}}  {'BER':<32} {'BLER':<32} {'reward':<27} messages"]
    for r in rows:
        lines.append(
            f"{r['label']:<{width}}  {format_interval(r['ber'], r['ber_ci95'], '.2e'):<32} "
            f"{format_interval(r['bler'], r['bler_ci95'], '.2e'):<32} "
            f"{format_interval(r['reward'], r['reward_ci95'], '.4f'):<27} {r['n_messages']}"
        )
    return "\n".join(lines)


NAMES = {
    "lucky_wheel": "Lucky Wheel",
    "catch_ball": "Catch the Ball",
    "erratic_robot": "Erratic Robot",
}
COLUMNS = {
    "learned": "act2comm",
    "posterior matching": "posterior_matching",
    "random code": "random_code",
}  # header: the reports' scheme


def markdown(folder: Path) -> str:
    """The README's headline table from the compare JSONs in ``folder``: per point the
    paper's BER and each scheme's with its 95% interval, the message count in the header
    where every row has the same (else in the cell)."""
    docs = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
    if not docs:
        raise ConfigError(f"--table: no compare JSON in {folder}")
    docs.sort(key=lambda d: (d["env"], -float(Fraction(d["rate"])), d["min_reward"]))
    counts = {r["n_messages"] for d in docs for r in d["rows"]}
    each = f", {counts.pop()} messages" if len(counts) == 1 else ""
    head = ["point", "paper", *(f"{column}{each}" for column in COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in docs:
        base, _, p = d["env"].partition("(")
        slip = p.rstrip(")").replace("=", " = ")
        label = NAMES.get(base, base) + (f" {slip}" if base == "catch_ball" else "")
        paper = paper_ber(d["env"], d["min_reward"], float(Fraction(d["rate"])))
        cells = [
            f"{label}, V = {d['min_reward']:g}, R = {d['rate']}",
            "—" if paper is None else _sci(paper, 1),
        ]
        for scheme in COLUMNS.values():  # the learned column: learned rows only
            row = next((r for r in d["rows"] if _column(r) == scheme), None)
            cells.append("—" if row is None else _cell(row, each))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _column(row: dict) -> str | None:
    """The column a compare row goes in: its scheme, a checkpoint's only where its config is
    of kind ``learned`` (kinds never share a column)."""
    if row["scheme"] == "act2comm" and kind(upgrade(row["config"])) != "learned":
        return None
    return row["scheme"]


def _cell(row: dict, counted: str) -> str:
    lo, hi = row["ber_ci95"]
    ber = _sci(row["ber"], 2) if row["ber"] else "0"
    text = f"{ber} [{_sci(lo, 1) if lo else 0}, {_sci(hi, 1)}]"
    return text if counted else f"{text} ({row['n_messages']})"


def _sci(x: float, digits: int) -> str:
    """x as 1.5e-2 (the README's style): ``digits`` after the point, trailing zeros of a
    one-digit mantissa dropped."""
    mantissa, exponent = f"{x:.{digits}e}".split("e")
    if digits == 1:
        mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exponent)}" if int(exponent) else mantissa
