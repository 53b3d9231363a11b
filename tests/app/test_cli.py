"""The command line end to end: evaluate, reproduce and leaderboard, and user errors."""

import json

from softland.cli import main


def test_cli_evaluate_json(capsys):
    assert main(["evaluate", "--policy", "guidance", "--episodes", "50", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in (
        "mean",
        "std",
        "skewness",
        "excess_kurtosis",
        "p_soft_2",
        "p_soft_6",
        "fuel_mean",
        "fuel_bound_ratio",
        "p_success",
        "fuel_same_speed_ratio",
    ):
        assert key in s
    assert s["episodes"] == 50 and 1.0 <= s["fuel_bound_ratio"] < 1.04
    # the bound at the speed each episode reached: near 0 m/s here, so close to the zero-speed one
    assert 1.0 <= s["fuel_same_speed_ratio"] < 1.04
    assert s["p_success"] == s["p_soft_2"] == 1.0


def test_cli_evaluate_is_the_scenario_set_summary(capsys):
    """``softland evaluate --env E`` prints the summary of E's ScenarioSet, the one path the
    leaderboard and the training's model selection score on (Hard's settings, dispersion,
    bounds)."""
    from softland.registry import make_policy
    from softland_env import HARD_ENV_ID
    from softland_env.harness import ScenarioSet
    from softland_env.io import strict_json

    argv = ["evaluate", "--policy", "filtered-guidance", "--episodes", "30", "--env", HARD_ENV_ID]
    assert main([*argv, "--split", "validation", "--dispersion-scale", "2", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    scenario_set = ScenarioSet(HARD_ENV_ID, 30, "validation", dispersion_scale=2.0)
    policy = make_policy("filtered-guidance", scenario_set.params, env_id=HARD_ENV_ID)
    expected = json.loads(json.dumps(strict_json(scenario_set.evaluate(policy).summary)))
    assert s == expected
    assert "fuel_same_speed_ratio" in s and "p_success" in s
    assert main([*argv, "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "P(success)" in text and "fuel at equal landing speed" in text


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
