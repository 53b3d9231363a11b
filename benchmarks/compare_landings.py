"""Which scenarios each of two policies lands, on the same validation scenarios: both, only one,
neither. Two policies that differ by a point of P(success) may land different scenarios (a
switch between them could then beat both) or one may land a subset of the other's (it cannot).

    python benchmarks/compare_landings.py cascade-guidance convex-guidance \
        --env SoftLandingPlanar-v0 --scale 3 --episodes 300
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from softland.registry import make_policy
from softland_env.harness import ScenarioSet


def landed(name: str, env_id: str, scale: float, episodes: int) -> np.ndarray:
    """Per scenario, whether ``name`` succeeded on the first ``episodes`` of the 1000 validation
    scenarios at ``scale``."""
    scenario_set = ScenarioSet(env_id, 1000, "validation", dispersion_scale=scale)
    policy = make_policy(name, scenario_set.params, env_id=env_id)
    result = scenario_set.evaluate(policy, first=episodes)
    return np.asarray(result.records["is_success"], dtype=bool)


def overlap(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """Counts of the scenarios both / only the first / only the second / neither landed."""
    if a.shape != b.shape:
        raise ValueError(f"the two policies flew {a.size} and {b.size} scenarios")
    return {
        "episodes": int(a.size),
        "both": int(np.sum(a & b)),
        "first_only": int(np.sum(a & ~b)),
        "second_only": int(np.sum(~a & b)),
        "neither": int(np.sum(~a & ~b)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("first", help="a policy name (baseline, shipped agent or model path)")
    parser.add_argument("second")
    parser.add_argument("--env", default="SoftLandingPlanar-v0")
    parser.add_argument("--scale", type=float, default=3.0, help="dispersion scale")
    parser.add_argument("--episodes", type=int, default=300, help="first N of the 1000")
    args = parser.parse_args(argv)
    if not 1 <= args.episodes <= 1000:
        parser.error(f"--episodes must be within 1-1000, got {args.episodes}")
    t0 = time.perf_counter()
    try:
        a, b = (landed(n, args.env, args.scale, args.episodes) for n in (args.first, args.second))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    counts = overlap(a, b)
    n = counts["episodes"]
    print(
        f"{args.env}, first {n} validation scenarios at x{args.scale:g} "
        f"({time.perf_counter() - t0:.0f} s)\n"
        f"| landed by | scenarios | share |\n|---|---|---|\n"
        f"| {args.first} | {int(a.sum())} | {a.mean():.1%} |\n"
        f"| {args.second} | {int(b.sum())} | {b.mean():.1%} |\n"
        f"| both | {counts['both']} | {counts['both'] / n:.1%} |\n"
        f"| {args.first} only | {counts['first_only']} | {counts['first_only'] / n:.1%} |\n"
        f"| {args.second} only | {counts['second_only']} | {counts['second_only'] / n:.1%} |\n"
        f"| either | {n - counts['neither']} | {(n - counts['neither']) / n:.1%} |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
