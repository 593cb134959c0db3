"""Re-run one row of results/README.md: ``act2comm reproduce ROW [--seed N]``
(``make reproduce ROW=…``; the command line is :mod:`act2comm.apps.reproduce`).

The row (``conf/rows.yaml``) is trained with ``train.py`` (resuming its run folder under
``outputs/reproduce/`` if a killed run left a checkpoint there), then evaluated with
``evaluate.py`` -- the neural decoder, exact MAP, and the random-coding baseline at the same
env, k, R and reward level (beyond k = 16: the beam search in MAP's place, and no random
code; posterior matching is the baseline there, ``results/posterior_matching/``). Into
``checkpoints/ROW[_sN]/`` go ``last.ckpt``, ``evaluation.json``, ``evaluation_ml.json``,
``random_code.json`` and ``train.json`` (the exact command, iterations, wall time on this
machine and the validation learning curve).
"""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

from act2comm.config import CONF_DIR, TrainConfig
from act2comm.errors import Act2CommError
from act2comm.runtime.files import write_atomic
from act2comm.runtime.process import threads_for
from act2comm.schemes.map_decoder import MAX_K
from act2comm.schemes.stored import read_checkpoint, slim_checkpoint, stored_config

ROOT = Path.cwd()  # the checkout whose zoo this is: make runs the tools from its top folder
ROWS = CONF_DIR / "rows.yaml"


def load_rows(path: Path = ROWS) -> dict[str, dict]:
    """Every row of ``conf/rows.yaml`` with the defaults filled in."""
    doc = yaml.safe_load(path.read_text())
    return {name: {**doc["defaults"], **row} for name, row in doc["rows"].items()}


def row_dir_name(name: str, seed: int) -> str:
    return name if seed == 0 else f"{name}_s{seed}"


def learning_curve(tb_dir: Path) -> list[dict]:
    """Validation BER per iteration and wall seconds of training since the first validation.

    A resumed run writes a new event file; the time between its predecessor's last point and
    its own first (the pause, often hours) is not counted: it is replaced by the
    new segment's own first spacing."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    curve, wall = {}, 0.0
    for events in sorted(tb_dir.rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        if "val/ber" not in acc.Tags()["scalars"]:
            continue
        points = acc.Scalars("val/ber")
        times = [e.wall_time for e in points]
        first_gap = times[1] - times[0] if len(times) > 1 and curve else 0.0
        for e, t in zip(points, times, strict=True):
            at = wall + first_gap + t - times[0]
            curve[e.step] = {"iteration": e.step, "ber": e.value, "wall_s": round(at, 1)}
        wall = curve[points[-1].step]["wall_s"]
    return list(curve.values())


def _python(*args: str) -> float:
    """Run a project entry point; seconds it took."""
    command = [sys.executable, *args]
    print("+", shlex.join(command), flush=True)
    t0 = time.perf_counter()
    code = subprocess.run(command, cwd=ROOT).returncode
    if code:
        raise Act2CommError(f"{args[0]} failed (exit code {code}); its own message is above")
    return time.perf_counter() - t0


def random_code_args(config: TrainConfig, messages: int) -> list[str]:
    """``evaluate.py scheme=random_code`` at a checkpoint's env, k, mu, R and reward level."""
    env, code = config.env, config.code
    args = [f"env={env['name']}", *[f"env.{k}={v}" for k, v in env.items() if k != "name"]]
    args += [f"code.k={code.k}", f"code.mu={code.mu}", f"code.rate={code.rate}"]
    level = code.min_reward if code.target == "capacity" else None
    args += ["code.target=capacity", f"code.min_reward={'null' if level is None else level}"]
    return ["scheme=random_code", *args, f"n_messages={messages}"]


def reproduce(name: str, row: dict, seed: int, zoo: Path, runs: Path) -> Path:
    out = zoo / row_dir_name(name, seed)
    run = runs / out.name
    last = run / "checkpoints" / "last.ckpt"
    train = ["train.py", *row["train"], *row["budget"], f"seed={seed}"]
    train.append("trainer.enable_progress_bar=false")
    stamp = runs / f"{out.name}.command.txt"  # a killed run goes on, if it was this command
    if run.exists() and not (stamp.is_file() and stamp.read_text() == shlex.join(train)):
        shutil.rmtree(run)  # another command's run: start afresh
    resume = [f"ckpt_path={last}"] if last.exists() else []
    runs.mkdir(parents=True, exist_ok=True)
    stamp.write_text(shlex.join(train))
    wall = _python(*train, f"hydra.run.dir={run}", *resume)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob("*.ckpt"):
        stale.unlink()
    chosen = evaluated_checkpoint(run / "checkpoints")  # what the row is evaluated at
    slim_checkpoint(chosen, out / chosen.name)  # the zoo keeps it without optimizer state
    import torch

    ckpt = torch.load(last, map_location="cpu", weights_only=True)
    record = {
        "row": name,
        "what": row["what"],
        "paper_ber": row["paper"],
        "command": shlex.join(["python", *train]),
        "iterations": int(ckpt["state_dict"]["iteration"]),
        "wall_seconds_last_session": round(wall, 1),
        "threads": threads_for(None),  # what train.py took, by the same rule
        "learning_curve": learning_curve(run / "tb"),
    }
    write_atomic(out / "train.json", json.dumps(record, indent=1) + "\n")
    evaluate(row, out, run / "eval")
    return out


EVALUATIONS = ("evaluation.json", "evaluation_ml.json", "random_code.json")


def evaluated_checkpoint(out: Path) -> Path:
    """``best.ckpt`` (the lowest validation BER among validations that met the reward level,
    ``val/select``) where the row has one; rows trained before it existed have ``last.ckpt``
    only. Each evaluation JSON names the file and why it was chosen."""
    best = out / "best.ckpt"
    return best if best.is_file() else out / "last.ckpt"


def evaluations(row: dict, config: TrainConfig, path: Path) -> dict[str, list[str]]:
    """``evaluate.py``'s arguments for each of a row's JSONs, its checkpoint at ``path``: the
    neural decoder, exact MAP and the random-coding baseline at the point; beyond k = 16 the
    beam search stands in for MAP and there is no random code."""
    ckpt_arg = f"ckpt_path={path}"
    exact = config.code.k <= MAX_K
    out = {"evaluation.json": [ckpt_arg, f"n_messages={row['messages']}"]}
    if exact:
        out["random_code.json"] = random_code_args(config, row["random_code_messages"])
    if row["map"]:
        out["evaluation_ml.json"] = [
            ckpt_arg,
            f"decoder={'ml' if exact else 'beam'}",
            f"n_messages={row['map_messages']}",
            f"batch_size={1024 if exact else 256}",
        ]
    return out


def evaluate(row: dict, out: Path, scratch: Path, only=EVALUATIONS) -> None:
    """The row's evaluations (:func:`evaluations`; those named in ``only``) of its
    checkpoint (:func:`evaluated_checkpoint`)."""
    path = evaluated_checkpoint(out)
    todo = evaluations(row, stored_config(read_checkpoint(path)), path)
    for filename in only:
        if filename in todo:
            args = todo[filename]
            _python("evaluate.py", *args, f"output={out / filename}", f"hydra.run.dir={scratch}")
