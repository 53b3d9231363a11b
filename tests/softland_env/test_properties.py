"""Property tests (hypothesis): invariants of SoftLanding-v0 over arbitrary action sequences,
scenarios up to 5x the study's dispersion and 1-3 ignitions; the input checks over arbitrary input.

Each example flies one whole episode through the single env (at most max_time / dt = 1500 cycles).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from softland_env import transition as tr
from softland_env.batch import check_action_value
from softland_env.config import (
    SCENARIO_KEYS,
    STUDY_DISPERSION,
    TRUNCATION_SIGMAS,
    validate_scenario,
)
from softland_env.vertical import SoftLandingEnv

MAX_FLOW = 325.0  # kg/s at 100 % throttle
#: 5x the study's dispersion at its truncation: |deviation| <= 5 * 4 sigma (0.25, beta 0.05).
SPAN = {k: 5 * TRUNCATION_SIGMAS * s for k, s in STUDY_DISPERSION.items()}

PROPERTY_SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,  # the same examples on every run: a failure is reproducible, CI is stable
    suppress_health_check=[HealthCheck.too_slow],
)

scenarios = st.fixed_dictionaries(
    {k: st.floats(-SPAN[k], SPAN[k], allow_nan=False, allow_infinity=False) for k in SCENARIO_KEYS}
)
# A command schedule: (action in [-2, 2], number of cycles it is held); flown cyclically, so a
# schedule relights as often as the ignitions allow. Out-of-range commands test the clipping.
arbitrary_schedules = st.lists(
    st.tuples(st.floats(-2.0, 2.0, allow_nan=False), st.integers(1, 120)), min_size=1, max_size=12
)
# Free fall, then one burn started near the hoverslam point: near-soft landings, touchdowns right
# at the stop, stops just above the ground.
hoverslam_schedules = st.tuples(
    st.tuples(st.just(-1.0), st.integers(170, 240)),
    st.tuples(st.floats(0.0, 1.5, allow_nan=False), st.just(1500)),
).map(list)
schedules = st.one_of(arbitrary_schedules, hoverslam_schedules)
# The default 60 s, or a short limit so that truncation is exercised too.
max_times = st.one_of(st.just(60.0), st.floats(0.5, 20.0, allow_nan=False))


def _fly(scenario, max_ignitions, schedule, max_time):
    env = SoftLandingEnv(max_ignitions=max_ignitions, max_time=max_time)
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    commands = [a for a, hold in schedule for _ in range(hold)]
    limit = math.ceil(env.max_time / env.params.dt - 1e-6)
    rows, observations, flags = [env.state_vector], [obs], []
    info = {}
    for k in range(limit + 5):  # a few more than the limit: an episode that runs over is caught
        obs, reward, terminated, truncated, info = env.step(np.array([commands[k % len(commands)]]))
        rows.append(env.state_vector)
        observations.append(obs)
        flags.append((terminated, truncated, reward))
        if terminated or truncated:
            break
    return env, np.array(rows), np.array(observations), flags, info, limit


@PROPERTY_SETTINGS
@given(scenario=scenarios, max_ignitions=st.integers(1, 3), schedule=schedules, max_time=max_times)
def test_episode_invariants(scenario, max_ignitions, schedule, max_time):
    env, rows, observations, flags, info, limit = _fly(scenario, max_ignitions, schedule, max_time)
    steps = len(flags)
    terminated, truncated, _ = flags[-1]

    # every episode ends, by touchdown or at the time limit, within max_time / dt cycles
    assert terminated or truncated, f"no end after {steps} cycles"
    assert steps <= limit, f"episode ran {steps} cycles, limit {limit}"
    assert not any(te or tr_ for te, tr_, _ in flags[:-1]), "a flag was raised before the last step"
    assert not (terminated and truncated)

    # observations inside the declared space, finite, float32; rewards finite
    assert np.all(np.isfinite(observations))
    for k, obs in enumerate(observations):
        assert obs.dtype == np.float32
        assert env.observation_space.contains(obs), f"cycle {k}: {obs} outside the space"
    assert all(math.isfinite(r) for _, _, r in flags)

    # the state: finite; mass never increases and never goes below the dry mass; the stage never
    # climbs (the speed is never negative: the engine shuts down at V = 0)
    assert np.all(np.isfinite(rows))
    mass = rows[:, tr.S_MASS]
    assert np.all(np.diff(mass) <= 0.0), "mass increased"
    assert mass[-1] >= min(env.params.dry_mass, mass[0])
    assert np.all(rows[:, tr.S_SPEED] >= 0.0), "negative speed"
    assert np.all(np.diff(rows[:, tr.S_ALTITUDE]) <= 0.0), "the stage climbed"

    # fuel: never negative, exactly the mass lost, at most full flow over the burn time and over
    # the elapsed time; ignitions never more than allowed
    fuel, burn, elapsed = rows[:, tr.S_FUEL_USED], rows[:, tr.S_BURN_TIME], rows[:, tr.S_TIME]
    assert np.all(fuel >= 0.0) and np.all(np.diff(fuel) >= 0.0)
    np.testing.assert_allclose(fuel, mass[0] - mass, rtol=0, atol=1e-6)
    assert np.all(fuel <= MAX_FLOW * burn * (1 + 1e-12) + 1e-9), "fuel > 325 kg/s x burn time"
    assert np.all(burn <= elapsed + 1e-9)
    assert np.all(fuel <= MAX_FLOW * elapsed * (1 + 1e-12) + 1e-9), "fuel > 325 kg/s x time"
    assert info["fuel_used"] == fuel[-1] and info["burn_time"] == burn[-1]
    assert info["fuel_used"] <= MAX_FLOW * info["burn_time"] * (1 + 1e-12) + 1e-9
    lit = rows[:, tr.S_FLOW] > 0
    ignitions = int(np.sum(lit[1:] & ~lit[:-1]))
    assert ignitions <= max_ignitions
    assert rows[-1, tr.S_IGNITIONS_LEFT] >= 0

    # the end-of-episode record
    # whole cycles: the last one ends at or after max_time only if the one before ended before it
    assert elapsed[-1] <= limit * env.params.dt + 1e-9
    assert elapsed[-2] < env.max_time - 1e-9
    if terminated:
        assert rows[-1, tr.S_ALTITUDE] == 0.0
        vk = info["landing_speed"]
        assert math.isfinite(vk) and vk >= 0.0, f"landing speed {vk}"
        assert info["touchdown_time"] == elapsed[-1]
        assert (steps - 1) * env.params.dt < info["touchdown_time"] <= steps * env.params.dt + 1e-9
        assert info["is_success"] == (vk <= env.soft_landing_speed)
    else:
        assert elapsed[-1] >= env.max_time - 1e-9
        assert math.isnan(info["landing_speed"]) and not info["is_success"]


# -- input checks over arbitrary input -------------------------------------------------------------

junk_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.text(max_size=5),
    st.none(),
    st.booleans(),
    st.lists(st.floats(-1, 1), max_size=2),
)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.dictionaries(
        st.one_of(st.sampled_from(SCENARIO_KEYS), st.text(max_size=6)), junk_values, max_size=6
    )
)
def test_scenario_validation_accepts_or_names_the_problem(scenario):
    """validate_scenario either returns a complete, finite scenario or raises ValueError naming
    the offending key; nothing else gets through (no TypeError, no NaN)."""
    try:
        out = validate_scenario(scenario)
    except ValueError as exc:
        msg = str(exc)
        assert "scenario" in msg
        unknown = sorted(set(scenario) - set(SCENARIO_KEYS))
        if unknown:
            assert repr(unknown[0]) in msg or "unknown" in msg
        return
    assert list(out) == list(SCENARIO_KEYS)
    assert all(isinstance(v, float) and math.isfinite(v) and v > -1.0 for v in out.values())
    assert set(scenario) <= set(SCENARIO_KEYS)


actions = st.one_of(
    hnp.arrays(
        dtype=st.sampled_from([np.float32, np.float64, np.int64]),
        shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3),
    ),
    hnp.arrays(
        np.float64,
        st.sampled_from([(), (1,), (2,), (1, 1)]),
        elements=st.floats(allow_nan=True, allow_infinity=True),
    ),
    junk_values,
)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(actions)
def test_action_check_accepts_or_rejects_before_any_change(action):
    """Any input to step(): either a valid one-element action (which then steps) or ValueError
    that names the action, with the state left exactly as it was."""
    env = SoftLandingEnv()
    env.reset(seed=1)
    before = env.state_vector
    try:
        value = check_action_value(action)
    except ValueError as exc:
        assert "action" in str(exc)
        with pytest.raises(ValueError, match="action"):
            env.step(action)
        np.testing.assert_array_equal(env.state_vector, before)
        return
    assert value.shape == () and math.isfinite(float(value))
    env.step(action)
    assert env.state_vector[tr.S_TIME] > 0
