"""PPO on SoftLanding-v0 with RLlib's current API stack, through the env's native vector env.

::

    pip install 'softland[distributed]'       # ray[tune] plus RLlib's own dependencies
    python examples/rllib_ppo.py --timesteps 200000 [--env-runners 0] [--envs-per-runner 64]

What it shows:

- RLlib's new API stack (RLModule, Learner, ``SingleAgentEnvRunner``, ConnectorV2): PPO's default
  in Ray >= 2.40, and what ``config.build_algo()`` gives here.
- The env made by Gymnasium's own vector path: ``config.environment(ENV)`` with
  ``gym_env_vectorize_mode="vector_entry_point"``, so each env runner calls
  ``gym.make_vec(ENV, num_envs=N, vectorization_mode="vector_entry_point")`` and gets
  ``softland_env.vector.SoftLandingVectorEnv``: N episodes stepped by one compiled call, no copies
  of the single env. Its next-step autoreset is the mode RLlib's env runner expects.
- ``ENV = "softland_env:SoftLanding-v0"``: Gymnasium's ``module:id`` form, so that every process
  that makes the env (remote env runners included) imports ``softland_env``, which registers
  ``SoftLanding-v0`` with its ``vector_entry_point``; in this process ``import softland_env`` does
  the same and ``"SoftLanding-v0"`` alone works too.
- ``env_config`` (here the shipped PPO recipe's env_kwargs: 2x dispersion, fuel_penalty 0.01,
  bonus_speed_scale 6) goes to ``gym.make_vec`` and so to the vector env, as for ``gym.make``.
- At the end the RLlib policy (its deterministic action, the mean of the Gaussian) is scored by
  the project's harness on validation scenarios, as any policy is.

Versions: checked with ray 2.61.0 and gymnasium 1.4.0. The ``ray[rllib]`` extra pins
``gymnasium==1.2.2``; softland's ``distributed`` extra installs RLlib's dependencies (dm-tree,
lz4, ormsgpack, and pandas, pyarrow, tensorboardX through ``ray[tune]``) instead, so Gymnasium stays
where it is. RLlib works with gymnasium 1.4.0 for this example (tests/app/test_sweeps.py runs a
few thousand steps).

This is an example of the plumbing, not the shipped recipe: the SB3 agents also train under the
``LitThrottle`` action transform and an initial action bias (agents/README.md), which this script
leaves out; without them PPO learns slowly here.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

ENV = "softland_env:SoftLanding-v0"
#: The shipped PPO recipe's env settings (agents/hyperparams/ppo.yml).
ENV_CONFIG = {"dispersion_scale": 2.0, "fuel_penalty": 0.01, "bonus_speed_scale": 6.0}


def build_config(
    envs_per_runner: int = 16,
    env_runners: int = 0,
    train_batch: int = 4096,
    minibatch: int = 512,
    epochs: int = 4,
    hidden: tuple[int, ...] = (64, 64),
    lr: float = 3e-4,
    seed: int = 0,
):
    """The PPO config (RLlib's new API stack) on the native vector env."""
    from ray.rllib.algorithms.ppo import PPOConfig

    return (
        PPOConfig()
        .environment(ENV, env_config=dict(ENV_CONFIG))
        .env_runners(
            num_env_runners=env_runners,  # 0: the driver's own env runner samples
            num_envs_per_env_runner=envs_per_runner,
            gym_env_vectorize_mode="vector_entry_point",  # the env's SoftLandingVectorEnv
            rollout_fragment_length="auto",
        )
        .training(
            train_batch_size_per_learner=train_batch,
            minibatch_size=minibatch,
            num_epochs=epochs,
            lr=lr,
            gamma=0.999,
            lambda_=0.95,
        )
        .rl_module(model_config={"fcnet_hiddens": list(hidden), "vf_share_layers": False})
        .debugging(seed=seed)
    )


class RLlibPolicy:
    """An RLlib RLModule as a harness policy: SB3's ``predict`` on raw observations, the
    deterministic action (the Gaussian's mean) clipped to the action space."""

    def __init__(self, module) -> None:
        self.module = module

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        import torch

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(observation)})
        mean, _log_std = torch.chunk(out["action_dist_inputs"], 2, dim=-1)
        return np.clip(mean.numpy(), -1.0, 1.0), state


def score(algo, episodes: int = 200) -> dict:
    """The trained policy on ``episodes`` validation scenarios of the harness (x1 dispersion)."""
    from softland_env.bound import fuel_bound
    from softland_env.harness import evaluate, make_scenarios
    from softland_env.params import EnvParams

    scenarios = make_scenarios(episodes, split="validation")
    bound, _ = fuel_bound(EnvParams(), scenarios)
    policy = RLlibPolicy(algo.get_module())
    carried = {k: v for k, v in ENV_CONFIG.items() if k != "dispersion_scale"}
    return evaluate(policy, scenarios, fuel_bound=bound, env_kwargs=carried).summary


def run(
    timesteps: int,
    envs_per_runner: int = 16,
    env_runners: int = 0,
    eval_episodes: int = 200,
    num_cpus: int | None = None,
    **config_kwargs,
) -> dict:
    """Train until ``timesteps`` env steps are sampled; returns the last training result's figures
    and the harness's validation summary."""
    import ray

    import softland_env  # noqa: F401  (registers SoftLanding-v0 here too)

    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        algo = build_config(envs_per_runner, env_runners, **config_kwargs).build_algo()
        t0 = time.perf_counter()
        steps, result = 0, {}
        while steps < timesteps:
            result = algo.train()
            steps = int(result["num_env_steps_sampled_lifetime"])
            runners = result.get("env_runners", {})
            print(
                f"iter {result['training_iteration']:>4d} steps {steps:>9d} "
                f"return {runners.get('episode_return_mean', float('nan')):9.3f} "
                f"length {runners.get('episode_len_mean', float('nan')):7.1f} "
                f"{time.perf_counter() - t0:7.1f} s",
                flush=True,
            )
        wall = time.perf_counter() - t0
        summary = score(algo, eval_episodes) if eval_episodes > 0 else None
        env_type = None
        if env_runners == 0:
            env_type = type(algo.env_runner.env.unwrapped).__name__
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    return {
        "steps": steps,
        "wall_time_s": wall,
        "iterations": int(result.get("training_iteration", 0)),
        "episode_return_mean": result.get("env_runners", {}).get("episode_return_mean"),
        "vector_env": env_type,
        "validation": summary,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=200_000)
    p.add_argument("--env-runners", type=int, default=0, help="remote env runners (0: local)")
    p.add_argument("--envs-per-runner", type=int, default=64)
    p.add_argument("--train-batch", type=int, default=8192)
    p.add_argument("--eval-episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-cpus", type=int, default=None, help="local Ray's CPUs (default: all)")
    a = p.parse_args(argv)
    out = run(
        a.timesteps,
        a.envs_per_runner,
        a.env_runners,
        a.eval_episodes,
        a.num_cpus,
        train_batch=a.train_batch,
        seed=a.seed,
    )
    s = out["validation"]
    print(f"{out['steps']} steps in {out['wall_time_s']:.0f} s on {out['vector_env']}")
    if s is not None:
        print(
            f"validation x1 ({s['episodes']} scenarios): P(Vk<=2) {100 * s['p_soft_2']:.1f} %, "
            f"P(Vk<=6) {100 * s['p_soft_6']:.1f} %, mean Vk {s['mean']:.2f} m/s, "
            f"fuel/bound {s['fuel_bound_ratio']:.4f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
