"""Sweep the guidance's ignition margin on the VALIDATION set (never the test set).

    python -m baselines.tune_guidance [--episodes 1000] [--margins 0.85 0.9 0.93 0.95 0.97]
        [--switch-margins 0 0.97 0.98 0.99 1]

Prints, for each ignition margin, switch margin (0: the one-phase burn; else the two-phase burn
of ``two-phase-guidance``) and dispersion scale (x1, x3), P(Vk <= 2 m/s), the mean landing speed
and the mean fuel relative to the perfect-knowledge bound. The shipped ignition margin is the
largest (least fuel) that keeps P(Vk <= 2) = 100 % at x3 on the validation set with the one-phase
burn; the shipped switch margin, the largest that keeps it with that ignition margin.
"""

from __future__ import annotations

import argparse

from baselines.guidance import GuidancePolicy
from softland_env.bound import fuel_bound
from softland_env.harness import evaluate, make_scenarios
from softland_env.params import EnvParams


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--margins", type=float, nargs="+", default=[0.85, 0.9, 0.93, 0.95, 0.97])
    parser.add_argument("--switch-margins", type=float, nargs="+", default=[0.0])
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 3.0])
    args = parser.parse_args(argv)
    params = EnvParams()  # the settings of the sweep: the policy, the runs and the bound use them
    print(
        "| margin | switch margin | dispersion | P(Vk<=2) | mean Vk [m/s] | max Vk [m/s] "
        "| fuel / bound |"
    )
    print("|---|---|---|---|---|---|---|")
    for scale in args.scales:
        scenarios = make_scenarios(args.episodes, split="validation", dispersion_scale=scale)
        bound, _ = fuel_bound(params, scenarios)
        for margin in args.margins:
            for switch in args.switch_margins:
                policy = GuidancePolicy(params, ignition_margin=margin, switch_margin=switch)
                s = evaluate(policy, scenarios, params=params, fuel_bound=bound).summary
                print(
                    f"| {margin:g} | {switch:g} | x{scale:g} | {100 * s['p_soft_2']:.1f} % | "
                    f"{s['mean']:.3f} | {s['max']:.2f} | {s['fuel_bound_ratio']:.4f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
