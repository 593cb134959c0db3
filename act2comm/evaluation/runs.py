"""One evaluation run from its settings: a trained checkpoint (its coder, refused where the
command line asks for another env or code, with the record of why this checkpoint), or a
baseline scheme built from the env and code settings; each is handed to
:func:`~act2comm.evaluation.evaluate.evaluate` and its report given its provenance."""

from __future__ import annotations

import hashlib
from pathlib import Path

from act2comm.coder.build import problem_from_config, rate_against_capacity
from act2comm.config import (
    BEAM_WIDTH,
    REWARD_SLACK,
    CodeConfig,
    ModelConfig,
    TrainConfig,
    as_dict,
    same,
)
from act2comm.errors import ConfigError
from act2comm.evaluation.evaluate import decoders_for, evaluate
from act2comm.evaluation.report import provenance
from act2comm.schemes.map_decoder import BEAM_DECODERS, MAP_DECODERS, check_enumerable
from act2comm.schemes.neural import load_coder
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.schemes.random_code import RandomCode
from act2comm.schemes.stored import stored_config

BASELINES = ("random_code", "posterior_matching")
LONG_LEARNED = "decoder=beam (or beam_bitwise) decodes a learned code at any k"


def _defining(code: CodeConfig, model: ModelConfig | None = None) -> dict:
    """The settings that define a point: the code's (and a trained coder's ``model``)."""
    return {
        "lam": None if model is None else model.control.lam,
        "mu": code.mu,
        "feedback": None if model is None else model.net.feedback,
        "target": code.target,
        "min_reward": code.min_reward,
    }


def check_requested(config: TrainConfig, requested: dict[str, object]) -> None:
    """Refuse a checkpoint whose env or code differs from a setting asked for on the command
    line (``requested``: flattened keys such as ``env.p``), rather than silently evaluating
    something else."""
    for key, want in requested.items():
        group, name = key.split(".", 1)
        have = config.env.get(name) if group == "env" else getattr(config.code, name, None)
        if not same(have, want):
            raise ConfigError(
                f"the checkpoint was trained with {key}={have}, not the requested {key}={want} "
                "(a checkpoint carries its own env and code)"
            )


def run_checkpoint(
    ckpt_path: str,
    n_messages: int,
    batch_size: int,
    seed: int,
    mode: str,
    decoder: str,
    requested: dict[str, object] | None = None,
    device: str = "cpu",
    beam_width: int = BEAM_WIDTH,
    **sampling,
) -> dict:
    """Evaluate a trained Act2Comm checkpoint, its networks on ``device``; ``requested``
    env/code settings must match; ``sampling``: burn-in, target errors and progress
    (:func:`evaluate`)."""
    scheme, ckpt = load_coder(ckpt_path, seed, device, beam_width)
    config = stored_config(ckpt)
    check_requested(config, requested or {})
    rules = decoders_for(decoder, scheme.decoders)
    if decoder in MAP_DECODERS:
        check_enumerable(scheme.spec.k, instead=LONG_LEARNED)  # before any message is sent
    print(rate_against_capacity(scheme.mdp, scheme.spec, config.code.min_reward)[1])
    report = evaluate(scheme, n_messages, batch_size, seed, mode, rules, **sampling)
    digest = hashlib.sha256(Path(ckpt_path).read_bytes()).hexdigest()
    point = provenance(
        seed=seed,
        env=scheme.mdp.name,
        scheme="act2comm",
        config=ckpt["hyper_parameters"]["config"],  # as the checkpoint stored it
        checkpoint_sha256=digest,
        **_defining(config.code, config.model),
    )
    extra = {"beam_width": beam_width} if decoder in BEAM_DECODERS else {}
    return {**report, **point, **extra, "checkpoint": checkpoint_choice(ckpt_path, ckpt)}


def checkpoint_choice(path: str | Path, ckpt: dict) -> dict:
    """Which checkpoint was evaluated and why: the validation it was saved at (iteration,
    BER, reward, whether the reward met the level) and the rule that chose it."""
    callbacks = ckpt.get("callbacks", {})
    monitors = [s.get("monitor") for name, s in callbacks.items() if "ModelCheckpoint" in name]
    best = Path(path).name.startswith("best")
    if best and "val/select" in monitors:
        why = (
            "best.ckpt: the lowest validation BER among validations whose reward met "
            f"code.min_reward within {REWARD_SLACK} (all of them without a level)"
        )
    elif best:
        why = f"best.ckpt: the lowest {monitors[0] if monitors else 'monitored value'}"
    else:
        why = "the weights the checkpoint holds (not chosen by validation)"
    return {"path": str(path), "validation": ckpt.get("validation") or None, "chosen_by": why}


def baseline_scheme(
    name: str,
    env: dict,
    code: CodeConfig,
    seed: int,
    order: str = "posterior",
    form: str = "table",
):
    """A scheme that needs no training, on the problem that ``env`` and ``code`` settings
    define: ``random_code`` or ``posterior_matching`` (messages laid out in ``order``, its
    posterior in ``form``)."""
    problem = problem_from_config(env, code)
    mdp, spec, policy = problem.mdp, problem.spec, problem.target
    if name == "random_code":
        return RandomCode(mdp, spec, policy, seed)
    if name == "posterior_matching":
        return PosteriorMatching(mdp, spec, policy, seed, order, form)
    raise ConfigError(f"no baseline scheme {name!r}")


def run_baseline(
    scheme_name: str,
    env: dict,
    code: CodeConfig,
    n_messages: int,
    batch_size: int,
    seed: int,
    mode: str,
    decoder: str = "ml",
    order: str = "posterior",
    form: str = "table",
    **sampling,
) -> dict:
    """Evaluate a baseline scheme (:func:`baseline_scheme`) on the problem of ``env`` and
    ``code``, decoded by block (``ml``) or bitwise (``ml_bitwise``) MAP."""
    scheme = baseline_scheme(scheme_name, env, code, seed, order, form)
    rules = decoders_for(decoder, scheme.decoders)
    print(rate_against_capacity(scheme.mdp, scheme.spec, code.min_reward)[1])
    report = evaluate(scheme, n_messages, batch_size, seed, mode, rules, **sampling)
    config = {"env": env, "code": as_dict(code)}
    point = provenance(
        seed=seed, env=scheme.mdp.name, scheme=scheme_name, config=config, **_defining(code)
    )
    extra = {"order": order, "form": form} if scheme_name == "posterior_matching" else {}
    return {**report, **point, **extra}
