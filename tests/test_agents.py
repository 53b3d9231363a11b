"""Tests of agents/: short real training runs (PPO, SAC), save/reload, resume, shipped agents, load() errors."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

import agents  # noqa: E402
from agents import train as T  # noqa: E402
from softland_env.harness import evaluate, make_scenarios, wilson_interval  # noqa: E402

torch.set_num_threads(1)  # 2 threads on 2 cores are much slower for these nets

TINY_PPO = {
    "n_envs": 4, "policy": "MlpPolicy", "n_steps": 128, "batch_size": 128, "n_epochs": 2,
    "gamma": 0.999, "policy_kwargs": "dict(log_std_init=-1.0, net_arch=[16, 16])",
    "env_wrapper": "agents.wrappers.StayLit",
    "callback": [{"agents.callbacks.InitialActionBias": {"bias": -1.0}}],
    "env_kwargs": {"dispersion_scale": 2.0},
}
TINY_SAC = {
    "n_envs": 4, "policy": "MlpPolicy", "learning_starts": 200, "batch_size": 64,
    "buffer_size": 5000, "train_freq": 4, "gradient_steps": 1,
    "policy_kwargs": "dict(net_arch=[16, 16])", "env_wrapper": "agents.wrappers.StayLit",
}


def _obs_batch(n: int = 64) -> np.ndarray:
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 1.0, size=(n, 7)).astype(np.float32)
    obs[: n // 2, 3] = 0.0  # half unlit, to exercise the StayLit transform both ways
    return obs


@pytest.mark.parametrize("algo,config,steps", [("ppo", TINY_PPO, 1024), ("sac", TINY_SAC, 800)])
def test_short_training_saves_reloads_and_resumes(tmp_path: Path, algo, config, steps) -> None:
    out = tmp_path / algo
    final = T.train(algo, config=config, total_timesteps=steps // 2, seed=1, output_dir=out,
                    eval_freq=steps // 4, eval_episodes=10, checkpoint_freq=steps // 2,
                    progress_bar=False)
    assert final.is_file() and (out / "best_model.zip").is_file()
    assert len((out / "evaluations.jsonl").read_text().splitlines()) >= 2
    assert list((out / "tb").rglob("events.out.tfevents*")), "no TensorBoard log"
    ckpt = T.last_checkpoint(out / "checkpoints")
    assert ckpt is not None and ckpt[1] == steps // 2
    if algo == "sac":
        assert list((out / "checkpoints").glob("*replay_buffer*.pkl"))
    # same actions after a save / reload round trip
    obs = _obs_batch()
    first = agents.load(final, algo=algo)
    a1, _ = first.predict(obs, deterministic=True)
    first.model.save(tmp_path / "again.zip")
    a2, _ = agents.load(tmp_path / "again.zip").predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    agents.load(ckpt[0], algo=algo)  # the checkpoint loads too
    assert np.all(a1[obs[:, 3] > 0] > 0), "StayLit: a lit engine is never commanded off"
    # resume continues to the new total
    T.train(algo, config=config, total_timesteps=steps, seed=1, output_dir=out, resume=True,
            eval_freq=0, checkpoint_freq=0, progress_bar=False)
    run = json.loads((out / "run.json").read_text())
    assert run["resumed"] and run["num_timesteps"] >= steps


def test_main_cli_parses(tmp_path: Path, monkeypatch) -> None:
    seen = {}
    monkeypatch.setattr(T, "train", lambda algo, **kw: seen.update(algo=algo, **kw) or tmp_path)
    assert T.main(["--algo", "sac", "--total-timesteps", "5", "--seed", "3", "--n-envs", "2",
                   "--output-dir", str(tmp_path), "--resume", "--no-progress"]) == 0
    assert seen["algo"] == "sac" and seen["total_timesteps"] == 5 and seen["resume"]
    assert seen["progress_bar"] is False and seen["n_envs"] == 2


def test_hyperparameter_files_are_rl_zoo_format() -> None:
    for algo in ("ppo", "sac"):
        hp = T.load_hyperparams(algo)
        settings = T.split_hyperparams(algo, hp)
        assert settings["n_envs"] >= 1 and settings["n_timesteps"] > 0
        assert isinstance(hp["policy_kwargs"], str)  # rl-zoo3 evaluates it as Python


# -- shipped agents ------------------------------------------------------------------------------

SUBSET = 200
Z = 3.29  # 99.9 % two-sided: several figures x agents are checked, keep false alarms rare


def _within_rate(card_rate: float, k: int, n: int) -> bool:
    lo, hi = wilson_interval(k, n, z=Z)
    # the subset is part of the card's 1000 episodes, so a perfect card must give a perfect subset
    return (k == n) if card_rate == 1.0 else (lo - 1e-12 <= card_rate <= hi + 1e-12)


def _within_mean(card_mean: float, card_std: float, x: np.ndarray, population: int = 1000) -> bool:
    # sampling without replacement from the card's 1000 episodes: finite-population correction
    se = card_std / math.sqrt(x.size) * math.sqrt((population - x.size) / (population - 1))
    return abs(float(np.mean(x)) - card_mean) <= Z * se + 1e-9


@pytest.mark.parametrize("name", agents.available())
def test_shipped_agent_reaches_its_card(name: str) -> None:
    from baselines.programme import fuel_bound
    from softland_env.config import StageParameters

    card = agents.model_card(name)
    policy = agents.load(name)
    for scale, fig in card["test_set"]["by_dispersion_scale"].items():
        scenarios = make_scenarios(1000, split="test", dispersion_scale=float(scale))[:SUBSET]
        bound, _ = fuel_bound(StageParameters(), scenarios)
        res = evaluate(policy, scenarios, fuel_bound=bound)
        vk, fuel = res.records["landing_speed"], res.records["fuel_used"]
        for thr, key in ((2.0, "p_soft_2"), (6.0, "p_soft_6")):
            k = int(np.sum(vk <= thr))
            assert _within_rate(fig[key], k, SUBSET), (name, scale, key, fig[key], k)
        assert _within_mean(fig["mean"], fig["std"], vk[np.isfinite(vk)]), (name, scale, "mean")
        assert _within_mean(fig["fuel_mean"], fig["fuel_std"], fuel), (name, scale, "fuel")
        assert _within_mean(fig["fuel_bound_ratio"], fig["fuel_bound_ratio_std"], fuel / bound), (
            name, scale, "fuel_bound_ratio")


def test_available_lists_shipped_agents() -> None:
    assert set(agents.available()) >= {"ppo", "sac"}


# -- load() errors -------------------------------------------------------------------------------


def test_load_unknown_name() -> None:
    with pytest.raises(ValueError, match="unknown agent"):
        agents.load("dqn")


def test_load_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        agents.load(tmp_path / "nope.zip")


def test_load_truncated_zip(tmp_path: Path) -> None:
    data = (agents.PRETRAINED_DIR / "ppo.zip").read_bytes()
    bad = tmp_path / "truncated.zip"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        agents.load(bad)


def test_load_corrupt_member(tmp_path: Path) -> None:
    src = agents.PRETRAINED_DIR / "ppo.zip"
    bad = tmp_path / "corrupt.zip"
    with zipfile.ZipFile(src) as zin:
        info = zin.getinfo("policy.pth")
    data = bytearray(src.read_bytes())
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for i in range(start + 10, start + 40):  # flip bytes inside the member: its CRC fails
        data[i] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt"):
        agents.load(bad)


def test_load_not_an_sb3_zip(tmp_path: Path) -> None:
    bad = tmp_path / "other.zip"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="not a complete Stable-Baselines3 model"):
        agents.load(bad)


def test_load_other_algorithm() -> None:
    with pytest.raises(ValueError, match="SAC model, not PPO"):
        agents.load(agents.PRETRAINED_DIR / "sac.zip", algo="ppo")
    with pytest.raises(ValueError, match="PPO model, not SAC"):
        agents.load(agents.PRETRAINED_DIR / "ppo.zip", algo="sac")


def test_resume_skips_a_truncated_checkpoint(tmp_path):
    from agents.train import CHECKPOINT_PREFIX, last_checkpoint

    good = tmp_path / f"{CHECKPOINT_PREFIX}_100_steps.zip"
    import zipfile

    with zipfile.ZipFile(good, "w") as zf:
        zf.writestr("data", "{}")
    bad = tmp_path / f"{CHECKPOINT_PREFIX}_200_steps.zip"
    bad.write_bytes(good.read_bytes()[:20])  # interrupted mid-save
    assert last_checkpoint(tmp_path) == (good, 100)
    bad.unlink()
    good.unlink()
    assert last_checkpoint(tmp_path) is None


def test_lit_throttle_maps_the_whole_range_once_lit() -> None:
    from agents.wrappers import lit_throttle, stay_lit

    obs = np.zeros((4, 7), dtype=np.float32)
    obs[2:, 3] = 0.6  # engine burning in rows 2, 3
    acts = np.array([[-1.0], [0.5], [-1.0], [0.0]], dtype=np.float32)
    np.testing.assert_allclose(lit_throttle(obs, acts)[:, 0], [-1.0, 0.5, 1e-6, 0.5])
    np.testing.assert_allclose(stay_lit(obs, acts)[:, 0], [-1.0, 0.5, 1e-6, 1e-6])
