"""The one typed schema (act2comm/config.py): the defaults Hydra composes are the schema's,
an older checkpoint's config is upgraded in one place, and every bad setting is refused
naming the key."""

import pytest
from omegaconf import OmegaConf

from act2comm.config import (
    ADDED_KEYS,
    CONF_DIR,
    EvaluateConfig,
    TrainConfig,
    upgrade,
    validate,
)
from act2comm.errors import ConfigError
from act2comm.training.run import compose_config


def test_the_composed_defaults_are_the_schema_s_and_live_nowhere_else():
    schema = OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    composed = compose_config()
    for group in ("code", "model", "data", "trainer", "logger", "callbacks"):
        assert composed[group] == schema[group], group
    for key in ("seed", "iterations", "val_every", "checkpoint_minutes", "ckpt_path"):
        assert composed[key] == schema[key], key
    held = {p.parent.name for p in CONF_DIR.glob("*/*.yaml")}
    assert not held & {"code", "model", "data", "logger", "callbacks"}  # no second default


def test_an_older_checkpoint_s_config_is_upgraded_to_what_it_ran():
    config = compose_config("model.encoder_loss=search", "model.fast_path=false")
    for key in ADDED_KEYS:
        config["model"].pop(key)
    del config["callbacks"]["stop_below"], config["trainer"]["threads"]
    del config["checkpoint_minutes"]
    upgraded = upgrade(config)
    assert {k: upgraded["model"][k] for k in ADDED_KEYS} == ADDED_KEYS  # critic, fast, ...
    assert upgraded["callbacks"]["stop_below"] is None and upgraded["checkpoint_minutes"] == 10
    assert upgrade(upgraded) == upgraded


@pytest.mark.parametrize(
    "config, words",
    [
        ({"code": {"k": "abc"}}, "code.k must be an integer, got 'abc'"),
        ({"data": {"batch_size": 2.5}}, "data.batch_size must be an integer, got 2.5"),
        ({"model": {"feedback": "maybe"}}, "model.feedback must be true or false"),
        ({"model": {"lr_encoder": 0.0}}, "model.lr_encoder must be > 0.0"),
        ({"model": {"gamma": float("nan")}}, "model.gamma must be a finite number"),
        ({"model": {"encoder_loss": "exact"}}, "model.encoder_loss must be one of"),
        ({"model": {"heads": 3}}, "model.heads must divide model.d"),
        ({"model": {"init_by_start": True}}, "model.init_by_start=true needs"),
        ({"model": {"wide": 1}}, "model.wide is not a setting"),
        ({"trainer": {"devices": 0}}, "trainer.devices must be >= 1"),
        ({"env": {"name": "lucky_wheel", "p": 2.0}}, "env.p must be in [0.0, 1.0]"),
    ],
)
def test_a_bad_setting_is_refused_naming_it(config, words):
    with pytest.raises(ConfigError) as refused:
        validate(config)
    assert words in str(refused.value)


def test_the_evaluation_schema_checks_its_own_settings():
    assert validate({"n_messages": 8}, EvaluateConfig)["n_messages"] == 8
    with pytest.raises(ConfigError, match="scheme must be one of"):
        validate({"scheme": "turbo"}, EvaluateConfig)
    with pytest.raises(ConfigError, match="code.k must be an integer"):
        compose_config("code.k=abc")  # Hydra's composition, in the schema's words
