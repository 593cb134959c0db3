"""Regenerate ``results/README.md`` and its figures from the checkpoint zoo:
``act2comm results [--zoo checkpoints] [--out results]`` (:mod:`act2comm.apps.results`).

For every row of ``conf/rows.yaml`` found in the zoo (its seeds ``ROW``, ``ROW_s1``, ...):
the paper's BER, ours with the neural decoder and with exact MAP (95% intervals, message
counts), the random-coding baseline at the same env, k, R and reward level, the reward
reached, C(V) and R / C(V), the training budget and its wall time; then the paper-style
trade-off figures per environment and the learning curves.
"""

from __future__ import annotations

import json
from pathlib import Path

from act2comm.config import REWARD_SLACK, TrainConfig, upgrade
from act2comm.mdp import slug
from act2comm.zoo.reproduce import ROOT, row_dir_name


def _read(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _ber(report: dict | None, rule: str | None = None) -> str:
    if report is None:
        return "—"
    r = report["decoders"][rule] if rule else report
    lo, hi = r["ber_ci95"]
    if r["ber"] == 0:
        return f"0 [0, {hi:.2g}] ({report['n_messages']})"
    return f"{r['ber']:.3g} [{lo:.2g}, {hi:.2g}] ({report['n_messages']})"


def _map_rule(report: dict | None) -> str:
    """Bitwise MAP, or beyond k = 16 its beam search (decoder=beam)."""
    return "ml_bitwise" if report is None or "ml_bitwise" in report["decoders"] else "beam_bitwise"


def _ratio(value: float | None) -> str:
    """R / C(V); none where C(V) = 0 at the reward reached."""
    return "—" if value is None else f"{value:.3f}"


def _key(report: dict) -> tuple:
    """What makes two evaluations the same point: env, k, rate, reward level."""
    level = report.get("min_reward") if report.get("target") == "capacity" else None
    if report.get("scheme") == "act2comm" and not report.get("lam"):
        level = None  # lambda = 0: pure communication, whatever the target
    return report["env"], report["k"], round(report["rate"], 6), level


def posterior_matching(folder: Path) -> dict[tuple, dict]:
    """Posterior-matching evaluations (``results/posterior_matching/*.json``) by point."""
    reports = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
    return {_key(r): r for r in reports if r.get("scheme") == "posterior_matching"}


def grid_reports(folder: Path) -> list[dict]:
    """Evaluations over a grid of reward levels, drawn as curves: the baselines (``make
    baselines``, ``results/baselines/*/N/evaluation.json``) and the swept checkpoints
    (``act2comm sweep DIR --copy-to results/sweeps/NAME``)."""
    return [{**r, "curve": True} for path in sorted(folder.rglob("*.json")) if (r := _read(path))]


def entries(zoo: Path, rows: dict[str, dict], pm: dict[tuple, dict] | None = None) -> list[dict]:
    """One entry per zoo folder that holds a row's evaluation."""
    out = []
    for name, row in rows.items():
        for seed in range(10):
            folder = zoo / row_dir_name(name, seed)
            neural = _read(folder / "evaluation.json")
            if neural is None:
                continue
            out.append(
                {
                    "row": name,
                    "seed": seed,
                    "folder": folder,
                    "spec": row,
                    "train": _read(folder / "train.json") or {},
                    "neural": neural,
                    "map": _read(folder / "evaluation_ml.json"),
                    "random": _read(folder / "random_code.json"),
                    "pm": (pm or {}).get(_key(neural)),
                }
            )
    return out


def kind(config: TrainConfig) -> str:
    """``learned`` (the encoder trained), ``fixed_code`` (a designed code played, only the
    decoder learned: ``model.tail.encoder_iterations=0`` after a ``model.init.code``) or
    ``paper_critic`` (the paper's recipe as written: the critic from a random start, the
    control loss on the codeword, a fixed lambda)."""
    model = config.model
    if model.init.code and model.tail.encoder_iterations == 0:
        return "fixed_code"
    as_written = (
        model.loss.encoder == "critic"
        and model.init.code is None
        and model.control.of == "codeword"
        and model.control.update == "none"
    )
    return "paper_critic" if as_written else "learned"


def fitted_to(config: TrainConfig) -> str | None:
    """What the encoder was first fitted to: null (a random start), ``simplex``,
    ``random_code`` (drawn from the target policy), ``searched_code`` (drawn, then
    searched on its union bound and long-run reward: ``model.init.search`` > 0) or
    ``searched_start_code`` (that search, then one code per start state:
    ``model.init.by_start``) or ``searched_chained_code`` (that search, then a tail-biting
    chained code: ``model.init.chain``)."""
    init = config.model.init
    if init.code != "random_code" or not init.search:
        return init.code
    if init.chain:
        return "searched_chained_code"
    return "searched_start_code" if init.by_start else "searched_code"


def train_wall(train: dict) -> float | None:
    """A row's training wall seconds: ``wall_seconds`` (all its runs, where a row was
    resumed) or its one run's."""
    return train.get("wall_seconds", train.get("wall_seconds_last_session"))


def zoo_index(items: list[dict]) -> list[dict]:
    """``results/zoo.json``: the zoo, one machine-readable entry per evaluated checkpoint."""
    out = []
    for e in items:
        report, train = e["neural"], e["train"]
        config = upgrade(report["config"])
        level = report["min_reward"] if (report.get("lam") or 0) > 0 else None
        wall = train_wall(train)
        path = Path(report.get("checkpoint", {}).get("path") or e["folder"] / "last.ckpt")
        checkpoint = str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)
        kept = (e["folder"] / path.name).is_file()  # else its JSONs only (zoo_checkpoint)
        out.append(
            {
                "name": e["row"] if e["seed"] == 0 else f"{e['row']}_s{e['seed']}",
                "env": config.env["name"],
                "p": config.env.get("p"),
                "k": report["k"],
                "rate": report["rate"],
                "min_reward": level,
                "kind": kind(config),
                "encoder_init": fitted_to(config),
                "checkpoint": checkpoint if kept else None,
                "superseded_by": e["spec"].get("superseded_by"),
                "ber": report["ber"],
                "ber_ci95": report["ber_ci95"],
                "reward": report["reward"],
                "reward_ci95": report["reward_ci95"],
                "n_messages": report["n_messages"],
                "iterations": train.get("iterations"),
                "wall_minutes": None if wall is None else round(wall / 60, 1),
            }
        )
    return out


def zoo_checkpoint(e: dict) -> str:
    """The table's checkpoint cell: the file the zoo keeps for the entry, or why it keeps
    none (a superseded row, a seed other than 0: their JSONs only; ``make reproduce`` makes
    the checkpoint again)."""
    kept = sorted(p.name for p in e["folder"].glob("*.ckpt"))
    if kept:
        return ", ".join(f"`{name}`" for name in kept)
    superseded = e["spec"].get("superseded_by")
    return f"— (superseded by {superseded})" if superseded else "— (seed 0 kept)"


def table(items: list[dict]) -> str:
    head = (
        "| row | seed | paper BER | ours, neural BER [95%] (messages) | "
        "ours, MAP BER (beam, k > 16) | random code BER | posterior matching BER | "
        "reward [95%] (target) | C(V) | R / C(V) | "
        "iterations | wall | checkpoint |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for e in items:
        n, t = e["neural"], e["train"]
        lo, hi = n["reward_ci95"]
        paper = e["spec"]["paper"]
        wall = train_wall(t)
        lines.append(
            f"| {e['row']} | {e['seed']} | {'—' if paper is None else f'{paper:g}'} | "
            f"{_ber(n)} | {_ber(e['map'], _map_rule(e['map']))} | "
            f"{_ber(e['random'], 'ml_bitwise')} | "
            f"{_ber(e['pm'], 'ml_bitwise')} | "
            f"{n['reward']:.3f} [{lo:.3f}, {hi:.3f}] ({_target(n)}) | "
            f"{n['capacity_bits_at_reward']:.4f} | {_ratio(n['rate_over_capacity'])} | "
            f"{t.get('iterations', '—')} | {'—' if wall is None else f'{wall / 60:.0f} min'} | "
            f"{zoo_checkpoint(e)} |"
        )
    return head + "\n".join(lines) + "\n"


def _target(report: dict) -> str:
    """The reward level asked for, and whether the evaluation reached it within REWARD_SLACK."""
    level = report.get("min_reward")
    if level is None:
        return "—"
    short = level - report["reward"]
    return f"{level:g}, met" if short <= REWARD_SLACK else f"{level:g}, short by {short:.2f}"


def spread(items: list[dict]) -> str:
    """Rows with several seeds: the spread of the neural BER, against the paper's."""
    lines = []
    for name in dict.fromkeys(e["row"] for e in items):
        runs = [e for e in items if e["row"] == name]
        if len(runs) < 2:
            continue
        bers = [e["neural"]["ber"] for e in runs]
        paper = runs[0]["spec"]["paper"]
        below = "—"
        if paper is not None:  # seeds whose 95% upper end is at or below the paper's BER
            below = f"{sum(e['neural']['ber_ci95'][1] <= paper for e in runs)} of {len(runs)}"
        lines.append(
            f"| {name} | {len(bers)} | {'—' if paper is None else f'{paper:g}'} | "
            f"{min(bers):.3g} | {sum(bers) / len(bers):.3g} | {max(bers):.3g} | {below} |"
        )
    if not lines:
        return ""
    head = (
        "| row | seeds | paper BER | min BER | mean BER | max BER | upper 95% end <= paper |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    return head + "\n".join(lines) + "\n"


def _paper_ber(report: dict) -> str:
    """The paper's BER at this env, reward level and rate (its trade-off table), if it has one."""
    from act2comm.viz.plots import paper_ber

    ber = paper_ber(report["env"], report.get("min_reward"), report["rate"])
    return "—" if ber is None else f"{ber:g}"


def pm_table(pm: dict[tuple, dict]) -> str:
    """Posterior matching at every point evaluated, and per environment and reward level the
    highest rate whose BER's 95% upper end is at most 1e-4."""
    if not pm:
        return ""
    lines = [
        "| env | V | R | messages | BER [95%] | BLER [95%] | reward [95%] | C(V) | R / C(V) "
        "| paper BER |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    best: dict[tuple, tuple[float, float]] = {}
    for key in sorted(pm, key=lambda k: (k[0], k[3] or 0, k[2])):
        r = pm[key]
        b = r["decoders"]["ml_bitwise"]
        lo, hi = r["reward_ci95"]
        blo, bhi = r["bler_ci95"]
        level = "—" if key[3] is None else f"{key[3]:g}"
        ber = _ber(r, "ml_bitwise").rsplit(" (", 1)[0]
        lines.append(
            f"| {r['env']} | {level} | {r['rate']:.3g} | {r['n_messages']} | {ber} "
            f"| {r['bler']:.2g} [{blo:.2g}, {bhi:.2g}] | {r['reward']:.3f} [{lo:.3f}, {hi:.3f}] "
            f"| {r['capacity_bits_at_reward']:.3f} | {_ratio(r['rate_over_capacity'])} "
            f"| {_paper_ber(r)} |"
        )
        if b["ber_ci95"][1] <= 1e-4:
            point = (r["rate"], r["capacity_bits_at_reward"])
            best[(r["env"], level)] = max(best.get((r["env"], level), point), point)
    lines += ["", "Highest rate evaluated with BER's 95% upper end <= 1e-4:", ""]
    lines += ["| env | V | rate | C(V) at the reward reached |", "|---|---|---|---|"]
    for (env, level), (rate, cap) in sorted(best.items()):
        lines.append(f"| {env} | {level} | {rate:.3g} | {cap:.3f} |")
    return "\n".join(lines) + "\n"


def curve_name(key: tuple) -> str:
    """learning_curves_ENV_kK_rR[_vV].png for a point (env, k, rate, reward level)."""

    env, k, rate, level = key
    tail = "" if level is None else f"_v{level:g}"
    return f"learning_curves_{slug(env)}_k{k}_r{rate:.3g}{tail}.png"


def plot_learning_curves(items: list[dict], folder: Path) -> list[Path]:
    """One figure per point (its rows and seeds), validation BER against iterations and
    wall time, log axis."""
    from act2comm.viz.plots import plt

    groups: dict[tuple, list] = {}
    for e in items:
        if e["train"].get("learning_curve"):
            groups.setdefault(_key(e["neural"]), []).append(e)
    paths = []
    for key, group in groups.items():
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), dpi=110)
        for e in group:
            c = e["train"]["learning_curve"]
            ber = [p["ber"] for p in c]
            axes[0].plot(
                [p["iteration"] for p in c], ber, "o-", ms=3, label=f"{e['row']} s{e['seed']}"
            )
            axes[1].plot([p["wall_s"] / 60 for p in c], ber, "o-", ms=3)
        for ax, x in zip(axes, ("iterations", "wall minutes (one thread)"), strict=True):
            ax.set_xlabel(x)
            ax.set_ylabel("validation BER")
            ax.set_yscale("log")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        env, k, rate, level = key
        reward = "" if level is None else f", V = {level:g}"
        fig.suptitle(f"learning curves: {env}, k = {k}, R = {rate:.3g}{reward}")
        fig.tight_layout()
        paths.append(folder / curve_name(key))
        fig.savefig(paths[-1])
        plt.close(fig)
    return paths


def write(zoo: Path, out: Path, rows: dict[str, dict]) -> Path:
    pm = posterior_matching(out / "posterior_matching")
    from act2comm.viz.plots import plot_by_env

    items = entries(zoo, rows, pm)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    cited = [e for e in items if not e["spec"].get("superseded_by")]  # what the zoo cites
    reports = [r for e in cited for r in (e["neural"], e["random"]) if r]
    for r in reports:  # the figures label each act2comm point by its kind
        if r["scheme"] == "act2comm":
            r["kind"] = kind(upgrade(r["config"]))
    swept = grid_reports(out / "sweeps")
    for r in swept:
        r["kind"] = kind(upgrade(r["config"]))
    reports += list(pm.values()) + grid_reports(out / "baselines") + swept
    pictures = plot_by_env(reports, figures)
    for old in figures.glob("learning_curves*.png"):  # points may have left the zoo
        old.unlink()
    pictures += plot_learning_curves(items, figures)
    text = [
        "# Results: the checkpoint zoo against the paper\n",
        "Generated by `act2comm results` from `checkpoints/*/` — do not edit. "
        "Each row: `make reproduce ROW=name` re-trains and re-evaluates it "
        "(`conf/rows.yaml`); `python evaluate.py ckpt_path=checkpoints/ROW/best.ckpt` "
        "re-checks a checkpoint (`last.ckpt` for rows trained before `best.ckpt` was chosen "
        "by validation BER among validations meeting the reward level; each evaluation "
        "JSON's `checkpoint` says which and why). The zoo keeps the checkpoint of each row's "
        "seed 0; a superseded row (`superseded_by`: the same point and kind at a lower BER) and "
        "the other seeds keep their JSONs. `zoo.json` indexes the rows. BER "
        "intervals are 95% over messages (the count in brackets); a zero-error BER is "
        "given with its upper end. MAP, random code and posterior matching "
        "(`results/posterior_matching/`, same env, k, R and reward "
        "level): bitwise MAP (minimum BER). Wall times are on 2 CPU cores.\n",
        table(items),
        spread(items),
        "\n## Posterior matching (no training)\n",
        pm_table(pm),
        "\n## Figures\n",
        *[f"![{p.stem}](figures/{p.name})\n" for p in pictures],
    ]
    path = out / "README.md"
    path.write_text("\n".join(t for t in text if t))
    (out / "zoo.json").write_text(json.dumps(zoo_index(items), indent=1) + "\n")
    return path
