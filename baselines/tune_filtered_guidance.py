"""Sweep the filtered guidance's parameters on the VALIDATION set (never the test set).

    python -m baselines.tune_filtered_guidance [--env SoftLandingHard-v0] [--episodes 2000]
        [--scales 1 2 3] [--grid] [--touchdown-speed 0.25 0.5 1 ...] [--onset-margin ...] ...

By default each parameter is varied in turn around the shipped defaults (the others held at
theirs); ``--grid`` flies every combination of the values given instead. Prints, for each setting,
P(Vk <= 2 m/s) at each dispersion scale, the mean and largest landing speed, the share of episodes
whose engine stopped above the ground (V = 0, then a free fall) and the mean fuel relative to the
perfect-knowledge bound, then the rule's pick: the highest P(Vk <= 2) at the worst of the scales,
then the lowest largest landing speed over all scales (to 0.1 m/s: the margin to the 2 m/s line),
then the least fuel at the first scale. The shipped defaults are its pick, with
``switch_margin`` 0 (the one-phase burn); ``two-phase-filtered-guidance``'s switch margin
(:data:`baselines.filtered_guidance.TWO_PHASE_TUNING`) is the pick of
``--grid --episodes 5000 --switch-margin 0.95 0.96 0.97 0.98``, the rest at the defaults.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

from baselines.filtered_guidance import DEFAULT_TUNING, FilteredGuidancePolicy
from softland_env import HARD_ENV_ID, env_params
from softland_env.bound import fuel_bound
from softland_env.harness import evaluate, make_scenarios

SWEEP = {
    "ignition_margin": [0.9, 0.93, 0.95, 0.97],
    "onset_margin": [0.0, 0.15, 0.3, 0.5],
    "touchdown_speed": [0.0, 0.25, 0.5, 1.0, 1.5],
    "aim_sigmas": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
    "lag_lead": [0.0, 0.5, 1.0],
    "process_noise": [0.01, 0.05, 0.1, 0.3],
    "switch_margin": [0.0, 0.95, 0.96, 0.97, 0.98, 0.99],
}


def settings_to_fly(values: dict[str, list[float]], grid: bool) -> list[dict[str, float]]:
    """The tunings of the sweep: every combination (``grid``), or one parameter at a time."""
    if grid:
        names = list(values)
        return [
            dict(zip(names, combo, strict=True)) for combo in itertools.product(*values.values())
        ]
    out: list[dict[str, float]] = []
    for name, options in values.items():
        for value in options:
            tuning = {**DEFAULT_TUNING, name: value}
            if tuning not in out:
                out.append(tuning)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default=HARD_ENV_ID, help="env id whose settings to fly")
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    parser.add_argument("--grid", action="store_true", help="every combination of the values")
    for name, default in SWEEP.items():
        parser.add_argument(
            "--" + name.replace("_", "-"),
            type=float,
            nargs="+",
            default=None,
            help=f"values to sweep (default {default}; with --grid, the shipped "
            "default unless given)",
        )
    args = parser.parse_args(argv)
    params = env_params(args.env)  # the settings of the sweep: policy, runs and bound use them
    values = {}
    for name, default in SWEEP.items():
        given = getattr(args, name)
        values[name] = (
            given if given is not None else ([DEFAULT_TUNING[name]] if args.grid else default)
        )
    tunings = settings_to_fly(values, args.grid)
    sets = []
    for scale in args.scales:
        scenarios = make_scenarios(
            args.episodes,
            split="validation",
            dispersion=dict(params.dispersion),
            dispersion_scale=scale,
        )
        sets.append((scale, scenarios, fuel_bound(params, scenarios)[0]))
    names = list(SWEEP)
    head = (
        names
        + [f"P(Vk<=2) x{s:g}" for s in args.scales]
        + [
            f"mean Vk x{args.scales[0]:g}",
            "max Vk (all scales)",
            f"stopped above ground x{args.scales[0]:g}",
        ]
        + [f"fuel / bound x{s:g}" for s in args.scales]
    )
    print(f"# {args.env}, {args.episodes} validation scenarios per scale", flush=True)
    print("| " + " | ".join(head) + " |", "|" + "---|" * len(head), sep="\n", flush=True)
    best = None
    start = time.perf_counter()
    for i, tuning in enumerate(tunings, 1):
        policy = FilteredGuidancePolicy(params, **tuning)
        results = [
            evaluate(policy, scenarios, params=params, fuel_bound=bound)
            for _scale, scenarios, bound in sets
        ]
        summaries = [r.summary for r in results]
        first = results[0].records
        s0 = summaries[0]
        worst = max(s["max"] for s in summaries)
        cells = [f"{tuning[n]:g}" for n in names]
        cells += [f"{100 * s['p_soft_2']:.2f} %" for s in summaries]
        cells += [
            f"{s0['mean']:.3f}",
            f"{worst:.2f}",
            f"{100 * first['engine_stopped_above_ground'].mean():.1f} %",
        ]
        cells += [f"{s['fuel_bound_ratio']:.4f}" for s in summaries]
        print("| " + " | ".join(cells) + " |", flush=True)
        print(
            f"  [{i}/{len(tunings)}, {time.perf_counter() - start:.0f} s]",
            file=sys.stderr,
            flush=True,
        )
        key = (min(s["p_soft_2"] for s in summaries), -round(worst, 1), -s0["fuel_bound_ratio"])
        if best is None or key > best[0]:
            best = (key, tuning)
    assert best is not None
    print(
        f"\nrule's pick (highest worst-scale P(Vk<=2), then lowest max Vk to 0.1 m/s, then least "
        f"fuel): {best[1]}"
    )


if __name__ == "__main__":
    main()
