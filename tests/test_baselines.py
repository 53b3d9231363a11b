"""The study's LQR law, our guidance, the fuel bound, the leaderboard and the CLI."""

import json

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from baselines.guidance import GuidancePolicy
from baselines.lqr import LQRPolicy, riccati_closed_form
from baselines.open_loop import OpenLoopPolicy
from softland_env.bound import fuel_bound
from softland.cli import main
from softland_env.params import EnvParams
from softland_env.harness import evaluate, make_scenarios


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
    rewards, lengths = evaluate_policy(GuidancePolicy(), venv, n_eval_episodes=4,
                                       return_episode_rewards=True)
    assert len(rewards) == 4 and min(rewards) > 5  # soft landings earn the bonus
    assert gym is not None


def test_cli_evaluate_json(capsys):
    assert main(["evaluate", "--policy", "guidance", "--episodes", "50", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("mean", "std", "skewness", "excess_kurtosis", "p_soft_2", "p_soft_6", "fuel_mean",
                "fuel_bound_ratio"):
        assert key in s
    assert s["episodes"] == 50 and 1.0 <= s["fuel_bound_ratio"] < 1.04


def test_cli_user_errors(capsys, tmp_path):
    assert main(["evaluate", "--policy", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown policy 'nope'" in err and "Traceback" not in err
    bad = tmp_path / "s.json"
    bad.write_text("{not json")
    assert main(["evaluate", "--policy", "lqr", "--scenario-file", str(bad)]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(["evaluate", "--policy", str(tmp_path / "missing.zip")]) == 2


def test_cli_reproduce_json(capsys, tmp_path):
    assert main(["reproduce", "--episodes", "200", "--json", "--no-report"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"case1", "case2", "case3"}
    assert out["case3"]["mean"] < out["case2"]["mean"] < out["case1"]["mean"]


def test_leaderboard_end_to_end(tmp_path, capsys):
    assert main(["leaderboard", "--episodes", "40", "--no-agents", "--no-progress",
                 "--output-dir", str(tmp_path)]) == 0
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "leaderboard_cdf.png",
                 "fuel_vs_soft.png", "leaderboard_hard_cdf.png", "fuel_vs_soft_hard.png"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "leaderboard.md").read_text()
    v0, hard = md.split("## SoftLandingHard-v0")
    assert "## SoftLanding-v0" in v0 and "| 1 | guidance |" in v0
    assert "| guidance |" in hard
    rows = (tmp_path / "leaderboard.csv").read_text().splitlines()
    n_policies = len([r for r in rows[1:] if r.startswith("SoftLanding-v0,")]) // 3
    assert n_policies >= 4 and len(rows) == 1 + 2 * n_policies * 3
