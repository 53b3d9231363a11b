"""SoftLanding-v0 through Gymnasium's and SB3's own checkers, and its contract."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import softland_env
from softland_env.vertical import SoftLandingEnv


def test_gymnasium_check_env():
    gym_check_env(gym.make("SoftLanding-v0").unwrapped, skip_render_check=False)


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    check_env(SoftLandingEnv(), warn=True)


def test_registration_by_module_prefix():
    env = gym.make("softland_env:SoftLanding-v0", dispersion_scale=2.0)
    assert env.unwrapped.sigma["mass"] == pytest.approx(0.025)


def _episode(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, te, tr, info = env.step(np.array([a], dtype=np.float32))
        out.append(obs)
        out.append(np.array([r]))
        if te or tr:
            break
    return np.concatenate(out), info


def test_same_seed_same_episode_bit_for_bit():
    rng = np.random.default_rng(0)
    actions = np.where(np.arange(400) < 215, -1.0, rng.uniform(0.2, 1.0, 400))
    a, ia = _episode(gym.make("SoftLanding-v0"), 7, actions)
    b, ib = _episode(gym.make("SoftLanding-v0"), 7, actions)
    c, _ = _episode(gym.make("SoftLanding-v0"), 8, actions)
    assert a.tobytes() == b.tobytes()
    assert ia["landing_speed"] == ib["landing_speed"]
    assert a.tobytes() != c.tobytes()


def test_dispersion_draws_match_the_study():
    env = SoftLandingEnv()
    env.reset(seed=0)
    scenarios = [env.reset()[1]["scenario"] for _ in range(4000)]
    # the engine's variables are not dispersed in the study
    assert all(s["ignition_delay"] == 0.0 == s["engine_time_constant"] for s in scenarios)
    draws = np.array([[s[k] for k in softland_env.config.STUDY_KEYS] for s in scenarios])
    sigma = np.array([0.0125, 0.0125, 0.0125, 0.0125, 0.0025])
    assert np.all(np.abs(draws) <= 4 * sigma + 1e-12)
    np.testing.assert_allclose(draws.std(axis=0), sigma, rtol=0.06)
    assert np.all(np.abs(np.corrcoef(draws.T) - np.eye(5)) < 0.06)
    env0 = SoftLandingEnv(dispersion_scale=0.0)
    assert all(v == 0.0 for v in env0.reset(seed=1)[1]["scenario"].values())
    env2 = SoftLandingEnv(dispersion={"beta": 0.0}, dispersion_scale=2.0)
    assert env2.sigma == {
        "mass": 0.025,
        "speed": 0.025,
        "cx": 0.025,
        "density": 0.025,
        "beta": 0.0,
        "ignition_delay": 0.0,
        "engine_time_constant": 0.0,
    }


def test_explicit_scenario():
    env = SoftLandingEnv()
    obs, info = env.reset(options={"scenario": {"mass": -0.05, "speed": 0.05}})
    assert info["scenario"] == {
        "mass": -0.05,
        "speed": 0.05,
        "cx": 0.0,
        "density": 0.0,
        "beta": 0.0,
        "ignition_delay": 0.0,
        "engine_time_constant": 0.0,
    }
    assert env.state_vector[2] == pytest.approx(19000.0)
    assert obs[1] * 200 == pytest.approx(168.0, rel=1e-6)
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"scenario": {"masss": 0.01}})


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"params": {"initial_mass": -1.0}}, "initial_mass"),
        ({"params": {"dt": 0.0}}, "dt"),
        ({"params": {"dt": -0.04}}, "dt"),
        ({"params": {"wingspan": 3.0}}, "wingspan"),
        ({"dispersion": {"mass": -0.01}}, "mass"),
        ({"dispersion": {"colour": 0.01}}, "colour"),
        ({"dispersion_scale": -1.0}, "dispersion_scale"),
        ({"max_ignitions": 0}, "max_ignitions"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_invalid_configuration_names_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        SoftLandingEnv(**kwargs)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_and_keeps_state(bad):
    env = SoftLandingEnv()
    env.reset(seed=0)
    env.step(np.array([-1.0]))
    before = env.state_vector
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad], dtype=np.float32))
    np.testing.assert_array_equal(env.state_vector, before)
    env.step(np.array([-1.0]))  # still usable


def test_wrong_action_shape_raises():
    env = SoftLandingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([0.5, 0.5]))


def test_out_of_range_actions_are_clipped():
    env_a, env_b = SoftLandingEnv(), SoftLandingEnv()
    env_a.reset(seed=3)
    env_b.reset(seed=3)
    for _ in range(210):
        env_a.step(np.array([-5.0]))
        env_b.step(np.array([-1.0]))
    oa = env_a.step(np.array([7.0]))[0]
    ob = env_b.step(np.array([1.0]))[0]
    np.testing.assert_array_equal(oa, ob)
    assert oa[3] == pytest.approx(1.0)


def test_single_ignition_then_off_for_good():
    env = SoftLandingEnv()
    env.reset(seed=0)
    for _ in range(150):
        env.step(np.array([-1.0]))
    obs = env.step(np.array([0.5]))[0]
    assert obs[3] > 0.6 and obs[5] == 0.0
    obs = env.step(np.array([-1.0]))[0]
    assert obs[3] == 0.0
    obs = env.step(np.array([1.0]))[0]
    assert obs[3] == 0.0  # no ignition left


def test_two_ignitions_when_allowed():
    env = SoftLandingEnv(max_ignitions=2)
    env.reset(seed=0)
    env.step(np.array([0.5]))
    env.step(np.array([-1.0]))
    obs = env.step(np.array([0.5]))[0]
    assert obs[3] > 0 and obs[5] == 0.0


def test_last_info_and_observation_space():
    env = SoftLandingEnv()
    obs, _ = env.reset(seed=0)
    while True:
        assert env.observation_space.contains(obs)
        obs, r, te, tr, info = env.step(np.array([-1.0 if obs[0] > 0.23 else 0.9]))
        if te or tr:
            break
    assert te and not tr
    for key in (
        "landing_speed",
        "fuel_used",
        "touchdown_time",
        "is_success",
        "scenario",
        "engine_stopped_above_ground",
        "ignition_altitude",
        "burn_time",
    ):
        assert key in info
    assert info["landing_speed"] >= 0 and info["fuel_used"] > 0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0]))


def test_truncation_at_time_limit():
    env = SoftLandingEnv(max_time=2.0)
    env.reset(seed=0)
    for k in range(100):  # noqa: B007 - the count is read after the loop
        _o, _r, te, tr, info = env.step(np.array([-1.0]))
        if te or tr:
            break
    assert tr and not te and k == 49
    assert np.isnan(info["landing_speed"]) and not info["is_success"]


def test_reward_prefers_soft_landing():
    env = SoftLandingEnv()
    cfg = env._cfg
    from softland_env import transition as tr

    def terminal(v):
        return (
            cfg[tr.C_SOFT_BONUS] * np.exp(-v / cfg[tr.C_BONUS_SPEED_SCALE])
            - cfg[tr.C_IMPACT_PENALTY] * v
        )

    assert terminal(0.0) > terminal(2.0) > terminal(6.0) > terminal(50.0)


def test_render_rgb_array_headless():
    env = SoftLandingEnv(render_mode="rgb_array")
    env.reset(seed=0)
    img0 = env.render()
    for _ in range(220):
        env.step(np.array([-1.0]))
    env.step(np.array([1.0]))
    img1 = env.render()
    assert img0.shape == (480, 360, 3) and img0.dtype == np.uint8
    assert not np.array_equal(img0, img1)
    flame = (img1[..., 0] > 250) & (img1[..., 1] > 150) & (img1[..., 2] < 60)
    assert flame.any() and not ((img0[..., 0] > 250) & (img0[..., 2] < 60)).any()
