"""Monte Carlo campaigns (issue 12): scenario blocks, exact merging, the rare-event bound, the
campaign's summary against the harness's (any env family, fuel bounds included), and on a
real local Ray cluster (``ray.init(num_cpus=2)``): local-vs-Ray identity, a killed worker retried,
an interrupted campaign resumed (stopped after some shards, and by Ctrl-C).

The tests marked ``ray`` share one Ray instance (started once, ~10 s) and stay under 2 minutes
together on 2 cores; ``-m 'not ray'`` skips them.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import toy_family
from baselines.guidance import GuidancePolicy
from softland.campaign import (
    BLOCK_SIZE,
    block_scenarios,
    campaign_scenarios,
    clopper_pearson_upper,
    run_campaign,
    summarize_campaign,
)
from softland.cli import main
from softland_env import HARD_ENV_ID, VERTICAL, env_params
from softland_env.harness import SPLIT_SEEDS, evaluate, make_scenarios, moments
from softland_env.summary import from_partials, partials, summarize_records

EPISODES = 20_000
SCALE = 3.0


# -- the bound -------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 7, 100, 1000, 20_000, 1_000_000, 10_000_000])
def test_zero_failures_closed_form(n):
    bound = clopper_pearson_upper(0, n)
    # 1 - 0.05**(1/n), without the cancellation of the subtraction at large n
    assert bound == pytest.approx(-math.expm1(math.log(0.05) / n), rel=1e-12)


@pytest.mark.parametrize("n", [1, 3, 10, 137, 1000, 20_000, 1_000_000, 10_000_000])
def test_clopper_pearson_upper_bound(n):
    for k in sorted({1, 2, 3, 5, 17, 100, 1000, n // 3, n // 2, n - 1}):
        if not 0 < k < n:
            continue
        # the defining property: k or fewer failures has probability 5 % at the bound
        assert stats.binom.cdf(k, n, clopper_pearson_upper(k, n)) == pytest.approx(0.05, rel=1e-6)
    assert clopper_pearson_upper(n, n) == 1.0
    for bad in ((-1, n), (n + 1, n), (1.5, n), (0, 0)):
        with pytest.raises(ValueError):
            clopper_pearson_upper(*bad)


# -- scenarios and merging (no Ray) ----------------------------------------------------------------


def test_scenario_i_depends_on_seed_index_and_dispersion_only():
    seed = SPLIT_SEEDS["test"]
    rows = campaign_scenarios(0, 2 * BLOCK_SIZE + 300, dispersion_scale=SCALE)
    assert np.array_equal(
        rows[:BLOCK_SIZE], make_scenarios(BLOCK_SIZE, seed=[seed, 0], dispersion_scale=SCALE)
    )
    assert np.array_equal(
        rows[BLOCK_SIZE : 2 * BLOCK_SIZE], block_scenarios(1, seed=seed, dispersion_scale=SCALE)
    )
    # a shorter last block is the prefix of the full one: a campaign's size changes no scenario
    assert np.array_equal(
        rows[2 * BLOCK_SIZE :], block_scenarios(2, seed=seed, dispersion_scale=SCALE)[:300]
    )
    assert np.array_equal(campaign_scenarios(4990, 5010, dispersion_scale=SCALE), rows[4990:5010])
    # the same draws at another dispersion, scaled
    assert np.allclose(campaign_scenarios(0, 100, dispersion_scale=1.0) * SCALE, rows[:100])


def test_campaign_scenarios_of_any_env():
    """The scenarios of a campaign of an env: the harness's sampler for its family, with the env's
    own dispersion (Hard: ignition delay and engine lag too; the toy family: its 2 variables)."""
    seed = SPLIT_SEEDS["test"]
    hard = env_params(HARD_ENV_ID)
    rows = campaign_scenarios(0, 200, env_id=HARD_ENV_ID)
    assert np.array_equal(
        rows,
        make_scenarios(200, seed=[seed, 0], env_id=HARD_ENV_ID, dispersion=dict(hard.dispersion)),
    )
    delay = VERTICAL.scenario_keys.index("ignition_delay")
    assert np.any(rows[:, delay] != 0) and np.all(campaign_scenarios(0, 200)[:, delay] == 0)
    toy = campaign_scenarios(0, 50, env_id=toy_family.TOY_ID)
    assert toy.shape == (50, len(toy_family.SCENARIO_KEYS))
    assert np.array_equal(toy, make_scenarios(50, seed=[seed, 0], env_id=toy_family.TOY_ID))


def _records(v, fuel=None):
    v = np.asarray(v, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        success = v <= 2.0
    return {
        "landing_speed": v,
        "fuel_used": np.ones(v.size) if fuel is None else fuel,
        "is_success": success,
        "episode_return": np.zeros(v.size),
    }


def test_moments_merge_exactly_in_any_split():
    """Blocks reduced to partials and merged give the one-batch statistics, whatever the split."""
    rng = np.random.default_rng(3)
    x = rng.gamma(0.5, 2.0, 10_001) ** 2
    x[::97] = np.nan  # some did not land
    fuel = rng.uniform(1000, 1600, x.size)
    ref = moments(x[np.isfinite(x)])
    whole = summarize_records(_records(x, fuel), VERTICAL)
    for cuts in ([5000], [1, 2, 9000], list(range(0, 10_001, 997))):
        rows = [
            partials(_records(xp, fp), VERTICAL)
            for xp, fp in zip(np.split(x, cuts), np.split(fuel, cuts), strict=True)
        ]
        s = from_partials(rows, x, VERTICAL)
        assert s["episodes"] == x.size and s["landed"] == whole["landed"]
        for key in ("mean", "std", "skewness", "excess_kurtosis"):
            assert s[key] == pytest.approx(ref[key], rel=1e-11), key
            assert s[key] == pytest.approx(whole[key], rel=1e-11), key
        for key in ("p_success", "p_soft_2", "p_soft_6", "quantiles", "max", "mean_ci95"):
            assert s[key] == whole[key], key
        assert s["fuel_mean"] == pytest.approx(whole["fuel_mean"], rel=1e-15)


def test_summary_counts_not_landed_as_failures():
    v = np.array([0.5, 1.9, 2.0, 2.5, np.nan, 7.0])
    s = summarize_campaign(partials(_records(v), VERTICAL)[None, :], v.astype(np.float32), VERTICAL)
    assert (s["episodes"], s["landed"], s["n_over_2"], s["n_over_6"]) == (6, 5, 3, 2)
    assert s["n_failure"] == 3 and s["p_failure"] == 0.5 and s["p_success"] == 0.5
    assert s["p_over_2_upper95"] == pytest.approx(stats.beta.ppf(0.95, 4, 3), rel=1e-9)
    assert s["p_failure_upper95"] == s["p_over_2_upper95"]
    assert s["p_soft_2"] == 0.5
    assert s["worst_episodes"][0] == {"index": 4, "landing_speed": None}
    assert s["worst_episodes"][1]["index"] == 5


def _assert_harness_summary(campaign, harness):
    """The campaign's summary holds every key of the harness's, equal up to float rounding (the
    landing speeds of quantiles and of the bootstrap interval are float32 in the campaign)."""
    assert set(harness) <= set(campaign), sorted(set(harness) - set(campaign))
    for key, ref in harness.items():
        got = campaign[key]
        if key in ("episodes", "landed") or key.endswith("_ci95") and key != "mean_ci95":
            assert got == ref, key
        elif key == "quantiles":
            for q, value in ref.items():
                assert got[q] == pytest.approx(value, rel=1e-7, abs=1e-9), q
        elif key in ("p99", "max", "mean_ci95"):
            assert got == pytest.approx(ref, rel=1e-6, abs=1e-9, nan_ok=True), key
        else:
            assert got == pytest.approx(ref, rel=1e-11, nan_ok=True), key


def test_campaign_with_bounds_is_the_harness_summary():
    """With fuel_bound=True the campaign's summary has the harness's fuel ratios, the same-speed
    one included, on the same scenarios."""
    n = 120
    out = run_campaign("guidance", episodes=n, dispersion_scale=SCALE, fuel_bound=True)
    params = env_params("SoftLanding-v0")
    scenarios = campaign_scenarios(0, n, dispersion_scale=SCALE)
    one = evaluate(
        GuidancePolicy(params),
        scenarios,
        params=params,
        fuel_bound=VERTICAL.fuel_bound(params, scenarios)[0],
        same_speed_bound=True,
    )
    assert "fuel_same_speed_ratio" in one.summary and "fuel_bound_ratio" in one.summary
    _assert_harness_summary(out.summary, one.summary)
    assert out.summary["p_over_2_upper95"] == pytest.approx(
        stats.beta.ppf(0.95, out.summary["n_over_2"] + 1, n - out.summary["n_over_2"]), rel=1e-9
    )


def test_campaign_of_another_family():
    """A campaign runs any env family: the toy family's own records and statistic, its summary the
    harness's on the same scenarios."""
    n = 400
    policy = toy_family.HoverslamPolicy()
    out = run_campaign(policy, toy_family.TOY_ID, n)
    scenarios = campaign_scenarios(0, n, env_id=toy_family.TOY_ID)
    one = evaluate(policy, scenarios, env_id=toy_family.TOY_ID)
    assert "peak_thrust_mean" in one.summary
    _assert_harness_summary(out.summary, one.summary)
    assert out.summary["n_failure"] == n - round(one.summary["p_success"] * n)
    assert "n_over_2" not in out.summary  # the vertical family's thresholds only


def test_campaign_of_the_planar_env():
    """SoftLandingPlanar-v0 through a campaign (the policy by name, gusts keyed per episode by the
    noise seed): the harness's summary on the same scenarios, per-criterion rates included."""
    n = 120
    out = run_campaign("cascade-guidance", "SoftLandingPlanar-v0", n, shard_size=BLOCK_SIZE)
    scenarios = campaign_scenarios(0, n, env_id="SoftLandingPlanar-v0")
    from softland.registry import make_policy

    policy = make_policy("cascade-guidance", env_id="SoftLandingPlanar-v0")
    one = evaluate(policy, scenarios, env_id="SoftLandingPlanar-v0")
    assert {"p_on_pad", "p_soft_lateral", "miss_distance_mean"} <= set(out.summary)
    _assert_harness_summary(out.summary, one.summary)


# -- on a local Ray cluster ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    # the test's policies travel by value: the workers cannot import this test module
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def reference():
    """The campaign on one process, one shard per block."""
    return run_campaign(
        "guidance", episodes=EPISODES, dispersion_scale=SCALE, shard_size=BLOCK_SIZE
    )


def _same(a, b):
    assert a.complete and b.complete
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    assert np.array_equal(a.landing_speed, b.landing_speed, equal_nan=True)


@pytest.mark.ray
def test_ray_identical_to_local(ray_cluster, reference):
    on_ray = run_campaign(
        "guidance",
        episodes=EPISODES,
        dispersion_scale=SCALE,
        backend="ray",
        workers=2,
        shard_size=BLOCK_SIZE,
    )
    _same(on_ray, reference)
    workers = on_ray.meta["workers"]
    assert len(workers) == 2 and sum(w["shards"] for w in workers) == EPISODES // BLOCK_SIZE
    assert all(w["warmups"] == 1 for w in workers)  # each worker built and compiled once
    # another shard split: the same numbers
    _same(
        run_campaign(
            "guidance", episodes=EPISODES, dispersion_scale=SCALE, shard_size=4 * BLOCK_SIZE
        ),
        reference,
    )
    # and the single batch of the harness on the same scenarios
    params = env_params("SoftLanding-v0")
    one = evaluate(
        GuidancePolicy(params),
        campaign_scenarios(0, EPISODES, dispersion_scale=SCALE),
        params=params,
    )
    s, r = reference.summary, one.summary
    assert np.array_equal(
        reference.landing_speed, one.records["landing_speed"].astype(np.float32), equal_nan=True
    )
    _assert_harness_summary(s, r)
    for key in ("p_success", "p_soft_2", "p_soft_6", "p_soft_2_ci95", "fuel_max"):
        assert s[key] == r[key], key
    assert s["n_over_2"] == EPISODES - round(r["p_soft_2"] * EPISODES)
    assert s["p_over_2_upper95"] == pytest.approx(
        stats.beta.ppf(0.95, s["n_over_2"] + 1, EPISODES - s["n_over_2"]), rel=1e-9
    )


class KillOnce(GuidancePolicy):
    """The guidance, whose worker process kills itself (SIGKILL) in the middle of its first real
    shard, once across all workers (the marker file says it happened)."""

    def __init__(self, marker: str) -> None:
        super().__init__(env_params("SoftLanding-v0"))
        self.marker = marker
        self.calls = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        if len(observation) > 100 and self.calls > 50:
            try:
                os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass
            else:
                os.kill(os.getpid(), signal.SIGKILL)
        return super().predict(observation, state, episode_start, deterministic)


@pytest.mark.ray
def test_killed_worker_is_retried(ray_cluster, reference, tmp_path):
    marker = tmp_path / "killed"
    out = run_campaign(
        KillOnce(str(marker)),
        episodes=EPISODES,
        dispersion_scale=SCALE,
        backend="ray",
        workers=2,
        shard_size=BLOCK_SIZE,
        output_dir=tmp_path / "c",
    )
    assert marker.exists()  # a worker did die mid-shard
    _same(out, reference)
    assert len(list((tmp_path / "c" / "shards").glob("shard-*.npz"))) == EPISODES // BLOCK_SIZE


@pytest.mark.ray
def test_interrupted_campaign_resumes_identically(ray_cluster, reference, tmp_path):
    kwargs = dict(
        episodes=EPISODES, dispersion_scale=SCALE, shard_size=BLOCK_SIZE, output_dir=tmp_path
    )
    part = run_campaign("guidance", backend="ray", workers=2, max_shards=2, **kwargs)
    assert not part.complete and part.summary is None and part.shards_done == 2
    assert len(list((tmp_path / "shards").glob("shard-*.npz"))) == 2
    with pytest.raises(RuntimeError, match="resume"):  # no silent overwrite
        run_campaign("guidance", **kwargs)
    with pytest.raises(RuntimeError, match="differs in dispersion"):
        run_campaign("guidance", **{**kwargs, "dispersion_scale": 2.0}, resume=True)
    done = run_campaign("guidance", resume=True, **kwargs)  # resumed on the other backend
    assert done.meta["shards_resumed"] == 2 and done.meta["shards_run"] == 2
    _same(done, reference)
    saved = json.loads((tmp_path / "summary.json").read_text())["summary"]
    assert saved["p_over_2_upper95"] == reference.summary["p_over_2_upper95"]


@pytest.mark.ray
def test_ctrl_c_then_resume(ray_cluster, reference, tmp_path):
    out = tmp_path / "campaign"
    # The child sets Python's SIGINT handler itself: a test run whose parent ignores SIGINT (nohup,
    # a background job) hands SIG_IGN down, and the Ctrl-C below would then do nothing.
    cmd = [
        sys.executable,
        "-c",
        "import runpy, signal, sys; "
        "signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'softland'; "
        "runpy.run_module('softland.cli', run_name='__main__', alter_sys=True)",
        "evaluate",
        "--policy",
        "guidance",
        "--episodes",
        str(EPISODES),
        "--dispersion-scale",
        str(SCALE),
        "--backend",
        "local",
        "--shard-size",
        str(BLOCK_SIZE),
        "--output",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list((out / "shards").glob("shard-*.npz")) and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    assert 1 <= len(list((out / "shards").glob("shard-*.npz"))) < EPISODES // BLOCK_SIZE
    done = run_campaign(
        "guidance",
        episodes=EPISODES,
        dispersion_scale=SCALE,
        backend="ray",
        workers=2,
        shard_size=BLOCK_SIZE,
        output_dir=out,
        resume=True,
    )
    assert done.meta["shards_resumed"] >= 1
    _same(done, reference)


# -- the command line ------------------------------------------------------------------------------


def test_cli_campaign_json(capsys, tmp_path):
    argv = [
        "evaluate",
        "--policy",
        "guidance",
        "--episodes",
        "6000",
        "--backend",
        "local",
        "--shard-size",
        "5000",
        "--json",
        "--output",
        str(tmp_path),
    ]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["episodes"] == 6000
    assert s["p_over_2_upper95"] == pytest.approx(clopper_pearson_upper(s["n_over_2"], 6000))
    assert s["p_over_6_upper95"] == pytest.approx(1 - 0.05 ** (1 / 6000))
    assert sorted(p.name for p in (tmp_path / "shards").iterdir()) == [
        "shard-000000.npz",
        "shard-000001.npz",
    ]
    assert main(argv) == 2  # the folder holds a campaign: --resume or another folder
    assert "--resume" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    assert json.loads(capsys.readouterr().out) == s


@pytest.mark.parametrize(
    "extra",
    [
        ["--workers", "2"],  # needs --backend
        ["--resume"],
        ["--backend", "local", "--resume"],  # needs --output
        ["--backend", "local", "--shard-size", "1234"],
        ["--backend", "local", "--workers", "2"],
        ["--backend", "local", "--scenario-file", "x.json"],
    ],
)
def test_cli_campaign_errors(extra, capsys):
    assert main(["evaluate", "--policy", "guidance", "--episodes", "10", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("softland evaluate: error:") and "Traceback" not in err


def test_plain_evaluate_unchanged(capsys):
    assert main(["evaluate", "--policy", "guidance", "--episodes", "20", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert "p_over_2_upper95" not in s and "fuel_bound_ratio" in s


def test_campaign_output_lists_no_foreign_files(tmp_path):
    Path(tmp_path / "shards").mkdir()
    (tmp_path / "shards" / "junk").write_text("x")
    with pytest.raises(RuntimeError, match="without a manifest"):
        run_campaign("guidance", episodes=10, output_dir=tmp_path)


def test_unknown_policy_fails_before_ray_starts(capsys):
    argv = ["evaluate", "--policy", "nope", "--episodes", "10", "--backend", "ray"]
    assert main(argv) == 2
    assert "unknown policy 'nope'" in capsys.readouterr().err


def test_noisy_env_episode_i_flies_noise_seed_plus_i():
    hard = env_params("SoftLandingHard-v0")
    out = run_campaign(
        "guidance", "SoftLandingHard-v0", BLOCK_SIZE + 1000, noise_seed=7, shard_size=BLOCK_SIZE
    )
    scenarios = campaign_scenarios(0, BLOCK_SIZE + 1000, dispersion=dict(hard.dispersion))
    assert np.array_equal(scenarios, campaign_scenarios(0, BLOCK_SIZE + 1000, env_id=HARD_ENV_ID))
    one = evaluate(GuidancePolicy(hard), scenarios, params=hard, noise_seed=7)
    assert np.array_equal(
        out.landing_speed, one.records["landing_speed"].astype(np.float32), equal_nan=True
    )
    _assert_harness_summary(out.summary, one.summary)  # two blocks merged, one batch
    other = run_campaign("guidance", "SoftLandingHard-v0", 1000, noise_seed=8)
    assert not np.array_equal(other.landing_speed, out.landing_speed[:1000])


def test_env_harness_and_cli_never_import_ray():
    code = (
        "import sys, softland_env, softland_env.harness, softland.cli, softland.campaign\n"
        "assert 'ray' not in sys.modules and 'optuna' not in sys.modules, 'ray imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
