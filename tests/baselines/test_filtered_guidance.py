"""The filtered guidance: its Kalman filter against filterpy's, soft landings on Hard and on v0,
its memory across episodes, its checks."""

import math

import gymnasium as gym
import numpy as np
import pytest

import softland_env  # noqa: F401  (registers the envs)
from baselines.common import decode
from baselines.filtered_guidance import DEFAULT_TUNING, FilteredGuidancePolicy
from baselines.guidance import GuidancePolicy
from softland_env.bound import fuel_bound
from softland_env.harness import evaluate, make_scenarios, scenarios_to_dicts
from softland_env.params import HARD_PARAMS, EnvParams


def hard_validation(n, scale=1.0):
    return make_scenarios(
        n, split="validation", dispersion=dict(HARD_PARAMS.dispersion), dispersion_scale=scale
    )


def fly_single(policy, params, scenario, seed=0):
    """One episode of the single env with the policy; the observations, actions and memories."""
    env = gym.make("SoftLandingHard-v0" if params.measured else "SoftLanding-v0")
    obs, _ = env.reset(seed=seed, options={"scenario": scenario})
    state, start = None, np.ones(1, dtype=bool)
    observations, actions, memories = [], [], []
    for _ in range(2000):
        action, state = policy.predict(obs[None, :], state=state, episode_start=start)
        start = np.zeros(1, dtype=bool)
        observations.append(obs.copy())
        actions.append(action[0].copy())
        memories.append(np.array(state[0], copy=True))
        obs, _r, terminated, truncated, info = env.step(action[0])
        if terminated or truncated:
            break
    env.close()
    return np.array(observations), np.array(actions), np.array(memories), info


def test_the_filter_gives_filterpys_estimates_on_one_row():
    filterpy = pytest.importorskip("filterpy.kalman")
    params = HARD_PARAMS
    policy = FilteredGuidancePolicy(params)
    scenario = scenarios_to_dicts(hard_validation(3))[2]
    observations, _actions, memories, info = fly_single(policy, params, scenario, seed=7)
    assert info["landing_speed"] <= 2.0 and len(observations) > 300

    d = params.sensor_delay_cycles
    assert d == 1
    kf = filterpy.KalmanFilter(dim_x=2, dim_z=2, dim_u=1)
    kf.F, kf.B, kf.H = policy.F, policy.B, np.eye(2)
    kf.Q, kf.R = policy.Q, policy.R
    m = decode(observations, params)
    compared = 0
    for k in range(len(observations)):
        z = np.array([m.altitude[k], m.speed[k]])
        if k < d:
            continue  # these show the initial state before the sensors' time frame starts
        if k == d:
            kf.x, kf.P = z.reshape(2, 1), policy.R.copy()
        else:
            u = params.gravity - 0.5 * (m.specific_force[k - 1] + m.specific_force[k])
            kf.predict(u=np.array([[u]]))
            kf.update(z)
        x, cov = policy.filter_estimate(memories[k])
        np.testing.assert_allclose(x[0], kf.x[:, 0], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(cov[0], kf.P, rtol=1e-9, atol=1e-15)
        compared += 1
    assert compared == len(observations) - d
    # and the filter is worth having: its altitude sigma is a fifth of the altimeter's
    assert math.sqrt(kf.P[0, 0]) < 0.25 * params.altimeter_noise


def test_it_lands_hard_validation_scenarios_softly_where_guidance_does_not():
    sc = hard_validation(40)
    bound, _ = fuel_bound(HARD_PARAMS, sc)
    filtered = evaluate(
        FilteredGuidancePolicy(HARD_PARAMS), sc, params=HARD_PARAMS, fuel_bound=bound
    ).summary
    plain = evaluate(GuidancePolicy(HARD_PARAMS), sc, params=HARD_PARAMS).summary
    assert filtered["p_soft_2"] == 1.0 and filtered["max"] < 2.0
    assert plain["p_soft_2"] < 0.5
    assert 1.0 < filtered["fuel_bound_ratio"] < 1.05


def test_it_runs_unchanged_on_v0_as_well_as_the_guidance():
    params = EnvParams()
    sc = make_scenarios(60, split="validation", dispersion_scale=2.0)
    bound, _ = fuel_bound(params, sc)
    filtered = evaluate(FilteredGuidancePolicy(params), sc, params=params, fuel_bound=bound)
    plain = evaluate(GuidancePolicy(params), sc, params=params, fuel_bound=bound).summary
    assert filtered.summary["p_soft_2"] == plain["p_soft_2"] == 1.0
    assert filtered.summary["fuel_bound_ratio"] <= plain["fuel_bound_ratio"]
    # perfect sensors and engine: the filter returns the measurements; it lands at the aim speed
    np.testing.assert_allclose(
        filtered.records["landing_speed"], DEFAULT_TUNING["touchdown_speed"], atol=0.05
    )
    assert not filtered.records["engine_stopped_above_ground"].any()


def test_episode_start_resets_the_memory():
    params = HARD_PARAMS
    policy = FilteredGuidancePolicy(params)
    scenario = scenarios_to_dicts(hard_validation(1))[0]
    observations, actions, memories, _ = fly_single(policy, params, scenario, seed=3)
    # two rows: row 0 is 50 cycles into another episode when row 1 starts this one
    state = None
    for k in range(50):
        _a, state = policy.predict(
            np.stack([observations[k], observations[k]]),
            state=state,
            episode_start=np.array([k == 0, k == 0]),
        )
    replay = []
    for k in range(len(observations)):
        a, state = policy.predict(
            np.stack([observations[(k + 50) % len(observations)], observations[k]]),
            state=state,
            episode_start=np.array([False, k == 0]),
        )
        replay.append(a[1].copy())
        np.testing.assert_array_equal(state[1], memories[k])
    np.testing.assert_array_equal(np.array(replay), actions)
    # a fresh state (None) is the initial memory
    _a, fresh = policy.predict(observations[:1])
    assert fresh.shape == (1, policy.memory_size)


def test_it_reads_only_nominal_settings_not_the_dispersion():
    sc = hard_validation(8)
    a = evaluate(FilteredGuidancePolicy(HARD_PARAMS), sc, params=HARD_PARAMS).records
    other = HARD_PARAMS.replace(dispersion={"ignition_delay": 0.3, "engine_time_constant": 0.0})
    b = evaluate(FilteredGuidancePolicy(other), sc, params=HARD_PARAMS).records
    np.testing.assert_array_equal(a["landing_speed"], b["landing_speed"])


def test_it_works_with_sb3_evaluate_policy_on_hard():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = make_vec_env("SoftLandingHard-v0", n_envs=2, seed=0)
    speeds = []

    def record(local_vars, _globals):
        if local_vars["done"]:
            speeds.append(local_vars["info"]["landing_speed"])

    rewards, _lengths = evaluate_policy(
        FilteredGuidancePolicy(HARD_PARAMS),
        venv,
        n_eval_episodes=4,
        return_episode_rewards=True,
        callback=record,
    )
    assert len(rewards) == 4 and len(speeds) >= 4 and max(speeds) <= 2.0
    assert min(rewards) > 0  # the touchdown bonus outweighs the fuel


@pytest.mark.parametrize(
    "name,value",
    [
        ("ignition_margin", 0.0),
        ("ignition_margin", 1.2),
        ("ignition_margin", float("nan")),
        ("onset_margin", -0.1),
        ("touchdown_speed", -1.0),
        ("touchdown_speed", float("inf")),
        ("aim_sigmas", -0.5),
        ("lag_lead", 2.5),
        ("process_noise", 0.0),
        ("lag_lead", True),
        ("onset_margin", "0.1"),
    ],
)
def test_bad_tuning_values_raise(name, value):
    with pytest.raises(ValueError, match=name):
        FilteredGuidancePolicy(HARD_PARAMS, **{name: value})


def test_unknown_tuning_names_raise():
    with pytest.raises(ValueError, match="margin_of_error"):
        FilteredGuidancePolicy(HARD_PARAMS, margin_of_error=0.1)


def test_registry_builds_it_with_the_envs_settings():
    from softland.registry import make_policy

    policy = make_policy("filtered-guidance", env_id="SoftLandingHard-v0")
    assert isinstance(policy, FilteredGuidancePolicy) and policy.stage == HARD_PARAMS
    assert make_policy("filtered-guidance").stage == EnvParams()
