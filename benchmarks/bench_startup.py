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
from pathlib import Path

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
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="fresh processes per figure")
    parser.add_argument(
        "--output", type=Path, help="also write the section into this markdown file"
    )
    args = parser.parse_args(argv)
    cartpole, cold, warm = [], [], []
    for _ in range(args.repeats):
        cartpole.append(one("CartPole-v1", None))
        with tempfile.TemporaryDirectory() as cache:
            cold.append(one("SoftLanding-v0", cache))
            warm.append(one("SoftLanding-v0", cache))
    cp, c, w = (statistics.median(x) for x in (cartpole, cold, warm))
    fork_ok = fork_check()
    load = "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    verdict = "MET" if w <= 5 * cp else "MISSED"
    body = "\n".join(
        [
            f"`.venv/bin/python benchmarks/bench_startup.py --repeats {args.repeats}` (medians of "
            f"{args.repeats} fresh processes each; load average at the end {load}).",
            "",
            "| run | first step from a fresh process (median) | vs CartPole-v1 |",
            "|---|---:|---:|",
            f"| CartPole-v1 | {cp:.3f} s | 1.0x |",
            f"| SoftLanding-v0, cold cache (kernels compile) | {c:.3f} s | {c / cp:.1f}x |",
            f"| SoftLanding-v0, warm cache | {w:.3f} s | {w / cp:.1f}x |",
            "",
            f"- TARGET warm first step <= 5x CartPole-v1: {w / cp:.1f}x: {verdict}",
            "- Fork test (issue 10's sequence: a threaded N=4096 vector env stepped, then a forked "
            "child does the same): "
            f"{'the child exits 0 with the same numbers' if fork_ok else 'FAILED'} "
            f"(numba threading layer: workqueue). Also `tests/softland_env/test_kernel_cache.py`.",
        ]
    )
    print(body)
    if args.output is not None:
        sys.path.insert(0, str(Path(__file__).parent))
        from _results import update_sections

        update_sections(args.output, {"Start-up and fork safety": body})
        print(f"\nwrote {args.output}")
    return 0


FORK_PROBE = """
import multiprocessing as mp, numpy as np
from softland_env.vertical import SoftLandingVectorEnv
def run(q=None):
    env = SoftLandingVectorEnv(4096, parallel=True)
    env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.ones((4096, 1), np.float32))
    if q is not None:
        q.put(float(obs.sum()))
    return float(obs.sum())
if __name__ == "__main__":
    a = run()
    ctx = mp.get_context("fork"); q = ctx.Queue()
    p = ctx.Process(target=run, args=(q,)); p.start()
    b = q.get(timeout=120); p.join(30)
    print("OK" if p.exitcode == 0 and a == b else f"FAIL {p.exitcode}")
"""


def fork_check() -> bool:
    """Issue 10's fork sequence in a fresh interpreter: True if the forked child survives."""
    out = subprocess.run(
        [sys.executable, "-c", FORK_PROBE], capture_output=True, text=True, timeout=300
    )
    return out.stdout.strip().endswith("OK")


if __name__ == "__main__":
    sys.exit(main())
