"""Tune the cascade guidance's gains on the VALIDATION set (never the test set).

    python -m baselines.tune_cascade [--episodes 200] [--scales 1 3] [--rounds 1]
        [--gains position_gain speed_gain ...] [--factors 0.5 0.75 1.33 2]
        [--policy cascade-guidance | convex-guidance] [--start name=value ...]

A coordinate search: from the shipped gains (:data:`baselines.cascade.DEFAULT_GAINS`), one gain
at a time, each of ``--factors`` times its current value (clipped to its admissible range) is
flown on the SoftLandingPlanar-v0 validation scenarios at each dispersion scale of ``--scales``;
the gain keeps the value with the highest mean P(success) over the scales (the current value on
a tie). Prints one row per trial (P(success) at each scale, the objective, whether it is kept)
and, at the end, the gains found. ``--policy convex-guidance`` searches the same gains for
convex-guidance, whose lateral and attitude loops are the cascade's (flown over its plan's time
left); ``--start`` sets gains before the search.
"""

from __future__ import annotations

import argparse
import math

from baselines.cascade import DEFAULT_GAINS, GAIN_RANGES, CascadeGuidancePolicy
from baselines.common import BaselinePolicy
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID

#: The gains searched by default, in search order: the lateral loop, the tilt bounds, the coast,
#: the attitude loop (the vertical channel keeps the two-phase guidance's tuned margins).
SEARCHED = (
    "aim_radius",
    "position_gain",
    "speed_gain",
    "min_time_to_go",
    "max_tilt",
    "final_tilt",
    "taper_time",
    "coast_gain",
    "coast_max_tilt",
    "lead_time",
    "attitude_frequency",
    "attitude_damping",
    "max_turn_rate",
)


def candidates(name: str, value: float, factors: list[float]) -> list[float]:
    """The values tried for gain ``name`` now at ``value``: ``value`` times each factor, rounded
    to 3 significant digits, within the gain's range, without repeats (``value`` itself first)."""
    low, high, low_open = GAIN_RANGES[name]
    out = [value]
    base = value if value != 0 else 0.1
    for f in factors:
        c = float(f"{base * f:.3g}")
        c = min(max(c, low), high)
        if (low_open and c <= low) or c in out:
            continue
        out.append(c)
    return out


def policy_class(name: str) -> type[BaselinePolicy]:
    """The policy whose gains are searched: ``cascade-guidance`` or ``convex-guidance``."""
    if name == "convex-guidance":
        from baselines.convex import ConvexGuidancePolicy

        return ConvexGuidancePolicy
    return CascadeGuidancePolicy


def objective(
    gains: dict[str, float], sets: list[ScenarioSet], policy: str = "cascade-guidance"
) -> list[float]:
    """P(success) of ``policy`` with ``gains`` on each scenario set."""
    cls = policy_class(policy)
    out = []
    for ss in sets:
        policy_ = cls(ss.params, **gains)
        out.append(float(ss.evaluate(policy_).summary["p_success"]))
    return out


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 3.0])
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--gains", nargs="+", default=list(SEARCHED), choices=list(DEFAULT_GAINS))
    parser.add_argument("--factors", type=float, nargs="+", default=[0.5, 0.75, 1.33, 2.0])
    parser.add_argument(
        "--policy", default="cascade-guidance", choices=["cascade-guidance", "convex-guidance"]
    )
    parser.add_argument("--start", nargs="*", default=[], metavar="NAME=VALUE")
    args = parser.parse_args(argv)
    sets = [
        ScenarioSet(PLANAR_ENV_ID, args.episodes, "validation", dispersion_scale=s, bounds=False)
        for s in args.scales
    ]
    gains = dict(DEFAULT_GAINS)
    for item in args.start:
        name, value = item.split("=", 1)
        if name not in DEFAULT_GAINS:
            parser.error(f"--start: unknown gain {name!r}; known: {sorted(DEFAULT_GAINS)}")
        try:
            gains[name] = float(value)
        except ValueError:
            parser.error(f"--start: {name} must be a number, got {value!r}")
    scales = " | ".join(f"P(success) x{s:g}" for s in args.scales)
    print(f"| round | gain | value | {scales} | mean | kept |")
    print("|---|---|---|" + "---|" * len(args.scales) + "---|---|")
    best = objective(gains, sets, args.policy)
    best_mean = sum(best) / len(best)
    cells = " | ".join(f"{100 * p:.1f} %" for p in best)
    start = "(start)" if args.start else "(shipped)"
    print(f"| 0 | {start} | - | {cells} | {100 * best_mean:.2f} % | yes |", flush=True)
    for rnd in range(1, args.rounds + 1):
        for name in args.gains:
            for value in candidates(name, gains[name], args.factors)[1:]:
                trial = {**gains, name: value}
                if trial["final_tilt"] > trial["max_tilt"]:
                    continue
                rates = objective(trial, sets, args.policy)
                mean = sum(rates) / len(rates)
                kept = mean > best_mean + 1e-12
                if kept:
                    gains, best, best_mean = trial, rates, mean
                cells = " | ".join(f"{100 * p:.1f} %" for p in rates)
                print(
                    f"| {rnd} | {name} | {value:g} | {cells} | {100 * mean:.2f} % | "
                    f"{'yes' if kept else ''} |",
                    flush=True,
                )
    print()
    print("gains:", {k: (v if math.isfinite(v) else str(v)) for k, v in gains.items()})
    return gains


if __name__ == "__main__":
    main()
