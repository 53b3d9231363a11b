"""The planar JAX twin (softland_env.jax.planar) against the numba env: the parity contract,
float64 on the CPU.

On the validation scenarios of SoftLandingPlanar-v0 (its gusts on), at its own settings and at
settings that make the engine burn out (a higher dry mass, two ignitions, two RK4 steps a cycle),
each scenario flies a fixed program of [throttle, gimbal, thrusters] commands (an engine never
lit with the gimbal and thrusters swinging, a throttled burn with swinging throttle, gimbal and
thruster commands, a late full burn that hits the ground lit, an early long burn that stops high
or burns out, a burn with gimbal steps the gimbal reaches inside a cycle). The numba side is the
batch every front end steps (softland_env.batch.EnvBatch); the JAX side is the twin vmapped over
the scenarios (and the two settings) in one jitted loop. State rows, observations and rewards
agree to 1e-9 for the first 50 steps, and the episode ends (the whole final row: landing speed,
lateral speed, miss, tilt, fuel, touchdown time) to 1e-9. The engine's dynamics (ignition delay,
lag) and imperfect sensors (noise on each, a delay) are held to the same on 200 of the scenarios,
in a second compiled loop (other code paths, so other shapes).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

import jax_parity  # noqa: E402
import softland_env.jax as sjax  # noqa: E402
from softland_env.harness import ScenarioSet  # noqa: E402
from softland_env.jax import planar as jp  # noqa: E402
from softland_env.jax import vertical as jv  # noqa: E402
from softland_env.planar import transition as tr  # noqa: E402
from softland_env.planar.family import SoftLandingPlanarEnv  # noqa: E402

ENV_ID = "SoftLandingPlanar-v0"
EPISODES = 1000
HEAD = jax_parity.HEAD  # steps compared row by row
STEPS = 1500  # max_time / dt: every episode has ended by then
BURNOUT = {"dry_mass": 18500.0, "max_ignitions": 2, "substeps": 2}
TOL = 1e-9

(
    PROGRAM_NEVER_LIT,
    PROGRAM_BURN,
    PROGRAM_LATE,
    PROGRAM_EARLY_LONG,
    PROGRAM_GIMBAL_STEPS,
) = range(5)


def action_programs(n: int, steps: int, seed: int = 7) -> np.ndarray:
    """(steps, n, 3) open-loop [throttle, gimbal, thrusters], one program per scenario (index
    mod 5)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps, dtype=np.float64)[:, None]
    kind = np.arange(n) % 5
    start = np.select(
        [kind == PROGRAM_BURN, kind == PROGRAM_LATE, kind == PROGRAM_GIMBAL_STEPS],
        [rng.integers(150, 215, n), rng.integers(225, 262, n), rng.integers(150, 215, n)],
        rng.integers(0, 10, n),
    )
    # commands that swing beyond [-1, 1] (clipped) at each program's own pace
    swing = 1.3 * np.sin(t / rng.uniform(3.0, 15.0, n) + rng.uniform(0.0, 6.3, n))
    thrusters = 1.2 * np.sin(t / rng.uniform(4.0, 20.0, n) + rng.uniform(0.0, 6.3, n))
    burn = rng.uniform(0.4, 0.9, n) + 0.35 * np.sin(t / 7.0 + rng.uniform(0.0, 6.3, n))
    # gimbal commands held 10 cycles: the slew arrives inside a cycle, then holds
    held = np.repeat(rng.uniform(-1.0, 1.0, (steps // 10 + 1, n)), 10, axis=0)[:steps]
    throttle = {
        PROGRAM_NEVER_LIT: -rng.uniform(0.0, 1.0, (steps, n)),
        PROGRAM_BURN: np.where(t >= start, burn, -1.0),
        PROGRAM_LATE: np.where(t >= start, 1.0, -0.2),
        PROGRAM_EARLY_LONG: np.where(t >= start, rng.uniform(0.0, 0.3, n) + 1e-3, 0.0),
        PROGRAM_GIMBAL_STEPS: np.where(t >= start, 0.8, 0.0),
    }
    gimbal = {PROGRAM_GIMBAL_STEPS: held, PROGRAM_EARLY_LONG: 0.3 * swing}
    rcs = {PROGRAM_GIMBAL_STEPS: np.zeros((steps, n)), PROGRAM_LATE: 0.0 * thrusters}
    out = np.zeros((steps, n, 3))
    for k in range(5):
        row = kind == k
        out[:, row, 0] = np.broadcast_to(throttle[k], (steps, n))[:, row]
        out[:, row, 1] = np.broadcast_to(gimbal.get(k, swing), (steps, n))[:, row]
        out[:, row, 2] = np.broadcast_to(rcs.get(k, thrusters), (steps, n))[:, row]
    return out


@functools.cache
def parity_run() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Both sides on the validation set, at the env's settings then at BURNOUT's."""
    return jax_parity.parity_run(ENV_ID, jp, action_programs(EPISODES, STEPS), EPISODES, BURNOUT)


#: The tests that read :func:`parity_run`'s cached flight run in one xdist worker, so that the
#: pair of flights is made once.
SHARES_THE_FLIGHT = pytest.mark.xdist_group("planar_parity_run")


@SHARES_THE_FLIGHT
def test_first_steps_match_row_by_row():
    """The start of each episode and its first 50 cycles: the whole state row (gust state and
    keys included), the observation and the reward, to 1e-9."""
    expected, got = parity_run()
    assert got["initial"].dtype == np.float64
    np.testing.assert_allclose(got["initial"], expected["initial"], rtol=0, atol=TOL)
    assert got["rows"].shape == expected["rows"].shape == (HEAD, 2 * EPISODES, got["rows"].shape[2])
    np.testing.assert_allclose(got["rows"], expected["rows"], rtol=0, atol=TOL)
    np.testing.assert_allclose(got["obs"], expected["obs"], rtol=0, atol=TOL)
    np.testing.assert_allclose(got["rewards"], expected["rewards"], rtol=0, atol=TOL)
    assert np.abs(expected["rewards"]).max() > 1e-3
    # the gusts blow and the gimbal moves in the compared cycles
    assert np.abs(expected["rows"][:, :, tr.S_GUST_X]).max() > 0.1
    assert np.abs(expected["rows"][:, :, tr.S_GIMBAL]).max() > 0.01


@SHARES_THE_FLIGHT
def test_episode_ends_match():
    """Landing speed, lateral speed, miss, tilt, fuel and touchdown time (and every other slot of
    the final row) to 1e-9, ended in the same cycle; and the programs flew what they are for."""
    expected, got = parity_run()
    np.testing.assert_array_equal(got["end_step"], expected["end_step"])
    final, twin = expected["final"], got["final"]
    for slot in (
        tr.S_LANDING_SPEED,
        tr.S_LANDING_LATERAL_SPEED,
        tr.S_LANDING_MISS,
        tr.S_LANDING_TILT,
        tr.S_FUEL_USED,
        tr.S_TIME,
    ):
        np.testing.assert_allclose(twin[:, slot], final[:, slot], rtol=0, atol=TOL)
    np.testing.assert_allclose(twin, final, rtol=0, atol=TOL)

    kind = np.tile(np.arange(EPISODES) % 5, 2)
    burnout_rows = np.arange(2 * EPISODES) >= EPISODES
    landed = final[:, tr.S_LANDING_SPEED] >= 0.0
    assert landed.all() and (expected["end_step"] >= HEAD).all()
    never_lit = final[:, tr.S_IGNITION_ALTITUDE] < 0.0
    np.testing.assert_array_equal(never_lit, kind == PROGRAM_NEVER_LIT)
    stopped = final[:, tr.S_STOP_ALTITUDE] > 0.0
    assert stopped[kind == PROGRAM_EARLY_LONG].mean() > 0.3
    lit_at_touchdown = final[:, tr.S_FLOW] > 0.0
    assert lit_at_touchdown[kind == PROGRAM_LATE].mean() > 0.8
    burned_out = np.abs(final[:, tr.S_MASS] - BURNOUT["dry_mass"]) < 1e-6
    assert burned_out[burnout_rows & (kind == PROGRAM_EARLY_LONG)].mean() > 0.3
    assert not burned_out[~burnout_rows].any()
    assert (final[:, tr.S_RCS_IMPULSE] > 0.0).mean() > 0.5


def test_reset_scenario_replays_a_dict_as_the_numba_env():
    """reset_scenario with a partial dict (missing keys 0) starts the row the numba env's
    reset(options={"scenario": ...}) starts (gust state included); unknown keys raise."""
    scenario = {"mass": -0.03, "x0": 12.0, "tilt0": -1.5, "wind": 3.0}
    env, params = sjax.make(ENV_ID)
    numba_env = SoftLandingPlanarEnv(env.settings)
    obs, _ = numba_env.reset(seed=5, options={"scenario": scenario})
    with jax.enable_x64(True):
        key = int(numba_env.state_vector[tr.S_NOISE_KEY])
        twin_obs, state = env.reset_scenario(jax.random.key(0), scenario, params, noise_key=key)
        np.testing.assert_allclose(
            np.asarray(jp.state_row(state)), numba_env.state_vector, rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(np.asarray(twin_obs, np.float32), obs, rtol=1e-6, atol=1e-7)
    with pytest.raises(ValueError, match="unknown key"):
        env.reset_scenario(jax.random.key(0), {"masss": 0.01}, params)


def test_params_cover_every_setting_the_kernels_read():
    """Every settings slot the numba planar transition reads (its C_* constants) is a field of
    the twin's EnvParams, with the same value: a new setting fails here until the twin has it."""
    from softland_env.planar.params import KERNEL_LAYOUT

    read = {KERNEL_LAYOUT[v] for k, v in vars(tr).items() if k.startswith("C_")}
    env, params = sjax.make(ENV_ID)
    vector = env.settings.kernel_vector()
    skip = {"substeps", "sensor_delay_cycles", "measured", "engine_dynamics"}  # static or ints
    for name in sorted(read - skip):
        assert float(getattr(params, name)) == vector[KERNEL_LAYOUT.index(name)], name


def test_step_auto_resets_under_jit_and_vmap_in_float32(jax_float32):
    """reset draws scenarios; vmap(env.step) in a jitted scan, in float32 (how training runs
    it), flies them from the numba env's keys: each lane's first episode ends within a cycle of
    the numba env's, its landing speed and miss to float32's accuracy; the state returned then is
    a new episode's (gymnax's auto-reset), which flies on."""
    n, steps = 10, 700
    env, params = sjax.make(ENV_ID)
    actions = action_programs(n, steps, seed=5)
    _obs, drawn = jax.vmap(env.reset, (0, None))(jax.random.split(jax.random.key(2), n), params)
    scenarios = np.asarray(drawn.scenario, dtype=np.float64)
    expected = jax_parity.numba_run(ScenarioSet(ENV_ID).params, scenarios, actions)
    keys = np.stack([jv.noise_key_words(int(k)) for k in expected["keys"]])
    state = jax.vmap(jp.initial_state, (0, 0, None))(jnp.asarray(scenarios), keys, params)

    @jax.jit
    def fly(state, key, actions):
        def body(state, inputs):
            key, action = inputs
            _obs, state, _reward, done, info = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(key, n), state, action, params
            )
            return state, (done, state.time, state.altitude, info["landing_speed"], info["miss"])

        return lax.scan(body, state, (jax.random.split(key, steps), actions))

    _state, outputs = fly(state, jax.random.key(3), jnp.asarray(actions, jnp.float32))
    done, time, altitude, landing, miss = (np.asarray(x) for x in outputs)
    assert landing.dtype == np.float32 and done.dtype == np.bool_
    for lane in range(n):
        k = expected["end_step"][lane]
        first = np.flatnonzero(done[:, lane])[0]
        assert abs(first - k) <= 1
        final = expected["final"][lane]
        assert abs(landing[first, lane] - final[tr.S_LANDING_SPEED]) < 0.05
        assert abs(miss[first, lane] - final[tr.S_LANDING_MISS]) < 0.05
        assert time[first, lane] == 0.0 and altitude[first, lane] == params.initial_altitude
        assert done[first + 1 : first + 100, lane].sum() == 0  # the new episode flies on


#: Engine dynamics and every sensor imperfect: an ignition delay and a lag (each episode's own,
#: dispersed +-30 %), white noise on each sensor, and a 2-cycle delay.
SENSED = {
    "ignition_delay": 0.3,
    "engine_time_constant": 0.15,
    "altimeter_noise": 2.0,
    "velocimeter_noise": 0.5,
    "accelerometer_noise": 0.3,
    "position_noise": 1.0,
    "attitude_noise": 0.2,
    "pitch_rate_noise": 0.1,
    "sensor_delay": 0.08,
}
SENSED_EPISODES = 200


def test_engine_dynamics_and_sensors_match():
    """The twin's other code paths (ignition delay and lag, sensor noise and delay) on 200
    validation scenarios with the same programs: rows, observations and rewards of the first
    50 steps and the final rows to 1e-9."""
    scenario_set = ScenarioSet(ENV_ID, episodes=SENSED_EPISODES, split="validation")
    settings = scenario_set.params.replace(**SENSED)
    assert settings.engine_dynamics and settings.measured and settings.sensor_delay_cycles == 2
    scenarios = scenario_set.scenarios.copy()
    rng = np.random.default_rng(1)
    scenarios[:, 5:7] = rng.uniform(-0.3, 0.3, (SENSED_EPISODES, 2))  # delay, lag
    actions = action_programs(SENSED_EPISODES, STEPS)
    expected = jax_parity.numba_run(settings, scenarios, actions)
    with jax.enable_x64(True):
        params = jax_parity.stack_params([sjax.make(ENV_ID, **SENSED)[1]], [SENSED_EPISODES])
        keys = np.stack([jv.noise_key_words(int(k)) for k in expected["keys"]])
        got = {
            k: np.asarray(v)
            for k, v in jax_parity.jax_run(jp)(params, scenarios, keys, actions).items()
        }
    for name in ("initial", "rows", "obs", "rewards", "final"):
        np.testing.assert_allclose(got[name], expected[name], rtol=0, atol=TOL, err_msg=name)
    np.testing.assert_array_equal(got["end_step"], expected["end_step"])
    # the sensors are noisy and late: the observed altitude is not the true one
    true_altitude = (
        expected["rows"][:, :, tr.S_ALTITUDE] * settings.kernel_vector()[tr.C_INV_ALTITUDE_SCALE]
    )
    assert np.abs(expected["obs"][:, :, 1] - true_altitude).max() > 1e-4
    onset = expected["final"][:, tr.S_BURN_TIME] > 0.0
    assert onset.mean() > 0.5


def test_success_flag_is_every_touchdown_criterion():
    """info's is_success is the numba records' (every criterion at once), on touchdowns drawn
    around each criterion's limit, and False before a touchdown."""
    from types import SimpleNamespace

    from softland_env.planar.records import record_blocks

    env, params = sjax.make(ENV_ID)
    settings = env.settings
    rng = np.random.default_rng(0)
    n = 4000
    rows = np.zeros((n, tr.N_STATE))
    limits = {
        tr.S_LANDING_SPEED: settings.soft_landing_speed,
        tr.S_LANDING_LATERAL_SPEED: settings.max_lateral_speed,
        tr.S_LANDING_MISS: settings.pad_radius,
        tr.S_LANDING_TILT: settings.max_tilt,
        tr.S_LANDING_PITCH_RATE: settings.max_pitch_rate,
    }
    for slot, limit in limits.items():
        rows[:, slot] = limit * rng.uniform(0.0, 1.25, n)
    rows[: n // 10, tr.S_LANDING_SPEED] = -1.0  # not landed
    _floats, flags = record_blocks(rows, settings)
    state = SimpleNamespace(
        landing_speed=jnp.asarray(rows[:, tr.S_LANDING_SPEED]),
        landing_lateral_speed=jnp.asarray(rows[:, tr.S_LANDING_LATERAL_SPEED]),
        landing_miss=jnp.asarray(rows[:, tr.S_LANDING_MISS]),
        landing_tilt=jnp.asarray(rows[:, tr.S_LANDING_TILT]),
        landing_pitch_rate=jnp.asarray(rows[:, tr.S_LANDING_PITCH_RATE]),
    )
    got = np.asarray(jp.landed_on_every_criterion(state, params))
    assert 0.1 < flags[0].mean() < 0.6  # the draws straddle the limits
    np.testing.assert_array_equal(got, flags[0])
