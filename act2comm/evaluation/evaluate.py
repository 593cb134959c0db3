"""Evaluate a trained Act2Comm checkpoint: ``python evaluate.py ckpt_path=PATH``.

Messages are sent back to back (continuous operation) from up to ``batch_size`` independent
slots, each starting in the MDP's initial state and counted only after a burn-in, or each
message from the initial state (``mode=reset``). The report carries BER and BLER with 95%
intervals (messages as the units), the reward with its interval, C(V) at the reward reached,
the message count, how they were sampled (slots, messages per slot, burn-in) and the
provenance of the numbers.
"""

from __future__ import annotations

import hashlib
import math
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import act2comm
from act2comm.coder.build import problem_from_config
from act2comm.coder.quantizer import hard_frequencies, played_counts, played_mse
from act2comm.coder.system import burn_in as burn_in_slots
from act2comm.config import MODES, REWARD_SLACK, same
from act2comm.errors import ConfigError
from act2comm.evaluation.stats import ber_interval, clopper_pearson, mean_interval
from act2comm.schemes import Scheme
from act2comm.schemes.map_decoder import MAP_DECODERS, check_enumerable
from act2comm.schemes.neural import load_coder
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.schemes.random_code import RandomCode
from act2comm.theory import capacity, solve_optimum

CAPACITY_TOL = 1e-6  # bits: the C(V) solvers' accuracy; a smaller C(V) is reported as 0


def _rule_stats(errors: np.ndarray, k: int, seed: int) -> dict:
    """BER and BLER with their 95% intervals from per-message bit-error counts."""
    N, block_errors = len(errors), int((errors > 0).sum())
    return {
        "ber": float(errors.sum() / (N * k)),
        "ber_ci95": list(ber_interval(errors, k, seed=seed)),
        "bler": block_errors / N,
        "bler_ci95": list(clopper_pearson(block_errors, N)),
    }


def _map_gain(errors: dict[str, np.ndarray], k: int) -> dict:
    """How much exact MAP beats the neural decoder on the same messages: per-message paired
    differences (neural - MAP) of block errors (vs ``ml``) and of bit errors / k (vs
    ``ml_bitwise``), with t-intervals over messages."""
    gain = {}
    for rule, name, diff in (
        ("ml", "bler_neural_minus_ml", lambda e: (e > 0).astype(float)),
        ("ml_bitwise", "ber_neural_minus_ml_bitwise", lambda e: e / k),
    ):
        if rule in errors and "neural" in errors:
            d = diff(errors["neural"]) - diff(errors[rule])
            gain[name] = float(d.mean())
            gain[name + "_ci95"] = list(mean_interval(d))
    return gain


class _Sampler:
    """How many messages go out: ``n_messages`` (rounded up to whole batches), or with
    ``target_errors`` until that many bit errors (or message errors, ``unit="block"``) of the
    first decoder or ``max_messages`` messages (sionna's ``sim_ber`` rule)."""

    def __init__(self, n_messages, batch_size, target_errors, max_messages, unit):
        if unit not in ("bit", "block"):
            raise ConfigError(f"target_unit must be bit or block, got {unit!r}")
        self.target, self.unit = target_errors, unit
        self.limit = n_messages if target_errors is None else (max_messages or n_messages)
        self.slots = min(batch_size, self.limit)
        self.rounds = math.ceil(self.limit / self.slots)  # the most it may take
        self.errors = 0

    def count(self, errors: torch.Tensor) -> None:
        self.errors += int(errors.sum() if self.unit == "bit" else (errors > 0).sum())

    def done(self, rounds: int) -> bool:
        reached = self.target is not None and self.errors >= self.target
        return rounds >= self.rounds or reached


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
    :meth:`TabularMDP.burn_in_messages`), then its counted messages back to back, so reward, BER and
    C(V) are those of the long-run regime whatever the message count. ``mode="reset"``
    starts every message in s_0 (no burn-in). ``progress``: a bar with messages/s, the BER
    so far and the ETA (None: when stderr is a terminal).

    A scheme has ``spec``, ``mdp``, ``channel``, ``target`` (pi), ``decoders`` (the rules it
    offers), ``transmit(bits, slots, gen) -> Transmission`` and ``decode(states, rules) ->
    {rule: bits}``.
    """
    if n_messages <= 0 or batch_size <= 0:
        raise ConfigError("n_messages and batch_size must be > 0")
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
    unknown = [d for d in decoders if d not in scheme.decoders]
    if unknown:
        raise ConfigError(f"decoder must be one of {scheme.decoders}, got {unknown[0]!r}")
    spec, mdp = scheme.spec, scheme.mdp
    sampler = _Sampler(n_messages, batch_size, target_errors, max_messages, target_unit)
    batch = sampler.slots
    if mode == "reset":
        burn_in = 0
    elif burn_in is None:
        burn_in = mdp.burn_in_messages(scheme.target, spec.n)
    gen = torch.Generator().manual_seed(seed)
    initial = torch.full((batch,), mdp.initial_state, dtype=torch.long)
    slots = burn_in_slots(scheme.transmit, initial, spec.k, burn_in, gen)  # sent, not counted
    errors = {d: [] for d in decoders}
    slot_reward, freq = torch.zeros(batch), torch.zeros(mdp.n_states, mdp.n_actions)
    played, visits = torch.zeros(mdp.n_states, mdp.n_actions), torch.zeros(mdp.n_states)
    bar = tqdm(total=sampler.rounds * batch, unit="msg", disable=_quiet(progress))
    t0, rounds = time.perf_counter(), 0
    while not sampler.done(rounds):
        bits = torch.randint(0, 2, (batch, spec.k), generator=gen)
        sent = scheme.transmit(bits, slots if mode == "continuous" else initial, gen)
        for rule, decoded in scheme.decode(sent.states, decoders).items():
            errors[rule].append((decoded != bits).sum(1))
        sampler.count(errors[decoders[0]][-1])
        slot_reward += scheme.channel.rewards(sent.states, sent.actions).mean(1)
        freq += hard_frequencies(sent.U, mdp.n_actions).sum(0)
        step_actions = torch.nn.functional.one_hot(sent.actions, mdp.n_actions).float()
        sums, count = played_counts(step_actions, sent.states[:, :-1], mdp.n_states)
        played, visits = played + sums, visits + count
        slots, rounds = sent.states[:, -1], rounds + 1
        bar.update(batch)
        bar.set_postfix(ber=f"{sampler.errors / max(1, rounds * batch * spec.k):.3g}")
    bar.close()
    seconds = time.perf_counter() - t0
    errors = {rule: torch.cat(e).numpy() for rule, e in errors.items()}
    N = len(errors[decoders[0]])
    reward_per_slot = (slot_reward / rounds).numpy()
    reward = float(reward_per_slot.mean())
    f_U = (freq / N).numpy()  # mean over messages of each codeword's f_U(x|s)
    v_star = solve_optimum(mdp).value
    cap = capacity(mdp, min(reward, v_star)).capacity_bits  # C(V) at the reward reached
    cap = 0.0 if cap < CAPACITY_TOL else cap
    rate = float(spec.rate)
    per_rule = {rule: _rule_stats(e, spec.k, seed) for rule, e in errors.items()}
    return {
        **per_rule[decoders[0]],
        "decoder": decoders[0],
        "decoders": per_rule,
        "map_gain": _map_gain(errors, spec.k),
        "reward": reward,
        "reward_ci95": list(mean_interval(reward_per_slot)),
        "rate": rate,
        "k": spec.k,
        "n": spec.n,
        "capacity_bits_at_reward": cap,
        "rate_over_capacity": rate / cap if cap > 0 else None,  # None: C(V) = 0
        "policy_mse": float(((f_U - scheme.target) ** 2).mean()),
        "played_mse": float(played_mse(played, visits, torch.as_tensor(scheme.target).float())),
        "n_messages": N,
        "n_bits": N * spec.k,
        "slots": batch,
        "messages_per_slot": rounds,
        "burn_in_messages": burn_in,  # per slot, sent before counting
        "target_errors": target_errors,
        "target_unit": target_unit if target_errors is not None else None,
        "messages_per_second": N / seconds,  # encode + every decoder in ``decoders``
        "mode": mode,
    }


def _quiet(progress: bool | None) -> bool:
    """tqdm's ``disable``: no bar unless asked for or stderr is a terminal."""
    return not (sys.stderr.isatty() if progress is None else progress)


def decoders_for(decoder: str, offered) -> tuple[str, ...]:
    """The rules run on the same messages: the requested one first; asking for an exact MAP
    rule also runs every other rule the scheme offers (the MAP posterior is shared, the
    neural decoder is cheap), so the report compares them."""
    if decoder not in MAP_DECODERS:
        return (decoder,)
    return (decoder, *[d for d in offered if d != decoder])


def _versions() -> dict:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lightning": _version("lightning"),
        "act2comm": act2comm.__version__,
    }


def _point(config: dict, scheme: str, env: str, seed: int, checkpoint_sha256=None) -> dict:
    """What defines the evaluated point, and where the numbers come from."""
    code, model = config["code"], config.get("model", {})
    return {
        "seed": seed,
        "env": env,
        "checkpoint_sha256": checkpoint_sha256,
        "scheme": scheme,
        "lam": model.get("lam"),
        "mu": code["mu"],
        "feedback": model.get("feedback"),
        "target": code["target"],
        "min_reward": code.get("min_reward"),
        "git_sha": _git_sha(),
        "versions": _versions(),
        "config": config,
    }


def requested_settings(config: dict, overrides) -> dict[str, object]:
    """The env and code settings named on the command line, flattened (``env.p``), with
    their values in the composed ``config``; a whole group (``env=catch_ball``) names every
    setting of that group."""
    wanted = {}
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        group = key.split(".", 1)[0]
        if group in ("env", "code"):
            names = config[group].keys() if key == group else [key.split(".", 1)[1]]
            wanted.update({f"{group}.{name}": config[group].get(name) for name in names})
    return wanted


def check_requested(config: dict, requested: dict[str, object]) -> None:
    """Refuse a checkpoint whose env or code differs from a setting asked for on the command
    line (``requested``: flattened keys such as ``env.p``), rather than silently evaluating
    something else."""
    for key, want in requested.items():
        group, name = key.split(".", 1)
        have = config.get(group, {}).get(name)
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
    config = ckpt["hyper_parameters"]["config"]
    check_requested(config, requested or {})
    rules = decoders_for(decoder, scheme.decoders)
    if decoder in MAP_DECODERS:
        check_enumerable(scheme.spec.k)  # before any message is sent
    report = evaluate(scheme, n_messages, batch_size, seed, mode, rules, **sampling)
    digest = hashlib.sha256(Path(ckpt_path).read_bytes()).hexdigest()
    return {
        **report,
        **_point(config, "act2comm", scheme.mdp.name, seed, digest),
        "checkpoint": checkpoint_choice(ckpt_path, ckpt),
    }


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


def run_baseline(
    scheme_name: str,
    config: dict,
    n_messages: int,
    batch_size: int,
    seed: int,
    mode: str,
    decoder: str = "ml",
    order: str = "posterior",
    **sampling,
) -> dict:
    """Evaluate a scheme that needs no training -- ``random_code`` or ``posterior_matching``
    (messages laid out in ``order``) -- on the ``env`` and ``code`` of a config, decoded by
    block (``ml``) or bitwise (``ml_bitwise``) MAP."""
    problem = problem_from_config(config["env"], config["code"])
    mdp, spec, policy = problem.mdp, problem.spec, problem.target
    if scheme_name == "random_code":
        scheme = RandomCode(mdp, spec, policy, seed)
    elif scheme_name == "posterior_matching":
        scheme = PosteriorMatching(mdp, spec, policy, seed, order)
    else:
        raise ConfigError(f"no baseline scheme {scheme_name!r}")
    rules = decoders_for(decoder, scheme.decoders)
    report = evaluate(scheme, n_messages, batch_size, seed, mode, rules, **sampling)
    extra = {"order": order} if scheme_name == "posterior_matching" else {}
    return {
        **report,
        **_point(config, scheme_name, mdp.name, seed),
        **extra,
    }


def _git_sha() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            check=True,
            timeout=10,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _version(package: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


def _interval(value: float, ci: list, fmt: str = ".3e") -> str:
    return f"{value:{fmt}}  [{ci[0]:{fmt}}, {ci[1]:{fmt}}]"


def _ratio(value: float | None) -> str:
    return "n/a (C(V) = 0 at this reward)" if value is None else f"{value:.3f}"


def _sampling(report: dict) -> str:
    """How the messages were sent (older reports lack the slot fields)."""
    if "slots" not in report:
        return f"{report['n_messages']} ({report['mode']})"
    return (
        f"{report['n_messages']} ({report['mode']}: {report['slots']} slots x "
        f"{report['messages_per_slot']}, after {report['burn_in_messages']} burn-in each)"
    )


def format_table(report: dict) -> str:
    rows = [
        ("env", report["env"]),
        ("rate R = k/n", f"{report['rate']:.4g} ({report['k']}/{report['n']})"),
        ("messages", _sampling(report)),
    ]
    for rule, r in report["decoders"].items():  # the requested decoder first
        rows += [
            (f"BER ({rule})", _interval(r["ber"], r["ber_ci95"])),
            (f"BLER ({rule})", _interval(r["bler"], r["bler_ci95"])),
        ]
    for name, gain in report["map_gain"].items():
        if not name.endswith("_ci95"):
            rows.append(
                (name.replace("_", " "), _interval(gain, report["map_gain"][name + "_ci95"]))
            )
    rows += [
        ("reward", _interval(report["reward"], report["reward_ci95"], ".4f")),
        ("C(V) at that reward", f"{report['capacity_bits_at_reward']:.4f} bits/step"),
        ("R / C(V)", _ratio(report["rate_over_capacity"])),
        ("policy MSE (f_U vs pi)", f"{report['policy_mse']:.4g}"),
        ("played MSE (visit-weighted)", f"{report['played_mse']:.4g}"),
        ("messages / s", f"{report['messages_per_second']:.0f}"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
