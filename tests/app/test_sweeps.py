"""Multi-seed training and the hyperparameter search on Ray Tune, and the RLlib example
(softland.sweeps, examples/rllib_ppo.py).

The tests that start Ray share one local Ray session (``ray.init(num_cpus=2)``) and run a few
thousand steps each; together about 45 s on the 2-core machine.
"""

import importlib.util
import json
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from softland.sweeps import (
    iqm,
    objective,
    parse_seeds,
    stratified_bootstrap_ci,
)
from softland_env import env_params
from softland_env.scoring import rank_key

ROOT = Path(__file__).resolve().parents[2]


# -- statistics (no Ray) ---------------------------------------------------------------------------


def test_iqm_is_scipy_trimmed_mean():
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(1)
    for n in range(1, 12):
        x = rng.normal(size=(n, 3))
        assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25, axis=None), abs=1e-12)
    assert iqm([0.2, 1.0, 0.9, 0.95, 0.0]) == pytest.approx((0.2 + 0.9 + 0.95) / 3)


def test_stratified_bootstrap_interval():
    x = np.array([0.9, 1.0, 0.95, 0.7, 1.0])
    lo, hi = stratified_bootstrap_ci(x, reps=20_000)
    assert lo <= iqm(x) <= hi and 0.7 <= lo < hi <= 1.0
    assert stratified_bootstrap_ci(x, reps=20_000) == (lo, hi)  # seeded
    assert stratified_bootstrap_ci(np.full(4, 0.5), reps=1000) == (0.5, 0.5)
    # stratified: a (runs, tasks) matrix is resampled within each column, never across
    two = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    assert stratified_bootstrap_ci(two, reps=2000) == (0.5, 0.5)


def test_bootstrap_against_rliable_when_it_imports():
    try:
        from rliable import library as rly
        from rliable import metrics
    except Exception as exc:  # rliable 1.2 pins arch<8, and arch 7.2 fails to import on pandas 3
        pytest.skip(f"rliable does not import here: {type(exc).__name__}: {exc}")
    rng = np.random.default_rng(3)
    x = rng.uniform(size=(5, 3))
    np.random.seed(0)  # noqa: NPY002  (rliable draws from numpy's global generator)
    pe, ie = rly.get_interval_estimates(
        {"a": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=50_000
    )
    assert iqm(x) == pytest.approx(pe["a"][0], abs=1e-12)
    lo, hi = stratified_bootstrap_ci(x)
    assert lo == pytest.approx(ie["a"][0, 0], abs=0.01)
    assert hi == pytest.approx(ie["a"][1, 0], abs=0.01)


def test_parse_seeds():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0-2,7") == [0, 1, 2, 7] and parse_seeds("3") == [3]
    for bad in ("", "4-1", "a", "1,1", "-1"):
        with pytest.raises(ValueError):
            parse_seeds(bad)


def _random_summaries(rng, n, scales=(1.0, 3.0)):
    """``{scale: summary}`` as the harness gives them on ``n`` episodes per scale: P(success) a
    multiple of 1 / n, the fuel ratio at equal speed (sometimes inf), NaN mean when none landed."""
    out = {}
    for scale in scales:
        k = int(rng.choice([0, n, rng.integers(0, n + 1), n - 1]))
        ratio = float(rng.choice([np.inf, 1.0, rng.uniform(0.98, 1.3), 1.0 + 1e-6]))
        mean = float(rng.choice([np.nan, rng.uniform(0, 20), 0.0]))
        out[scale] = {
            "episodes": n,
            "p_success": k / n,
            "fuel_same_speed_ratio": ratio,
            "mean": mean,
        }
    return out


@pytest.mark.parametrize("n", [1, 20, 200, 1000])
def test_objective_orders_exactly_as_rank_key(n):
    """The search maximises the one ranking rule: objective(a) > objective(b) exactly when
    rank_key(a) sorts before rank_key(b), and equal objectives for equal keys."""
    rng = np.random.default_rng(n)
    pool = [_random_summaries(rng, n) for _ in range(300)]
    # ties on the first two keys, differing in fuel or mean only
    base = pool[0]
    for ratio in (1.0, 1.01, 1.5, np.inf):
        for mean in (0.5, 3.0, np.nan):
            tie = {"fuel_same_speed_ratio": ratio, "mean": mean}
            pool.append({s: {**v, **tie} for s, v in base.items()})
    keys = [rank_key(s) for s in pool]
    values = [objective(s) for s in pool]
    for i in range(len(pool)):
        assert 0.0 <= values[i] <= 1.0 + 1.0 / n
        assert values[i] == objective(pool[i], episodes=n)
        for j in range(len(pool)):
            if keys[i] < keys[j]:
                assert values[i] > values[j], (pool[i], pool[j])
            elif keys[i] == keys[j]:
                assert values[i] == values[j]
    # the value is the worst-case P(success), to within 1 / n
    for s, v in zip(pool, values, strict=True):
        worst = min(x["p_success"] for x in s.values())
        assert worst <= v < worst + 1.0 / n
    with pytest.raises(ValueError, match="episodes"):
        objective({1.0: {"p_success": 0.5, "fuel_same_speed_ratio": 1.0}})
    with pytest.raises(ValueError, match="episodes"):
        objective({1.0: {**pool[0][1.0], "episodes": n}, 3.0: {**pool[0][3.0], "episodes": n + 1}})


def test_search_scores_on_the_env_it_trains():
    """A search on SoftLandingHard-v0 scores its trials on Hard's validation sets: Hard's settings,
    Hard's dispersion (ignition delay and lag), the objective of Hard's summaries."""
    pytest.importorskip("ray.tune")
    from softland.registry import make_policy
    from softland.sweeps import _report_callback
    from softland_env import HARD_ENV_ID, HARD_PARAMS
    from softland_env.harness import ScenarioSet

    episodes = 30
    callback = _report_callback(1000, episodes, {"max_time": 60.0}, None, HARD_ENV_ID)
    scorer = callback.scorer
    assert scorer.env_id == HARD_ENV_ID
    sets = scorer.sets.sets
    assert sorted(sets) == [1.0, 3.0]
    for scale, one in sets.items():
        assert one.env_id == HARD_ENV_ID and one.split == "validation"
        assert one.params == HARD_PARAMS.replace(max_time=60.0)  # episode rules carried over
        hard = ScenarioSet(HARD_ENV_ID, episodes, "validation", dispersion_scale=scale)
        v0 = ScenarioSet("SoftLanding-v0", episodes, "validation", dispersion_scale=scale)
        assert np.array_equal(one.scenarios, hard.scenarios)
        assert not np.array_equal(one.scenarios, v0.scenarios)  # Hard draws delay and lag too
        assert np.array_equal(one.fuel_bound, hard.fuel_bound)
    assert {d["env_id"] for d in scorer.describe().values()} == {HARD_ENV_ID}
    policy = make_policy("filtered-guidance", HARD_PARAMS, env_id=HARD_ENV_ID)
    metrics = scorer(policy)
    on_hard = {s: one.evaluate(policy).summary for s, one in sets.items()}
    assert metrics["score"] == objective(on_hard)
    assert metrics["p_success"] == on_hard[1.0]["p_success"]
    assert metrics["p_success_worst"] == min(v["p_success"] for v in on_hard.values())
    # the same policy scored as the old code scored it (v0's scenarios and settings) differs
    v0_scorer = _report_callback(1000, episodes, {"max_time": 60.0}, None, "SoftLanding-v0").scorer
    v0_params = env_params("SoftLanding-v0").replace(max_time=60.0)
    assert all(one.params == v0_params for one in v0_scorer.sets.sets.values())
    assert v0_scorer(policy) != metrics


def test_tune_env_option():
    pytest.importorskip("optuna")
    from softland.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["tune", "--trials", "1", "--env", "SoftLanding-v9"])
    assert exc.value.code == 2


# -- on a local Ray cluster ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


@pytest.fixture
def tiny_recipe(tmp_path):
    """The shipped PPO recipe with a tiny net and rollout; no initial action bias, so that the
    engine is lit at random and the scores differ between seeds."""
    from agents.config import load_hyperparams

    hp = load_hyperparams("ppo")
    hp.update(n_envs=4, n_steps=256, batch_size=256, n_epochs=2, callback=[])
    hp["policy_kwargs"] = {"log_std_init": -1.0, "net_arch": {"pi": [16, 16], "vf": [16, 16]}}
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"SoftLanding-v0": hp, "SoftLandingHard-v0": hp}))
    return path


@pytest.mark.slow
def test_two_seed_tune_run_writes_report(ray_local, tiny_recipe, tmp_path, capsys):
    from softland.cli import main

    out = tmp_path / "seeds"
    common = [
        "--config",
        str(tiny_recipe),
        *shlex.split("--algo ppo --total-timesteps 2048 --eval-freq 1024 --eval-episodes 20"),
        *shlex.split("--checkpoint-freq 0 --no-progress --report-episodes 20"),
    ]
    argv = ["train", *common, "--seeds", "0-1", "--backend", "ray", "--output-dir", str(out)]
    assert main(argv) == 0
    report = json.loads((out / "seeds_report.json").read_text())
    md = (out / "seeds_report.md").read_text()
    assert report["seeds"] == [0, 1] and report["timesteps"] == [2048, 2048]
    assert report["backend"] == "ray" and "--backend ray" in report["command"]
    for key in ("p_soft_2", "fuel_same_speed_ratio", "fuel_bound_ratio"):
        for scale in ("x1", "x2", "x3"):
            a = report["aggregate"][f"{key}_{scale}"]
            assert len(a["values"]) == 2
            if a["iqm"] is not None:
                assert a["ci95"][0] <= a["iqm"] <= a["ci95"][1]
    assert "P(Vk <= 2 m/s) x3" in md and "IQM" in md
    for seed in (0, 1):
        run = json.loads((out / f"seed_{seed}" / "run.json").read_text())
        assert run["seed"] == seed and run["torch_threads"] == 1
        assert (out / f"seed_{seed}" / "best_model.zip").is_file()
    # deterministic: seed 1 trained again here, without Ray, scores the same, number for number
    local = tmp_path / "local"
    argv = ["train", *common, "--seeds", "1", "--output-dir", str(local)]
    assert main(argv) == 0
    again = json.loads((local / "seeds_report.json").read_text())
    assert again["per_seed"][0]["scores"] == report["per_seed"][1]["scores"]
    # seeds trained by separate commands into one folder: --report-only scores them from disk
    shutil.rmtree(out / "seed_1")
    shutil.copytree(local / "seed_1", out / "seed_1")
    (out / "seeds_report.json").unlink()
    argv = ["train", *common, "--seeds", "0-1", "--report-only", "--output-dir", str(out)]
    assert main(argv) == 0
    merged = json.loads((out / "seeds_report.json").read_text())
    assert merged["backend"] == "scored from disk" and merged["seeds"] == [0, 1]
    assert [r["scores"] for r in merged["per_seed"]] == [r["scores"] for r in report["per_seed"]]
    assert "time_to_solve_s" in merged["aggregate"]
    argv = ["train", *common, "--seeds", "0-2", "--report-only", "--output-dir", str(out)]
    assert main(argv) == 2  # seed 2 was never trained: a clear error, no report


@pytest.mark.slow
def test_optuna_search_resumes_from_its_sqlite_file(ray_local, tiny_recipe, tmp_path, capsys):
    from softland.cli import main

    study = tmp_path / "study.db"
    argv = [
        *shlex.split("tune --algo ppo --trials 1 --timesteps 2048 --eval-freq 1024"),
        *shlex.split("--eval-episodes 20 --sampler-seed 0 --config"),
        str(tiny_recipe),
        "--study-file",
        str(study),
        "--output-dir",
        str(tmp_path / "tune"),
    ]
    assert main(argv) == 0
    first = json.loads((tmp_path / "tune" / "tune_report.json").read_text())
    assert study.is_file() and first["trials_before"] == 0 and first["trials_after"] == 1
    assert first["errors"] == [] and first["best"] is not None
    assert all(t["intermediate"] for t in first["trials"])  # the validation scores on the way
    assert main(argv) == 0  # the same study file: the study goes on
    second = json.loads((tmp_path / "tune" / "tune_report.json").read_text())
    assert second["trials_before"] == 1 and second["trials_after"] == 2
    assert [t["number"] for t in second["trials"]] == [0, 1]
    params = [tuple(sorted(t["params"].items())) for t in second["trials"]]
    assert len(set(params)) == 2  # the resumed study draws new suggestions, not the same again
    assert (tmp_path / "tune" / "best.yml").is_file()
    assert "1 -> 2 trials" in capsys.readouterr().out


@pytest.mark.slow
def test_search_on_hard_trains_and_scores_on_hard(ray_local, tiny_recipe, tmp_path):
    from softland.cli import main

    out = tmp_path / "tune-hard"
    argv = [
        *shlex.split("tune --algo ppo --env SoftLandingHard-v0 --trials 1 --timesteps 1024"),
        *shlex.split("--eval-freq 1024 --eval-episodes 10 --sampler-seed 0 --config"),
        str(tiny_recipe),
        "--output-dir",
        str(out),
    ]
    assert main(argv) == 0
    report = json.loads((out / "tune_report.json").read_text())
    assert report["errors"] == [] and report["env"] == "SoftLandingHard-v0"
    assert report["study"] == "ppo-SoftLandingHard-v0"
    assert {s["env_id"] for s in report["evaluation"].values()} == {"SoftLandingHard-v0"}
    (trial,) = report["trials"]
    assert trial["state"] == "COMPLETE" and 0.0 <= trial["value"] <= 1.1
    (this,) = report["this_run"]
    assert this["score"] == trial["value"] and this["timesteps"] == 1024
    (run,) = list((out / "trials").iterdir())
    # the trial trained on Hard (its config.yml is keyed by the env it trained on)
    assert list(yaml.safe_load((run / "config.yml").read_text())) == ["SoftLandingHard-v0"]
    assert "SoftLandingHard-v0" in yaml.safe_load((out / "best.yml").read_text())


@pytest.mark.slow
def test_rllib_example_smoke(ray_local):
    pytest.importorskip("ray.rllib")
    spec = importlib.util.spec_from_file_location("rllib_ppo", ROOT / "examples" / "rllib_ppo.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = example.run(
        4096,
        envs_per_runner=8,
        env_runners=0,
        eval_episodes=20,
        train_batch=2048,
        minibatch=256,
        epochs=1,
        hidden=(16, 16),
    )
    assert out["steps"] >= 4096 and out["iterations"] == 2
    assert out["vector_env"] == "SoftLandingVectorEnv"  # the env's own vector env, not Sync
    assert out["validation"]["episodes"] == 20


def test_jax_merge_refuses_parts_trained_with_different_settings(tmp_path):
    """softland train --backend jax --merge pools seeds of one recipe: a part trained with
    another setting is refused, naming it; the output folder and device count may differ, and
    an argument an older report lacks counts as its default."""
    from softland.jax_train import check_same_settings

    base = {"env": "SoftLandingPlanar-v0", "total_steps": 24_000_000, "frame_stack": 4}
    a = {"train_args": {**base, "output_dir": "runs/a", "success_bonus": 10.0}}
    b = {"train_args": {**base, "output_dir": "runs/b", "cpu_devices": 1, "success_bonus": 10.0}}
    check_same_settings(["runs/a", "runs/b"], [a, b])
    old = {"train_args": {**base, "output_dir": "runs/old"}}  # before --success-bonus existed
    check_same_settings(
        ["runs/old", "runs/c"], [old, {"train_args": {**base, "success_bonus": 0.0}}]
    )
    with pytest.raises(ValueError, match="success_bonus: 10.0 vs 0.0"):
        check_same_settings(["runs/a", "runs/old"], [a, old])


def test_a_merged_jax_report_says_its_seeds_ran_in_several_programs():
    """The pooled report's rate is its parts' rates added: it must not read as one program's."""
    from softland.jax_train import format_report

    reports = Path(__file__).resolve().parents[2] / "docs" / "reports"
    merged = json.loads((reports / "ppo-jax-planar-sb10m08x8.seeds_report.json").read_text())
    part = json.loads((reports / "ppo-jax-planar-sb10m08-s2-7.seeds_report.json").read_text())
    text = format_report(merged)
    assert "the 8 seeds in 2 programs pooled by --merge: their rates added" in text
    assert "in one program:" not in text
    assert "- all 6 seeds in one program:" in format_report(part)
