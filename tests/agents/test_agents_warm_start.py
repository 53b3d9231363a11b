"""Warm starts (imitation, then RL), frame stacking at inference, and the pieces around them."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents import wrappers as W
from agents.algorithms import WarmStartSAC, WarmStartTD3
from agents.callbacks import FreezeActor, actor_parameters
from agents.make_card import median_seed
from agents.policy import frame_stack_of, stack_frames
from agents.train import TrainArgs, constrain_to_start, time_to_solve, train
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


def _sac(cls: type, seed: int = 0, **kwargs):
    from softland_env.sb3_vec import SoftLandingVecEnv

    settings = dict(
        ent_coef=0.01,
        learning_rate=1e-3,
        buffer_size=2000,
        learning_starts=64,
        batch_size=32,
        train_freq=8,
        gradient_steps=4,
        policy_kwargs={"net_arch": [16, 16]},
    )
    return cls("MlpPolicy", SoftLandingVecEnv(2, seed=seed), seed=seed, **{**settings, **kwargs})


def test_behavior_penalty_is_weight_times_distance_over_ent_coef() -> None:
    """The actor loss reads log_prob + weight * |mu - mu_start|^2 / ent_coef."""
    model = _sac(WarmStartSAC)
    obs = torch.as_tensor(_obs(64, np.random.default_rng(3)))
    model.hold_near_start(2.0)
    with torch.no_grad():  # the start is the actor as it was: shift the actor away from it
        reference = model.actor(obs, deterministic=True)
        for p in model.actor.mu.parameters():
            p.add_(0.05)
        mu = model.actor(obs, deterministic=True)
    logp = torch.zeros(64)
    penalized = model.penalized_log_prob(obs, logp)
    assert penalized.requires_grad  # the penalty's gradient reaches the actor
    expected = 2.0 * ((mu - reference) ** 2).sum(-1) / 0.01
    torch.testing.assert_close(penalized.detach(), expected)
    assert float(expected.min()) > 0


def test_penalized_sac_trains_as_sb3_sac_where_the_penalty_is_zero() -> None:
    """WarmStartSAC.train (SB3's SAC.train with the penalty): with the start equal to the actor,
    the first update (penalty and its gradient zero) is SB3's bit for bit; after it the penalty
    holds the actor nearer its start than plain SAC; weight 0 is SB3's SAC throughout."""
    from stable_baselines3 import SAC

    def trained(cls: type, weight: float, steps: int, gradient_steps: int = 4):
        model = _sac(cls, ent_coef="auto", gradient_steps=gradient_steps)
        start = {k: v.clone() for k, v in model.policy.actor.state_dict().items()}
        if weight:
            model.hold_near_start(weight)
        model.set_random_seed(0)  # the start's copy drew from the generators
        model.learn(steps)
        return model, start

    def same(a, b) -> bool:
        sa, sb = a.policy.state_dict(), b.policy.state_dict()
        return all(torch.equal(sa[k], sb[k]) for k in sa) and torch.equal(
            a.log_ent_coef, b.log_ent_coef
        )

    # learning_starts, then one train() call of one gradient step
    plain, _ = trained(SAC, 0.0, 64 + 2, gradient_steps=1)
    ours, _ = trained(WarmStartSAC, 50.0, 64 + 2, gradient_steps=1)
    assert plain._n_updates == ours._n_updates == 1 and same(plain, ours)
    assert same(trained(SAC, 0.0, 200)[0], trained(WarmStartSAC, 0.0, 200)[0])
    plain, start = trained(SAC, 0.0, 400)
    held, start_held = trained(WarmStartSAC, 50.0, 400)
    assert held._n_updates > 50
    assert all(torch.equal(start[k], start_held[k]) for k in start)
    obs = torch.as_tensor(_obs(256, np.random.default_rng(5)))
    with torch.no_grad():
        start_actor = held.policy.make_actor()
        start_actor.load_state_dict(start)
        mu0 = start_actor(obs, deterministic=True)
        drift_plain = float(((plain.actor(obs, deterministic=True) - mu0) ** 2).mean())
        drift_held = float(((held.actor(obs, deterministic=True) - mu0) ** 2).mean())
    assert drift_held < 0.5 * drift_plain, (drift_held, drift_plain)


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


def test_slow_actor_scales_only_the_actor_and_saves_plain_zips(tmp_path: Path) -> None:
    """actor_lr_scale scales the actor's learning rate only (SAC and TD3); the zip is a plain SB3
    zip: none of the training-time settings in it, SB3's own policy class, SAC.load reads it."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    model = _sac(WarmStartSAC)
    model.set_logger(configure(None, []))
    model.actor_lr_scale = 0.1
    model.hold_near_start(3.0)
    model._update_learning_rate([model.actor.optimizer, model.critic.optimizer])
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
    assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    model.save(tmp_path / "m.zip")
    _sac(SAC).save(tmp_path / "plain.zip")
    with zipfile.ZipFile(tmp_path / "m.zip") as z, zipfile.ZipFile(tmp_path / "plain.zip") as p:
        assert sorted(z.namelist()) == sorted(p.namelist())
        data, plain = json.loads(z.read("data")), json.loads(p.read("data"))
    assert set(data) == set(plain)
    assert not {"actor_lr_scale", "behavior_penalty", "start_actor"} & set(data)
    assert data["policy_class"]["__module__"] == "stable_baselines3.sac.policies"
    loaded = SAC.load(tmp_path / "m.zip")
    assert type(loaded) is SAC and loaded.learning_rate == 1e-3
    assert agents.load(tmp_path / "m.zip").model.__class__ is SAC
    # a resumed run loads its checkpoint with the subclass: the defaults until set again
    again = WarmStartSAC.load(tmp_path / "m.zip")
    assert again.actor_lr_scale == 1.0 and again.start_actor is None

    from softland_env.sb3_vec import SoftLandingVecEnv

    td3 = WarmStartTD3("MlpPolicy", SoftLandingVecEnv(1, seed=0), learning_rate=1e-3, seed=0)
    td3.set_logger(configure(None, []))
    td3.actor_lr_scale = 0.5
    td3._update_learning_rate([td3.actor.optimizer, td3.critic.optimizer])
    assert td3.actor.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    assert td3.critic.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)


def test_a_resumed_run_is_held_near_its_imitation_not_its_checkpoint(tmp_path: Path) -> None:
    """constrain_to_start with the imitation's saved model (what a resumed run passes): the
    penalty's reference is that model's actor, and the actor's learning rate is scaled again."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    imitation = _sac(SAC, seed=1)
    imitation.save(tmp_path / "imitation.zip")
    resumed = _sac(WarmStartSAC, seed=2)
    resumed.set_logger(configure(None, []))
    obs = torch.as_tensor(_obs(32, np.random.default_rng(4)))
    with torch.no_grad():
        reference = imitation.actor(obs, deterministic=True)
        mu = resumed.actor(obs, deterministic=True)
    assert float((mu - reference).abs().max()) > 1e-3  # two different actors
    constrain_to_start(
        resumed, {"behavior_penalty": 3.0, "actor_lr_scale": 0.5}, tmp_path / "imitation.zip"
    )
    penalized = resumed.penalized_log_prob(obs, torch.zeros(32))
    expected = 3.0 * ((mu - reference) ** 2).sum(-1) / 0.01
    torch.testing.assert_close(penalized.detach(), expected)
    resumed._update_learning_rate([resumed.actor.optimizer, resumed.critic.optimizer])
    assert resumed.actor.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    # the constraints need the subclasses: a plain SB3 model is refused, not left unconstrained
    with pytest.raises(ValueError, match="behavior_penalty needs SAC"):
        constrain_to_start(imitation, {"behavior_penalty": 3.0})
    with pytest.raises(ValueError, match="actor_lr_scale needs SAC or TD3"):
        constrain_to_start(imitation, {"actor_lr_scale": 0.5})
