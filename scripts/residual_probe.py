"""A probe: does RL add anything on top of cascade-guidance on SoftLandingPlanar-v0?

    python scripts/residual_probe.py [--steps 4e6] [--seed 0] [--tilt 2] [--flow 0.1]

PPO (Stable-Baselines3) learns a residual on the cascade's commands at 3x dispersion with the
env's reward: the network's two outputs in [-1, 1], times ``--tilt`` degrees, are added to the
cascade's wanted tilt (its attitude loop then tracks it), and times 2 ``--flow`` to the engine
command once lit (the ignition stays the cascade's). SB3 starts the action layer near zero, so
the initial policy is the cascade. Printed before training and after each quarter of it:
P(success), P(success, reachable) and mean fuel [kg] on the first 300 VALIDATION scenarios at x1
and x3. A probe, not a shipped agent: docs/jax-ppo.md, "A residual on the cascade".
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnvWrapper

from baselines.cascade import CascadeGuidancePolicy
from softland_env.harness import ScenarioSet
from softland_env.planar.params import PlanarParams
from softland_env.sb3_vec import SoftLandingVecEnv

ENV_ID = "SoftLandingPlanar-v0"


class ResidualCascade(CascadeGuidancePolicy):
    """The cascade with ``residual`` (N, 2) in [-1, 1] added to its tilt and lit engine command."""

    def __init__(self, tilt_deg: float, flow_share: float) -> None:
        super().__init__()
        self.tilt = np.radians(tilt_deg)
        self.flow_share = flow_share
        self.residual: np.ndarray | None = None

    def lateral_command(self, *args, **kwargs):
        tilt = super().lateral_command(*args, **kwargs)
        if self.residual is not None:
            tilt = tilt + self.tilt * self.residual[:, 0]
        return tilt

    def act(self, m, memory):
        actions = super().act(m, memory)
        if self.residual is not None:
            lit = m.flow > 0
            pushed = np.clip(actions[:, 0] + 2 * self.flow_share * self.residual[:, 1], 1e-6, 1.0)
            actions[:, 0] = np.where(lit, pushed, actions[:, 0])
        return actions

    def with_residual(self, obs: np.ndarray, memory: np.ndarray, residual) -> np.ndarray:
        self.residual = np.clip(np.asarray(residual, np.float64), -1.0, 1.0)
        try:
            return self.act(self.measurements(np.asarray(obs, np.float64)), memory)
        finally:
            self.residual = None


class ResidualVecEnv(VecEnvWrapper):
    """The env seen through the cascade: the agent's action is the residual."""

    def __init__(self, venv, base: ResidualCascade) -> None:
        super().__init__(venv, action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32))
        self.base = base

    def reset(self):
        self.obs = self.venv.reset()
        self.memory = self.base.initial_memory(self.num_envs)
        return self.obs

    def step_async(self, actions) -> None:
        commands = self.base.with_residual(self.obs, self.memory, actions)
        self.venv.step_async(commands.astype(np.float32))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.memory[dones] = self.base.initial_memory(1)[0]  # same-step autoreset
        self.obs = obs
        return obs, rewards, dones, infos


class ResidualAgent:
    """SB3's ``predict`` for the harness: the cascade's memory is the recurrent state."""

    def __init__(self, model: PPO, base: ResidualCascade) -> None:
        self.model, self.base = model, base

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        residual, _ = self.model.predict(np.asarray(observation, np.float32), deterministic=True)
        self.base.residual = np.clip(np.asarray(residual, np.float64), -1.0, 1.0)
        try:  # the cascade's own predict: its memory reset at episode starts
            return self.base.predict(observation, state, episode_start, deterministic)
        finally:
            self.base.residual = None


def validation(model: PPO, base_args: tuple[float, float], n: int = 300) -> dict:
    out = {}
    for scale in (1.0, 3.0):
        sset = ScenarioSet(ENV_ID, episodes=1000, split="validation", dispersion_scale=scale)
        s = sset.evaluate(ResidualAgent(model, ResidualCascade(*base_args)), first=n).summary
        out[f"x{scale:g}"] = (
            round(100 * s["p_success"], 1),
            round(100 * s["p_success_reachable"], 1),
            round(float(s["fuel_mean"]), 1),
        )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=float, default=4e6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tilt", type=float, default=2.0, help="deg of tilt per unit of residual")
    p.add_argument("--flow", type=float, default=0.1, help="engine command per unit / 2")
    args = p.parse_args()
    torch.set_num_threads(1)
    base_args = (args.tilt, args.flow)
    params = PlanarParams(dispersion_scale=3.0, fuel_penalty=0.01, bonus_speed_scale=6.0)
    venv = ResidualVecEnv(
        SoftLandingVecEnv(64, seed=args.seed, params=params), ResidualCascade(*base_args)
    )
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=256,
        batch_size=2048,
        n_epochs=5,
        gamma=0.999,
        gae_lambda=0.95,
        learning_rate=1e-4,
        clip_range=0.1,
        ent_coef=0.0,
        max_grad_norm=0.5,
        seed=args.seed,
        policy_kwargs={"log_std_init": -1.5, "net_arch": {"pi": [64, 64], "vf": [128, 128]}},
        device="cpu",
    )
    print("P(success) %, P(success, reachable) %, fuel kg (300 validation scenarios)")
    print("start (the cascade):", validation(model, base_args), flush=True)
    start, chunk = time.perf_counter(), int(args.steps) // 4
    for k in range(4):
        model.learn(chunk, reset_num_timesteps=False)
        wall = time.perf_counter() - start
        print(f"{(k + 1) * chunk:,} steps, {wall:.0f} s:", validation(model, base_args), flush=True)


if __name__ == "__main__":
    main()
