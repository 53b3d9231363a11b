"""convex-guidance's figures and cost on SoftLandingPlanar-v0, beside cascade-guidance's.

    python benchmarks/bench_convex.py [--split test] [--episodes 1000] [--scales 1 2 3]
        [--no-cascade] [--set name=value ...] [--real-time]

Per scale, on the split's scenarios (the harness's ScenarioSet, as ``softland evaluate``):
P(success), mean fuel, the failures by criterion, ``p_reachable``, ``p_success_reachable`` and
``fuel_reference_ratio`` where the set's convex reference is stored, the SOCP calls' wall time
p50 / p99 and their Clarabel iterations p50 / p99 / max, the deadline misses (calls stopped by
the iteration budget without a solution; ``calls_at_budget`` also counts those flown "almost
solved"), the wall-clock overruns (calls past ``deadline``: counted and flown, unless
``--real-time``), the solver failures, and the wall time of the whole evaluation (one process,
the batch's SOCPs solved row by row). ``--set`` overrides a setting of the policy (tuning, on
the validation split only).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from baselines.cascade import CascadeGuidancePolicy
from baselines.convex import ConvexGuidancePolicy
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.records import CRITERIA


def run(policy, ss: ScenarioSet) -> dict:
    start = time.perf_counter()
    result = ss.evaluate(policy)
    wall = time.perf_counter() - start
    rec, summary = result.records, result.summary
    out = {
        "p_success": float(summary["p_success"]),
        "fuel_mean": float(summary["fuel_mean"]),
        "failures": int((~rec["is_success"].astype(bool)).sum()),
        "missed": {c: int((~rec[c].astype(bool)).sum()) for c in CRITERIA},
        "wall_s": round(wall, 1),
    }
    # the set's stored convex reference, where there is one (ScenarioSet.reference)
    for key in ("p_reachable", "p_success_reachable", "fuel_reference_ratio"):
        if key in summary:
            out[key] = float(summary[key])
    if isinstance(policy, ConvexGuidancePolicy):
        times = np.asarray(policy.solve_times) * 1e3
        iterations = np.asarray(policy.solve_iterations)
        out.update(
            socp_calls=int(times.size),
            solve_ms_p50=round(float(np.percentile(times, 50)), 2),
            solve_ms_p99=round(float(np.percentile(times, 99)), 2),
            iterations_p50=float(np.percentile(iterations, 50)),
            iterations_p99=float(np.percentile(iterations, 99)),
            iterations_max=int(iterations.max()),
            iteration_budget=policy.iteration_budget,
            # calls that used the whole budget: misses, or flown "almost solved"
            calls_at_budget=int(np.sum(iterations >= policy.iteration_budget)),
            deadline_misses=policy.deadline_misses,
            deadline_ms=policy.deadline * 1e3,
            wall_overruns=policy.wall_overruns,
            solver_failures=policy.failures,
        )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="test", choices=["test", "validation"])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    parser.add_argument("--no-cascade", action="store_true")
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE")
    parser.add_argument(
        "--real-time",
        action="store_true",
        help="enforce the wall-clock deadline as well (figures then depend on the load)",
    )
    args = parser.parse_args(argv)
    settings = {k: float(v) for k, v in (item.split("=", 1) for item in args.set)}
    for scale in args.scales:
        ss = ScenarioSet(PLANAR_ENV_ID, args.episodes, args.split, dispersion_scale=scale)
        rows = {
            "convex-guidance": run(
                ConvexGuidancePolicy(ss.params, real_time=args.real_time, **settings), ss
            )
        }
        if not args.no_cascade:
            rows["cascade-guidance"] = run(CascadeGuidancePolicy(ss.params), ss)
        for name, row in rows.items():
            print(json.dumps({"split": args.split, "scale": scale, "policy": name, **row}))


if __name__ == "__main__":
    main()
