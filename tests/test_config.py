"""The env's settings in a trainer's config: the defaults are HighwayConfig's, values are typed, bad keys are named."""

import dataclasses

import pytest

from sadrl.envs.config import HighwayConfig, RewardConfig
from sadrl.envs.reactive import ReactiveConfig
from sadrl.trainers.compose import compose_config, typed
from sadrl.trainers.config import A2CConfig


def env_config(*overrides) -> HighwayConfig:
    return typed(compose_config("a2c_scratch", list(overrides)), A2CConfig).env


def test_the_schema_holds_the_defaults():
    env = env_config("env.compile=false")
    assert HighwayConfig(**{f.name: getattr(env, f.name) for f in dataclasses.fields(HighwayConfig)}) == HighwayConfig()


def test_values_are_taken():
    cfg = env_config("env.reward.collision=-5", "env.standstill_time=2", "env.compile=true")
    assert cfg.reward == RewardConfig(collision=-5.0) and cfg.standstill_time == 2.0 and cfg.compile
    assert isinstance(cfg, HighwayConfig)  # what the env takes
    assert env_config("env.reactive.vehicles=2").reactive == ReactiveConfig(vehicles=2)


@pytest.mark.parametrize("override, message", [
    ("+env.sensor_rnage=50", r"config: unknown key 'env.sensor_rnage'"),
    ("+env.reward.goal=1", r"config: unknown key 'env.reward.goal'"),
    ("env.sensor_range=far", r"config: env.sensor_range expects float \(a number\), got 'far'"),
    ("env.allow_reverse=maybe", r"config: env.allow_reverse expects true or false, got .maybe."),
    ("env.invalid_action=ignore", r"config: env.invalid_action must be raise or zero, got 'ignore'"),
    ("env.sensor_range=-1.0", r"config: env.sensor_range must be positive"),
    ("env.reactive.vehicles=-1", r"config: env.reactive.vehicles must be 0 or more"),
])
def test_bad_config_names_the_key(override, message):
    with pytest.raises(ValueError, match=message):
        env_config(override)
