"""Robustness of the env and the harness: determinism, bad input, atomic files, pickling and
worker processes, and the physics at the edges of the envelope. See docs/robustness.md.

The same for the application (the CLI, the leaderboard) is in tests/app/test_app_robustness.py;
the interrupted training run in tests/agents/test_agents_resume.py; the property tests over
arbitrary actions and scenarios in tests/softland_env/test_properties.py; the single-vs-vector
equivalence in tests/softland_env/test_vector.py.
"""

from __future__ import annotations

import copy
import itertools
import json
import pickle

import gymnasium as gym
import numpy as np
import pytest

import softland_env  # noqa: F401 - registers SoftLanding-v0
from baselines.guidance import GuidancePolicy
from reference import reference_episode
from softland_env import transition as tr
from softland_env.config import SCENARIO_KEYS, STUDY_DISPERSION, TRUNCATION_SIGMAS
from softland_env.harness import EvaluationResult, evaluate, make_scenarios
from softland_env.io import atomic_write
from softland_env.vertical import SoftLandingEnv

ENV_ID = "SoftLanding-v0"
#: Every combination of +-4 sigma on the five variables (32 scenarios).
CORNERS = np.array(
    [
        [
            sign * TRUNCATION_SIGMAS * STUDY_DISPERSION[k]
            for sign, k in zip(signs, SCENARIO_KEYS, strict=False)
        ]
        for signs in itertools.product((-1.0, 1.0), repeat=5)
    ]
)


def _continue(env, actions):
    """Step on without a reset, then one more (unseeded) reset: the generator state counts too."""
    out = []
    for a in actions:
        obs, r, te, tr_, info = env.step(np.array([a], dtype=np.float32))
        out += [obs.tobytes(), repr((r, te, tr_, info))]
        if te or tr_:
            break
    out.append(repr(env.reset()[1]))
    return out


def _fly_constant(env, action, scenario, max_steps=5000):
    env.reset(options={"scenario": scenario})
    for _ in range(max_steps):
        obs, _r, te, tr_, info = env.step(np.array([action]))
        if te or tr_:
            return obs, te, info
    raise AssertionError("episode did not end")


# -- determinism -----------------------------------------------------------------------------------


def test_harness_summaries_identical_across_runs_and_batches():
    sc = make_scenarios(150, dispersion_scale=2.0)
    a = evaluate(GuidancePolicy(), sc)
    b = evaluate(GuidancePolicy(), sc)
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    assert a.summary == b.summary
    for key in a.records:
        assert a.records[key].tobytes() == b.records[key].tobytes(), key
    # An episode's numbers do not depend on the other scenarios of the batch.
    part = evaluate(GuidancePolicy(), sc[40:77])
    for key in part.records:
        assert part.records[key].tobytes() == a.records[key][40:77].tobytes(), key


def test_harness_records_equal_the_gymnasium_env():
    """What the harness reports is exactly what a user gets stepping gym.make's env."""
    sc = make_scenarios(4, split="validation", dispersion_scale=3.0)
    records = evaluate(GuidancePolicy(), sc).records
    for i, row in enumerate(sc):
        env = gym.make(ENV_ID)
        policy = GuidancePolicy()
        obs, _ = env.reset(options={"scenario": dict(zip(SCENARIO_KEYS, row, strict=True))})
        memory = None
        while True:
            action, memory = policy.predict(obs, state=memory)
            obs, _r, te, tr_, info = env.step(action)
            if te or tr_:
                break
        for key in ("landing_speed", "fuel_used", "touchdown_time", "burn_time"):
            assert info[key] == records[key][i], (i, key)


# -- bad input: a clear error naming what is wrong, and no partial output --------------------------


@pytest.mark.parametrize(
    "action",
    [
        np.array([np.nan], np.float32),
        np.array([-np.inf]),
        np.zeros(0),
        np.zeros((1, 1)),
        np.zeros((2, 1)),
        "full",
        None,
        [0.1, 0.2],
        {"throttle": 1.0},
    ],
    ids=["nan", "-inf", "empty", "(1,1)", "(2,1)", "str", "None", "list2", "dict"],
)
def test_bad_actions_through_gym_make(action):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    env.step(np.array([-1.0], np.float32))
    before = env.unwrapped.state_vector
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state_vector, before)
    env.step(np.array([-1.0], np.float32))  # still usable


@pytest.mark.parametrize(
    "options,match",
    [
        ({"scenario": {"mass": float("nan")}}, r"scenario\['mass'\]"),
        ({"scenario": {"beta": -1.0}}, r"scenario\['beta'\]"),
        ({"scenario": {"cx": "big"}}, r"scenario\['cx'\].*number"),
        ({"scenario": ["mass", 0.01]}, "mapping"),
        ({"scenario": {"Mass": 0.01}}, "unknown key.*Mass"),
        ({"scenarios": [{}]}, "unknown key.*scenarios"),
    ],
)
def test_bad_reset_options_name_the_problem(options, match):
    env = SoftLandingEnv()
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)


def test_harness_rejects_misshapen_scenarios_and_actions():
    guidance = GuidancePolicy()
    for bad in (np.zeros((10, 4)), np.zeros(5), np.zeros((0, 5)), []):
        with pytest.raises(ValueError, match="scenarios must be"):
            evaluate(guidance, bad)

    def two_per_row(obs):  # e.g. a policy built for another action space
        return np.zeros((obs.shape[0], 2))

    def one_short(obs):
        return np.zeros(obs.shape[0] - 1)

    for policy in (two_per_row, one_short):
        policy.batched = True
        with pytest.raises(ValueError, match=r"policy returned actions of shape"):
            evaluate(policy, np.zeros((3, 5)))

    with pytest.raises(ValueError, match="NaN or infinite"):
        evaluate(lambda o: np.array([np.inf]), np.zeros((2, 5)))
    with pytest.raises(ValueError, match=r"scenario\['speed'\]"):
        evaluate(guidance, np.array([[0.0, np.nan, 0.0, 0.0, 0.0]]))


# -- atomic files ----------------------------------------------------------------------------------


def test_crash_mid_csv_keeps_the_previous_evaluation(tmp_path, monkeypatch):
    import csv

    result = evaluate(GuidancePolicy(), make_scenarios(5))
    paths = result.save(tmp_path, "guidance")
    before = {k: p.read_bytes() for k, p in paths.items()}

    def rows_then_crash(self, rows):
        self.writerow(next(iter(rows)))
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv.DictWriter, "writerows", rows_then_crash)
    worse = EvaluationResult(result.records, result.scenarios, {"episodes": -1}, {})
    with pytest.raises(OSError, match="No space"):
        worse.save(tmp_path, "guidance")
    assert {k: p.read_bytes() for k, p in paths.items()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["guidance.csv", "guidance.json"]

    def boom(f):
        f.write("partial")
        raise ValueError("stop")

    target = tmp_path / "new.txt"
    with pytest.raises(ValueError):
        atomic_write(target, boom)
    assert not target.exists() and len(list(tmp_path.iterdir())) == 2


# -- pickling, copies, worker processes ------------------------------------------------------------


def _actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, n)


@pytest.mark.parametrize(
    "make",
    [
        lambda: gym.make(ENV_ID, max_ignitions=2),
        lambda: SoftLandingEnv(max_ignitions=2, render_mode="rgb_array"),
    ],
    ids=["gym.make", "raw+render"],
)
def test_pickle_and_deepcopy_mid_episode_continue_identically(make):
    env = make()
    env.reset(seed=5)
    for a in _actions(120, seed=1):
        env.step(np.array([a], dtype=np.float32))
    if env.render_mode == "rgb_array":
        env.render()
    pickled = pickle.loads(pickle.dumps(env))
    copied = copy.deepcopy(env)
    rest = _actions(600, seed=2)
    reference = _continue(env, rest)
    assert len(reference) > 3
    assert _continue(pickled, rest) == reference
    assert _continue(copied, rest) == reference


def test_vector_envs_pickle_and_copy():
    pytest.importorskip("softland_env.vector")
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=9)
    acts = _actions(3 * 400, seed=3).reshape(400, 3, 1).astype(np.float32)
    for a in acts[:50]:
        envs.step(a)
    twins = [pickle.loads(pickle.dumps(envs)), copy.deepcopy(envs)]

    def run(e):
        return [np.concatenate([np.ravel(x) for x in e.step(a)[:4]]).tobytes() for a in acts[50:]]

    ref = run(envs)
    for twin in twins:
        assert run(twin) == ref


def test_sb3_subproc_vec_env_matches_dummy():
    import multiprocessing as mp

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    kwargs = {"max_time": 3.0, "max_ignitions": 2}
    sub = make_vec_env(
        ENV_ID,
        n_envs=2,
        seed=4,
        env_kwargs=kwargs,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": method},
    )
    dummy = make_vec_env(ENV_ID, n_envs=2, seed=4, env_kwargs=kwargs, vec_env_cls=DummyVecEnv)
    try:
        np.testing.assert_array_equal(sub.reset(), dummy.reset())
        ends = 0
        for a in _actions(2 * 300, seed=6).reshape(300, 2, 1).astype(np.float32):
            o1, r1, d1, i1 = sub.step(a)
            o2, r2, d2, i2 = dummy.step(a)
            np.testing.assert_array_equal(o1, o2)
            # DummyVecEnv keeps rewards in a float32 buffer, SubprocVecEnv stacks the floats
            np.testing.assert_array_equal(r1.astype(np.float32), r2)
            np.testing.assert_array_equal(d1, d2)
            for x, y in zip(i1, i2, strict=True):
                if "terminal_observation" in y:
                    ends += 1
                    np.testing.assert_array_equal(
                        x["terminal_observation"], y["terminal_observation"]
                    )
                    np.testing.assert_equal(x["landing_speed"], y["landing_speed"])
                    assert x["episode"]["r"] == y["episode"]["r"]
        assert ends >= 4
        assert sub.get_attr("max_ignitions") == [2, 2]
    finally:
        sub.close()
        dummy.close()


# -- physics at the edges --------------------------------------------------------------------------


def _reference(env, flows):
    p = env._physical
    return reference_episode(
        flows,
        env.params.initial_altitude,
        p[tr.P_INITIAL_SPEED],
        p[tr.P_INITIAL_MASS],
        p[tr.P_EXHAUST_VELOCITY],
        p[tr.P_DRAG_AREA],
    )


@pytest.mark.parametrize(
    "scenario",
    [
        {},
        dict(zip(SCENARIO_KEYS, CORNERS[0], strict=False)),
        dict(zip(SCENARIO_KEYS, CORNERS[-1], strict=False)),
    ],
    ids=["nominal", "all-4sigma", "all+4sigma"],
)
def test_engine_never_lit_lands_at_the_free_fall_speed(scenario):
    env = SoftLandingEnv()
    obs, terminated, info = _fly_constant(env, -1.0, scenario)
    vk, fuel, t, stopped = _reference(env, [])
    assert terminated and np.isfinite(info["landing_speed"])
    assert abs(info["landing_speed"] - vk) < 1e-3 and abs(info["touchdown_time"] - t) < 1e-4
    assert 170 < vk < 210  # the study's free fall reaches ~184 m/s
    assert info["fuel_used"] == 0.0 and info["burn_time"] == 0.0 and fuel == 0.0
    assert np.isnan(info["ignition_altitude"]) and np.isnan(info["stop_altitude"])
    assert not info["engine_stopped_above_ground"] and not stopped
    assert obs[5] == 1.0  # the ignition was never used


@pytest.mark.parametrize(
    "scenario", [{}, dict(zip(SCENARIO_KEYS, CORNERS[5], strict=False))], ids=["nominal", "corner"]
)
def test_engine_lit_at_2000_m_stops_high_then_falls_hard(scenario):
    env = SoftLandingEnv()
    obs, terminated, info = _fly_constant(env, 1.0, scenario)  # full throttle from the first cycle
    vk, fuel, t, stopped = _reference(env, [325.0] * 5000)
    assert terminated and np.isfinite(info["landing_speed"])
    assert info["ignition_altitude"] == 2000.0
    assert info["engine_stopped_above_ground"] and stopped and info["stop_altitude"] > 1500.0
    assert info["landing_speed"] > 100.0  # a free fall of some 1.6 km
    assert abs(info["landing_speed"] - vk) < 0.05 and abs(info["touchdown_time"] - t) < 1e-3
    assert abs(info["fuel_used"] - fuel) < 0.5
    assert info["fuel_used"] == pytest.approx(325.0 * info["burn_time"], rel=1e-12)
    assert obs[3] == 0.0 and obs[5] == 0.0


def _fly_constant_from_here(env, action=1.0):
    for _ in range(5000):
        obs, _r, te, tr_, info = env.step(np.array([action]))
        if te or tr_:
            return obs, te, info
    raise AssertionError("episode did not end")


def test_relight_after_the_stop_burns_while_falling():
    """max_ignitions=2: the engine stops itself at V = 0, the stage falls, a relight burns (V > 0)
    until V = 0 again, and then no ignition is left."""
    env = SoftLandingEnv(max_ignitions=2)
    env.reset(options={"scenario": {}})
    k = 0
    while True:
        obs, _r, te, _tr, _i = env.step(np.array([1.0]))
        k += 1
        if obs[3] == 0.0:  # stopped by V = 0
            break
    s = env.state_vector
    assert not te and s[tr.S_STOP_ALTITUDE] > 1500 and s[tr.S_IGNITIONS_LEFT] == 1
    assert 0.0 < s[tr.S_SPEED] < 9.81 * 0.04 + 1e-9  # what is left of the cycle was free fall
    # keep the engine off until the stage falls fast again, then relight
    while env.state_vector[tr.S_SPEED] < 100.0:
        env.step(np.array([-1.0]))
    before = env.state_vector
    obs, _r, te, _tr, _i = env.step(np.array([1.0]))
    after = env.state_vector
    assert obs[3] == 1.0 and after[tr.S_IGNITIONS_LEFT] == 0
    assert after[tr.S_FUEL_USED] - before[tr.S_FUEL_USED] == pytest.approx(325.0 * 0.04, rel=1e-9)
    assert after[tr.S_SPEED] < before[tr.S_SPEED]
    while obs[3] > 0:
        obs, _r, te, _tr, info = env.step(np.array([1.0]))
    assert not te and 0.0 < env.state_vector[tr.S_SPEED] < 0.4  # second stop at V = 0
    assert env.state_vector[tr.S_STOP_ALTITUDE] == s[tr.S_STOP_ALTITUDE]  # the first stop is kept
    obs, *_ = env.step(np.array([1.0]))
    assert obs[3] == 0.0  # no ignition left
    _o, te, info = _fly_constant_from_here(env)
    assert te and info["landing_speed"] > 50
    assert info["fuel_used"] == pytest.approx(325.0 * info["burn_time"], rel=1e-12)


def test_engine_lit_at_zero_speed_shuts_down_at_once():
    """Documented: an engine lit while V <= 0 shuts down at once (no fuel, the stage falls).
    V = 0 at the start of a cycle is set directly: in flight the stop lies inside a cycle."""
    env = SoftLandingEnv(max_ignitions=2)
    env.reset(options={"scenario": {}})
    env._state[tr.S_ALTITUDE] = 900.0
    env._state[tr.S_SPEED] = 0.0
    obs, _r, te, _tr, _i = env.step(np.array([1.0]))
    s = env.state_vector
    assert not te and obs[3] == 0.0 and s[tr.S_FLOW] == 0.0
    assert s[tr.S_FUEL_USED] == 0.0 and s[tr.S_BURN_TIME] == 0.0
    assert s[tr.S_SPEED] == pytest.approx(9.81 * 0.04, rel=1e-3) and s[tr.S_ALTITUDE] < 900.0
    assert s[tr.S_STOP_ALTITUDE] == 900.0 and s[tr.S_IGNITIONS_LEFT] == 1  # the try used one
    env.step(np.array([1.0]))  # falling now (V > 0): the second ignition burns, until V = 0
    s = env.state_vector
    assert s[tr.S_IGNITIONS_LEFT] == 0 and 0.0 < s[tr.S_FUEL_USED] < 325.0 * 0.04
    assert s[tr.S_FUEL_USED] == pytest.approx(325.0 * s[tr.S_BURN_TIME], rel=1e-12)


def test_touchdown_at_the_instant_of_the_stop_counts_as_a_landing():
    """A perfect hoverslam: the stage reaches the ground as its speed reaches 0 (the altitude was
    found by bisection; the state is set directly at the start of the cycle). Before the clamp in
    physics.advance (commit 355ca6a) the located touchdown came out at -1.5e-11 m/s and the record
    read "not landed" (landing_speed NaN, is_success False) although the episode terminated."""
    env = SoftLandingEnv()
    env.reset(options={"scenario": {}})
    env._state[tr.S_ALTITUDE] = 0.010374443572703205
    env._state[tr.S_SPEED] = 1.0
    env._state[tr.S_MASS] = 15500.0
    env._state[tr.S_FLOW] = 325.0
    _obs, _r, terminated, truncated, info = env.step(np.array([1.0]))
    assert terminated and not truncated
    assert info["landing_speed"] >= 0.0 and info["is_success"], info
    assert info["landing_speed"] < 1e-6 and np.isfinite(info["touchdown_time"])


def test_all_32_four_sigma_corners():
    corners = CORNERS
    assert corners.shape == (32, 5) and len({tuple(np.sign(r)) for r in corners}) == 32
    guided = evaluate(GuidancePolicy(), corners)
    r = guided.records
    assert guided.summary["landed"] == 32 and not r["truncated"].any()
    for key in ("landing_speed", "fuel_used", "touchdown_time", "burn_time"):
        assert np.all(np.isfinite(r[key])), key
    assert np.all(r["landing_speed"] < 2.0), r["landing_speed"]
    assert np.all(r["fuel_used"] <= 325.0 * r["burn_time"] * (1 + 1e-12))
    free = evaluate(lambda o: np.array([-1.0]), corners).records
    assert np.all(np.isfinite(free["landing_speed"])) and np.all(free["landing_speed"] > 150)
    full = evaluate(lambda o: np.array([1.0]), corners).records
    assert np.all(np.isfinite(full["landing_speed"]))
    assert np.all(full["engine_stopped_above_ground"])
