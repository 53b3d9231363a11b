"""Training throughput, updates included: SB3 PPO on the native VecEnv against PPO on the JAX twin
(agents.jax_ppo), with the same batch, in the same run.

Prints env steps/s and ratios (a script, not a timed test)::

    python benchmarks/bench_jax_ppo.py                # the recipe's batch, 1 and 16 seeds
    python benchmarks/bench_jax_ppo.py --steps 65536  # SB3 env steps timed
    python benchmarks/bench_jax_ppo.py --write        # also update benchmarks/RESULTS.md

Rows:

1. SB3 PPO (``agents/hyperparams/ppo.yml``'s SoftLanding-v0 batch: 8 envs x 1024 steps,
   minibatch 256, 10 epochs, the LitThrottle transform, torch on one thread) on
   :class:`softland_env.sb3_vec.SoftLandingVecEnv`, ``model.learn`` timed after one warm-up batch;
2. JAX PPO with the same batch (8 x 1024, minibatch 256, 10 epochs), one seed, then 16 seeds in
   one vmapped program split over one CPU device per core, as ``softland train --backend jax``
   runs it (compile excluded; one validation of 8 scenarios at the end);
3. JAX PPO with the batch ``softland train --backend jax`` uses (64 envs x 128 steps, minibatch
   and epochs of :class:`agents.jax_ppo.JaxPPOArgs`), 1 and 16 seeds.

The machine is shared: the load average is printed with every figure, and SB3 and JAX are timed
one after the other in the same process.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ENV_ID = "SoftLanding-v0"
TARGET_RATIO = 10.0  # issue 21: >= 10x SB3 PPO's, same batch, same run


def load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def sb3_ppo(steps: int) -> dict[str, float]:
    """SB3 PPO's env steps/s, updates included, on the recipe's batch."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3 import PPO

    from agents.config import load_hyperparams, split_hyperparams
    from agents.train_env import make_train_env

    hp = load_hyperparams("ppo", None, ENV_ID)
    parts = split_hyperparams("ppo", hp)
    venv = make_train_env(8, 0, parts["env_kwargs"], hp.get("env_wrapper"))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=1024,
        batch_size=256,
        n_epochs=10,
        gamma=0.999,
        gae_lambda=0.95,
        learning_rate=3e-4,
        ent_coef=0.0,
        max_grad_norm=0.5,
        policy_kwargs={"log_std_init": -1.0, "net_arch": {"pi": [64, 64], "vf": [64, 64]}},
        device="cpu",
        seed=0,
    )
    model.learn(8192)  # warm-up: one batch
    before = load()
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    return {
        "steps_per_s": steps / wall,
        "wall_s": wall,
        "steps": steps,
        "load": f"{before} -> {load()}",
    }


def jax_ppo(cfg, seeds: int, updates: int) -> dict[str, float]:
    from agents import jax_ppo as J

    short = dataclasses.replace(
        cfg, total_steps=updates * cfg.batch_size, eval_every=updates, eval_episodes=8
    )
    before = load()
    r = J.run(short, list(range(seeds)))
    steps = short.n_updates * short.batch_size * seeds
    return {
        "steps_per_s": steps / r["run_s"],
        "wall_s": r["run_s"],
        "compile_s": r["compile_s"],
        "steps": steps,
        "load": f"{before} -> {load()}",
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=4 * 8192, help="SB3 env steps timed")
    p.add_argument("--updates", type=int, default=8, help="JAX updates timed per program")
    p.add_argument("--seeds", type=int, default=16)
    p.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    p.add_argument(
        "--same-batch-only", action="store_true", help="leave out the trainer's own batch"
    )
    p.add_argument(
        "--cpu-devices",
        type=int,
        default=0,
        help="CPU devices the seeds are split over (0: one per core, as softland train)",
    )
    args = p.parse_args(argv)
    from agents.jax_ppo import JaxPPOArgs, use_cpu_devices

    use_cpu_devices(args.cpu_devices)  # before JAX starts

    same = JaxPPOArgs(n_envs=8, n_steps=1024, minibatch_size=256, n_epochs=10)
    ours = JaxPPOArgs()
    rows = []
    sb3 = sb3_ppo(args.steps)
    rows.append(("SB3 PPO, native VecEnv, 8 x 1024, mb 256, 10 epochs", sb3, None))
    configs = [("same batch (8 x 1024, mb 256, 10 epochs)", same)]
    if not args.same_batch_only:
        configs.append(
            (
                f"trainer's batch ({ours.n_envs} x {ours.n_steps}, mb {ours.minibatch_size}, "
                f"{ours.n_epochs} epochs)",
                ours,
            )
        )
    for label, cfg in configs:
        for seeds in (1, args.seeds):
            r = jax_ppo(cfg, seeds, args.updates)
            rows.append(
                (
                    f"JAX PPO, {label}, {seeds} seed{'s' if seeds > 1 else ''}",
                    r,
                    r["steps_per_s"] / sb3["steps_per_s"],
                )
            )
    import jax

    devices = jax.devices()
    machine = (
        f"{platform.machine()}, {os.cpu_count()} CPU cores, jax {jax.__version__} "
        f"({len(devices)} {devices[0].platform} devices; one seed runs on one, several seeds "
        "are split over all)"
    )
    lines = [
        f"Machine: {machine}. Env steps/s of the whole training loop, updates included, "
        "compile excluded; load average before -> after each row.",
        "",
        "| run | env steps/s | x SB3 | load |",
        "|---|---:|---:|---|",
    ]
    for label, r, ratio in rows:
        lines.append(
            f"| {label} | {r['steps_per_s']:,.0f} | "
            f"{'' if ratio is None else f'{ratio:.1f}x'} | {r['load']} |"
        )
    flags = f" --steps {args.steps} --updates {args.updates} --seeds {args.seeds}"
    flags += f" --cpu-devices {args.cpu_devices}" if args.cpu_devices else ""
    flags += " --same-batch-only" if args.same_batch_only else ""
    lines += [
        "",
        f"Target (issue 21): >= {TARGET_RATIO:.0f}x SB3 PPO's with the same batch, same run.",
        "Command: `python benchmarks/bench_jax_ppo.py"
        + flags
        + (" --write" if args.write else "")
        + "`",
    ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        from _results import update_sections

        update_sections(
            Path(__file__).with_name("RESULTS.md"), {"PPO on the JAX twin (issue 21)": text}
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
