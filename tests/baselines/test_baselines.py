"""The study's programme (case 1) and LQR law, our guidance, and the fuel bound they respect."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from baselines.guidance import GuidancePolicy
from baselines.lqr import LQRPolicy, riccati_closed_form
from baselines.open_loop import OpenLoopPolicy
from baselines.programme import design_programme, fly_programme_batch
from softland_env.bound import fuel_bound
from softland_env.harness import evaluate, make_scenarios, moments
from softland_env.params import EnvParams


@pytest.mark.parametrize("a,b", [(-0.093, -0.138), (-0.05, -0.15), (-0.001, -0.12), (-0.2, -0.14)])
def test_riccati_closed_form_matches_scipy(a, b):
    A = np.array([[0.0, -1.0], [0.0, a]])
    B = np.array([[0.0], [b]])
    P = solve_continuous_are(A, B, np.eye(2), np.eye(1))
    p11, p12, p22 = riccati_closed_form(a, b)
    np.testing.assert_allclose([[p11, p12], [p12, p22]], P, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_guidance_beats_lqr_and_open_loop():
    sc = make_scenarios(300)
    g = evaluate(GuidancePolicy(), sc).summary
    lqr = evaluate(LQRPolicy(), sc).summary
    ol = evaluate(OpenLoopPolicy(), sc).summary
    assert g["p_soft_6"] > lqr["p_soft_6"] > ol["p_soft_6"]
    assert g["p_soft_2"] >= 0.99


def test_no_soft_lander_beats_the_fuel_bound():
    stage = EnvParams()
    for scale in (1.0, 3.0):
        sc = make_scenarios(200, dispersion_scale=scale)
        bound, _ = fuel_bound(stage, sc)
        for policy in (GuidancePolicy(), GuidancePolicy(ignition_margin=0.99), LQRPolicy()):
            r = evaluate(policy, sc).records
            soft = r["landing_speed"] < 0.5
            # Landing at Vk instead of 0 saves about m Vk / beta of fuel (< 3.4 kg at 0.5 m/s):
            # that, plus 0.5 kg of numerics, is the tolerance.
            tol = 18500.0 * r["landing_speed"] / 2766.0 + 0.5
            assert np.all(r["fuel_used"][soft] >= bound[soft] - tol[soft])


def test_baselines_work_with_sb3_evaluate_policy():
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    import softland_env  # noqa: F401

    venv = make_vec_env("SoftLanding-v0", n_envs=2, seed=0)
    rewards, lengths = evaluate_policy(
        GuidancePolicy(), venv, n_eval_episodes=4, return_episode_rewards=True
    )
    assert len(rewards) == 4 and min(rewards) > 5  # soft landings earn the bonus
    assert gym is not None


def test_open_loop_nominal_lands_softly():
    prog = design_programme(EnvParams())
    r = fly_programme_batch(EnvParams(), np.zeros((1, 5)), prog.ignition_altitude, prog.flow)
    assert r["landing_speed"][0] < 0.5 and not r["stop_altitude"][0] > 1e-6
    grid = evaluate(OpenLoopPolicy(), np.zeros((1, 5))).records["landing_speed"][0]
    assert grid < 0.5
    lqr = evaluate(LQRPolicy(), np.zeros((1, 5))).records["landing_speed"][0]
    assert lqr < 0.5


def test_case1_reproduces_the_study():
    """1000 scenarios, in-cycle trigger: within 1 m/s of the study's mean 17.47 and sigma 9.61."""
    stage = EnvParams()
    prog = design_programme(stage)
    r = fly_programme_batch(stage, make_scenarios(1000), prog.ignition_altitude, prog.flow)
    m = moments(r["landing_speed"])
    assert abs(m["mean"] - 17.4698) < 1.0
    assert abs(m["std"] - 9.608866) < 1.0


def test_lqr_reference_table_gives_the_interpolated_values():
    """LetovLQR.flow reads h*, V* from a table per whole cycle since ignition: the very numbers
    np.interp gives at tau = k dt, past the end of the design trajectory too."""
    law = LQRPolicy().law
    k = np.arange(0, len(law.tau) + 40, dtype=np.float64)
    rng = np.random.default_rng(3)
    h = rng.uniform(0.0, 500.0, k.shape)
    v = rng.uniform(0.0, 200.0, k.shape)
    fuel = rng.uniform(0.0, 1500.0, k.shape)
    tau = k * law.stage.dt
    table = law.flow(h, v, fuel, tau, cycles=k)
    interp = law.flow(h, v, fuel, tau)
    assert table.tobytes() == interp.tobytes()
