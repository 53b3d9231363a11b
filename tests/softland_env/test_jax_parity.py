"""The JAX twin (softland_env.jax) against the numba env: the parity contract, float64 on the CPU.

On the 1000 validation scenarios of each env, at its own settings and at settings that make the
engine burn out (a higher dry mass, two ignitions, two RK4 steps a cycle), each scenario flies a
fixed action program (a throttled burn that moves its command, an engine never lit, an aborted
start and a relight, a late burn that hits the ground lit, an early long burn that stops high or
burns out). The numba side is the batch every front end steps (softland_env.batch.EnvBatch); the
JAX side is the twin vmapped over the scenarios (and over the two settings) in one jitted loop.
State rows, observations and rewards must agree to 1e-9 for the first 50 steps, and the episode
ends (landing speed, fuel, touchdown time, the whole final row) to 1e-9.
"""

from __future__ import annotations

import functools
import math
import subprocess
import sys

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

import jax_parity  # noqa: E402
import softland_env.jax as sjax  # noqa: E402
from softland_env import transition as tr  # noqa: E402
from softland_env.config import SCENARIO_KEYS  # noqa: E402
from softland_env.harness import ScenarioSet  # noqa: E402
from softland_env.jax import vertical as jv  # noqa: E402
from softland_env.vertical import SoftLandingEnv  # noqa: E402

EPISODES = 1000
HEAD = jax_parity.HEAD  # steps compared row by row
STEPS = 1500  # max_time / dt: every episode has ended by then
#: Settings under which the early long burn starves (1500 kg of fuel at the design mass), with
#: a relight and two RK4 steps a cycle.
BURNOUT = {"dry_mass": 18500.0, "max_ignitions": 2, "substeps": 2}
ENV_IDS = ("SoftLanding-v0", "SoftLandingHard-v0")
TOL = 1e-9

(
    PROGRAM_BURN,
    PROGRAM_NEVER_LIT,
    PROGRAM_ABORTED,
    PROGRAM_LATE,
    PROGRAM_EARLY_LONG,
) = range(5)


def action_programs(n: int, steps: int, seed: int = 7) -> np.ndarray:
    """(steps, n) engine commands, open loop, one program per scenario (index mod 5)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps, dtype=np.float64)[:, None]
    kind = np.arange(n) % 5
    start = np.select(
        [kind == PROGRAM_BURN, kind == PROGRAM_ABORTED, kind == PROGRAM_LATE],
        [rng.integers(150, 215, n), rng.integers(100, 200, n), rng.integers(225, 262, n)],
        rng.integers(0, 10, n),
    )
    # a burn whose command swings over the throttle range and beyond full (clipped)
    burn = rng.uniform(0.4, 0.9, n) + 0.35 * np.sin(t / 7.0 + rng.uniform(0.0, 6.3, n))
    # lit for 1-7 cycles (on Hard, shorter than the ignition delay: no thrust), then off, then
    # commanded again (a relight where an ignition is left)
    short = rng.integers(1, 8, n)
    pulse = np.where(
        (t >= start) & (t < start + short),
        rng.uniform(0.05, 1.0, n),
        np.where(t >= start + short + 20, 1.0, 0.0),
    )
    programs = {
        PROGRAM_BURN: np.where(t >= start, burn, -1.0),
        PROGRAM_NEVER_LIT: -rng.uniform(0.0, 1.0, (steps, n)),
        PROGRAM_ABORTED: pulse,
        PROGRAM_LATE: np.where(t >= start, 1.0, -0.2),
        PROGRAM_EARLY_LONG: np.where(t >= start, rng.uniform(0.0, 0.3, n) + 1e-3, 0.0),
    }
    out = np.zeros((steps, n))
    for k, program in programs.items():
        out = np.where(kind == k, program, out)
    return out


@functools.cache
def parity_run(env_id: str) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Both sides on the validation set, at the env's settings then at BURNOUT's."""
    return jax_parity.parity_run(env_id, jv, action_programs(EPISODES, STEPS), EPISODES, BURNOUT)


#: The tests that read :func:`parity_run`'s cached flight run in one xdist worker, so that each
#: env's pair of flights is made once.
SHARES_THE_FLIGHT = pytest.mark.xdist_group("vertical_parity_run")


@SHARES_THE_FLIGHT
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_first_steps_match_row_by_row(env_id):
    """The start of each episode and its first 50 cycles: the whole state row (the sensors'
    history and noise key included), the observation and the reward, to 1e-9."""
    expected, got = parity_run(env_id)
    assert got["initial"].dtype == np.float64
    np.testing.assert_allclose(got["initial"], expected["initial"], rtol=0, atol=TOL)
    assert got["rows"].shape == expected["rows"].shape == (HEAD, 2 * EPISODES, got["rows"].shape[2])
    np.testing.assert_allclose(got["rows"], expected["rows"], rtol=0, atol=TOL)
    np.testing.assert_allclose(got["obs"], expected["obs"], rtol=0, atol=TOL)
    np.testing.assert_allclose(got["rewards"], expected["rewards"], rtol=0, atol=TOL)
    # the shaping's potential and the fuel moved: the rewards are not trivially 0
    assert np.abs(expected["rewards"]).max() > 1e-3


@SHARES_THE_FLIGHT
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_episode_ends_match(env_id):
    """Landing speed, fuel and touchdown time (and every other slot of the final row) to 1e-9,
    ended in the same cycle; and the programs flew what they are for."""
    expected, got = parity_run(env_id)
    np.testing.assert_array_equal(got["end_step"], expected["end_step"])
    final, twin = expected["final"], got["final"]
    for slot in (tr.S_LANDING_SPEED, tr.S_FUEL_USED, tr.S_TIME):
        np.testing.assert_allclose(twin[:, slot], final[:, slot], rtol=0, atol=TOL)
    np.testing.assert_allclose(twin, final, rtol=0, atol=TOL)

    kind = np.tile(np.arange(EPISODES) % 5, 2)
    burnout_rows = np.arange(2 * EPISODES) >= EPISODES
    landed = final[:, tr.S_LANDING_SPEED] >= 0.0
    assert landed.all() and (expected["end_step"] >= HEAD).all()
    never_lit = final[:, tr.S_IGNITION_ALTITUDE] < 0.0
    np.testing.assert_array_equal(never_lit, kind == PROGRAM_NEVER_LIT)
    stopped = final[:, tr.S_STOP_ALTITUDE] > 0.0  # the engine shut down at zero speed
    assert stopped[kind == PROGRAM_EARLY_LONG].mean() > 0.3
    lit_at_touchdown = final[:, tr.S_FLOW] > 0.0
    assert lit_at_touchdown[kind == PROGRAM_LATE].mean() > 0.8
    burned_out = np.abs(final[:, tr.S_MASS] - BURNOUT["dry_mass"]) < 1e-6
    assert burned_out[burnout_rows & (kind == PROGRAM_EARLY_LONG)].mean() > 0.3
    assert not burned_out[~burnout_rows].any()
    # every aborted start used its ignition; with two, the relight burned
    aborted = kind == PROGRAM_ABORTED
    assert (final[aborted & ~burnout_rows, tr.S_IGNITIONS_LEFT] == 0.0).all()
    assert (final[aborted & burnout_rows, tr.S_BURN_TIME] > 0.0).all()
    if env_id == "SoftLandingHard-v0":
        # a pulse shorter than the ignition delay never made thrust: no fuel, no burn time
        unlit = aborted & ~burnout_rows
        assert (final[unlit, tr.S_FUEL_USED] == 0.0).mean() > 0.9


def test_sensor_noise_is_the_numba_generators():
    """The counter-based generator's two 32-bit words are the numba function's, bit for bit, and
    its normals agree to float64 rounding (Box-Muller's log and cos are XLA's, not libm's)."""
    rng = np.random.default_rng(3)
    keys = rng.integers(1, 2**52, 300)
    steps = rng.integers(0, 2000, 300)
    channels = rng.integers(0, 3, 300)

    def words(key, step, channel):
        lo, hi = key & 0xFFFFFFFF, key >> 32
        counter = step * 8 + channel * 2
        mix = tr._mix32.py_func if hasattr(tr._mix32, "py_func") else tr._mix32
        a = mix(lo ^ mix(hi ^ mix(counter + 0x9E3779B9)))
        b = mix(lo ^ mix(hi ^ mix(counter + 0x9E3779BA)))
        return a, b

    draws = [(int(k), int(s), int(c)) for k, s, c in zip(keys, steps, channels, strict=True)]
    expected = np.array([words(k, s, c) for k, s, c in draws])
    normals = np.array([tr.sensor_normal(float(k), s, c) for k, s, c in draws])
    key_words = np.stack([jv.noise_key_words(int(k)) for k in keys])
    with jax.enable_x64(True):
        got_a, got_b = jax.vmap(jv.sensor_words)(key_words, steps, channels)
        got = np.asarray(jax.vmap(jv.sensor_normal)(key_words, steps, channels))
    np.testing.assert_array_equal(np.asarray(got_a, dtype=np.int64), expected[:, 0])
    np.testing.assert_array_equal(np.asarray(got_b, dtype=np.int64), expected[:, 1])
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, normals, rtol=1e-14, atol=1e-15)
    assert 0.8 < normals.std() < 1.2  # real noise, not zeros


def test_reset_draws_the_scenario_distribution():
    """reset draws each variable as the numba env does: truncated at 4 sigma, exactly 0 where its
    sigma is 0, with the truncated normal's moments; a noise key on Hard only, in [1, 2**52)."""
    n = 4000
    for env_id in ENV_IDS:
        env, params = sjax.make(env_id)
        with jax.enable_x64(True):
            keys = jax.random.split(jax.random.key(11), n)
            _obs, state = jax.jit(jax.vmap(env.reset, (0, None)))(keys, params)
            scenarios = np.asarray(state.scenario)
            words = np.asarray(state.noise_key).astype(np.int64)
        sigma = np.array(params.sigma)
        assert scenarios.shape == (n, len(SCENARIO_KEYS))
        for j, s in enumerate(sigma):
            column = scenarios[:, j]
            if s == 0.0:
                assert (column == 0.0).all()
                continue
            assert np.abs(column).max() <= 4.0 * s * (1 + 1e-12)
            assert abs(column.mean()) < 4 * s / math.sqrt(n)
            assert 0.95 * s < column.std() < 1.05 * s
            assert np.abs(column).max() > 2.5 * s  # the tails are drawn
        key = words[:, 0] + words[:, 1] * 2**32
        if params.noisy:
            assert (key >= 1).all() and (key < 2**52).all()
            assert len(np.unique(key)) == n and words[:, 1].max() > 2**19
        else:
            assert (key == 0).all()
    # the physical values follow the scenario as in the numba env (episode_values)
    assert np.allclose(np.asarray(state.initial_mass), 20000.0 * (1 + scenarios[:, 0]))


def test_reset_scenario_replays_a_dict_as_the_numba_env():
    """reset_scenario with a partial dict (missing keys 0) starts the state the numba env's
    reset(options={"scenario": ...}) starts, and the same first steps follow; unknown keys
    raise ValueError as there."""
    scenario = {"mass": -0.03, "density": 0.02, "ignition_delay": 0.1}
    numba_env = SoftLandingEnv(sjax.make("SoftLandingHard-v0")[0].settings)
    obs, _ = numba_env.reset(seed=5, options={"scenario": scenario})
    env, params = sjax.make("SoftLandingHard-v0")
    with jax.enable_x64(True):
        twin_obs, state = env.reset_scenario(
            jax.random.key(0), scenario, params, noise_key=int(numba_env.state_vector[16])
        )
        np.testing.assert_allclose(
            np.asarray(jv.state_row(state)), numba_env.state_vector, rtol=0, atol=0
        )
        np.testing.assert_allclose(np.asarray(twin_obs, np.float32), obs, rtol=1e-6)
    with pytest.raises(ValueError, match="unknown key"):
        env.reset_scenario(jax.random.key(0), {"masss": 0.01}, params)


def test_step_auto_resets_under_jit_and_vmap_in_float32(jax_float32):
    """vmap(env.step) in a jitted scan, in float32 (no jax_enable_x64: how training runs it):
    each lane's first episode ends in the cycle the numba env's ends, with its reward and
    landing speed to float32's accuracy; the state returned then is a new episode's (gymnax's
    auto-reset), and the lane flies on."""
    n, steps = 10, 700
    env, params = sjax.make("SoftLanding-v0")
    actions = action_programs(n, steps, seed=5)
    _obs, state = jax.vmap(env.reset, (0, None))(jax.random.split(jax.random.key(2), n), params)
    scenarios = np.asarray(state.scenario, dtype=np.float64)

    @jax.jit
    def fly(state, key, actions):
        def body(state, inputs):
            key, action = inputs
            obs, state, reward, done, info = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(key, n), state, action[:, None], params
            )
            return state, (reward, done, state.time, state.altitude, info["landing_speed"], obs)

        return lax.scan(body, state, (jax.random.split(key, steps), actions))

    _state, outputs = fly(state, jax.random.key(3), jnp.asarray(actions, jnp.float32))
    reward, done, time, altitude, landing, obs = jax.tree_util.tree_map(np.asarray, outputs)
    assert obs.dtype == np.float32 and reward.dtype == np.float32 and done.dtype == np.bool_
    assert obs.shape == (steps, n, tr.N_OBS)
    expected = jax_parity.numba_run(params_of("SoftLanding-v0"), scenarios, actions)
    finals = expected["final"]
    for lane in range(n):
        k = expected["end_step"][lane]
        assert np.flatnonzero(done[:, lane])[0] == k
        assert done[k + 1 : k + 150, lane].sum() == 0  # the new episode flies on
        assert abs(landing[k, lane] - finals[lane, tr.S_LANDING_SPEED]) < 0.05
        assert time[k, lane] == 0.0 and altitude[k, lane] == params.initial_altitude
        assert time[k + 1, lane] == pytest.approx(params.dt)
    lit = finals[:, tr.S_BURN_TIME] > 0
    assert lit.sum() >= n // 2  # most lanes flew a burn, not a free fall


def params_of(env_id: str):
    return ScenarioSet(env_id).params


def test_params_cover_every_setting_the_kernels_read():
    """Every settings slot the numba transition reads (its C_* constants) is a field of the
    twin's EnvParams, with the same value: a new setting fails here until the twin has it."""
    from softland_env.params import KERNEL_LAYOUT

    read = {KERNEL_LAYOUT[v] for k, v in vars(tr).items() if k.startswith("C_")}
    params = sjax.make("SoftLandingHard-v0")[1]
    vector = sjax.make("SoftLandingHard-v0")[0].settings.kernel_vector()
    for name in sorted(read):
        value = getattr(params, name)
        assert float(value) == vector[KERNEL_LAYOUT.index(name)], name


def test_importing_softland_env_never_imports_jax():
    code = (
        "import sys; import softland_env, softland_env.vertical, softland_env.harness; "
        "assert 'jax' not in sys.modules, 'jax imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    missing = (
        "import sys; sys.modules['jax'] = None\n"
        "try:\n    import softland_env.jax\nexcept ImportError as e:\n    print(e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", missing], check=True, capture_output=True, text=True, timeout=120
    )
    assert "pip install softland[jax]" in out.stdout
