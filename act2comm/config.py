"""The type and range of every setting of ``train.py`` and ``evaluate.py``, checked before any
work, and the small helpers on nested config dicts that resuming and evaluation share.

A bad value is a ``ConfigError`` naming the key (``error: code.k must be an integer, got
'abc'``); nothing is truncated or coerced silently (``data.batch_size=2.5`` is refused).
"""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

import yaml

from act2comm.errors import Act2CommError, ConfigError

CONF_DIR = Path(__file__).resolve().parent / "conf"  # Hydra's configs, shipped in the package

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
    "model.decoder_d?": (_INT, 1, None),
    "model.encoder_layers": (_INT, 1, None),
    "model.decoder_layers": (_INT, 1, None),
    "model.heads": (_INT, 1, None),
    "model.critic_hidden": (_INT, 1, None),
    "model.feedback": (_BOOL, None, None),
    "model.fast_path": (_BOOL, None, None),
    "model.init_by_start": (_BOOL, None, None),
    "model.start_feedback": (_BOOL, None, None),
    "model.lam": (_FLOAT, 0.0, None),
    "model.dual_lr": (_FLOAT, 0.0, None),
    "model.lam_min": (_FLOAT, 0.0, None),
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
    "model.tail_from": (_STR, None, None),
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
    for width in ("model.d", "model.decoder_d"):
        if flat.get(width) and "model.heads" in flat and flat[width] % flat["model.heads"]:
            raise ConfigError(
                f"model.heads must divide {width}, got {width[6:]} = {flat[width]}, "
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


# --- model.*: the keys added later, and the checks on their values ---------------------

LATER_KEYS = {  # added later: what the checkpoints from before them ran
    "lr_schedule": "constant",
    "lr_min_ratio": 0.05,
    "lam_warmup": 0,
    "control_on": "codeword",
    "lam_update": "none",
    "dual_lr": 0.5,
    "lam_min": 1e-3,
    "encoder_loss": "critic",
    "bound_gamma": 5.0,
    "search_flips": 1,
    "decoder_steps": 2,
    "search_weight": 1.0,
    "search_messages": None,
    "search_anchor": 0.0,
    "encoder_iterations": None,
    "encoder_init": None,
    "init_steps": 300,
    "init_draws": 16,
    "init_search": 0,
    "init_restarts": 1,
    "init_by_start": False,
    "start_feedback": False,
    "init_lr": None,
    "decoder_d": None,
    "tail_optimizer": "resumed",
    "tail_from": "last",
    "fast_path": True,  # the same function as the reference; any checkpoint may use it
}
TAIL_OPTIMIZERS = ("resumed", "fresh")
TAIL_FROM = ("last", "best_met")
CONTROL_ON = ("codeword", "played")
LAM_UPDATES = ("none", "dual")
ENCODER_LOSSES = ("critic", "bound", "search")
ENCODER_INITS = (None, "simplex", "random_code")


def check_model_config(model: dict) -> None:
    """The project's own checks on ``model.*`` (before any training); keys it lacks take
    their ``LATER_KEYS`` defaults."""
    model = {**LATER_KEYS, **model}
    if model["lam"] < 0:
        raise ConfigError(f"model.lam must be >= 0, got {model['lam']}")
    if int(model["lam_warmup"]) < 0:
        raise ConfigError(f"model.lam_warmup must be >= 0, got {model['lam_warmup']}")
    choices = {
        "control_on": CONTROL_ON,
        "lam_update": LAM_UPDATES,
        "encoder_loss": ENCODER_LOSSES,
        "tail_optimizer": TAIL_OPTIMIZERS,
        "tail_from": TAIL_FROM,
    }
    for key, options in choices.items():
        if model[key] not in options:
            raise ConfigError(f"model.{key} must be one of {options}, got {model[key]!r}")
    if model["lam_update"] == "dual" and not (model["lam"] > 0 and model["dual_lr"] > 0):
        raise ConfigError("model.lam_update=dual needs model.lam > 0 and model.dual_lr > 0")
    if not 0 < model["lam_min"] <= max(model["lam"], 1e-3):
        raise ConfigError(f"model.lam_min must be in (0, model.lam], got {model['lam_min']}")
    if model["encoder_init"] not in ENCODER_INITS:
        raise ConfigError(
            f"model.encoder_init must be null, simplex or random_code, "
            f"got {model['encoder_init']!r}"
        )
    if int(model["init_steps"]) < 1:
        raise ConfigError(f"model.init_steps must be >= 1, got {model['init_steps']}")
    if model["start_feedback"] and not model["feedback"]:
        raise ConfigError("model.start_feedback=true needs model.feedback=true")
    if model["init_by_start"] and not (model["init_search"] and model["start_feedback"]):
        raise ConfigError(
            "model.init_by_start=true needs model.init_search > 0 and "
            "model.start_feedback=true (the encoder must see every round's start state)"
        )
    if model["bound_gamma"] <= 0:
        raise ConfigError(f"model.bound_gamma must be > 0, got {model['bound_gamma']}")
    if model["encoder_iterations"] is not None and int(model["encoder_iterations"]) < 0:
        raise ConfigError(
            f"model.encoder_iterations must be >= 0 or null, got {model['encoder_iterations']}"
        )
    if int(model["decoder_steps"]) < 1:
        raise ConfigError(f"model.decoder_steps must be >= 1, got {model['decoder_steps']}")
    if model["search_weight"] < 0:
        raise ConfigError(f"model.search_weight must be >= 0, got {model['search_weight']}")
    if int(model["search_flips"]) < 1:
        raise ConfigError(f"model.search_flips must be >= 1, got {model['search_flips']}")
    if model["gamma"] <= 0:
        raise ConfigError(f"model.gamma must be > 0, got {model['gamma']}")
    if model["sigma_w2"] < 0:
        raise ConfigError(f"model.sigma_w2 must be >= 0, got {model['sigma_w2']}")
    if int(model["s_in"]) < 1:
        raise ConfigError(f"model.s_in must be >= 1, got {model['s_in']}")
    if model["lr_schedule"] not in ("constant", "cosine"):
        raise ConfigError(
            f"model.lr_schedule must be constant or cosine, got {model['lr_schedule']!r}"
        )
    if not 0 <= model["lr_min_ratio"] <= 1:
        raise ConfigError(f"model.lr_min_ratio must be in [0, 1], got {model['lr_min_ratio']}")
    for key in ("lr_encoder", "lr_decoder", "lr_critic"):
        if model[key] <= 0:
            raise ConfigError(f"model.{key} must be > 0, got {model[key]}")
