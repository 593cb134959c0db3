"""A run's communication problem and its networks, built from its config (``env``, ``code``,
``model``): the one place that turns a config into them, for training and for a checkpoint
read back alone."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from act2comm.channel import EASChannel
from act2comm.coder.critic import Critic
from act2comm.coder.decoder import Decoder
from act2comm.coder.encoder import Encoder
from act2comm.coder.layers import StateFeatures
from act2comm.coder.spec import CodeSpec
from act2comm.coder.target import target_policy
from act2comm.envs import env_from_config
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP


@dataclass(frozen=True)
class Problem:
    """The MDP, the code's sizes, the EAS channel and the target policy pi (S, X)."""

    mdp: TabularMDP
    spec: CodeSpec
    channel: EASChannel
    target: np.ndarray


def problem_from_config(env: dict, code: dict) -> Problem:
    mdp = env_from_config(env)
    spec = CodeSpec.create(code["k"], code["mu"], code["rate"])
    pi = target_policy(mdp, code["target"], code.get("min_reward"))
    return Problem(mdp, spec, EASChannel(mdp), np.asarray(pi, dtype=float))


def networks(problem: Problem, model: dict) -> tuple[Encoder, Decoder, Critic]:
    """The encoder, decoder and critic of ``model`` (a whole ``model.*``, as
    :func:`act2comm.config.validate` gives it) for ``problem``."""
    mdp, spec = problem.mdp, problem.spec
    if model["encoder_init"] == "simplex" and mdp.n_actions != 2:
        raise ConfigError(
            f"model.encoder_init=simplex needs binary actions, {mdp.name} has {mdp.n_actions}"
        )
    S, X = mdp.n_states, mdp.n_actions
    features = StateFeatures(model["state_repr"], S, X, mdp.state_vectors)
    d, heads = model["d"], model["heads"]
    encoder = Encoder(
        spec, S, features, d, model["encoder_layers"], heads, model["feedback"],
        model["start_feedback"],
    )  # fmt: skip
    d_r = model["decoder_d"] or max(d, 2 ** (spec.mu + 1))  # a row carries 2^mu values' scores
    if d_r % heads:  # only a derived width gets here: the schema checks the ones set
        raise ConfigError(
            f"model.heads must divide the decoder's width 2^(code.mu + 1) = {d_r}, got heads = "
            f"{heads} (or set model.decoder_d)"
        )
    decoder = Decoder(spec, features, d_r, model["decoder_layers"], heads, model["decoder_input"])
    encoder.transformer.fast = decoder.transformer.fast = bool(model["fast_path"])
    return encoder, decoder, Critic(spec, S, model["critic_hidden"])
