"""Time of the perfect-knowledge fuel bound (softland_env.bound.fuel_bound), per scenario.

    python benchmarks/bench_bound.py              # 1000 scenarios per set, best of 3
    python benchmarks/bench_bound.py --episodes 300 --repeats 1

For SoftLanding-v0 and SoftLandingHard-v0 at dispersion x1 and x3 (the test sets the leaderboard
uses), the zero-speed bound and the same-speed bound (at landing speeds spread over 0 ... 6 m/s),
each timed three ways in the same process, in turns: the plain flights (``shoot_trigger`` and
``fly_programme`` from the start, one thread: the bound before the free-fall table), the
table-resumed shooting on one thread, and the same on numba's threads (the default). Checks that
the three give the same numbers bit for bit.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import numba

import softland_env  # noqa: F401  (registers the envs)
from softland_env._jit import THREADING_LAYER
from softland_env.bound import fuel_bound
from softland_env.harness import make_scenarios


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    threads = numba.get_num_threads()
    print(f"threads {threads} ({THREADING_LAYER}), load {os.getloadavg()}")
    for env_id in ("SoftLanding-v0", "SoftLandingHard-v0"):
        params = gym.make(env_id).unwrapped.params
        for scale in (1.0, 3.0):
            sc = make_scenarios(
                args.episodes, dispersion_scale=scale, dispersion=dict(params.dispersion)
            )
            speeds = np.random.default_rng(0).uniform(0.0, 6.0, len(sc))
            for label, ls in (("zero-speed", None), ("same-speed", speeds)):
                ways = {
                    "plain, 1 thread": (True, 1),
                    "table, 1 thread": (False, 1),
                    f"table, {threads} threads": (False, threads),
                }
                best = dict.fromkeys(ways, float("inf"))
                out = {}
                for _ in range(args.repeats):
                    for way, (plain, n_threads) in ways.items():
                        numba.set_num_threads(n_threads)
                        t0 = time.perf_counter()
                        out[way] = fuel_bound(params, sc, ls, _plain=plain)
                        best[way] = min(best[way], time.perf_counter() - t0)
                numba.set_num_threads(threads)
                ref = out["plain, 1 thread"]
                same = all(
                    a.tobytes() == b.tobytes()
                    for o in out.values()
                    for a, b in zip(o, ref, strict=True)
                )
                figures = ", ".join(f"{way} {1e3 * t / len(sc):.3f} ms" for way, t in best.items())
                gain = best["plain, 1 thread"] / min(best.values())
                print(
                    f"{env_id} x{scale:g} {label}: per scenario {figures}; "
                    f"{gain:.1f}x; identical: {same}",
                    flush=True,
                )
    print(f"load at the end {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
