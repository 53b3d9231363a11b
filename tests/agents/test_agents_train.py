"""agents.train and agents.bc: short real training runs (PPO, SAC, DAgger), save/reload, resume."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

import agents
from agents import bc as B
from agents import train as T
from agents.evaluation import record_rank
from agents.policy import saved_action_transform
from softland_env import ENV_ID, scoring

TINY_PPO = {
    "n_envs": 4,
    "policy": "MlpPolicy",
    "n_steps": 128,
    "batch_size": 128,
    "n_epochs": 2,
    "gamma": 0.999,
    "policy_kwargs": {"log_std_init": -1.0, "net_arch": [16, 16]},
    "env_wrapper": "agents.wrappers.StayLit",
    "callback": [{"agents.callbacks.InitialActionBias": {"bias": -1.0}}],
    "env_kwargs": {"dispersion_scale": 2.0},
}
TINY_SAC = {
    "n_envs": 4,
    "policy": "MlpPolicy",
    "learning_starts": 200,
    "batch_size": 64,
    "buffer_size": 5000,
    "train_freq": 4,
    "gradient_steps": 1,
    "policy_kwargs": {"net_arch": [16, 16]},
    "env_wrapper": "agents.wrappers.StayLit",
}


def _obs_batch(n: int = 64) -> np.ndarray:
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 1.0, size=(n, 7)).astype(np.float32)
    obs[: n // 2, 3] = 0.0  # half unlit, to exercise the StayLit transform both ways
    return obs


def _read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _assert_best_is_first_minimum_of_rank_key(out: Path) -> None:
    """best.json is the first selectable evaluation with the lowest rank over its scales."""
    evals = [e for e in _read_jsonl(out / "evaluations.jsonl") if e.get("selectable", True)]
    best = json.loads((out / "best.json").read_text())
    first_min = min(evals, key=record_rank)  # min() keeps the first of equal keys
    for key in ("timesteps", "round"):
        assert best.get(key) == first_min.get(key)
    assert set(best["by_scale"]) == {"1", "3"}  # x1 and x3 (agents.train.EVAL_SCALES)
    for scale, figures in first_min["by_scale"].items():
        assert best["by_scale"][scale] == pytest.approx(figures, nan_ok=True)
    by_scale = {float(k): v for k, v in best["by_scale"].items()}
    assert best["rank"] == pytest.approx(list(scoring.rank_key(by_scale)), nan_ok=True)


def test_model_selection_uses_the_env_layers_rank_key() -> None:
    assert not hasattr(T, "rank_key") or T.rank_key is scoring.rank_key
    assert not hasattr(B, "rank_key") or B.rank_key is scoring.rank_key


@pytest.mark.slow
@pytest.mark.parametrize("algo,config,steps", [("ppo", TINY_PPO, 1024), ("sac", TINY_SAC, 800)])
def test_short_training_saves_reloads_and_resumes(tmp_path: Path, algo, config, steps) -> None:
    out = tmp_path / algo
    if algo == "ppo":  # through the command line and a YAML file
        path = tmp_path / "tiny.yml"
        path.write_text(yaml.safe_dump({ENV_ID: config}))
        assert (
            T.main(
                [
                    "--algo",
                    algo,
                    "--config",
                    str(path),
                    "--total-timesteps",
                    str(steps // 2),
                    "--seed",
                    "1",
                    "--output-dir",
                    str(out),
                    "--eval-freq",
                    str(steps // 4),
                    "--eval-episodes",
                    "10",
                    "--checkpoint-freq",
                    str(steps // 2),
                    "--no-progress",
                ]
            )
            == 0
        )
        final = out / "final_model.zip"
    else:  # through the Python API and a mapping
        final = T.train(
            T.TrainArgs(
                algo=algo,
                config=config,
                total_timesteps=steps // 2,
                seed=1,
                output_dir=out,
                eval_freq=steps // 4,
                eval_episodes=10,
                checkpoint_freq=steps // 2,
                progress=False,
            )
        )
    assert final.is_file() and (out / "best_model.zip").is_file()
    assert len((out / "evaluations.jsonl").read_text().splitlines()) >= 2
    _assert_best_is_first_minimum_of_rank_key(out)
    assert list((out / "tb").rglob("events.out.tfevents*")), "no TensorBoard log"
    ckpt = T.last_checkpoint(out / "checkpoints")
    assert ckpt is not None and ckpt[1] == steps // 2
    if algo == "sac":
        assert list((out / "checkpoints").glob("*replay_buffer*.pkl"))
    # every zip records the transform of its training wrapper
    for zip_path in (final, out / "best_model.zip", ckpt[0]):
        assert saved_action_transform(zip_path) == "stay_lit", zip_path
    written = yaml.safe_load((out / "config.yml").read_text())[ENV_ID]
    assert written["policy_kwargs"] == config["policy_kwargs"]
    # same actions after a save / reload round trip
    obs = _obs_batch()
    first = agents.load(final, algo=algo)
    assert first.action_transform == "stay_lit" and not hasattr(first.model, "action_transform")
    a1, _ = first.predict(obs, deterministic=True)
    first.save(tmp_path / "again.zip")
    a2, _ = agents.load(tmp_path / "again.zip").predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    agents.load(ckpt[0], algo=algo)  # the checkpoint loads too
    assert np.all(a1[obs[:, 3] > 0] > 0), "StayLit: a lit engine is never commanded off"
    # resume continues to the new total
    T.train(
        T.TrainArgs(
            algo=algo,
            config=config,
            total_timesteps=steps,
            seed=1,
            output_dir=out,
            resume=True,
            eval_freq=0,
            checkpoint_freq=0,
            progress=False,
        )
    )
    run = json.loads((out / "run.json").read_text())
    assert run["resumed"] and run["num_timesteps"] >= steps
    assert saved_action_transform(final) == "stay_lit"


@pytest.mark.slow
def test_short_imitation_run(tmp_path: Path) -> None:
    args = B.ImitateArgs(
        algo="ppo",
        config=TINY_PPO,
        output_dir=tmp_path / "bc",
        episodes=20,
        dagger_rounds=1,
        epochs=1,
        eval_episodes=20,
    )
    best = B.imitate(args)
    out = tmp_path / "bc"
    assert best == out / "best_model.zip" and (out / "final_model.zip").is_file()
    assert len(_read_jsonl(out / "evaluations.jsonl")) == 2
    _assert_best_is_first_minimum_of_rank_key(out)
    policy = agents.load(best, algo="ppo")
    assert policy.action_transform == B.ACTION_TRANSFORM == "stay_lit"
    run = json.loads((out / "run.json").read_text())
    assert run["method"] == "dagger-from-guidance" and run["dagger_rounds"] == 1
    assert math.isfinite(_read_jsonl(out / "evaluations.jsonl")[-1]["loss"])


def test_imitation_cli_is_the_dataclass() -> None:
    from agents.dataclass_cli import parse

    args = parse(
        B.ImitateArgs,
        ["--algo", "sac", "--episodes", "5", "--dagger-rounds", "0", "--dispersion-scale", "1.5"],
    )
    assert args == B.ImitateArgs(algo="sac", episodes=5, dagger_rounds=0, dispersion_scale=1.5)
    assert args.run_dir == Path("runs/bc_sac")
    with pytest.raises(SystemExit):
        parse(B.ImitateArgs, ["--rounds", "3"])


def test_imitation_teacher_is_any_classical_guidance() -> None:
    assert B.teacher_for("SoftLanding-v0").name == "guidance"
    assert B.teacher_for("SoftLandingHard-v0").name == "filtered-guidance"
    two = B.teacher_for("SoftLanding-v0", "two-phase-guidance", switch_margin=0.97)
    assert two.name == "two-phase-guidance" and two.switch_margin == 0.97
    hard = B.teacher_for("SoftLandingHard-v0", "two-phase-filtered-guidance")
    assert hard.switch_margin > 0 and hard.delay_cycles >= 1
    with pytest.raises(ValueError, match="unknown classical policy .lqr."):
        B.teacher_for("SoftLanding-v0", "lqr")
    with pytest.raises(ValueError, match="teacher must be one of"):
        B.ImitateArgs(teacher="bang-bang")
    with pytest.raises(ValueError, match="switch_margin"):
        B.teacher_for("SoftLanding-v0", "guidance", switch_margin=2.0)
    later = B.teacher_for("SoftLanding-v0", ignition_margin=0.94)
    assert later.name == "guidance" and later.ignition_margin == 0.94
    with pytest.raises(ValueError, match="ignition_margin"):
        B.teacher_for("SoftLandingHard-v0", ignition_margin=0.0)


def test_resume_skips_a_truncated_checkpoint(tmp_path: Path) -> None:
    good = tmp_path / f"{T.CHECKPOINT_PREFIX}_100_steps.zip"
    with zipfile.ZipFile(good, "w") as zf:
        zf.writestr("data", "{}")
    bad = tmp_path / f"{T.CHECKPOINT_PREFIX}_200_steps.zip"
    bad.write_bytes(good.read_bytes()[:20])  # interrupted mid-save
    assert T.last_checkpoint(tmp_path) == (good, 100)
    bad.unlink()
    good.unlink()
    assert T.last_checkpoint(tmp_path) is None


@pytest.mark.slow
def test_a_resumed_sac_learns_from_n_step_returns(tmp_path: Path) -> None:
    """A SAC run with n_steps > 1 resumes with an n-step replay buffer of its own n and gamma
    (SB3 saves replay_buffer_class and replay_buffer_kwargs, and the checkpoint's pickled buffer
    keeps both), without SB3's warning that n_steps is ignored."""
    import warnings

    import torch
    from stable_baselines3.common.buffers import NStepReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback

    config = {**TINY_SAC, "learning_starts": 64, "n_steps": 4, "gamma": 0.98}
    common = dict(algo="sac", config=config, seed=3, output_dir=tmp_path / "sac")
    common.update(eval_freq=0, progress=False)
    T.train(T.TrainArgs(total_timesteps=256, checkpoint_freq=128, **common))

    class Buffer(BaseCallback):
        def _on_training_start(self) -> None:
            buffer = self.model.replay_buffer
            self.seen = (type(buffer), buffer.n_steps, buffer.gamma, buffer.pos)
            self.discounts = buffer.sample(256).discounts

        def _on_step(self) -> bool:
            return True

    seen = Buffer()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        T.train(T.TrainArgs(total_timesteps=384, resume=True, checkpoint_freq=0, **common), [seen])
    assert not [w for w in caught if "n_steps" in str(w.message)], [str(w.message) for w in caught]
    kind, n, gamma, pos = seen.seen
    assert kind is NStepReplayBuffer and (n, gamma) == (4, 0.98)
    # the checkpoint's transitions, not an empty buffer (SB3's callback saves it at step 256
    # before that step's transition is stored)
    assert pos == 256 // config["n_envs"] - 1
    # the sampled targets discount by gamma ** (steps to the episode's end, at most n)
    allowed = torch.tensor([0.98**k for k in range(1, 5)])
    assert ((seen.discounts - allowed[None, :]).abs().min(dim=1).values < 1e-6).all()
    assert float(seen.discounts.min()) < 0.98  # n-step returns, not one-step ones
    run = json.loads((tmp_path / "sac" / "run.json").read_text())
    assert run["resumed"] and run["num_timesteps"] >= 384


def test_a_model_whose_buffer_lost_its_n_step_returns_is_refused(tmp_path: Path) -> None:
    from stable_baselines3 import SAC

    from agents.algorithms import check_n_step_returns
    from softland_env.sb3_vec import SoftLandingVecEnv

    env = SoftLandingVecEnv(1, seed=0)
    SAC("MlpPolicy", env, buffer_size=100, seed=0).save_replay_buffer(tmp_path / "one_step.pkl")
    model = SAC("MlpPolicy", env, buffer_size=100, n_steps=3, gamma=0.9, seed=0)
    check_n_step_returns(model)
    model.load_replay_buffer(tmp_path / "one_step.pkl")
    with pytest.raises(RuntimeError, match="would not learn from n-step returns"):
        check_n_step_returns(model)


def test_engine_started_reads_the_throttle_and_the_ignition_left():
    # what a classical DAgger teacher is told where a student flies: lit once it burns or once
    # its one ignition is spent (a burn-out leaves the throttle at 0)
    slots = B.observation_slots(7)
    obs = np.zeros((3, 7), dtype=np.float32)
    obs[:, slots["ignitions_left"]] = 1.0
    obs[1, slots["throttle"]] = 0.6
    obs[2, slots["ignitions_left"]] = 0.0
    np.testing.assert_array_equal(B.engine_started(obs), [False, True, True])
