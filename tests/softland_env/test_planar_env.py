"""SoftLandingPlanar-v0 through every front end: the Gymnasium and SB3 checkers, the single env,
the native vector env, the SB3 VecEnv and the harness flying the same episodes bit for bit
(gusts and their per-episode keys included), scenario replay, and the records' criteria."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softland_env  # noqa: F401
from softland_env.harness import ScenarioSet, evaluate
from softland_env.planar.family import PLANAR, PLANAR_ENV_ID, failures
from softland_env.sb3_vec import SoftLandingVecEnv

N_STEPS = 400


def programme(n: int, steps: int = N_STEPS) -> np.ndarray:
    """A fixed action programme per env: coast, light at 60 %, then throttle, gimbal and
    thrusters that differ between envs (so rows are told apart)."""
    t = np.arange(steps)[:, None]
    k = np.arange(n)[None, :]
    throttle = np.where(t < 230 + 3 * k, -1.0, 0.2 + 0.1 * np.sin(0.05 * t + k))
    gimbal = 0.5 * np.sin(0.03 * t + 0.7 * k)
    rcs = 0.3 * np.cos(0.02 * t + k)
    return np.stack([throttle, gimbal, rcs], axis=-1).astype(np.float32)  # (steps, n, 3)


def test_checkers_pass():
    env = gym.make(PLANAR_ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    from stable_baselines3.common.env_checker import check_env as sb3_check

    sb3_check(gym.make(PLANAR_ENV_ID), warn=True)


def single_episode(seed: int, actions: np.ndarray) -> tuple[np.ndarray, list[float], dict]:
    env = gym.make(PLANAR_ENV_ID)
    obs, _ = env.reset(seed=seed)
    seen, rewards = [obs], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        seen.append(obs)
        rewards.append(r)
        if term or trunc:
            return np.array(seen), rewards, info
    raise AssertionError("episode did not end within the programme")


def test_vector_env_and_sb3_vecenv_equal_single_envs():
    n = 4
    acts = programme(n)
    singles = [single_episode(s, acts[:, i]) for s in range(n) for i in [s]]
    vec = gym.make_vec(PLANAR_ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    venv = SoftLandingVecEnv(n, seed=0, params=PLANAR.ids[PLANAR_ENV_ID])
    obs, _ = vec.reset(seed=0)
    sb3_obs = venv.reset()
    done = np.zeros(n, dtype=bool)
    for t in range(N_STEPS):
        for i in np.flatnonzero(~done):
            np.testing.assert_array_equal(obs[i], singles[i][0][t])
            np.testing.assert_array_equal(sb3_obs[i], singles[i][0][t])
        obs, rew, term, trunc, info = vec.step(acts[t])
        sb3_obs, sb3_rew, sb3_done, sb3_info = venv.step(acts[t])
        for i in np.flatnonzero(~done):
            assert rew[i] == singles[i][1][t] == sb3_rew[i]
        for i in np.flatnonzero((term | trunc) & ~done):
            record = singles[i][2]
            for key in ("landing_speed", "miss_distance", "tilt", "fuel_used", "rcs_impulse"):
                assert info[key][i] == record[key] == sb3_info[i][key], key
            assert bool(info["is_success"][i]) == record["is_success"]
        done |= term | trunc
        if done.all():
            break
    assert done.all()


def test_harness_flies_the_single_envs_episodes():
    """The harness's episode i is a single env reset with seed noise_seed + i and scenario i."""
    scenario_set = ScenarioSet(PLANAR_ENV_ID, episodes=3, split="validation", noise_seed=7)
    acts = programme(3)

    class Programme:
        def __init__(self) -> None:
            self.t = 0

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            a = acts[min(self.t, N_STEPS - 1)]
            self.t += 1
            return a, state

    result = scenario_set.evaluate(Programme())
    for i in range(3):
        env = gym.make(PLANAR_ENV_ID)
        scenario = PLANAR.scenario_dict(scenario_set.scenarios[i])
        env.reset(seed=7 + i, options={"scenario": scenario})
        for a in acts[:, i]:
            *_, term, trunc, info = env.step(a)
            if term or trunc:
                break
        for key in ("landing_speed", "miss_distance", "lateral_speed", "tilt", "fuel_used"):
            assert result.records[key][i] == info[key], key


def test_gusts_are_reproducible_and_keyed_per_episode():
    env = gym.make(PLANAR_ENV_ID)
    a = np.zeros(3, dtype=np.float32)
    runs = []
    for seed in (3, 3, 4):
        env.reset(seed=seed, options={"scenario": {}})
        for _ in range(50):
            env.step(a)
        runs.append(env.unwrapped.state_vector[PLANAR.slot("gust_x")])
    assert runs[0] == runs[1] != runs[2]
    calm = gym.make(PLANAR_ENV_ID, gust_intensity=0.0)
    calm.reset(seed=3, options={"scenario": {}})
    for _ in range(50):
        calm.step(a)
    assert calm.unwrapped.state_vector[PLANAR.slot("gust_x")] == 0.0


def test_scenario_replay_and_bad_input():
    env = gym.make(PLANAR_ENV_ID, gust_intensity=0.0)
    _, info = env.reset(options={"scenario": {"x0": 12.0, "tilt0": 2.0}})
    assert info["scenario"]["x0"] == 12.0 and info["scenario"]["wind"] == 0.0
    state = env.unwrapped.state_vector
    assert state[PLANAR.slot("x")] == 12.0
    assert state[PLANAR.slot("pitch")] == pytest.approx(np.radians(2.0))
    with pytest.raises(ValueError, match="wingspan"):
        env.reset(options={"scenario": {"wingspan": 1.0}})
    with pytest.raises(ValueError, match="pad_radius"):
        gym.make(PLANAR_ENV_ID, pad_radius=-1.0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(1, dtype=np.float32))


def test_records_name_the_criteria_missed():
    # engine never lit: a hard vertical touchdown, every other criterion met on a calm start
    env = gym.make(PLANAR_ENV_ID, gust_intensity=0.0)
    env.reset(options={"scenario": {}})
    while True:
        *_, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
        if term or trunc:
            break
    assert not info["is_success"] and "soft_vertical" in info["failure"]
    assert failures(info) == info["failure"]
    assert info["on_pad"] and info["miss_distance"] < 1e-9
    result = evaluate(lambda o: np.zeros(3), np.zeros((5, 12)), env_id=PLANAR_ENV_ID)
    s = result.summary
    assert s["p_success"] == 0.0 and s["p_soft_vertical"] == 0.0 and s["p_on_pad"] == 1.0
