"""The settings object: one field per setting, validated once, the kernel vector generated."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import softland_env
from softland_env import transition as tr
from softland_env.params import DERIVED, KERNEL_FIELDS, KERNEL_LAYOUT, EnvParams, slot
from softland_env.vertical import VERTICAL, SoftLandingEnv


def test_every_field_has_a_unit_and_a_row_in_the_env_docstring():
    doc = SoftLandingEnv.__doc__
    arguments = doc[doc.index("## Arguments") : doc.index("## Version History")]
    for f in dataclasses.fields(EnvParams):
        assert f.metadata["unit"], f.name
        assert f"| `{f.name}`" in arguments, f"{f.name} missing from the Arguments table"


def test_kernel_vector_is_generated_from_the_fields():
    p = EnvParams(max_ignitions=3, fuel_penalty=0.5, initial_altitude=1500.0)
    cfg = p.kernel_vector()
    assert cfg.shape == (len(KERNEL_LAYOUT),) and cfg.dtype == np.float64
    for name in KERNEL_FIELDS:
        assert cfg[slot(name)] == float(getattr(p, name)), name
    for name, derive in DERIVED.items():
        assert cfg[slot(name)] == derive(p)
    assert cfg[tr.C_MAX_IGNITIONS] == 3 and cfg[tr.C_FUEL_PENALTY] == 0.5
    assert cfg[tr.C_INV_ALTITUDE_SCALE] == 1.0 / 1500.0
    with pytest.raises(KeyError, match="soft_landing_speed"):
        slot("soft_landing_speed")  # not read by the kernels


@pytest.mark.parametrize(
    "name,value",
    [
        ("gravity", -1.0),
        ("gravity", math.nan),
        ("dt", 0.0),
        ("initial_speed", -5.0),
        ("max_ignitions", 0),
        ("max_ignitions", 1.5),
        ("substeps", True),
        ("fuel_penalty", math.inf),
        ("bonus_speed_scale", 0.0),
        ("dispersion_scale", -1.0),
        ("soft_landing_speed", "2"),
    ],
)
def test_bad_values_raise_naming_the_field(name, value):
    with pytest.raises(ValueError, match=name):
        EnvParams(**{name: value})
    with pytest.raises(ValueError, match=name):
        gym.make("SoftLanding-v0", **{name: value})


def test_cross_field_checks_and_unknown_names():
    with pytest.raises(ValueError, match="dry_mass"):
        EnvParams(dry_mass=25000.0)
    with pytest.raises(ValueError, match="min_flow"):
        EnvParams(min_flow=400.0)
    with pytest.raises(ValueError, match="unknown setting"):
        EnvParams().replace(gravty=9.0)
    with pytest.raises(ValueError, match="dispersion"):
        EnvParams(dispersion={"mass": -0.1})
    with pytest.raises(ValueError, match="unknown"):
        EnvParams(dispersion={"wind": 0.1})


def test_frozen_hashable_and_every_front_end_takes_it():
    p = EnvParams(max_ignitions=2, dispersion={"mass": 0.02}, dispersion_scale=2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.gravity = 1.0  # type: ignore[misc]
    assert hash(p) == hash(
        EnvParams(max_ignitions=2, dispersion={"mass": 0.02}, dispersion_scale=2.0)
    )
    assert p.sigma["mass"] == 0.04 and p.sigma["speed"] == 0.025
    assert VERTICAL.make_params(p, max_time=30.0).max_time == 30.0
    assert VERTICAL.make_params({"gravity": 9.0}).gravity == 9.0
    assert not hasattr(softland_env, "StageParameters")  # the old alias is gone (0.5.0)
    env = gym.make("SoftLanding-v0", params=p).unwrapped
    assert env.params == p
    from softland_env.batch import EnvBatch
    from softland_env.vertical import SoftLandingVectorEnv

    assert EnvBatch(2, p).params == p
    assert SoftLandingVectorEnv(2, p).batch.params == p
    assert SoftLandingVectorEnv(2, max_ignitions=2).batch.params.max_ignitions == 2


def test_keyword_settings_reach_the_kernel():
    """A setting passed to gym.make changes the episode (here the cycle length)."""
    env = gym.make("SoftLanding-v0", dt=0.02, dispersion_scale=0.0)
    env.reset(seed=0)
    env.step([-1.0])
    assert env.unwrapped.state_vector[tr.S_TIME] == pytest.approx(0.02)
