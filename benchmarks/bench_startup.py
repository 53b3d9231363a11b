"""Start-up cost: a fresh process's ``gym.make`` + ``reset`` + first ``step``, against CartPole-v1.

Each figure is the median of ``--repeats`` fresh Python processes (import of gymnasium and
softland_env included). "cold" starts each process with an empty numba cache folder (the kernels
compile), "warm" reuses the folder the previous process filled.

    .venv/bin/python benchmarks/bench_startup.py [--repeats 5]

The target of issue 10: warm <= 5x CartPole-v1's time in the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile

PROBE = """
import time
t0 = time.perf_counter()
import gymnasium as gym
{imports}
env = gym.make({env_id!r})
env.reset(seed=0)
env.step(env.action_space.sample())
print(time.perf_counter() - t0)
"""


def one(env_id: str, cache: str | None) -> float:
    imports = "import softland_env" if env_id.startswith("SoftLanding") else ""
    env = dict(os.environ)
    if cache is not None:
        env["SOFTLAND_CACHE_DIR"] = cache
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(imports=imports, env_id=env_id)],
        env=env, capture_output=True, text=True, check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="fresh processes per figure")
    args = parser.parse_args(argv)
    cartpole, cold, warm = [], [], []
    for _ in range(args.repeats):
        cartpole.append(one("CartPole-v1", None))
        with tempfile.TemporaryDirectory() as cache:
            cold.append(one("SoftLanding-v0", cache))
            warm.append(one("SoftLanding-v0", cache))
    cp, c, w = (statistics.median(x) for x in (cartpole, cold, warm))
    print("| run | first step from a fresh process (median) | vs CartPole-v1 |")
    print("|---|---:|---:|")
    print(f"| CartPole-v1 | {cp:.3f} s | 1.0x |")
    print(f"| SoftLanding-v0, cold cache (kernels compile) | {c:.3f} s | {c / cp:.1f}x |")
    print(f"| SoftLanding-v0, warm cache | {w:.3f} s | {w / cp:.1f}x |")
    verdict = "MET" if w <= 5 * cp else "MISSED"
    print(f"\nTARGET warm first step <= 5x CartPole-v1: {w / cp:.1f}x: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
