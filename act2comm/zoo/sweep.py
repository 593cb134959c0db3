"""From a Hydra sweep to the paper's trade-off figures: ``act2comm sweep DIR``
(:mod:`act2comm.apps.sweep`).

``python train.py -m hydra/launcher=joblib +experiment=wheel model.control.lam=0,2
code.rate=1/2,1/3`` leaves one job folder per setting under ``multirun/DATE/TIME/N``. This
evaluates each job's ``checkpoints/best.ckpt`` (``last.ckpt`` where a job has none;
``evaluation.json`` beside it), prints one line per job with the overrides that define it, and
draws the trade-off views of every environment in the sweep (``DIR/ENV_tradeoff.png``, see
:mod:`act2comm.viz.plots`).
"""

from __future__ import annotations

import json
from pathlib import Path

from act2comm.errors import Act2CommError
from act2comm.mdp import load_yaml
from act2comm.runtime.files import write_atomic


def jobs(sweep_dir: Path) -> list[Path]:
    """Job folders of a sweep: those holding a final checkpoint."""
    found = sorted(p.parents[1] for p in sweep_dir.rglob("checkpoints/last.ckpt"))
    if not found:
        raise Act2CommError(f"no job with checkpoints/last.ckpt under {sweep_dir}")
    return found


def overrides(job: Path) -> list[str]:
    path = job / ".hydra" / "overrides.yaml"
    return load_yaml(path.read_text(), str(path)) if path.is_file() else []


def collect(
    sweep_dir: Path,
    n_messages: int,
    batch_size: int,
    decoder: str,
    seed: int,
    copy_to: Path | None = None,
):
    """Evaluate every job; a job that cannot be evaluated (a corrupt checkpoint, say) is
    reported and skipped. ``copy_to``: each report also goes to ``copy_to/JOB.json`` (e.g.
    ``results/sweeps/NAME``, which ``act2comm results`` draws). Returns the reports
    and the broken jobs' folders."""
    from act2comm.evaluation.runs import run_checkpoint

    reports, broken = [], []
    for job in jobs(sweep_dir):
        best = job / "checkpoints" / "best.ckpt"
        try:
            report = run_checkpoint(
                str(best if best.is_file() else job / "checkpoints" / "last.ckpt"),
                n_messages,
                batch_size,
                seed,
                "continuous",
                decoder,
            )
        except Act2CommError as e:
            print(f"{job.name:>4}  error: {e}")
            broken.append(job)
            continue
        report["overrides"] = overrides(job)
        for path in [job / "evaluation.json"] + ([copy_to / f"{job.name}.json"] if copy_to else []):
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, json.dumps(report, indent=1) + "\n")
        lo, hi = report["ber_ci95"]
        point = f"reward {report['reward']:.4f}  R {report['rate']:.3g}"
        print(f"{job.name:>4}  BER {report['ber']:.3e} [{lo:.2e}, {hi:.2e}]  {point}  ", end="")
        print(" ".join(report["overrides"]))
        reports.append(report)
    return reports, broken
