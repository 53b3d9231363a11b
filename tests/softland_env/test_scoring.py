"""The fair fuel metric (the same-speed bound) and the robust ranking rule (issue 13)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.filtered_guidance import TwoPhaseFilteredGuidancePolicy
from baselines.guidance import GuidancePolicy, TwoPhaseGuidancePolicy
from baselines.lqr import LQRPolicy
from baselines.open_loop import OpenLoopPolicy
from softland_env.bound import fuel_bound
from softland_env.harness import evaluate, make_scenarios, summarize
from softland_env.params import HARD_PARAMS, EnvParams
from softland_env.scoring import rank_key


@pytest.mark.parametrize("params", [EnvParams(), HARD_PARAMS], ids=["v0", "hard"])
def test_no_policy_beats_the_same_speed_bound(params):
    """Every episode of every classical policy, on v0 and on Hard: fuel >= the bound of a
    touchdown at the speed it reached, to float tolerance (the bound is the optimum)."""
    scenarios = make_scenarios(
        60, split="validation", dispersion=dict(params.dispersion), dispersion_scale=2.0
    )
    checked = 0
    for policy in (
        GuidancePolicy(params),
        LQRPolicy(params),
        OpenLoopPolicy(params),
        GuidancePolicy(params, ignition_margin=0.8),
        TwoPhaseGuidancePolicy(params),  # the closest to the bound: tested on both envs
        TwoPhaseFilteredGuidancePolicy(params),
    ):
        r = evaluate(policy, scenarios, params=params, same_speed_bound=True)
        rec = r.records
        landed = np.isfinite(rec["landing_speed"])
        fuel, bound = rec["fuel_used"][landed], rec["fuel_same_speed_bound"][landed]
        assert np.all(fuel >= bound - 1e-6 * np.maximum(bound, 1.0)), (
            type(policy).__name__,
            float((fuel - bound).min()),
        )
        checked += int(landed.sum())
        assert r.summary["fuel_same_speed_ratio"] >= 1.0 - 1e-9
    assert checked >= 200


def test_same_speed_bound_falls_with_the_landing_speed_and_matches_zero():
    params = EnvParams()
    sc = make_scenarios(5, split="validation")
    zero, _ = fuel_bound(params, sc)
    same0, _ = fuel_bound(params, sc, landing_speed=np.zeros(5))
    np.testing.assert_array_equal(zero, same0)
    nan, _ = fuel_bound(params, sc, landing_speed=np.full(5, np.nan))
    np.testing.assert_array_equal(zero, nan)
    fast, _ = fuel_bound(params, sc, landing_speed=np.full(5, 5.0))
    faster, _ = fuel_bound(params, sc, landing_speed=np.full(5, 20.0))
    assert np.all(faster < fast) and np.all(fast < zero)
    with pytest.raises(ValueError, match="landing_speed"):
        fuel_bound(params, sc, landing_speed=np.zeros(4))


def _summary(p2: float, fuel: float, mean: float = 1.0) -> dict:
    return {
        "p_soft_2": p2,
        "p_soft_6": 1.0,
        "mean": mean,
        "fuel_same_speed_ratio": fuel,
        "fuel_bound_ratio": fuel - 0.01,
        "fuel_mean": 1500.0,
    }


def test_ranking_rule_on_a_constructed_table():
    """Worst P2 over the scales first, then P2 at x1, then fuel at equal speed at x1."""
    table = {
        "robust-but-thirsty": {
            1.0: _summary(1.0, 1.05),
            2.0: _summary(0.999, 1.05),
            3.0: _summary(0.99, 1.05),
        },
        "frugal-but-fragile": {
            1.0: _summary(1.0, 1.01),
            2.0: _summary(0.98, 1.01),
            3.0: _summary(0.90, 1.01),
        },
        "robust-and-frugal": {
            1.0: _summary(1.0, 1.02),
            2.0: _summary(0.999, 1.02),
            3.0: _summary(0.99, 1.02),
        },
        "robust-less-at-x1": {
            1.0: _summary(0.995, 1.00),
            2.0: _summary(0.995, 1.00),
            3.0: _summary(0.99, 1.00),
        },
        "never-soft": {
            1.0: _summary(0.0, 0.0, mean=30.0),
            2.0: _summary(0.0, 0.0),
            3.0: _summary(0.0, 0.0),
        },
        "never-soft-slower": {
            1.0: _summary(0.0, 0.5, mean=10.0),
            2.0: _summary(0.0, 0.5),
            3.0: _summary(0.0, 0.5),
        },
    }
    order = sorted(table, key=lambda name: rank_key(table[name]))
    assert order == [
        "robust-and-frugal",
        "robust-but-thirsty",
        "robust-less-at-x1",
        "frugal-but-fragile",
        "never-soft-slower",
        "never-soft",
    ]
    # one summary alone ranks as a table of one scale; the scales are sorted numerically
    assert rank_key(table["robust-and-frugal"][1.0]) == (-1.0, -1.0, 1.02)
    assert rank_key({"3.0": _summary(0.5, 1.0), "1.0": _summary(0.9, 1.2)}) == (-0.5, -0.9, 1.2)
    # without the same-speed figure the rule falls back to the zero-speed ratio, then fuel [kg]
    s = _summary(1.0, 1.02)
    del s["fuel_same_speed_ratio"]
    assert rank_key(s)[2] == pytest.approx(1.01)


def test_summary_reports_the_same_speed_ratio():
    s = summarize(
        np.array([0.0, 1.0, 200.0]),
        np.array([1500.0, 1490.0, 0.0]),
        same_speed_bound=np.array([1450.0, 1480.0, 0.0]),
    )
    assert s["fuel_same_speed_ratio"] == pytest.approx(np.mean([1500 / 1450, 1490 / 1480, 1.0]))


def test_a_policy_that_never_lights_meets_the_same_speed_bound_exactly():
    """Its touchdown speed is the free fall's, whose bound is no fuel at all: ratio 1, not 0/0."""
    scenarios = make_scenarios(20, split="validation", dispersion=dict(HARD_PARAMS.dispersion))
    for params in (EnvParams(), HARD_PARAMS):
        r = evaluate(lambda o: -1.0, scenarios, params=params, same_speed_bound=True)
        assert np.all(r.records["fuel_same_speed_bound"] == 0.0)
        assert r.summary["fuel_same_speed_ratio"] == 1.0


def test_interval_of_the_mean_is_the_bootstrap_then_its_normal_limit():
    from softland_env.harness import BOOTSTRAP_MAX_VALUES, bootstrap_mean_interval

    rng = np.random.default_rng(0)
    x = rng.gamma(2.0, 1.0, BOOTSTRAP_MAX_VALUES)
    boot = bootstrap_mean_interval(x)
    big = np.concatenate([x, x[:1]])  # one value more: the normal approximation
    normal = bootstrap_mean_interval(big)
    width = boot[1] - boot[0]
    assert abs(normal[0] - boot[0]) < 0.05 * width and abs(normal[1] - boot[1]) < 0.05 * width
