"""SoftLandingHard-v0's physics: the ignition delay, the engine lag and the sensors (issue 11)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import softland_env
from reference import reference_engine_episode
from softland_env import transition as tr
from softland_env.batch import EnvBatch
from softland_env.harness import evaluate, make_scenarios
from softland_env.params import HARD_PARAMS
from softland_env.vertical import SoftLandingEnv, SoftLandingVectorEnv


def _throttle(k, ign):
    """A command sequence: off, then lit at cycle ``ign`` with a throttle that varies."""
    if k < ign:
        return -1.0
    return 0.55 + 0.4 * math.sin(0.07 * (k - ign))


@pytest.mark.parametrize("ign", [185, 196, 205])
@pytest.mark.parametrize("delay,lag", [(0.3, 0.0), (0.0, 0.15), (0.3, 0.15), (0.17, 0.4)])
def test_engine_matches_solve_ivp(ign, delay, lag):
    """Touchdown speed within 0.05 m/s and fuel within 0.5 kg of scipy's DOP853 (rtol 1e-10)
    with the delay and the lag, for several ignition cycles (hard landings and stops)."""
    env = SoftLandingEnv(ignition_delay=delay, engine_time_constant=lag, dispersion_scale=0.0)
    env.reset(seed=0)
    commands, k = [], 0
    while True:
        a = _throttle(k, ign)
        commands.append(float(tr.throttle_to_flow(a, 195.0, 325.0)))
        _o, _r, te, trunc, info = env.step([a])
        k += 1
        if te or trunc:
            break
    p = env._physical
    vk, fuel, t, stopped = reference_engine_episode(
        commands,
        2000.0,
        p[tr.P_INITIAL_SPEED],
        p[tr.P_INITIAL_MASS],
        p[tr.P_EXHAUST_VELOCITY],
        p[tr.P_DRAG_AREA],
        delay,
        lag,
    )
    assert abs(info["landing_speed"] - vk) < 0.05
    assert abs(info["fuel_used"] - fuel) < 0.5
    assert abs(info["touchdown_time"] - t) < 1e-3
    assert info["engine_stopped_above_ground"] == stopped


def test_delay_moves_thrust_onset_to_the_exact_instant():
    """Lit at the start of cycle k with delay d: the flow is 0 (and the fuel untouched) until
    t = k dt + d, and the fuel burned in the onset cycle is the flow times the part after d."""
    delay = 0.3 + 0.01  # onset 0.01 s into a cycle
    env = SoftLandingEnv(ignition_delay=delay, dispersion_scale=0.0)
    env.reset(seed=0)
    for _ in range(10):
        env.step([-1.0])
    t_cmd = env.state_vector[tr.S_TIME]
    fuel_steps = []
    for _ in range(9):
        env.step([1.0])
        s = env.state_vector
        fuel_steps.append(s[tr.S_FUEL_USED])
        assert s[tr.S_ENGINE] in (tr.ENGINE_STARTING, tr.ENGINE_RUNNING)
    onset_cycle = int((delay + 1e-12) // 0.04)  # the cycle holding t_cmd + delay
    assert all(f == 0.0 for f in fuel_steps[:onset_cycle])
    burned = fuel_steps[onset_cycle]
    expected = 325.0 * ((onset_cycle + 1) * 0.04 - delay)
    assert burned == pytest.approx(expected, rel=1e-9)
    assert fuel_steps[onset_cycle + 1] - burned == pytest.approx(325.0 * 0.04, rel=1e-12)
    assert t_cmd == pytest.approx(0.4)


def test_lag_flow_follows_first_order_response():
    lag = 0.2
    env = SoftLandingEnv(engine_time_constant=lag, dispersion_scale=0.0)
    env.reset(seed=0)
    for _ in range(5):
        env.step([-1.0])
    flows = []
    for _ in range(10):
        obs, *_ = env.step([1.0])
        flows.append(env.state_vector[tr.S_FLOW])
        assert obs[3] == np.float32(flows[-1] / 325.0)  # the observation shows the actual flow
    t = 0.04 * np.arange(1, 11)
    np.testing.assert_allclose(flows, 325.0 * (1 - np.exp(-t / lag)), rtol=1e-12)


def test_noise_changes_the_observation_not_the_trajectory():
    """Under a fixed action sequence the true trajectory is the same with and without sensor noise
    and delay, bit for bit; the observations differ, and by about the set sigmas."""
    actions = [-1.0] * 190 + [0.8] * 400
    clean = SoftLandingEnv(dispersion_scale=0.0)
    noisy = SoftLandingEnv(
        dispersion_scale=0.0, altimeter_noise=2.0, velocimeter_noise=0.5, accelerometer_noise=0.3
    )
    late = SoftLandingEnv(dispersion_scale=0.0, sensor_delay=0.12)
    runs = {}
    for name, env in (("clean", clean), ("noisy", noisy), ("late", late)):
        obs, _ = env.reset(seed=3)
        states, observations = [], [obs]
        for a in actions:
            obs, _r, te, trunc, info = env.step([a])
            states.append(env.state_vector[: tr.S_ENGINE].copy())
            observations.append(obs)
            if te or trunc:
                break
        runs[name] = (np.array(states), np.array(observations), info)
    for name in ("noisy", "late"):
        np.testing.assert_array_equal(runs[name][0], runs["clean"][0])
        assert runs[name][2]["landing_speed"] == runs["clean"][2]["landing_speed"]
    diff = (runs["noisy"][1] - runs["clean"][1])[:, :3] * np.array([2000.0, 200.0, 50.0])
    np.testing.assert_allclose(diff.std(axis=0), [2.0, 0.5, 0.3], rtol=0.15)
    assert abs(diff.mean(axis=0) / diff.std(axis=0)).max() < 0.2
    np.testing.assert_array_equal(runs["noisy"][1][:, 3:6], runs["clean"][1][:, 3:6])
    # three cycles late: the observation at step k is the clean one of step k - 3
    np.testing.assert_array_equal(runs["late"][1][3:, :3], runs["clean"][1][:-3, :3])
    np.testing.assert_array_equal(
        runs["late"][1][:3, :3], np.repeat(runs["clean"][1][:1, :3], 3, 0)
    )


def test_noise_is_white_and_reproducible_per_seed():
    from softland_env.transition import sensor_normal

    z = np.array([[sensor_normal(123456789, k, c) for c in range(3)] for k in range(20000)])
    assert abs(z.mean()) < 0.02 and abs(z.std() - 1.0) < 0.02
    np.testing.assert_allclose(np.corrcoef(z.T), np.eye(3), atol=0.03)
    lag1 = np.corrcoef(z[1:, 0], z[:-1, 0])[0, 1]
    assert abs(lag1) < 0.03
    kurt = ((z - z.mean()) ** 4).mean() / z.var() ** 2
    assert abs(kurt - 3.0) < 0.15
    a = gym.make("SoftLandingHard-v0")
    b = gym.make("SoftLandingHard-v0")
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    np.testing.assert_array_equal(oa, ob)
    oc, _ = b.reset(seed=6)
    assert not np.array_equal(oa, oc)


def _single_env_episode(params, scenario, seed, policy_actions):
    env = SoftLandingEnv(params)
    obs, _ = env.reset(seed=seed, options={"scenario": scenario})
    out = [obs]
    for a in policy_actions:
        obs, _r, te, trunc, info = env.step([a])
        out.append(obs)
        if te or trunc:
            return np.array(out), info
    return np.array(out), None


def test_noise_identical_in_single_env_vector_env_and_harness():
    """The same scenario and seed give the same noisy observations in all three front ends."""
    params = HARD_PARAMS
    scenarios = make_scenarios(4, split="validation", dispersion=dict(params.dispersion))
    actions = [-1.0] * 180 + [1.0] * 600
    seeds = [100, 101, 102, 103]
    singles = [
        _single_env_episode(
            params, dict(zip(softland_env.SCENARIO_KEYS, row, strict=True)), s, actions
        )
        for row, s in zip(scenarios, seeds, strict=True)
    ]
    # vector env: the same seeds and scenarios
    venv = SoftLandingVectorEnv(4, params)
    obs, _ = venv.reset(
        seed=seeds,
        options={
            "scenarios": [dict(zip(softland_env.SCENARIO_KEYS, r, strict=True)) for r in scenarios]
        },
    )
    for i in range(4):
        np.testing.assert_array_equal(obs[i], singles[i][0][0])
    for k in range(20):
        obs, *_ = venv.step(np.full((4, 1), actions[k], dtype=np.float32))
        for i in range(4):
            np.testing.assert_array_equal(obs[i], singles[i][0][k + 1])
    # harness: episode i flies seed noise_seed + i
    seen: list[np.ndarray] = []

    def record(o):
        seen.append(o.copy())
        return np.full(o.shape[0], actions[len(seen) - 1])

    record.batched = True
    result = evaluate(record, scenarios, params=params, noise_seed=100)
    for k in range(20):
        for i in range(4):
            np.testing.assert_array_equal(seen[k][i], singles[i][0][k])
    np.testing.assert_array_equal(
        result.records["landing_speed"], [s[1]["landing_speed"] for s in singles]
    )


def test_new_settings_at_zero_reproduce_v0_bit_for_bit():
    """Explicit zeros, and a nonzero dispersion of a delay that is 0, leave v0 as it was."""
    plain = SoftLandingEnv()
    zeros = SoftLandingEnv(
        ignition_delay=0.0,
        engine_time_constant=0.0,
        altimeter_noise=0.0,
        velocimeter_noise=0.0,
        accelerometer_noise=0.0,
        sensor_delay=0.0,
        dispersion={"ignition_delay": 0.0, "engine_time_constant": 0.0},
    )
    rng = np.random.default_rng(0)
    for seed in range(3):
        o1, _ = plain.reset(seed=seed)
        o2, _ = zeros.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        for k in range(600):
            a = [-1.0] if k < 190 + 5 * seed else [float(rng.uniform(0.2, 1.0))]
            r1 = plain.step(a)
            r2 = zeros.step(a)
            np.testing.assert_array_equal(r1[0], r2[0])
            assert r1[1:4] == r2[1:4]
            if r1[2] or r1[3]:
                assert r1[4] == r2[4]
                break


@pytest.mark.parametrize(
    "name,value,match",
    [
        ("ignition_delay", -0.1, "ignition_delay"),
        ("engine_time_constant", math.nan, "engine_time_constant"),
        ("sensor_delay", 0.05, "sensor_delay"),
        ("sensor_delay", -0.04, "sensor_delay"),
        ("altimeter_noise", -1.0, "altimeter_noise"),
        ("velocimeter_noise", math.inf, "velocimeter_noise"),
        ("accelerometer_noise", math.nan, "accelerometer_noise"),
    ],
)
def test_bad_engine_and_sensor_values_raise(name, value, match):
    with pytest.raises(ValueError, match=match):
        gym.make("SoftLanding-v0", **{name: value})
    with pytest.raises(ValueError, match=match):
        gym.make("SoftLandingHard-v0", **{name: value})


def test_hard_env_passes_the_checkers_and_scenarios_disperse_the_engine():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(gym.make("SoftLandingHard-v0").unwrapped, skip_render_check=True)
    sb3_check_env(gym.make("SoftLandingHard-v0").unwrapped)
    env = gym.make("SoftLandingHard-v0")
    draws = np.array(
        [
            [
                env.reset(seed=s)[1]["scenario"][k]
                for k in ("ignition_delay", "engine_time_constant")
            ]
            for s in range(2000)
        ]
    )
    np.testing.assert_allclose(draws.std(axis=0), [0.08, 0.08], rtol=0.08)
    assert (np.abs(draws).max(axis=0) <= 0.32 + 1e-12).all()
    # the drawn delay and lag are what the engine flies
    env.reset(seed=7)
    sc = env.unwrapped.scenario
    phys = env.unwrapped._physical
    assert phys[tr.P_IGNITION_DELAY] == pytest.approx(0.3 * (1 + sc["ignition_delay"]))
    assert phys[tr.P_ENGINE_TIME_CONSTANT] == pytest.approx(0.15 * (1 + sc["engine_time_constant"]))
    # a user's partial dispersion keeps the Hard engine dispersion
    env2 = gym.make("SoftLandingHard-v0", dispersion={"mass": 0.02})
    assert env2.unwrapped.sigma["ignition_delay"] == 0.08 and env2.unwrapped.sigma["mass"] == 0.02


def test_hard_batch_matches_single_env_kernels():
    """The batched kernel on Hard rows equals env_step row by row (delay, lag, sensors)."""
    n = 32
    batch = EnvBatch(n, HARD_PARAMS, dispersion_scale=2.0)
    batch.reset_rows(range(n), seeds=list(range(n)))
    ref_state = batch.state.copy()
    rng = np.random.default_rng(0)
    for t in range(400):
        actions = np.where(np.arange(n) * 2 + 170 > t, -1.0, rng.uniform(0, 1, n))
        obs, rew, te, trunc = batch.step_fresh(actions)
        for i in range(n):
            r, a, b = tr.env_step(ref_state[i], batch.physical[i], batch.cfg, actions[i])
            o = np.empty(tr.N_OBS, np.float32)
            tr.observe(ref_state[i], batch.cfg, o)
            assert (r, a, b) == (rew[i], te[i], trunc[i])
            np.testing.assert_array_equal(o, obs[i])
        np.testing.assert_array_equal(batch.state, ref_state)
