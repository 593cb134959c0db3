"""A run's communication problem and its networks, built from its config (``env``, ``code``,
``model``): the one place that turns a config into them, for training and for a checkpoint
read back alone."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch

from act2comm.channel import EASChannel
from act2comm.coder.critic import Critic
from act2comm.coder.decoder import Decoder
from act2comm.coder.encoder import Encoder
from act2comm.coder.layers import StateFeatures
from act2comm.coder.spec import CodeSpec
from act2comm.coder.support import pair_keys
from act2comm.coder.target import target_policy
from act2comm.config import CodeConfig, NetConfig
from act2comm.envs import env_from_config
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP
from act2comm.theory.capacity import capacity


@dataclass(frozen=True)
class Problem:
    """The MDP, the code's sizes, the EAS channel and the target policy pi (S, X)."""

    mdp: TabularMDP
    spec: CodeSpec
    channel: EASChannel
    target: np.ndarray


def problem_from_config(env: dict, code: CodeConfig, target: np.ndarray | None = None) -> Problem:
    """The problem of ``env`` (a conf/env config) and ``code``; ``target``: the policy pi as
    a run stored it, where given (a checkpoint's buffer: C(V) is not solved again)."""
    mdp = env_from_config(env)
    channel = EASChannel(mdp)
    spec = CodeSpec.create(code.k, code.mu, code.rate)
    pi = target_policy(mdp, code.target, code.min_reward) if target is None else target
    return Problem(mdp, spec, channel, np.asarray(pi, dtype=float))


def rate_against_capacity(mdp: TabularMDP, spec: CodeSpec, min_reward: float | None):
    """R / C(V) at the run's level V (Theorem 2; Theorem 1's C without a level), and the
    line that says it before a training or an evaluation starts."""
    C = capacity(mdp, min_reward).capacity_bits
    at = "with no reward level (Theorem 1)" if min_reward is None else f"at V = {min_reward:g}"
    ratio = float(spec.rate) / C if C > 0 else math.inf
    line = f"rate: R = {spec.rate} against C(V) = {C:.4g} bits/step {at}: R / C(V) = {ratio:.3f}"
    return ratio, line


def warn_above_capacity(ratio: float, line: str) -> None:
    """One ``warning:`` line where R / C(V) > 1: no code makes the errors vanish there."""
    if ratio > 1:
        warnings.warn(
            f"{line.removeprefix('rate: ')} is above 1: no code makes the BER vanish at this "
            "rate and reward level (lower code.rate or code.min_reward)",
            stacklevel=2,
        )


def networks(problem: Problem, net: NetConfig, init: str | None = None):
    """The encoder, decoder and critic of ``net`` for ``problem``; ``init``: the warm start
    the encoder will be fitted to (``model.init.code``), checked against the MDP."""
    mdp, spec = problem.mdp, problem.spec
    if init == "simplex" and mdp.n_actions != 2:
        raise ConfigError(
            f"model.init.code=simplex needs binary actions, {mdp.name} has {mdp.n_actions}"
        )
    S, X = mdp.n_states, mdp.n_actions
    features = StateFeatures(net.state_repr, S, X, mdp.state_vectors)
    encoder = Encoder(
        spec,
        S,
        features,
        d=net.d,
        layers=net.encoder_layers,
        heads=net.heads,
        feedback=net.feedback,
        start_feedback=net.start_feedback,
        attention=net.encoder_attention,
        memory=net.chain_memory if net.previous_block else 0,
    )
    d_r = net.decoder_d or max(net.d, 2 ** (spec.mu + 1))  # a row carries 2^mu values' scores
    if d_r % net.heads:  # only a derived width gets here: the schema checks the ones set
        raise ConfigError(
            f"model.net.heads must divide the decoder's width 2^(code.mu + 1) = {d_r}, got "
            f"heads = {net.heads} (or set model.net.decoder_d)"
        )
    T = torch.tensor(mdp.T, device="cpu")  # the support, also while counting on "meta"
    pairs = pair_keys(T) if net.decoder_input.endswith("pairs") else None
    decoder = Decoder(
        spec,
        features,
        d_r,
        net.decoder_layers,
        net.heads,
        net.decoder_input,
        pairs,
        net.chain_memory,
    )
    for layers in (encoder.transformer, decoder.transformer):
        if layers is not None:  # chain_pairs decodes without one
            layers.fast = net.fast_path
    return encoder, decoder, Critic(spec, S, net.critic_hidden)
