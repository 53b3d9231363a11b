"""A probe: PPO learning a residual on cascade-guidance (SoftLandingPlanar-v0).

    python benchmarks/probe_residual.py [--channels commands|schedule|actuators] [--seed 0]
        [--total-steps 3000000] [--chunks 6] [--log-std -2] [--learning-rate 3e-4]
        [--freeze-actor-steps 300000] [--eval-episodes 200] [--output-dir runs/residual]
    python benchmarks/probe_residual.py --channels C --evaluate runs/residual/seed_0_3000000.zip \
        --eval-episodes 1000

Residual policy learning (Silver et al. 2018; Johannink et al. 2019; RAJS, arXiv 2407.15083,
seeds PPO with a guide controller) starts from a working controller and learns a correction to
it. Here the controller is ``cascade-guidance`` and the correction is SB3 PPO's action, whose
last layer starts at zero, so that the run starts exactly at the cascade (fuel / reference 1.0156
at x1) and can only move from there. The question is the one the planar frontier asks: can RL
add success at x3 to the cascade's burn without adding fuel at x1?

The correction acts on one of three sets of channels (``--channels``), each in [-1, 1]:

- ``actuators``: added to the cascade's gimbal and thruster commands;
- ``commands``: +-10 deg on the tilt the lateral loop asks (inside the attitude loop, which
  tracks it), +-0.2 on the lit engine's throttle command (never shutting it down; the ignition
  stays the cascade's);
- ``schedule``: ``commands``, and the attitude loop's turn-rate bound and the tilt bound scaled
  by ``2^r`` (4.4-17.6 deg/s, 3.2-12.8 deg);
- ``attitude``: not a residual: the agent's action *is* the gimbal and thruster command, over
  the cascade's engine (its ignition and two-phase burn); a run starts with neither moving.

The actor sees the env's last 4 observations (as the planar agents do). Training: PPO on 16
native envs at x3 with the criteria tightened to 0.8 of their limits and a bonus of 10 for a
touchdown that meets them (the planar ``ppo-jax`` recipe's), fuel at 0.01 per kg, the lateral
speed and miss penalties of ``ppo-distill.yml``; the critic first learns with the actor frozen.
Each chunk is scored on the first ``--eval-episodes`` validation scenarios at x1 and x3.
Findings: docs/jax-ppo.md, "A residual on cascade-guidance".
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.inference import stack_frames
from agents.jax_ppo import tighten_criteria
from baselines.cascade import CascadeGuidancePolicy
from softland_env import env_params
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID

CHANNELS = ("commands", "schedule", "actuators", "attitude")
#: The residual's reach: tilt asked [rad], throttle command, factor exponent of the bounds.
TILT_REACH = math.radians(10.0)
THROTTLE_REACH = 0.2
FRAME_STACK = 4


class ResidualCascade(CascadeGuidancePolicy):
    """cascade-guidance with a per-row residual (``residual``, set before each ``predict``)
    on the channels of ``channels`` (module docstring); a residual of 0 is the cascade."""

    def __init__(self, stage, channels: str = "commands") -> None:
        if channels not in CHANNELS:
            raise ValueError(f"channels must be one of {CHANNELS}, got {channels!r}")
        super().__init__(stage)
        self.channels = channels
        self.residual: np.ndarray | None = None

    @property
    def width(self) -> int:
        return {"commands": 2, "schedule": 4, "actuators": 2, "attitude": 2}[self.channels]

    def lateral_command(self, *args, **kwargs):
        tilt = super().lateral_command(*args, **kwargs)
        if self.residual is None or self.channels in ("actuators", "attitude"):
            return tilt
        return tilt + TILT_REACH * self.residual[:, 0]

    def act(self, m, memory):
        r = self.residual
        if r is None:
            return super().act(m, memory)
        shipped = self.max_turn_rate, self.max_tilt
        if self.channels == "schedule":  # the law reads its bounds per row, as arrays
            self.max_turn_rate = shipped[0] * 2.0 ** r[:, 2]
            self.max_tilt = shipped[1] * 2.0 ** r[:, 3]
        try:
            actions = super().act(m, memory)
        finally:
            self.max_turn_rate, self.max_tilt = shipped
        if self.channels == "actuators":
            actions[:, 1:] = np.clip(actions[:, 1:] + r[:, :2], -1.0, 1.0)
        elif self.channels == "attitude":
            actions[:, 1:] = r[:, :2]
        else:
            lit = actions[:, 0] > 0
            throttle = np.clip(actions[:, 0] + THROTTLE_REACH * r[:, 1], 1e-6, 1.0)
            actions[:, 0] = np.where(lit, throttle, actions[:, 0])
        return actions

    def fly(self, obs, state, episode_start, residual):
        """The env's actions for ``residual`` (rows of [-1, 1]) and the cascade's next memory."""
        self.residual = np.clip(np.asarray(residual, np.float64), -1.0, 1.0)
        try:
            return self.predict(obs, state, episode_start=episode_start)
        finally:
            self.residual = None


class ResidualVecEnv(VecEnvWrapper):
    """SB3's VecEnv of the residual: the agent's action is ``base``'s residual, the env's action
    is ``base``'s; ``success_bonus`` is added at each touchdown the env scores a success."""

    def __init__(self, venv, base: ResidualCascade, success_bonus: float) -> None:
        space = gym.spaces.Box(-1.0, 1.0, (base.width,), np.float32)
        super().__init__(venv, action_space=space)
        self.base, self.success_bonus = base, float(success_bonus)
        self.obs = self.state = self.start = None

    def reset(self):
        self.obs, self.state = self.venv.reset(), None
        self.start = np.ones(len(self.obs), bool)
        return self.obs

    def step_async(self, actions) -> None:
        env_actions, self.state = self.base.fly(self.obs, self.state, self.start, actions)
        self.venv.step_async(env_actions)

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        self.obs, self.start = obs, done
        for i in np.flatnonzero(done):
            reward[i] += self.success_bonus * bool(infos[i].get("is_success"))
        return obs, reward, done, infos


class ResidualPolicy:
    """The trained residual on the plain env (SB3's ``predict``, batched, for the harness)."""

    def __init__(self, model, base: ResidualCascade) -> None:
        self.model, self.base = model, base

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, np.float32)
        base_state, stack = state if state is not None else (None, None)
        start = np.ones(len(obs), bool) if episode_start is None else np.asarray(episode_start)
        stack = stack_frames(stack, obs, start, FRAME_STACK)
        residual, _ = self.model.predict(stack, deterministic=deterministic)
        actions, base_state = self.base.fly(obs, base_state, start, residual)
        return actions, (base_state, stack)


def policy(params):
    """A saved model as a policy of the harness, for ``softland frontier`` (which judges it
    against the classical curves as the leaderboard does)::

        PYTHONPATH=benchmarks RESIDUAL_MODEL=runs/.../seed_0.zip RESIDUAL_CHANNELS=attitude \
            softland frontier probe_residual:policy --env SoftLandingPlanar-v0
    """
    from stable_baselines3 import PPO

    path, channels = os.environ.get("RESIDUAL_MODEL"), os.environ.get("RESIDUAL_CHANNELS")
    if not path or not os.path.isfile(path):
        raise ValueError(f"RESIDUAL_MODEL must name a saved model (.zip), got {path!r}")
    model = PPO.load(path, device="cpu")
    return ResidualPolicy(model, ResidualCascade(params, channels or "attitude"))


def score(
    model, channels: str, episodes: int, split: str = "validation", scales=(1.0, 3.0)
) -> dict[float, tuple[float, float]]:
    """P(success) and fuel / reference on the first ``episodes`` scenarios of ``split``."""
    out = {}
    for scale in scales:
        ss = ScenarioSet(PLANAR_ENV_ID, 1000, split, dispersion_scale=scale)
        policy = ResidualPolicy(model, ResidualCascade(ss.params, channels))
        s = ss.evaluate(policy, first=episodes).summary
        out[scale] = (s["p_success"], s.get("fuel_reference_ratio", math.nan))
    return out


def make_model(args: argparse.Namespace):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecFrameStack

    from softland_env.sb3_vec import SoftLandingVecEnv

    torch.set_num_threads(1)
    params = env_params(PLANAR_ENV_ID)
    training = params.replace(
        dispersion_scale=3.0, fuel_penalty=0.01, lateral_speed_penalty=3.0, miss_penalty=0.2
    )
    venv = SoftLandingVecEnv(16, seed=1000 + args.seed, params=tighten_criteria(training, 0.8))
    base = ResidualCascade(params, args.channels)
    venv = VecFrameStack(ResidualVecEnv(venv, base, success_bonus=10.0), FRAME_STACK)
    model = PPO(
        "MlpPolicy", venv, n_steps=512, batch_size=512, n_epochs=10, gamma=0.999,
        gae_lambda=0.95, learning_rate=args.learning_rate, clip_range=0.1, ent_coef=0.0,
        max_grad_norm=0.5, seed=args.seed,
        policy_kwargs={
            "log_std_init": args.log_std, "net_arch": {"pi": [128, 128], "vf": [128, 128]}
        },
    )  # fmt: skip
    with torch.no_grad():  # the residual starts at 0: the run starts at the cascade
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    return model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--channels", default="commands", choices=CHANNELS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--total-steps", type=int, default=3_000_000)
    parser.add_argument("--chunks", type=int, default=6, help="scored after each")
    parser.add_argument("--log-std", type=float, default=-2.0, help="initial log std")
    parser.add_argument("--learning-rate", type=float, default=3e-4)
    parser.add_argument("--freeze-actor-steps", type=int, default=300_000)
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--output-dir", default="runs/residual")
    parser.add_argument("--evaluate", metavar="ZIP", help="instead: score a saved residual")
    parser.add_argument(
        "--split",
        default="validation",
        choices=["validation", "test"],
        help="the scenarios --evaluate flies (training always scores on validation)",
    )
    args = parser.parse_args(argv)
    if args.evaluate:
        from stable_baselines3 import PPO

        if not os.path.isfile(args.evaluate):
            parser.error(f"--evaluate: no file {args.evaluate!r}")
        model = PPO.load(args.evaluate, device="cpu")
        s = score(model, args.channels, args.eval_episodes, args.split, (1.0, 2.0, 3.0))
        print(
            f"{args.evaluate}: {args.eval_episodes} {args.split} scenarios per scale | "
            + " | ".join(
                f"x{k:g} P(success) {100 * p:.1f} %, fuel / reference {r:.4f}"
                for k, (p, r) in s.items()
            )
        )
        return
    if args.total_steps < args.chunks or args.chunks < 1:
        parser.error("--total-steps must be >= --chunks >= 1")
    from agents.callbacks import FreezeActor

    model = make_model(args)
    os.makedirs(args.output_dir, exist_ok=True)

    def line(steps: int, wall: float) -> None:
        s = score(model, args.channels, args.eval_episodes)
        print(
            f"{steps:>9d} steps {wall:6.0f} s | x1 P(success) {100 * s[1.0][0]:5.1f} %, "
            f"fuel / reference {s[1.0][1]:.4f} | x3 P(success) {100 * s[3.0][0]:5.1f} %",
            flush=True,
        )

    print(f"channels {args.channels}, seed {args.seed}, {args.eval_episodes} validation "
          "scenarios per scale")  # fmt: skip
    line(0, 0.0)
    t0 = time.perf_counter()
    chunk = args.total_steps // args.chunks
    freeze = FreezeActor(args.freeze_actor_steps)
    for i in range(args.chunks):
        model.learn(chunk, reset_num_timesteps=False, callback=freeze)
        model.save(os.path.join(args.output_dir, f"seed_{args.seed}_{(i + 1) * chunk}"))
        line((i + 1) * chunk, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
