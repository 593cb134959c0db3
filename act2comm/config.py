"""The type and range of every setting of ``train.py`` and ``evaluate.py``, checked before any
work, and the small helpers on nested config dicts that resuming and evaluation share.

A bad value is a ``ConfigError`` naming the key (``error: code.k must be an integer, got
'abc'``); nothing is truncated or coerced silently (``data.batch_size=2.5`` is refused).
"""

from __future__ import annotations

import math
from fractions import Fraction

import yaml

from act2comm.errors import Act2CommError, ConfigError

# key: (kind, low, high) with kind int | float | bool | str | any; None bounds are open;
# a key ending in "?" may be null. Ranges are inclusive.
_INT, _FLOAT, _BOOL, _STR = "an integer", "a finite number", "true or false", "a string"
TRAIN_KEYS = {
    "seed": (_INT, 0, None),
    "iterations": (_INT, 1, None),
    "val_every": (_INT, 1, None),
    "checkpoint_minutes?": (_FLOAT, 0.0, None),
    "ckpt_path?": (_STR, None, None),
    "code.k": (_INT, 1, None),
    "code.mu": (_INT, 1, None),
    "code.min_reward?": (_FLOAT, None, None),
    "model.d": (_INT, 1, None),
    "model.encoder_layers": (_INT, 1, None),
    "model.decoder_layers": (_INT, 1, None),
    "model.heads": (_INT, 1, None),
    "model.critic_hidden": (_INT, 1, None),
    "model.feedback": (_BOOL, None, None),
    "model.lam": (_FLOAT, 0.0, None),
    "model.dual_lr": (_FLOAT, 0.0, None),
    "model.lam_warmup": (_INT, 0, None),
    "model.gamma": (_FLOAT, 0.0, None),
    "model.bound_gamma": (_FLOAT, 0.0, None),
    "model.search_flips": (_INT, 1, None),
    "model.search_weight": (_FLOAT, 0.0, None),
    "model.search_messages?": (_INT, 1, None),
    "model.search_anchor": (_FLOAT, 0.0, None),
    "model.decoder_steps": (_INT, 1, None),
    "model.encoder_iterations?": (_INT, 0, None),
    "model.tail_optimizer": (_STR, None, None),
    "model.init_steps": (_INT, 1, None),
    "model.init_draws": (_INT, 1, None),
    "model.init_search": (_INT, 0, None),
    "model.init_restarts": (_INT, 1, None),
    "model.init_lr?": (_FLOAT, 0.0, None),
    "model.s_in": (_INT, 1, None),
    "model.sigma_w2": (_FLOAT, 0.0, None),
    "model.lr_encoder": (_FLOAT, 0.0, None),
    "model.lr_decoder": (_FLOAT, 0.0, None),
    "model.lr_critic": (_FLOAT, 0.0, None),
    "model.lr_min_ratio": (_FLOAT, 0.0, 1.0),
    "model.lookahead_k": (_INT, 1, None),
    "model.lookahead_alpha": (_FLOAT, 0.0, 1.0),
    "callbacks.stop_below?": (_FLOAT, 0.0, None),
    "data.batch_size": (_INT, 1, None),
    "data.val_messages": (_INT, 1, None),
    "data.val_batch_size": (_INT, 1, None),
    "trainer.num_nodes": (_INT, 1, None),
    "trainer.log_every_n_steps": (_INT, 1, None),
    "trainer.enable_progress_bar": (_BOOL, None, None),
    "trainer.threads?": (_INT, 1, None),
}
REWARD_SLACK = 0.02  # a reward level V counts as met by a reward >= V - this (zoo, best.ckpt)
POSITIVE = {  # > rather than >= their low bound
    "model.init_lr",
    "model.gamma",
    "model.bound_gamma",
    "model.lr_encoder",
    "model.lr_decoder",
    "model.lr_critic",
    "model.lookahead_alpha",
    "checkpoint_minutes",
}
EVALUATE_KEYS = {
    "seed": (_INT, 0, None),
    "n_messages": (_INT, 1, None),
    "batch_size": (_INT, 1, None),
    "burn_in?": (_INT, 0, None),
    "target_errors?": (_INT, 1, None),
    "max_messages?": (_INT, 1, None),
    "threads?": (_INT, 1, None),
    "code.k": (_INT, 1, None),
    "code.mu": (_INT, 1, None),
    "code.min_reward?": (_FLOAT, None, None),
    "ckpt_path?": (_STR, None, None),
}
ENV_KEYS = {"p": (_FLOAT, 0.0, 1.0), "reward": (_FLOAT, None, None), "path": (_STR, None, None)}
_MISSING = object()


def check_keys(config: dict, table: dict) -> None:
    """Check every key of ``table`` that ``config`` has (and those it must have)."""
    flat = flatten(config)
    for name, (kind, low, high) in table.items():
        key, nullable = name.rstrip("?"), name.endswith("?")
        value = flat.get(key, _MISSING)
        if value is _MISSING or (value is None and nullable):
            continue
        _check_value(key, value, kind, low, high)
    for key in ("env." + k for k in ENV_KEYS):
        if key in flat:
            _check_value(key, flat[key], *ENV_KEYS[key[4:]])
    if "model.d" in flat and "model.heads" in flat and flat["model.d"] % flat["model.heads"]:
        raise ConfigError(
            f"model.heads must divide model.d, got d = {flat['model.d']}, "
            f"heads = {flat['model.heads']}"
        )
    devices = flat.get("trainer.devices")
    if isinstance(devices, int | float) and not isinstance(devices, bool) and devices < 1:
        raise ConfigError(f"trainer.devices must be >= 1 (or auto), got {devices}")


def _check_value(key: str, value, kind: str, low, high) -> None:
    if kind == _BOOL:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be {kind}, got {value!r}")
        return
    if kind == _STR:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be {kind}, got {value!r}")
        return
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if kind == _INT and not (number and isinstance(value, int)):
        raise ConfigError(f"{key} must be {kind}, got {value!r}")
    if kind == _FLOAT and not (number and math.isfinite(value)):
        raise ConfigError(f"{key} must be {kind}, got {value!r}")
    strict = key in POSITIVE
    if low is not None and (value < low or (strict and value == low)):
        raise ConfigError(f"{key} must be {'>' if strict else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(f"{key} must be <= {high}, got {value!r}")


def flatten(config: dict, prefix: str = "") -> dict:
    """Nested dicts as one level of dotted keys (``{"model": {"d": 32}}`` -> ``model.d``)."""
    flat = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def set_key(config: dict, dotted: str, value) -> None:
    """``config[a][b] = value`` for ``dotted = "a.b"``."""
    *groups, last = dotted.split(".")
    for group in groups:
        config = config.setdefault(group, {})
    config[last] = value


def same(a, b) -> bool:
    """Config values equal as written or as numbers (``1/3`` and ``0.3333333333333333``)."""
    if a == b and type(a) is type(b):
        return True
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return False
    if str(a) == str(b):
        return True
    try:
        return abs(Fraction(str(a)) - Fraction(str(b))) < Fraction(1, 10**9)
    except (ValueError, ZeroDivisionError):
        return False


class _NoAliasLoader(yaml.SafeLoader):
    """YAML without anchors and aliases: a few hundred bytes of nested aliases expand to
    gigabytes (the "billion laughs"), and no MDP or policy file needs them."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, "aliases (*name) are not allowed", event.start_mark
            )
        return super().compose_node(parent, index)


def load_yaml(text: str, what: str):
    """A YAML document without aliases; ``Act2CommError`` naming ``what`` if it is not one."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise Act2CommError(f"{what}: cannot parse YAML ({first})") from None
