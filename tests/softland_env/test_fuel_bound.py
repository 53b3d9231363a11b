"""The perfect-knowledge fuel bound (softland_env.bound): the settings in use, the numbers kept."""

import numpy as np
import pytest

import baselines.programme as programme
from softland_env import bound as bound_module
from softland_env import transition as tr
from softland_env.bound import fuel_bound, physical_values
from softland_env.harness import make_scenarios
from softland_env.params import EnvParams

# fuel_bound(StageParameters(), make_scenarios(5, split="test")) before the bound moved out of
# baselines/programme.py (commit 192f7cb): the numbers must stay bit for bit.
PREVIOUS_FUEL = [
    1555.1928492785955,
    1431.2441952739027,
    1534.7979686127655,
    1517.6064991779494,
    1536.626528945686,
]
PREVIOUS_TRIGGER = [
    435.56706859545,
    394.87467810493854,
    423.75865077551543,
    422.7938492790114,
    425.26286745757864,
]


def test_default_bound_equals_the_previous_numbers():
    fuel, trigger = fuel_bound(EnvParams(), make_scenarios(5, split="test"))
    np.testing.assert_array_equal(fuel, PREVIOUS_FUEL)
    np.testing.assert_array_equal(trigger, PREVIOUS_TRIGGER)


@pytest.mark.parametrize(
    "setting,value",
    [
        ("exhaust_velocity", 2900.0),
        ("initial_mass", 20500.0),
        ("initial_speed", 150.0),
        ("reference_area", 12.0),
        ("max_flow", 300.0),
        ("gravity", 9.0),
        ("initial_altitude", 1900.0),
    ],
)
def test_bound_uses_the_settings_it_is_given(setting, value):
    scenarios = make_scenarios(5, split="test")
    default, _ = fuel_bound(EnvParams(), scenarios)
    other, _ = fuel_bound(EnvParams().replace(**{setting: value}), scenarios)
    assert np.all(np.isfinite(other)) and np.all(other > 0)
    assert np.all(other != default), setting


def test_bound_maps_scenarios_with_the_envs_own_mapping():
    """A design mass 1 % higher is the same problem as a +1 % mass deviation, bit for bit."""
    base = EnvParams()
    heavier = base.replace(initial_mass=base.initial_mass * (1.0 + 0.01))
    deviated = np.array([[0.01, 0.0, 0.0, 0.0, 0.0]])
    a = fuel_bound(heavier, np.zeros((1, 5)))
    b = fuel_bound(base, deviated)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    scenarios = make_scenarios(20, split="test", dispersion_scale=2.0)
    values = physical_values(heavier, scenarios)
    cfg = heavier.kernel_vector()
    for row, s in zip(values, scenarios, strict=True):
        assert tuple(row) == tr.episode_values(cfg, s)


def test_bound_needs_the_settings_object():
    with pytest.raises(TypeError, match="EnvParams"):
        fuel_bound({"gravity": 9.81}, np.zeros((1, 5)))


def test_one_home_for_the_shooting_kernels():
    assert not hasattr(programme, "scenario_arrays")
    assert not hasattr(programme, "fuel_bound")
    for name in ("fly_programme", "shoot_trigger"):
        assert getattr(programme, name) is getattr(bound_module, name)


@pytest.mark.parametrize("env_id", ["SoftLanding-v0", "SoftLandingHard-v0"])
def test_table_resumed_shooting_equals_the_plain_flights(env_id):
    """The bound shoots each trial trigger from the shared free-fall table and stops a trial once
    its miss is known; the plain flights (shoot_trigger, fly_programme from the start) give the
    same triggers and fuel bit for bit, zero-speed and same-speed (landing speeds 0, soft, hard,
    faster than the free fall, NaN and negative)."""
    import gymnasium as gym

    params = gym.make(env_id).unwrapped.params
    scenarios = make_scenarios(
        60, split="validation", dispersion_scale=3.0, dispersion=dict(params.dispersion)
    )
    rng = np.random.default_rng(5)
    speeds = rng.choice([0.0, 0.4, 1.9, 6.0, 45.0, 500.0, np.nan, -1.0], size=len(scenarios))
    for landing_speed in (None, speeds):
        fast = fuel_bound(params, scenarios, landing_speed)
        plain = fuel_bound(params, scenarios, landing_speed, _plain=True)
        for a, b in zip(fast, plain, strict=True):
            assert a.tobytes() == b.tobytes()
    assert np.any(fast[0] == 0.0) and np.any(fast[0] > 0.0)  # both kinds of rows were exercised


def test_free_fall_table_matches_free_fall_speed():
    p = physical_values(EnvParams(), make_scenarios(5, split="test"))
    base = EnvParams()
    for row in p:
        args = (base.initial_altitude, row[1], row[0], row[2], row[3], base.gravity)
        args += (base.dry_mass, base.dt)
        hs, vs, ms, ts, k = bound_module.free_fall_table(*args)
        assert k > 0 and hs[k] > 0.0 >= hs[k + 1]
        assert np.all(np.diff(hs[: k + 2]) < 0.0)
        speed = bound_module.free_fall_speed(*args)
        assert speed > vs[k] > 0.0
