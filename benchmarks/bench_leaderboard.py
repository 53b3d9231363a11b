"""Wall time of ``softland leaderboard`` with a warm kernel cache (target: <= 60 s on 2 cores).

    python benchmarks/bench_leaderboard.py               # one warm-up run, then 2 timed runs
    python benchmarks/bench_leaderboard.py --repeats 1 --no-warmup

Each run is a fresh process of ``softland leaderboard --output-dir TMP --no-progress`` (every
env, agents and frontiers included, the outputs written to a temporary folder, results/ left
alone). The warm-up run fills numba's cache, so the timed runs are "warm". Prints each run's wall
time with the load average (1, 5, 15 min) before and after it, and the verdict on the best run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_WARM_S = 60.0


def _load() -> str:
    return "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def run_once(extra: list[str]) -> float:
    softland = Path(sys.executable).with_name("softland")
    cmd = [str(softland)] if softland.exists() else [sys.executable, "-m", "softland.cli"]
    with tempfile.TemporaryDirectory() as out:
        cmd += ["leaderboard", "--output-dir", out, "--no-progress", *extra]
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--no-warmup", action="store_true", help="the cache is known to be warm")
    parser.add_argument("extra", nargs="*", help="more arguments for softland leaderboard")
    args = parser.parse_args(argv)
    if not args.no_warmup:
        print(f"warm-up run (load {_load()}) ...", flush=True)
        print(f"  {run_once(args.extra):.1f} s", flush=True)
    times = []
    for k in range(args.repeats):
        before = _load()
        seconds = run_once(args.extra)
        times.append(seconds)
        print(f"run {k + 1}: {seconds:.1f} s  (load before {before}, after {_load()})", flush=True)
    best = min(times)
    verdict = "MET" if best <= TARGET_WARM_S else "MISSED"
    print(f"TARGET softland leaderboard, warm: {best:.1f} s vs <= {TARGET_WARM_S:.0f} s: {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
