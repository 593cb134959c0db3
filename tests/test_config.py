"""The one typed schema (act2comm/config.py): the defaults Hydra composes are the schema's,
an older checkpoint's config is upgraded in one place, and every bad setting is refused
naming the key."""

from dataclasses import FrozenInstanceError

import pytest
from omegaconf import OmegaConf

from act2comm.config import (
    CONF_DIR,
    FLAT_MODEL_KEYS,
    EvaluateConfig,
    TrainConfig,
    as_dict,
    flatten,
    less_named,
    run_settings,
    upgrade,
    validate,
)
from act2comm.errors import ConfigError
from act2comm.training.run import compose_config


def test_the_composed_defaults_are_the_schema_s_and_live_nowhere_else():
    schema = OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    composed = as_dict(compose_config())
    for group in ("code", "model", "data", "trainer", "logger", "callbacks"):
        assert composed[group] == schema[group], group
    for key in ("seed", "iterations", "val_every", "checkpoint_minutes", "ckpt_path"):
        assert composed[key] == schema[key], key
    held = {p.parent.name for p in CONF_DIR.glob("*/*.yaml")}
    assert not held & {"code", "model", "data", "logger", "callbacks"}  # no second default


def test_an_older_checkpoint_s_flat_model_settings_move_to_their_groups():
    """Version 1 (flat ``model.*``): every key moves to its group, one it lacks (added after
    it was written, with the old behaviour as its default) takes the default."""
    flat = {"lam": 2.5, "encoder_loss": "search", "fast_path": False, "tail_from": "best_met"}
    old = {"model": flat, "code": {"k": 6}, "trainer": {}}
    upgraded = upgrade(old, version=1)
    model = upgraded.model
    assert (model.control.lam, model.loss.encoder, model.net.fast_path) == (2.5, "search", False)
    assert model.tail.start == "best_met" and upgraded.code.k == 6
    assert as_dict(upgrade({"model": {}}, version=1)) == as_dict(validate({}))  # defaults
    retired = {"model": {"message_input": "bits", "z_rms": 0.0, "sigma_w2_final": None}}
    assert as_dict(upgrade(retired, version=1)) == as_dict(validate({}))
    with pytest.raises(ConfigError, match="model.z_rms is not a setting"):
        upgrade({"model": {"z_rms": 1.0}}, version=1)
    today = as_dict(upgraded)
    assert as_dict(upgrade(today, version=2)) == today  # today's form is left as it is
    moved = {f"model.{v}" for v in FLAT_MODEL_KEYS.values()}
    every = {k for k in flatten(as_dict(validate({}))) if k.startswith("model.")}
    assert moved == every  # every model setting has its version-1 name, and only those


def test_the_validated_config_is_typed_and_frozen():
    config = compose_config("model.control.lam=0.5")
    assert isinstance(config, TrainConfig) and config.model.control.lam == 0.5
    with pytest.raises(FrozenInstanceError):
        config.model.control.lam = 1.0
    with pytest.raises(FrozenInstanceError):
        config.seed = 3


@pytest.mark.parametrize(
    "config, words",
    [
        ({"code": {"k": "abc"}}, "code.k must be an integer, got 'abc'"),
        ({"data": {"batch_size": 2.5}}, "data.batch_size must be an integer, got 2.5"),
        ({"model": {"net": {"feedback": "maybe"}}}, "model.net.feedback must be true or false"),
        ({"model": {"optim": {"lr_encoder": 0.0}}}, "model.optim.lr_encoder must be > 0.0"),
        ({"model": {"loss": {"gamma": float("nan")}}}, "model.loss.gamma must be a finite"),
        ({"model": {"loss": {"encoder": "exact"}}}, "model.loss.encoder must be one of"),
        ({"model": {"net": {"heads": 3}}}, "model.net.heads must divide model.net.d"),
        ({"model": {"init": {"by_start": True}}}, "model.init.by_start=true needs"),
        ({"model": {"control": {"update": "dual"}}}, "model.control.update=dual needs"),
        ({"model": {"wide": 1}}, "model.wide is not a setting"),
        ({"model": {"lam": 1.0}}, "model.lam is not a setting"),
        ({"trainer": {"devices": 0}}, "trainer.devices must be >= 1"),
        ({"env": {"name": "lucky_wheel", "p": 2.0}}, "env.p must be in [0.0, 1.0]"),
    ],
)
def test_a_bad_setting_is_refused_naming_it(config, words):
    with pytest.raises(ConfigError) as refused:
        validate(config)
    assert words in str(refused.value)


def test_the_evaluation_schema_checks_its_own_settings():
    assert validate({"n_messages": 8}, EvaluateConfig).n_messages == 8
    with pytest.raises(ConfigError, match="scheme must be one of"):
        validate({"scheme": "turbo"}, EvaluateConfig)
    with pytest.raises(ConfigError, match="code.k must be an integer"):
        compose_config("code.k=abc")  # Hydra's composition, in the schema's words


def test_a_resume_counts_a_setting_named_at_its_default_value():
    """``iterations=1000`` (the default) on a checkpoint of 600 iterations extends the run:
    compared with the defaults alone it looked unchanged, and the run ended at 600."""
    default = as_dict(validate({}))
    assert default["iterations"] == 1000
    stored = validate({"iterations": 600, "code": {"k": 6}})
    composed = {**default, "iterations": 1000, "ckpt_path": "run/checkpoints/last.ckpt"}
    overrides = ["iterations=1000", "ckpt_path=run/checkpoints/last.ckpt"]
    named = less_named(default, overrides)
    assert "iterations" not in named and named["code"] == default["code"]
    assert run_settings(composed, stored, named, done=600).iterations == 1000
    assert run_settings(composed, stored, default, done=600).iterations == 600  # unnamed
    nested = less_named(default, ["+model.net.d=64", "~data.batch_size"])
    assert "d" not in nested["model"]["net"] and "batch_size" not in nested["data"]
    assert run_settings(composed, stored, named, done=600).code.k == 6  # the run's own
