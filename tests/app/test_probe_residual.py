"""benchmarks/probe_residual.py: PPO's residual on cascade-guidance."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.cascade import CascadeGuidancePolicy
from benchmark_scripts import load
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID

probe = load("probe_residual")
KEYS = ("fuel_used", "landing_speed", "miss_distance", "lateral_speed", "tilt", "burn_time")


class ConstantResidual:
    """A stand-in for the SB3 model: the same residual on every row and cycle."""

    def __init__(self, residual) -> None:
        self.residual = np.asarray(residual, np.float32)

    def predict(self, obs, deterministic=True):
        return np.tile(self.residual, (len(obs), 1)), None


@pytest.fixture(scope="module")
def scenarios():
    return ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=3.0)


@pytest.fixture(scope="module")
def cascade(scenarios):
    return scenarios.evaluate(CascadeGuidancePolicy(scenarios.params), first=4).records


@pytest.mark.parametrize("channels", [c for c in probe.CHANNELS if c != "attitude"])
def test_a_zero_residual_flies_the_cascade_to_the_bit(scenarios, cascade, channels):
    base = probe.ResidualCascade(scenarios.params, channels)
    policy = probe.ResidualPolicy(ConstantResidual(np.zeros(base.width)), base)
    records = scenarios.evaluate(policy, first=4).records
    for key in KEYS:
        np.testing.assert_array_equal(records[key], cascade[key], err_msg=key)


def test_a_residual_tilt_moves_the_landing_and_the_throttle_the_fuel(scenarios, cascade):
    base = probe.ResidualCascade(scenarios.params, "commands")
    tilted = scenarios.evaluate(
        probe.ResidualPolicy(ConstantResidual([0.3, 0.0]), base), first=4
    ).records
    # 3 deg more tilt asked throughout: the lateral loop, a feedback, takes most of it back,
    # but every landing moves
    assert np.all(np.abs(tilted["miss_distance"] - cascade["miss_distance"]) > 0.1)
    harder = scenarios.evaluate(
        probe.ResidualPolicy(ConstantResidual([0.0, 1.0]), base), first=4
    ).records
    # more throttle than the cascade asks: the stage brakes early, then sinks slowly on the
    # engine to the ground, a longer burn on more fuel
    assert np.all(harder["burn_time"] > cascade["burn_time"] + 0.2)
    assert np.all(harder["fuel_used"] > cascade["fuel_used"])


def test_the_attitude_channels_are_the_agents_over_the_cascades_engine(scenarios, cascade):
    base = probe.ResidualCascade(scenarios.params, "attitude")
    obs = np.zeros((3, 13), np.float32)
    obs[:, 1], obs[:, 3] = 0.5, 1.6  # 500 m up at 160 m/s
    actions, _ = base.fly(obs, None, np.ones(3, bool), [[0.5, -0.25]] * 3)
    engine, _ = CascadeGuidancePolicy(scenarios.params).predict(obs, None, np.ones(3, bool))
    np.testing.assert_array_equal(actions[:, 0], engine[:, 0])
    np.testing.assert_array_equal(actions[:, 1:], np.tile([0.5, -0.25], (3, 1)))


def test_the_training_env_adds_the_bonus_at_each_success_and_checks_its_channels():
    from softland_env import env_params
    from softland_env.sb3_vec import SoftLandingVecEnv

    params = env_params(PLANAR_ENV_ID)
    base = probe.ResidualCascade(params, "schedule")
    venv = probe.ResidualVecEnv(SoftLandingVecEnv(4, seed=3, params=params), base, 10.0)
    plain = SoftLandingVecEnv(4, seed=3, params=params)
    assert venv.action_space.shape == (4,)
    obs, ref_obs = venv.reset(), plain.reset()
    memory, bonus = None, []
    for _ in range(2000):
        actions, memory = CascadeGuidancePolicy(params).predict(
            ref_obs, memory, episode_start=np.zeros(4, bool)
        )
        obs, reward, done, infos = venv.step(np.zeros((4, 4), np.float32))
        ref_obs, ref_reward, ref_done, ref_infos = plain.step(actions)
        np.testing.assert_array_equal(obs, ref_obs)
        if done.any():
            assert np.array_equal(done, ref_done)
            i = int(np.flatnonzero(done)[0])
            bonus.append(reward[i] - ref_reward[i])
            assert bonus[-1] == pytest.approx(10.0 * bool(ref_infos[i]["is_success"]))
            break
    assert bonus, "no episode ended"
    with pytest.raises(ValueError, match="channels"):
        probe.ResidualCascade(params, "gimbal")


def test_a_saved_model_is_a_policy_for_softland_frontier(tmp_path, monkeypatch, scenarios):
    import argparse

    args = argparse.Namespace(channels="attitude", seed=0, learning_rate=3e-4, log_std=-1.0)
    model = probe.make_model(args)
    model.save(tmp_path / "untrained")
    monkeypatch.setenv("RESIDUAL_MODEL", str(tmp_path / "untrained.zip"))
    monkeypatch.setenv("RESIDUAL_CHANNELS", "attitude")
    flown = scenarios.evaluate(probe.policy(scenarios.params), first=2).records
    # an untrained actor's mean is 0: no gimbal, no thrusters, over the cascade's engine
    base = probe.ResidualCascade(scenarios.params, "attitude")
    zero = probe.ResidualPolicy(ConstantResidual(np.zeros(2)), base)
    np.testing.assert_array_equal(
        flown["fuel_used"], scenarios.evaluate(zero, first=2).records["fuel_used"]
    )
    monkeypatch.setenv("RESIDUAL_MODEL", str(tmp_path / "missing.zip"))
    with pytest.raises(ValueError, match="RESIDUAL_MODEL"):
        probe.policy(scenarios.params)
