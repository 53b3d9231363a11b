"""A second env family, declared in tests/toy_family.py and nowhere else, runs through every
generic front end: the single env, the Gymnasium vector env, the SB3 VecEnv, the harness and its
scenario sets, and ``softland evaluate --env``."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softland_env  # noqa: F401  # the project's families first
import toy_family
from softland_env.family import env_ids, family_of_id
from softland_env.harness import ScenarioSet, evaluate
from softland_env.summary import partial_fields

TOY = toy_family.TOY_ID


def test_registered_with_its_own_declaration():
    assert TOY in env_ids() and family_of_id(TOY) is toy_family.TOY
    env = gym.make(TOY)
    assert env.action_space.shape == (2,) and env.observation_space.shape == (3,)
    assert env.unwrapped.state_vector.shape == (7,)
    check_env(env.unwrapped, skip_render_check=True)


def fly_single(seed: int, actions: np.ndarray) -> tuple[list[np.ndarray], dict]:
    env = gym.make(TOY)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, _r, term, trunc, info = env.step(a.astype(np.float32))
        out.append(obs)
        if term or trunc:
            return out, info
    raise AssertionError("the episode did not end")


def test_every_front_end_flies_the_same_episodes():
    n = 3
    actions = np.tile(np.array([[0.0, 0.1]] * 20 + [[0.5, -0.2]] * 400), (1, 1))
    singles = [fly_single(s, actions) for s in range(n)]

    vec = gym.make_vec(TOY, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    done = np.zeros(n, dtype=bool)
    final: dict[int, float] = {}
    peak: dict[int, float] = {}
    for k, a in enumerate(actions):
        for i in range(n):
            if not done[i] and k < len(singles[i][0]):
                np.testing.assert_array_equal(obs[i], singles[i][0][k])
        obs, _r, term, trunc, info = vec.step(np.tile(a, (n, 1)).astype(np.float32))
        for i in np.flatnonzero((term | trunc) & ~done):
            final[i] = info["landing_speed"][i]
            peak[i] = info["peak_thrust"][i]
        done |= term | trunc
        if done.all():
            break
    for i in range(n):
        assert final[i] == singles[i][1]["landing_speed"]
        assert peak[i] == singles[i][1]["peak_thrust"] == 12.5
        assert np.isfinite(final[i])

    from softland_env.sb3_vec import SoftLandingVecEnv

    venv = SoftLandingVecEnv(n, seed=0, params=toy_family.ToyParams())
    first = venv.reset()
    np.testing.assert_array_equal(first, np.stack([s[0][0] for s in singles]))
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        venv.step(np.zeros((n, 1), dtype=np.float32))


def test_the_harness_scores_it_with_its_extra_record_and_statistic():
    scenario_set = ScenarioSet(TOY, episodes=64, split="validation")
    assert scenario_set.scenarios.shape == (64, 2)
    assert scenario_set.fuel_bound is None  # the toy declares no bound
    result = scenario_set.evaluate(toy_family.HoverslamPolicy())
    assert set(result.records) >= {"landing_speed", "peak_thrust", "is_success", "episode_return"}
    s = result.summary
    assert 0.0 < s["p_success"] <= 1.0 and s["peak_thrust_mean"] == 25.0
    assert "fuel_same_speed_ratio" not in s
    assert "peak_thrust_mean:sum" in partial_fields(toy_family.TOY)
    # the same scenarios through evaluate() directly, by env id
    again = evaluate(toy_family.HoverslamPolicy(), scenario_set.scenarios, env_id=TOY)
    np.testing.assert_array_equal(again.records["landing_speed"], result.records["landing_speed"])


def test_softland_evaluate_shows_it(capsys):
    from softland.cli import main

    code = main(
        [
            "evaluate",
            "--env",
            TOY,
            "--policy",
            "toy_family:make_policy",
            "--episodes",
            "32",
            "--json",
            "--no-progress",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 32 and "peak_thrust_mean" in summary
