"""Evaluate a checkpoint or a baseline scheme (``act2comm-evaluate``, ``act2comm evaluate`` or
``python evaluate.py``): ``ckpt_path=PATH`` or ``scheme=random_code env=... code.k=...``
(Hydra, conf/evaluate.yaml)."""

import json
import sys
from dataclasses import dataclass

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from act2comm.apps.common import exit_on_error, hydra_exit_codes
from act2comm.config import CONF_DIR, CodeConfig, EvaluateConfig, as_dict, validate
from act2comm.errors import ConfigError
from act2comm.evaluation.report import format_table
from act2comm.evaluation.runs import BASELINES, run_baseline, run_checkpoint
from act2comm.runtime.allocator import keep_freed_memory
from act2comm.runtime.files import prepare_output, write_atomic
from act2comm.runtime.process import threads_for
from act2comm.runtime.run_folder import note_existing_run_dirs, run_folder


@dataclass(frozen=True)
class Job:
    """What one evaluation run takes from its settings."""

    scheme: str
    ckpt_path: str | None
    decoder: str | None
    beam_width: int
    order: str
    form: str
    device: str
    threads: int | None
    output: str | None
    env: dict  # a baseline's problem: the MDP
    code: CodeConfig  # and the code
    common: dict  # n_messages, batch_size, seed, mode
    sampling: dict  # burn_in, target_errors, max_messages, target_unit, progress


def read_settings(config: EvaluateConfig) -> Job:
    """The one place that reads the validated config."""
    return Job(
        scheme=config.scheme,
        ckpt_path=config.ckpt_path,
        decoder=config.decoder,
        beam_width=config.beam_width,
        order=config.order,
        form=config.form,
        device=config.device,
        threads=config.threads,
        output=config.output,
        env=config.env,
        code=config.code,
        common={k: getattr(config, k) for k in ("n_messages", "batch_size", "seed", "mode")},
        sampling={
            k: getattr(config, k)
            for k in ("burn_in", "target_errors", "max_messages", "target_unit", "progress")
        },
    )


def requested_settings(groups: dict, overrides) -> dict[str, object]:
    """The env and code settings named on the command line (Hydra's task ``overrides``),
    flattened (``env.p``), with their values in ``groups`` ({"env": ..., "code": ...}); a
    whole group (``env=catch_ball``) names every setting of that group."""
    wanted = {}
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        group = key.split(".", 1)[0]
        if group in ("env", "code"):
            names = groups[group].keys() if key == group else [key.split(".", 1)[1]]
            wanted.update({f"{group}.{name}": groups[group].get(name) for name in names})
    return wanted


def evaluate_job(job: Job, overrides) -> dict:
    """Run the scheme the settings name: a baseline, or the checkpoint at ``ckpt_path``
    (refused where a setting on the command line differs from the checkpoint's own)."""
    if job.scheme in BASELINES:
        decoder = job.decoder or "ml"
        return run_baseline(
            job.scheme,
            job.env,
            job.code,
            **job.common,
            decoder=decoder,
            order=job.order,
            form=job.form,
            **job.sampling,
        )
    if job.scheme == "act2comm":
        if job.ckpt_path is None:
            raise ConfigError("scheme=act2comm needs ckpt_path=PATH")
        return run_checkpoint(
            job.ckpt_path,
            **job.common,
            decoder=job.decoder or "neural",
            beam_width=job.beam_width,
            requested=requested_settings({"env": job.env, "code": as_dict(job.code)}, overrides),
            device=job.device,
            **job.sampling,
        )
    raise ConfigError(
        f"scheme must be act2comm, random_code or posterior_matching, got {job.scheme!r}"
    )


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="evaluate")
@exit_on_error(keep_memory=False)
def main(cfg: DictConfig) -> None:
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("hydra", None)
    job = read_settings(validate(config, EvaluateConfig))
    # freed memory kept for the coder's tensors; a baseline's large numpy arrays, of other
    # sizes every batch, fragmented that heap (posterior matching at k = 128, batch 4096:
    # 0.73 GB peak after one batch, 0.99 GB after 25), so glibc's own thresholds serve them
    keep_freed_memory(job.scheme not in BASELINES)
    with run_folder(config, "evaluate") as folder:
        out = prepare_output(job.output or f"{folder}/evaluation.json")
        # (before any work: an unwritable output is found now)
        torch.set_num_threads(threads_for(job.threads))
        report = evaluate_job(job, HydraConfig.get().overrides.task)
        print(format_table(report))
        write_atomic(out, json.dumps(report, indent=1) + "\n")
        print(f"wrote {out}")


def run() -> None:
    """The console script ``act2comm-evaluate`` and ``python evaluate.py``."""
    note_existing_run_dirs(sys.argv[1:])
    with hydra_exit_codes(EvaluateConfig):
        main()


if __name__ == "__main__":  # act2comm evaluate
    run()
