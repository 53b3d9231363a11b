"""Compare candidate models on the VALIDATION set at x1 and x2 dispersion (never the test set).

    python -m agents.select_model runs/a/best_model.zip runs/b/final_model.zip ...

Prints P(Vk <= 2 m/s), the mean landing speed and fuel / bound of each on 1000 validation
scenarios per dispersion level; the shipped agents were picked with it (see their cards).
"""

from __future__ import annotations

import argparse

from agents import load
from softland_env.bound import fuel_bound
from softland_env.harness import evaluate, make_scenarios
from softland_env.params import EnvParams


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 2.0])
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    sets = {
        s: make_scenarios(args.episodes, split="validation", dispersion_scale=s)
        for s in args.scales
    }
    bounds = {s: fuel_bound(EnvParams(), sc)[0] for s, sc in sets.items()}
    for path in args.models:
        cells = []
        for s in args.scales:
            r = evaluate(load(path), sets[s], fuel_bound=bounds[s]).summary
            cells.append(
                f"x{s:g}: P(Vk<=2)={r['p_soft_2']:.3f} mean={r['mean']:.2f} "
                f"fuel/bound={r['fuel_bound_ratio']:.4f}"
            )
        print(path, " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
