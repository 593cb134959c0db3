"""Evaluate a scheme at a point: a trained checkpoint (:func:`run_checkpoint`), a baseline
built from env and code settings (:func:`run_baseline`), or any scheme (:func:`evaluate`).

Messages are sent back to back (continuous operation) from up to ``batch_size`` independent
slots, each starting in the MDP's initial state and counted only after a burn-in, or each
message from the initial state (``mode=reset``). The report carries BER and BLER with 95%
intervals (messages as the units), the reward with its interval, C(V) at the reward reached,
the message count, how they were sampled (slots, messages per slot, burn-in) and the
provenance of the numbers. The loop is :mod:`~act2comm.evaluation.loop`, what it counts
:mod:`~act2comm.evaluation.accumulators`, the report :mod:`~act2comm.evaluation.report`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import torch

from act2comm.coder.build import problem_from_config
from act2comm.config import MODES, REWARD_SLACK, CodeConfig, ModelConfig, TrainConfig, as_dict, same
from act2comm.errors import ConfigError
from act2comm.evaluation import loop
from act2comm.evaluation.accumulators import (
    BitErrors,
    CodewordFrequencies,
    MapGain,
    PlayedFrequencies,
    Reward,
)
from act2comm.evaluation.report import measurements, provenance
from act2comm.schemes import Scheme
from act2comm.schemes.map_decoder import MAP_DECODERS, check_enumerable
from act2comm.schemes.neural import load_coder
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.schemes.random_code import RandomCode
from act2comm.schemes.stored import stored_config

BASELINES = ("random_code", "posterior_matching")


class SchemeSource:
    """A scheme as the loop's source: each batch sends ``slots`` messages of k random bits
    (drawn from ``gen``) and decodes them with every rule in ``decoders``. Continuous
    operation: each slot starts where its last message ended; ``mode="reset"``: in s_0."""

    def __init__(self, scheme: Scheme, decoders, slots: int, mode: str, gen: torch.Generator):
        self.scheme, self.decoders, self.mode, self.gen = scheme, tuple(decoders), mode, gen
        self.initial = torch.full((slots,), scheme.mdp.initial_state, dtype=torch.long)
        self.slots = self.initial

    def _bits(self) -> torch.Tensor:
        shape = (self.initial.shape[0], self.scheme.spec.k)
        return torch.randint(0, 2, shape, generator=self.gen, device="cpu")

    def warm_up(self) -> None:
        sent = self.scheme.transmit(self._bits(), self.slots, self.gen)
        self.slots = sent.states[:, -1].cpu()

    def __call__(self) -> loop.Batch:
        bits = self._bits()
        start = self.slots if self.mode == "continuous" else self.initial
        sent = self.scheme.transmit(bits, start, self.gen)
        decoded = self.scheme.decode(sent.states, self.decoders)
        self.slots = sent.states[:, -1]
        return loop.Batch(bits, {rule: decoded[rule] for rule in self.decoders}, sent)


@torch.no_grad()
def evaluate(
    scheme: Scheme,
    n_messages: int,
    batch_size: int,
    seed: int,
    mode: str = "continuous",
    decoders=("neural",),
    burn_in: int | None = None,
    target_errors: int | None = None,
    max_messages: int | None = None,
    target_unit: str = "bit",
    progress: bool | None = None,
) -> dict:
    """Send messages with a scheme and decode each batch with every rule in ``decoders``
    (the first one heads the report).

    Continuous operation: ``slots`` = min(batch_size, messages) independent slots start in
    s_0; each first sends ``burn_in`` messages that are not counted (default
    :meth:`TabularMDP.burn_in_messages`), then its counted messages back to back, so reward,
    BER and C(V) are those of the long-run regime whatever the message count.
    ``mode="reset"`` starts every message in s_0 (no burn-in). ``n_messages`` is rounded up
    to whole batches; with ``target_errors`` messages go until that many bit errors (or
    message errors, ``target_unit="block"``) of the first decoder or ``max_messages``
    (sionna's ``sim_ber`` rule). ``progress``: a bar (None: when stderr is a terminal).

    A scheme has ``spec``, ``mdp``, ``channel``, ``target`` (pi), ``decoders`` (the rules it
    offers), ``transmit(bits, slots, gen) -> Transmission`` and ``decode(states, rules) ->
    {rule: bits}``.
    """
    batches = loop.plan(n_messages, batch_size, target_errors, max_messages)
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
    unknown = [d for d in decoders if d not in scheme.decoders]
    if unknown:
        raise ConfigError(f"decoder must be one of {scheme.decoders}, got {unknown[0]!r}")
    spec, mdp = scheme.spec, scheme.mdp
    if mode == "reset":
        burn_in = 0
    elif burn_in is None:
        burn_in = mdp.burn_in_messages(scheme.target, spec.n)
    errors = [BitErrors(rule, spec.k, seed) for rule in decoders]
    gain = MapGain(spec.k, decoders)
    reward = Reward(scheme.channel.rewards, batches.slots)
    codewords, played = CodewordFrequencies(scheme.target), PlayedFrequencies(scheme.target)
    gen = torch.Generator().manual_seed(seed)
    source = SchemeSource(scheme, decoders, batches.slots, mode, gen)
    ran = loop.run(
        source,
        [*errors, gain, reward, codewords, played],
        slots=batches.slots,
        rounds=batches.rounds,
        burn_in=burn_in,
        target_errors=target_errors,
        target_unit=target_unit,
        progress=progress,
    )
    return measurements(
        decoders={e.rule: e.compute() for e in errors},
        map_gain=gain.compute(),
        reward=reward.compute(),
        policy_mse=codewords.compute(),
        played_mse=played.compute(),
        mdp=mdp,
        k=spec.k,
        n=spec.n,
        rate=float(spec.rate),
        n_messages=ran.messages,
        slots=batches.slots,
        messages_per_slot=ran.rounds,
        burn_in=burn_in,
        target_errors=target_errors,
        target_unit=target_unit,
        seconds=ran.seconds,
        mode=mode,
    )


def decoders_for(decoder: str, offered) -> tuple[str, ...]:
    """The rules run on the same messages: the requested one first; asking for an exact MAP
    rule also runs every other rule the scheme offers (the MAP posterior is shared, the
    neural decoder is cheap), so the report compares them."""
    if decoder not in MAP_DECODERS:
        return (decoder,)
    return (decoder, *[d for d in offered if d != decoder])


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
    **sampling,
) -> dict:
    """Evaluate a trained Act2Comm checkpoint, its networks on ``device``; ``requested``
    env/code settings must match; ``sampling``: burn-in, target errors and progress
    (:func:`evaluate`)."""
    scheme, ckpt = load_coder(ckpt_path, seed, device)
    config = stored_config(ckpt)
    check_requested(config, requested or {})
    rules = decoders_for(decoder, scheme.decoders)
    if decoder in MAP_DECODERS:
        check_enumerable(scheme.spec.k)  # before any message is sent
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
    return {**report, **point, "checkpoint": checkpoint_choice(ckpt_path, ckpt)}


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


def baseline_scheme(name: str, env: dict, code: CodeConfig, seed: int, order: str = "posterior"):
    """A scheme that needs no training, on the problem that ``env`` and ``code`` settings
    define: ``random_code`` or ``posterior_matching`` (messages laid out in ``order``)."""
    problem = problem_from_config(env, code)
    mdp, spec, policy = problem.mdp, problem.spec, problem.target
    if name == "random_code":
        return RandomCode(mdp, spec, policy, seed)
    if name == "posterior_matching":
        return PosteriorMatching(mdp, spec, policy, seed, order)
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
    **sampling,
) -> dict:
    """Evaluate a baseline scheme (:func:`baseline_scheme`) on the problem of ``env`` and
    ``code``, decoded by block (``ml``) or bitwise (``ml_bitwise``) MAP."""
    scheme = baseline_scheme(scheme_name, env, code, seed, order)
    rules = decoders_for(decoder, scheme.decoders)
    report = evaluate(scheme, n_messages, batch_size, seed, mode, rules, **sampling)
    config = {"env": env, "code": as_dict(code)}
    point = provenance(
        seed=seed, env=scheme.mdp.name, scheme=scheme_name, config=config, **_defining(code)
    )
    extra = {"order": order} if scheme_name == "posterior_matching" else {}
    return {**report, **point, **extra}
