"""The harness's statistics, scenario sets, policy forms and result files."""

import json

import numpy as np
import pytest
import scipy.stats as st

from baselines.open_loop import OpenLoopPolicy
from softland_env.harness import (
    bootstrap_mean_interval,
    evaluate,
    load_scenario_file,
    make_scenarios,
    moments,
    summarize,
    wilson_interval,
)


def test_moments_against_scipy():
    x = np.random.default_rng(1).gamma(2.0, 3.0, 5000)
    m = moments(x)
    assert m["mean"] == pytest.approx(x.mean())
    assert m["std"] == pytest.approx(x.std(ddof=1))
    assert m["skewness"] == pytest.approx(st.skew(x))
    assert m["excess_kurtosis"] == pytest.approx(st.kurtosis(x))


def test_moments_known_values():
    m = moments(np.array([1.0, 2.0, 3.0, 4.0]))
    assert m["mean"] == 2.5
    assert m["std"] == pytest.approx(np.sqrt(5 / 3))
    assert m["skewness"] == pytest.approx(0.0)
    assert m["excess_kurtosis"] == pytest.approx(1.64 - 3.0)


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(1000, 1000)
    assert hi == 1.0 and lo == pytest.approx(0.99617, abs=1e-5)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)


def test_bootstrap_interval_covers_mean():
    x = np.random.default_rng(2).normal(5.0, 1.0, 1000)
    lo, hi = bootstrap_mean_interval(x)
    assert lo < x.mean() < hi and hi - lo < 0.2


def test_summary_rates_count_unlanded_as_failures():
    s = summarize(np.array([0.5, 1.5, 3.0, 7.0, np.nan]), np.ones(5), np.ones(5))
    assert s["p_soft_2"] == pytest.approx(0.4) and s["p_soft_6"] == pytest.approx(0.6)
    assert s["landed"] == 4 and s["fuel_bound_ratio"] == 1.0


def test_scenario_sets_fixed_disjoint_and_scaled():
    a = make_scenarios(200, split="test")
    assert np.array_equal(a, make_scenarios(200, split="test"))
    v = make_scenarios(200, split="validation")
    assert not (a[:, None, :] == v[None, :, :]).all(axis=2).any()
    np.testing.assert_allclose(make_scenarios(200, split="test", dispersion_scale=2.0), 2 * a)
    assert np.array_equal(make_scenarios(50, split="test"), a[:50])
    with pytest.raises(ValueError, match="split"):
        make_scenarios(10, split="train")


def test_policy_forms_agree():
    sc = make_scenarios(20, split="validation")
    ol = OpenLoopPolicy()
    trig, flow = ol.trigger_altitude, ol.flow
    lit_action = (flow - 195.0) / 130.0

    def per_obs(o):  # a memoryless reading of the same programme (it never relights)
        return np.array([lit_action if (o[0] * 2000 <= trig or o[3] > 0) else -1.0])

    def batched(obs):
        return np.where((obs[:, 0] * 2000 <= trig) | (obs[:, 3] > 0), lit_action, -1.0)

    batched.batched = True
    r1 = evaluate(ol, sc).records["landing_speed"]
    r2 = evaluate(per_obs, sc).records["landing_speed"]
    r3 = evaluate(batched, sc).records["landing_speed"]
    # the baseline hands float32 actions to the env, the callables float64: 1e-7 in the flow
    np.testing.assert_allclose(r1, r2, atol=1e-3)
    np.testing.assert_allclose(r2, r3, atol=1e-12)


def test_evaluate_rejects_nan_actions():
    with pytest.raises(ValueError, match="NaN"):
        evaluate(lambda o: np.array([np.nan]), make_scenarios(3))


def test_results_saved(tmp_path):
    r = evaluate(OpenLoopPolicy(), make_scenarios(5))
    paths = r.save(tmp_path, "ol")
    assert paths["csv"].read_text().count("\n") == 6
    assert json.loads(paths["json"].read_text())["summary"]["episodes"] == 5


def test_scenario_file(tmp_path):
    good = tmp_path / "s.json"
    good.write_text(json.dumps([{"mass": 0.01}, {"beta": -0.01, "cx": 0.02}]))
    sc = load_scenario_file(good)
    assert sc.shape == (2, 7) and sc[1, 4] == -0.01 and not sc[:, 5:].any()
    bad = tmp_path / "bad.json"
    bad.write_text("[{")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_scenario_file(bad)
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario_file(tmp_path / "missing.json")
