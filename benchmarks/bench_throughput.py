"""Throughput of SoftLanding-v0: single env, native vector env, SB3 VecEnv, and the harness.

Prints figures and ratios (it is a script, not a timed test)::

    python benchmarks/bench_throughput.py            # full run (a few minutes)
    python benchmarks/bench_throughput.py --quick    # shorter runs, fewer sizes
    python benchmarks/bench_throughput.py --output results/throughput.md

Sections:

1. single env steps/s (``gymnasium.make``, default wrappers) vs CartPole-v1 and Pendulum-v1;
2. vector env steps/s at N = 16, 256, 4096 (``make_vec(..., "vector_entry_point")``) vs Gymnasium's
   native CartPole vector env and vs a ``SyncVectorEnv`` of SoftLanding-v0;
3. SB3 PPO training steps/s with :class:`softland_env.sb3_vec.SoftLandingVecEnv` vs
   ``DummyVecEnv`` at N = 8 and 64 (``torch.set_num_threads(1)``), total and rollout-only;
4. :func:`harness_benchmarks` (the Monte Carlo harness; filled in by the harness's author).

Every env gets the same kind of actions: a pool pre-sampled from its own action space, cycled, so
action sampling is outside the timed loop. Episode ends are handled inside it (``reset`` for single
envs, autoreset for vector envs), as in training. Figures that are compared are timed in turns
(round after round, best round kept), so background load affects them alike. Numbers still depend
on the machine and on what else runs on it; the script prints the machine it ran on.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import softland_env

ENV_ID = "SoftLanding-v0"
HARD_ENV_ID = "SoftLandingHard-v0"
PLANAR_ENV_ID = "SoftLandingPlanar-v0"
ACTION_POOL = 64  # pre-sampled actions (or action batches), cycled

# Targets of issue 6 (the CartPole ratio and the harness time raised since: >= 1.0x, <= 5 s).
TARGET_SINGLE_VS_CARTPOLE = 1.0  # issue 18
TARGET_VECTOR_4096_STEPS_S = 10e6
TARGET_VECTOR_VS_CARTPOLE = 1.0
TARGET_HARD_VS_V0 = 0.5
#: SoftLandingPlanar-v0's vector env at N = 4096 against v0's (issue 19).
TARGET_PLANAR_VS_V0 = 0.3
TARGET_HARNESS_LQR_100K_S = 5.0


@dataclass
class Row:
    """One measured figure: ``value`` in ``unit`` (steps/s or s), with an optional comparison."""

    section: str
    name: str
    value: float
    unit: str
    note: str = ""


def interleaved(runners: dict[str, Callable[[], int]], min_seconds: float) -> dict[str, float]:
    """Best steps/s of each runner (a callable returning how many env steps it took).

    The runners are timed in turns, round after round, until each has run ``min_seconds`` in all:
    on a shared machine, the figures being compared then see the same background load, and the
    best round is the one least disturbed by it.
    """
    best = dict.fromkeys(runners, 0.0)
    spent = dict.fromkeys(runners, 0.0)
    while min(spent.values()) < min_seconds:
        for name, run in runners.items():
            t0 = time.perf_counter()
            steps = run()
            dt = time.perf_counter() - t0
            spent[name] += dt
            best[name] = max(best[name], steps / dt)
    return best


# -- 1. single env ---------------------------------------------------------------------------------


def single_env_runner(env_id: str, steps: int) -> Callable[[], int]:
    """A runner of ``steps`` steps of ``gym.make(env_id)`` (default wrappers), resets included."""
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(ACTION_POOL)]

    def run() -> int:
        for k in range(steps):
            _, _, terminated, truncated, _ = env.step(actions[k % ACTION_POOL])
            if terminated or truncated:
                env.reset()
        return steps

    run()  # warm-up (numba compilation)
    return run


# -- 2. vector envs --------------------------------------------------------------------------------


#: Vector steps per timed round, at least: more than a SoftLanding episode under random actions
#: (~300 cycles). The envs start together and stay nearly in step, so their resets come in bursts
#: every episode; a shorter round could miss them all and flatter the figure.
MIN_VECTOR_ITERATIONS = 400


def vector_env_runner(
    envs: gym.vector.VectorEnv, total_steps: int, min_iterations: int = MIN_VECTOR_ITERATIONS
) -> Callable[[], int]:
    """A runner of about ``total_steps`` env steps (N per vector step), autoresets included."""
    n = envs.num_envs
    envs.reset(seed=0)
    envs.action_space.seed(0)
    actions = [envs.action_space.sample() for _ in range(ACTION_POOL)]
    iterations = max(min_iterations, total_steps // n)

    def run() -> int:
        for k in range(iterations):
            envs.step(actions[k % ACTION_POOL])
        return iterations * n

    for k in range(min(iterations, 50)):  # warm-up
        envs.step(actions[k % ACTION_POOL])
    return run


# -- 3. SB3 PPO ------------------------------------------------------------------------------------


def ppo_steps_per_s(make_venv: Callable[[], object], total_timesteps: int) -> tuple[float, float]:
    """(total, rollout-only) env steps/s of an SB3 PPO run on ``make_venv()``.

    PPO: n_steps = 2048 // N, batch 256, 4 epochs, MlpPolicy on the CPU with one torch thread.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)

    class RolloutClock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.seconds = 0.0
            self._t0 = 0.0

        def _on_rollout_start(self) -> None:
            self._t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.seconds += time.perf_counter() - self._t0

        def _on_step(self) -> bool:
            return True

    venv = make_venv()
    n = venv.num_envs
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=max(16, 2048 // n),
        batch_size=256,
        n_epochs=4,
        seed=0,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=n * model.n_steps)  # warm-up: compile, first allocations
    clock = RolloutClock()
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_timesteps, callback=clock, reset_num_timesteps=True)
    wall = time.perf_counter() - t0
    steps = model.num_timesteps
    venv.close()
    return steps / wall, steps / max(clock.seconds, 1e-9)


# -- 4. harness ------------------------------------------------------------------------------------


def harness_benchmarks(quick: bool = False) -> list[Row]:
    """HOOK for the harness engineer: Monte Carlo harness timings, in seconds.

    To report (section "harness", unit "s"):

    - wall time of 1000 scenarios flown by the LQR baseline (best of 2, 1 with ``quick``);
    - wall time of 100 000 scenarios flown by the LQR baseline (the same; target <= 5 s);
    - wall time of 1000 scenarios flown by a pretrained agent.

    Skipped, with a message, while :mod:`softland_env.harness` cannot be imported.
    """
    try:
        import softland_env.harness  # noqa: F401
    except ImportError as exc:
        print(f"[harness] skipped: softland_env.harness is not importable ({exc})")
        return []
    import time

    from baselines.lqr import LQRPolicy
    from softland_env.harness import evaluate, make_scenarios

    rows: list[Row] = []
    evaluate(LQRPolicy(), make_scenarios(10))  # compile the kernels outside the timings
    for n in (1000, 100_000):
        scenarios = make_scenarios(n)
        seconds = float("inf")
        for _ in range(1 if quick else 2):  # best of 2: the least disturbed by other work
            t0 = time.perf_counter()
            evaluate(LQRPolicy(), scenarios)
            seconds = min(seconds, time.perf_counter() - t0)
        print(f"  LQR, {n} scenarios: {seconds:.2f} s")
        rows.append(Row("harness", f"LQR, {n} scenarios", seconds, "s"))
    try:
        import agents

        model = agents.load("ppo")
        scenarios = make_scenarios(1000)
        t0 = time.perf_counter()
        evaluate(model, scenarios)
        seconds = time.perf_counter() - t0
        print(f"  pretrained PPO, 1000 scenarios: {seconds:.2f} s")
        rows.append(Row("harness", "pretrained PPO, 1000 scenarios", seconds, "s"))
    except (ImportError, ValueError) as exc:
        print(f"[harness] pretrained agent skipped: {exc}")
    return rows


# -- driver ----------------------------------------------------------------------------------------


def _fmt(value: float, unit: str) -> str:
    if unit == "steps/s":
        if value >= 1e6:
            return f"{value / 1e6:.2f} M steps/s"
        return f"{value / 1e3:.1f} k steps/s"
    return f"{value:.3g} {unit}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs, N=4096 sync skipped")
    parser.add_argument("--output", type=Path, help="also write the results as markdown here")
    parser.add_argument(
        "--skip-ppo", action="store_true", help="skip the SB3 PPO section (needs torch)"
    )
    args = parser.parse_args(argv)
    quick = args.quick
    min_seconds = 0.5 if quick else 2.0
    rows: list[Row] = []
    lines: list[str] = []

    def report(row: Row) -> None:
        rows.append(row)
        text = f"  {row.name:<48} {_fmt(row.value, row.unit):>18}  {row.note}"
        print(text, flush=True)

    def verdict(label: str, value: float, target: float, unit: str = "x") -> None:
        ok = value >= target
        verdict_word = "MET" if ok else "MISSED"
        text = f"  TARGET {label}: {value:.3g}{unit} vs >= {target:.3g}{unit}: {verdict_word}"
        lines.append(text.strip())
        print(text, flush=True)

    machine = (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}, "
        f"numba {'on' if softland_env.physics.HAVE_NUMBA else 'OFF'}"
    )
    if softland_env.physics.HAVE_NUMBA:
        from softland_env._jit import THREADING_LAYER

        machine += f" (threading layer {THREADING_LAYER})"
    if hasattr(os, "getloadavg"):
        machine += ", load average at start {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    print(f"machine: {machine}{'  (quick)' if quick else ''}")

    # 1. single env
    print("\n1. single env (gymnasium.make, default wrappers)")
    steps = 20_000 if quick else 100_000
    single = interleaved(
        {
            env_id: single_env_runner(env_id, steps)
            for env_id in (ENV_ID, "CartPole-v1", "Pendulum-v1")
        },
        min_seconds,
    )
    for env_id, rate in single.items():
        note = "" if env_id == ENV_ID else f"SoftLanding = {single[ENV_ID] / rate:.2f}x"
        report(Row("single", env_id, rate, "steps/s", note))
    verdict(
        "single env vs CartPole-v1",
        single[ENV_ID] / single["CartPole-v1"],
        TARGET_SINGLE_VS_CARTPOLE,
    )

    # 2. vector envs
    print("\n2. vector envs (env steps/s = N x vector steps/s)")
    total = 250_000 if quick else 1_000_000
    from softland_env.batch import PARALLEL_MIN_ENVS, use_parallel

    for n in (16, 256, 4096):
        native_env = gym.make_vec(ENV_ID, n, vectorization_mode="vector_entry_point")
        runners = {
            "native": vector_env_runner(native_env, total),
            "cartpole": vector_env_runner(
                gym.make_vec("CartPole-v1", n, vectorization_mode="vector_entry_point"), total
            ),
        }
        if n == 4096:
            # SoftLandingHard-v0: engine dynamics and sensors on every row (issue 11: >= 0.5x v0)
            runners["hard"] = vector_env_runner(
                gym.make_vec(HARD_ENV_ID, n, vectorization_mode="vector_entry_point"), total
            )
            # SoftLandingPlanar-v0 with its default (light) gusts
            runners["planar"] = vector_env_runner(
                gym.make_vec(PLANAR_ENV_ID, n, vectorization_mode="vector_entry_point"), total
            )
        if use_parallel(n):
            # The default (parallel=None) picks the threaded kernel at this N; the serial kernel
            # alone, for comparison.
            runners["serial"] = vector_env_runner(
                gym.make_vec(ENV_ID, n, vectorization_mode="vector_entry_point", parallel=False),
                total,
            )
        if not (n == 4096 and quick):
            # The Python loop over N envs is ~100x slower: fewer steps per round (its cost is
            # per env step, so missing the reset bursts hardly changes it).
            runners["sync"] = vector_env_runner(
                gym.make_vec(ENV_ID, n, vectorization_mode="sync"), total // 20, min_iterations=20
            )
        rates = interleaved(runners, min_seconds)
        native, cartpole = rates["native"], rates["cartpole"]
        kernel = "threaded" if native_env.batch.parallel else "serial"
        report(
            Row(
                "vector",
                f"SoftLanding native, N={n}",
                native,
                "steps/s",
                f"{kernel} kernel (parallel=None)" if n >= PARALLEL_MIN_ENVS else "",
            )
        )
        if "serial" in rates:
            report(
                Row(
                    "vector",
                    f"SoftLanding native parallel=False, N={n}",
                    rates["serial"],
                    "steps/s",
                    f"default = {native / rates['serial']:.2f}x",
                )
            )
        report(
            Row(
                "vector",
                f"CartPole native, N={n}",
                cartpole,
                "steps/s",
                f"SoftLanding = {native / cartpole:.2f}x",
            )
        )
        if "sync" in rates:
            report(
                Row(
                    "vector",
                    f"SoftLanding SyncVectorEnv, N={n}",
                    rates["sync"],
                    "steps/s",
                    f"native = {native / rates['sync']:.1f}x",
                )
            )
        else:
            print(f"  {'SoftLanding SyncVectorEnv, N=4096':<48} {'skipped (--quick)':>18}")
        if "hard" in rates:
            report(
                Row(
                    "vector",
                    f"SoftLandingHard native, N={n}",
                    rates["hard"],
                    "steps/s",
                    f"= {rates['hard'] / native:.2f}x SoftLanding-v0",
                )
            )
            verdict("Hard vector env N=4096 vs v0", rates["hard"] / native, TARGET_HARD_VS_V0)
        if "planar" in rates:
            report(
                Row(
                    "vector",
                    f"SoftLandingPlanar native, N={n}",
                    rates["planar"],
                    "steps/s",
                    f"= {rates['planar'] / native:.2f}x SoftLanding-v0",
                )
            )
            verdict("Planar vector env N=4096 vs v0", rates["planar"] / native, TARGET_PLANAR_VS_V0)
        if n == 4096:
            verdict(
                "vector env N=4096 steps/s", native / 1e6, TARGET_VECTOR_4096_STEPS_S / 1e6, " M"
            )
            verdict(
                "vector env N=4096 vs CartPole vector env",
                native / cartpole,
                TARGET_VECTOR_VS_CARTPOLE,
            )

    # 3. SB3
    if not args.skip_ppo:
        print(
            "\n3. SB3 PPO (MlpPolicy, n_steps 2048/N, batch 256, n_epochs 4, CPU, 1 torch thread): "
            "training steps/s, total / rollout-only"
        )
        from stable_baselines3.common.env_util import make_vec_env

        from softland_env.sb3_vec import SoftLandingVecEnv

        timesteps = 8192 if quick else 16384
        repeats = 1 if quick else 2
        for n in (8, 64):
            makers = {
                "native": lambda n=n: SoftLandingVecEnv(n, seed=0),
                "dummy": lambda n=n: make_vec_env(ENV_ID, n_envs=n, seed=0),
            }
            best = {name: (0.0, 0.0) for name in makers}
            for _ in range(repeats):  # interleaved, best of: less exposed to other work
                for name, make in makers.items():
                    total_rate, rollout_rate = ppo_steps_per_s(make, timesteps)
                    best[name] = (max(best[name][0], total_rate), max(best[name][1], rollout_rate))
            (nat_total, nat_roll), (dum_total, dum_roll) = best["native"], best["dummy"]
            report(
                Row(
                    "ppo",
                    f"PPO native SoftLandingVecEnv, N={n}",
                    nat_total,
                    "steps/s",
                    f"rollout-only {_fmt(nat_roll, 'steps/s')}",
                )
            )
            report(
                Row(
                    "ppo",
                    f"PPO DummyVecEnv, N={n}",
                    dum_total,
                    "steps/s",
                    f"rollout-only {_fmt(dum_roll, 'steps/s')}; native = "
                    f"{nat_total / dum_total:.2f}x total, {nat_roll / dum_roll:.2f}x rollout",
                )
            )

    # 4. harness
    print("\n4. harness")
    for row in harness_benchmarks(quick):
        report(row)
        if row.name == "LQR, 100000 scenarios":
            ok = row.value <= TARGET_HARNESS_LQR_100K_S
            text = (
                f"  TARGET harness, 100 000 LQR scenarios: {row.value:.3g} s vs <= "
                f"{TARGET_HARNESS_LQR_100K_S:.3g} s: {'MET' if ok else 'MISSED'}"
            )
            lines.append(text.strip())
            print(text, flush=True)

    if hasattr(os, "getloadavg"):
        end_load = "load average at the end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
        lines.append(end_load)
        print(f"\n{end_load}")
    if args.output is not None:
        from _results import update_sections

        titles = {
            "single": "Single env",
            "vector": "Vector envs",
            "ppo": "SB3 PPO",
            "harness": "Harness",
        }
        sections = {}
        for section, title in titles.items():
            chosen = [r for r in rows if r.section == section]
            if chosen:
                body = ["| run | figure | note |", "|---|---:|---|"]
                body += [f"| {r.name} | {_fmt(r.value, r.unit)} | {r.note} |" for r in chosen]
                sections[title] = "\n".join(body)
        if lines:
            sections["Targets"] = "\n".join(f"- {line}" for line in lines)
        header = (
            f"# SoftLanding throughput{' (quick)' if quick else ''}\n\nProduced by "
            f"`.venv/bin/python benchmarks/bench_throughput.py --output benchmarks/RESULTS.md`"
            f"{' --quick' if quick else ''}; other sections by the scripts they name.\n\n"
            f"Machine: {machine}\n\n"
        )
        update_sections(args.output, sections, header)
        print(f"\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
