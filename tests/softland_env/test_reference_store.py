"""The stored convex fuel reference of planar scenario sets (planar/reference_store.py): its keys,
the lookup (shipped store, user cache, miss), the summary keys it adds, and the command that
computes it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softland_env.harness import ScenarioSet, evaluate
from softland_env.planar import reference_store as store
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.params import PlanarParams
from softland_env.planar.scenario import SCENARIO_KEYS
from softland_env.summary import REFERENCE_KEYS

X0 = SCENARIO_KEYS.index("x0")
#: Settings the reference does not read, each changed (a valid value): rewards, sensors, gusts,
#: attitude and gimbal, the engine's delay and lag, the other success limits.
OTHER_SETTINGS = {
    "fuel_penalty": 0.01,
    "soft_landing_bonus": 5.0,
    "shaping_weight": 0.0,
    "miss_penalty": 0.3,
    "soft_landing_speed": 1.0,
    "max_lateral_speed": 2.0,
    "max_pitch_rate": 3.0,
    "gust_intensity": 2.0,
    "gimbal_limit": 3.0,
    "gimbal_rate_limit": 10.0,
    "rcs_torque": 1.0e4,
    "pitch_inertia": 3.0e6,
    "engine_arm": 12.0,
    "cp_offset": 3.0,
    "normal_force_slope": 1.0,
    "position_noise": 0.5,
    "altimeter_noise": 1.0,
    "ignition_delay": 0.08,
    "max_time": 50.0,
    "design_flow": 300.0,
}


@pytest.fixture
def user_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SOFTLAND_CACHE_DIR", str(tmp_path))
    return tmp_path / "reference"


def _source() -> str:
    return (Path(store.__file__).parent / "reference.py").read_text()


# -- the keys -------------------------------------------------------------------------------------


def test_formulation_hash_is_the_code_the_reference_runs():
    src = _source()
    code = store.formulation_hash(src)
    assert code == store.formulation_hash()
    # docstrings, comments and code the reference does not reach leave it unchanged
    assert "Convex powered-descent guidance" in src
    edited = src.replace("Convex powered-descent guidance", "Convex guidance", 1)
    assert store.formulation_hash(edited) == code
    assert store.formulation_hash(src + "\n\ndef unused():  # not reached\n    return 1\n") == code
    # a change to a constant or to a function it runs changes it
    assert "NODES = 40" in src and "tau / 6.0" in src
    assert store.formulation_hash(src.replace("NODES = 40", "NODES = 41")) != code
    assert store.formulation_hash(src.replace("tau / 6.0", "tau / 6.5", 1)) != code


def test_set_key_holds_the_settings_the_reference_reads():
    params = PlanarParams()
    scenarios = np.zeros((3, len(SCENARIO_KEYS)))
    key = store.set_key(params, scenarios)
    for name in store.REFERENCE_SETTINGS:
        changed = params.replace(**{name: getattr(params, name) * 1.01 + 0.01})
        assert store.set_key(changed, scenarios) != key, name
    assert not set(OTHER_SETTINGS) & set(store.REFERENCE_SETTINGS)
    assert store.set_key(params.replace(**OTHER_SETTINGS), scenarios) == key
    # options at their defaults are the same entry; another option or scenario is another
    assert store.set_key(params, scenarios, nodes=40, cone_deg=params.max_tilt) == key
    assert store.set_key(params, scenarios, nodes=30) != key
    assert store.set_key(params, scenarios + 1e-9) != key
    assert store.set_key(params, scenarios[:2]) != key


def test_the_other_settings_leave_the_reference_unchanged():
    # what the set key leaves out must not change the numbers
    pytest.importorskip("cvxpy")
    from softland_env.planar.reference import fuel_reference

    scenario = np.zeros((1, len(SCENARIO_KEYS)))
    scenario[0, X0] = 20.0
    base = fuel_reference(PlanarParams(), scenario)
    other = fuel_reference(PlanarParams().replace(**OTHER_SETTINGS), scenario)
    # to the re-solves' reproducibility: each warm-starts from the solve before it (~1e-7)
    for key in ("fuel_reference", "ignition_altitude", "burn_time"):
        np.testing.assert_allclose(other[key], base[key], rtol=1e-6)
    np.testing.assert_allclose(other["min_miss"], base["min_miss"], atol=1e-6)


# -- the lookup -----------------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [1.0, 2.0, 3.0])
def test_the_leaderboard_sets_are_shipped(scale, user_cache):
    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "test", dispersion_scale=scale)
    path = store.locate(ss.params, ss.scenarios)
    assert path is not None and path.parent == store.SHIPPED_DIR, store.miss_reason(
        ss.params, ss.scenarios
    )
    assert ss.reference_missing is None
    reach, fuel = ss.reachable, ss.fuel_reference
    assert reach.dtype == np.bool_ and reach.shape == fuel.shape == (1000,)
    assert np.all(np.isfinite(fuel[reach])) and np.all(np.isnan(fuel[~reach]))
    assert np.nanmin(fuel) > 1200.0 and np.nanmax(fuel) < 2500.0
    # a found landing's least miss decides the reach
    miss = ss.reference["min_miss"]
    np.testing.assert_array_equal(reach, miss <= ss.params.pad_radius)


def test_a_shipped_entry_is_what_the_formulation_computes(user_cache):
    pytest.importorskip("cvxpy")
    from softland_env.planar.reference import fuel_reference

    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "test", dispersion_scale=3.0)
    stored = ss.reference
    # the first scenario out of reach and the first in reach
    rows = [int(np.argmin(stored["reachable"])), int(np.argmax(stored["reachable"]))]
    out = fuel_reference(ss.params, ss.scenarios[rows])
    # to the search's tolerance, not bit for bit: the same process gives the same bits (a new
    # solver each call), but another CPU's floating point can end the search elsewhere in its
    # bracket (0.004 s of the polish's bracket at full flow is 1.3 kg)
    np.testing.assert_array_equal(out["reachable"], stored["reachable"][rows])
    np.testing.assert_allclose(out["min_miss"], stored["min_miss"][rows], rtol=1e-3, atol=0.05)
    np.testing.assert_allclose(out["fuel_reference"], stored["fuel_reference"][rows], rtol=1e-3)


def test_a_missing_set_says_how_to_compute_it(user_cache):
    ss = ScenarioSet(PLANAR_ENV_ID, 3, "validation", dispersion_scale=2.0)
    assert ss.reference is None and ss.fuel_reference is None and ss.reachable is None
    message = ss.reference_missing
    assert "no fuel reference of this set is stored" in message
    assert (
        f"softland reference --env {PLANAR_ENV_ID} --split validation --episodes 3 --scales 2"
        in message
    )
    # an entry of the same set by another formulation is stale: named, not used
    n = len(ss.scenarios)
    arrays = {k: np.zeros(n) for k in store.ARRAYS}
    arrays["reachable"] = np.ones(n, dtype=bool)
    path = store.store(arrays, ss.params, ss.scenarios, formulation="0" * 64)
    assert path.parent == user_cache
    fresh = ScenarioSet(PLANAR_ENV_ID, 3, "validation", dispersion_scale=2.0)
    assert fresh.reference is None
    assert "another version of the formulation" in fresh.reference_missing
    assert str(path) in fresh.reference_missing


def test_the_vertical_family_has_none():
    ss = ScenarioSet("SoftLanding-v0", 3)
    assert ss.reference is None and ss.reference_missing is None
    with pytest.raises(ValueError, match="has no reference"):
        ss.compute_reference()


# -- the summary keys -----------------------------------------------------------------------------


def test_summary_keys_on_a_known_reachable_mask():
    """Five scenarios, one built out of reach (300 m off the pad): the rates and the mean ratio
    from the records, reduced independently."""
    pytest.importorskip("cvxpy")
    from baselines.cascade import CascadeGuidancePolicy
    from softland_env.planar.reference import fuel_reference

    params = PlanarParams()
    scenarios = ScenarioSet(PLANAR_ENV_ID, 5, "validation").scenarios.copy()
    scenarios[2, X0] = 300.0
    reference = fuel_reference(params, scenarios)
    assert reference["reachable"].tolist() == [True, True, False, True, True]
    result = evaluate(
        CascadeGuidancePolicy(params), scenarios, env_id=PLANAR_ENV_ID, reference=reference
    )
    s, rec = result.summary, result.records
    success = rec["is_success"]
    assert not success[2] and success.sum() >= 2  # a test that can tell the keys apart
    assert s["p_reachable"] == pytest.approx(0.8)
    assert s["p_success_reachable"] == pytest.approx(success[[0, 1, 3, 4]].mean())
    assert s["p_success"] == pytest.approx(success.mean())
    won = success & reference["reachable"]
    ratios = rec["fuel_used"][won] / reference["fuel_reference"][won]
    assert s["fuel_reference_ratio"] == pytest.approx(ratios.mean(), rel=1e-12)
    assert s["fuel_reference_mean"] == pytest.approx(reference["fuel_reference"][won].mean())
    assert 0.9 < s["fuel_reference_ratio"] < 1.5
    lo, hi = s["p_success_reachable_ci95"]
    assert lo <= s["p_success_reachable"] <= hi
    # without the reference the keys are absent
    plain = evaluate(CascadeGuidancePolicy(params), scenarios, env_id=PLANAR_ENV_ID)
    assert not set(REFERENCE_KEYS) & set(plain.summary)


def test_the_command_stores_what_a_scenario_set_then_finds(user_cache, capsys):
    pytest.importorskip("cvxpy")
    from softland.cli import main

    argv = ["reference", "--split", "validation", "--episodes", "2", "--scales", "1,3"]
    assert main([*argv, "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert out.count("computed and stored in") == 2 and "SOCPs" in out
    assert len(list(user_cache.glob("*.npz"))) == 2
    ss = ScenarioSet(PLANAR_ENV_ID, 2, "validation", dispersion_scale=3.0)
    assert store.locate(ss.params, ss.scenarios).parent == user_cache
    assert ss.reachable.shape == (2,)
    arrays, meta = store.read_entry(store.locate(ss.params, ss.scenarios))
    assert meta["set"]["dispersion_scale"] == 3.0
    assert meta["formulation"] == store.formulation_hash()
    # every SOCP timed (but the first of the process: the problem's compile, in the build)
    assert int(arrays["solves"].sum()) - 1 <= meta["socp_seconds"]["n"] <= arrays["solves"].sum()
    # a second run finds them
    assert main([*argv, "--no-progress"]) == 0
    assert capsys.readouterr().out.count("already stored in") == 2
    # a family without a reference is a user error
    assert main(["reference", "--env", "SoftLanding-v0"]) == 2
    assert "has no reference optimum" in capsys.readouterr().err


def test_the_leaderboard_reports_a_missing_reference(user_cache, capsys):
    from baselines.cascade import CascadeGuidancePolicy
    from softland.leaderboard import Entry, markdown_table, run_leaderboard

    entry = Entry("cascade-guidance", "baseline", CascadeGuidancePolicy(PlanarParams()))
    ranked = run_leaderboard(
        episodes=3, scales=(1.0,), entries=[entry], progress=False, env_id=PLANAR_ENV_ID
    )
    err = capsys.readouterr().err
    assert f"softland reference --env {PLANAR_ENV_ID} --split test --episodes 3" in err
    table = markdown_table(ranked, (1.0,), PLANAR_ENV_ID)
    assert "P(success, reachable) %" in table and "fuel/reference" in table
    assert table.count("n/a") == 3  # p_reachable, p_success_reachable, fuel_reference_ratio


def test_first_flies_a_prefix_with_its_reference_and_noise(user_cache):
    """evaluate(first=n) is the whole set's evaluation cut to its first n episodes: the same
    records (reference, reach and sensor noise per scenario), and bad counts are refused."""
    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "test", dispersion_scale=3.0)

    def policy(obs):  # a late full burn steered by what it observes
        lit = np.where(obs[:, 0] < 0.35, 1.0, -1.0)
        return np.column_stack([lit, np.clip(obs[:, 2], -1.0, 1.0), np.clip(obs[:, 1], -1, 1)])

    policy.batched = True  # type: ignore[attr-defined]
    whole = ss.evaluate(policy).records
    part = ss.evaluate(policy, first=40)
    assert part.meta["scenario_set"]["first"] == 40
    for key in ("landing_speed", "fuel_used", "fuel_reference", "reachable", "is_success"):
        np.testing.assert_array_equal(part.records[key], whole[key][:40])
    assert "p_success_reachable" in part.summary
    with pytest.raises(ValueError, match="first must be"):
        ss.evaluate(policy, first=0)
