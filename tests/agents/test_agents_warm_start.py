"""Warm starts (imitation, then RL), frame stacking at inference, and the pieces around them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents import wrappers as W
from agents.callbacks import FreezeActor, actor_parameters
from agents.make_card import median_seed
from agents.policy import frame_stack_of, stack_frames
from agents.train import TrainArgs, regularize_towards_start, time_to_solve, train
from softland_env import HARD_ENV_ID
from softland_env.harness import evaluate, make_scenarios

torch.set_num_threads(1)


def _obs(n: int, rng: np.random.Generator) -> np.ndarray:
    obs = rng.uniform(0.0, 1.0, (n, 7)).astype(np.float32)
    obs[:, 3] = np.where(rng.uniform(size=n) < 0.5, 0.0, rng.uniform(0.6, 1.0, n))
    obs[:, 5] = rng.integers(0, 2, n)  # ignitions left: 1 before the command, 0 after
    return obs


@pytest.mark.parametrize("transform", ["stay_lit", "lit_throttle", "started_throttle"])
def test_policy_action_is_the_inverse_of_the_transform(transform: str) -> None:
    """An imitation label, flown through the transform, gives the teacher's env action back."""
    rng = np.random.default_rng(0)
    obs = _obs(500, rng)
    started = (obs[:, 5] < 1) | (obs[:, 3] > 0)
    lit = obs[:, 3] > 0
    mapped = {"stay_lit": lit, "lit_throttle": lit, "started_throttle": started}[transform]
    # teacher actions: a throttle in (0, 1] where the transform maps, off (-1) or on elsewhere
    env_actions = np.where(
        mapped, rng.uniform(1e-6, 1.0, 500), rng.choice([-1.0, 0.5], 500)
    ).astype(np.float32)[:, None]
    label = W.policy_action(obs, env_actions, transform)
    np.testing.assert_allclose(W.TRANSFORMS[transform](obs, label), env_actions, atol=1e-6)
    with pytest.raises(ValueError, match="unknown action transform"):
        W.policy_action(obs, env_actions, "nope")


def test_started_throttle_keeps_an_ignition_alive_through_the_delay() -> None:
    """During the ignition delay the flow reads 0 but an ignition was used: no abort."""
    obs = np.zeros((1, 7), dtype=np.float32)
    obs[0, 5] = 0.0  # ignition commanded
    act = np.array([[-1.0]], dtype=np.float32)
    assert W.lit_throttle(obs, act)[0, 0] == -1.0  # keyed on the flow: this would abort
    assert W.started_throttle(obs, act)[0, 0] > 0  # keyed on the ignitions left: minimum flow


def test_stack_frames_is_vecframestack() -> None:
    """Inference rebuilds exactly the stack that SB3's VecFrameStack fed the model in training,
    across autoresets."""
    from stable_baselines3.common.vec_env import VecFrameStack

    from softland_env.sb3_vec import SoftLandingVecEnv

    venv = VecFrameStack(SoftLandingVecEnv(3, seed=1, params=agents_hard_params()), 4)
    stacked = venv.reset()
    ours = stack_frames(None, stacked[:, -7:], np.ones(3, bool), 4)
    np.testing.assert_array_equal(ours, stacked)
    rng = np.random.default_rng(2)
    resets = 0
    for _ in range(600):
        actions = rng.uniform(-0.2, 1.0, (3, 1)).astype(np.float32)
        stacked, _, dones, _ = venv.step(actions)
        ours = stack_frames(ours, stacked[:, -7:], dones, 4)
        np.testing.assert_array_equal(ours, stacked)
        resets += int(dones.sum())
    assert resets > 0  # the autoreset branch was exercised


def agents_hard_params():
    from softland_env import env_params

    return env_params(HARD_ENV_ID)


def test_freeze_actor_trains_the_critic_only() -> None:
    from stable_baselines3 import PPO

    from softland_env.sb3_vec import SoftLandingVecEnv

    model = PPO(
        "MlpPolicy",
        SoftLandingVecEnv(2, seed=0),
        n_steps=64,
        batch_size=64,
        n_epochs=2,
        seed=0,
        policy_kwargs={"net_arch": {"pi": [8], "vf": [8]}},
    )
    actor = [p.detach().clone() for p in actor_parameters(model.policy)]
    critic = [p.detach().clone() for p in model.policy.value_net.parameters()]
    model.learn(256, callback=FreezeActor(10_000))
    assert all(
        torch.equal(a, p) for a, p in zip(actor, actor_parameters(model.policy), strict=True)
    )
    after = list(model.policy.value_net.parameters())
    assert not all(torch.equal(c, p) for c, p in zip(critic, after, strict=True))
    assert all(p.requires_grad for p in actor_parameters(model.policy))  # left trainable
    with pytest.raises(ValueError, match="steps must be an integer >= 0"):
        FreezeActor(-1)


def test_behavior_penalty_is_added_to_the_actor_loss_only() -> None:
    """SAC's actor.action_log_prob gains weight * |mu - mu_start|^2 / ent_coef where gradients
    flow (the actor loss), nothing under no_grad (the critics' targets)."""
    from stable_baselines3 import SAC

    from softland_env.sb3_vec import SoftLandingVecEnv

    model = SAC("MlpPolicy", SoftLandingVecEnv(1, seed=0), ent_coef=0.01, seed=0)
    obs = torch.as_tensor(_obs(64, np.random.default_rng(3)))
    regularize_towards_start(model, 2.0)
    torch.manual_seed(5)
    with torch.no_grad():  # at the start the mean is the reference: no penalty
        for p in model.actor.mu.parameters():
            p.add_(0.05)
    torch.manual_seed(5)
    with torch.no_grad():
        plain_actions, plain_logp = model.actor.action_log_prob(obs)
        mu = model.actor(obs, deterministic=True)
    torch.manual_seed(5)
    actions, logp = model.actor.action_log_prob(obs)
    torch.testing.assert_close(actions, plain_actions)
    assert logp.requires_grad
    # reference: the start's mean action (mu before the shift)
    for p in model.actor.mu.parameters():
        p.data.sub_(0.05)
    with torch.no_grad():
        reference = model.actor(obs, deterministic=True)
    expected = plain_logp + 2.0 * ((mu - reference) ** 2).sum(-1) / 0.01
    torch.testing.assert_close(logp.detach(), expected)
    assert float((logp.detach() - plain_logp).min()) > 0


def test_time_to_solve_reads_both_phases(tmp_path: Path) -> None:
    (tmp_path / "imitation").mkdir()

    def line(wall: float, p1: float, steps=None) -> str:
        rec = {"wall_s": wall, "timesteps": steps, "by_scale": {"1": {"p_soft_2": p1}}}
        return json.dumps(rec) + "\n"

    (tmp_path / "imitation" / "evaluations.jsonl").write_text(line(3.0, 0.2) + line(7.0, 0.95))
    (tmp_path / "evaluations.jsonl").write_text(line(30.0, 0.98, 50) + line(41.0, 0.995, 100))
    assert time_to_solve(tmp_path) == {"wall_s": 41.0, "timesteps": 100, "phase": "rl"}
    assert time_to_solve(tmp_path, threshold=0.9) == {
        "wall_s": 7.0,
        "timesteps": None,
        "phase": "imitation",
    }
    assert time_to_solve(tmp_path, threshold=0.999) is None


def test_median_seed_by_the_rank_rule() -> None:
    def seed(s: int, worst: float, fuel: float) -> dict:
        x1 = {"p_soft_2": 1.0, "fuel_same_speed_ratio": fuel, "mean": 0.5}
        x3 = {"p_soft_2": worst, "fuel_same_speed_ratio": fuel, "mean": 0.5}
        return {"seed": s, "scores": {"x1": x1, "x3": x3}}

    report = {
        "per_seed": [
            seed(0, 0.99, 1.02),
            seed(1, 1.0, 1.03),
            seed(2, 0.5, 1.00),
            seed(3, 1.0, 1.01),
            seed(4, 0.99, 1.01),
        ]
    }
    chosen, order = median_seed(report)
    assert order == [3, 1, 4, 0, 2]  # safety first, then fuel
    assert chosen["seed"] == 4


@pytest.mark.slow
def test_warm_started_frame_stacked_run_on_hard(tmp_path: Path) -> None:
    """A real, tiny warm-started run on the Hard tier: imitation of filtered-guidance with 2
    stacked frames, critic-only PPO steps, a saved model that agents.load flies on the plain
    env with its stack rebuilt."""
    config = {
        "n_envs": 2,
        "policy": "MlpPolicy",
        "frame_stack": 2,
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "policy_kwargs": {"log_std_init": -2.0, "net_arch": {"pi": [16], "vf": [16]}},
        "env_wrapper": "agents.wrappers.StartedThrottle",
        "warm_start": {
            "imitation": {"episodes": 20, "dagger_rounds": 1, "epochs": 1, "eval_episodes": 20},
            "freeze_actor_steps": 128,
        },
    }
    out = tmp_path / "run"
    train(
        TrainArgs(
            algo="ppo",
            env=HARD_ENV_ID,
            config=config,
            total_timesteps=384,
            eval_freq=128,
            eval_episodes=20,
            checkpoint_freq=0,
            output_dir=str(out),
            progress=False,
        )
    )
    run = json.loads((out / "run.json").read_text())
    assert run["env"] == HARD_ENV_ID and run["imitation_wall_time_s"] > 0
    assert json.loads((out / "imitation" / "run.json").read_text())["method"] == (
        "dagger-from-filtered-guidance"
    )
    records = [json.loads(x) for x in (out / "evaluations.jsonl").read_text().splitlines()]
    assert records and set(records[0]["by_scale"]) == {"1", "3"}
    assert records[0]["wall_s"] >= run["imitation_wall_time_s"]
    # the frozen actor's evaluations (the imitation itself) are never the shipped model
    assert [r["selectable"] for r in records] == [r["timesteps"] > 128 for r in records]
    assert not records[0]["selectable"] and any(r["selectable"] for r in records)
    assert json.loads((out / "best.json").read_text())["timesteps"] > 128
    policy = agents.load(out / "best_model.zip")
    assert policy.frame_stack == 2 and frame_stack_of(policy.model) == 2
    assert policy.action_transform == "started_throttle"
    res = evaluate(policy, make_scenarios(5, split="validation"), params=agents_hard_params())
    assert res.summary["landed"] == 5


def test_slow_actor_scales_only_the_actor_and_saves(tmp_path: Path) -> None:
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    from agents.train import slow_actor
    from softland_env.sb3_vec import SoftLandingVecEnv

    model = SAC("MlpPolicy", SoftLandingVecEnv(1, seed=0), learning_rate=1e-3, seed=0)
    model.set_logger(configure(None, []))
    slow_actor(model, 0.1)
    model._update_learning_rate([model.actor.optimizer, model.critic.optimizer])
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
    assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    model.save(tmp_path / "m.zip")  # the patch is not pickled with the model
    assert SAC.load(tmp_path / "m.zip").learning_rate == 1e-3


def test_a_resumed_run_is_held_near_its_imitation_not_its_checkpoint(tmp_path: Path) -> None:
    """constrain_to_start with the imitation's saved model (what a resumed run passes): the
    penalty's reference is that model's actor, and the actor's learning rate is scaled again."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    from agents.train import constrain_to_start
    from softland_env.sb3_vec import SoftLandingVecEnv

    env = SoftLandingVecEnv(1, seed=0)
    imitation = SAC("MlpPolicy", env, ent_coef=0.01, seed=1)
    imitation.save(tmp_path / "imitation.zip")
    resumed = SAC("MlpPolicy", env, ent_coef=0.01, learning_rate=1e-3, seed=2)
    resumed.set_logger(configure(None, []))
    obs = torch.as_tensor(_obs(32, np.random.default_rng(4)))
    with torch.no_grad():
        reference = imitation.actor(obs, deterministic=True)
        mu = resumed.actor(obs, deterministic=True)
        torch.manual_seed(7)
        _, plain_logp = resumed.actor.action_log_prob(obs)
    assert float((mu - reference).abs().max()) > 1e-3  # two different actors
    constrain_to_start(
        resumed, {"behavior_penalty": 3.0, "actor_lr_scale": 0.5}, tmp_path / "imitation.zip"
    )
    torch.manual_seed(7)
    _, logp = resumed.actor.action_log_prob(obs)
    expected = plain_logp + 3.0 * ((mu - reference) ** 2).sum(-1) / 0.01
    torch.testing.assert_close(logp.detach(), expected)
    resumed._update_learning_rate([resumed.actor.optimizer, resumed.critic.optimizer])
    assert resumed.actor.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
