"""Compare candidate models on the VALIDATION set (never the test set), ranked by our rule.

    python -m agents.select_model runs/a/best_model.zip runs/b/final_model.zip ...
        [--env SoftLandingHard-v0] [--episodes 1000] [--scales 1 2 3]

Flies each model on the env's validation scenarios at each dispersion scale (drawn with the env's
own dispersion, flown as the leaderboard flies them: :class:`agents.evaluation.ScenarioSets`) and
prints P(Vk <= 2 m/s), the mean landing speed and fuel / same-speed bound per scale, best first
by :func:`softland_env.scoring.rank_key` (worst P(Vk <= 2) over the scales, then P(Vk <= 2) at
the first scale, then fuel / same-speed bound there).
"""

from __future__ import annotations

import argparse

from agents import load
from agents.evaluation import ScenarioSets
from softland_env import ENV_ID, ENV_IDS
from softland_env.scoring import rank_key


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+")
    parser.add_argument("--env", default=ENV_ID, choices=ENV_IDS)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    sets = ScenarioSets(args.episodes, scales=args.scales, env_id=args.env)
    scored = [(path, sets.score(load(path))) for path in args.models]
    for path, scores in sorted(scored, key=lambda item: rank_key(item[1])):
        cells = [
            f"x{s:g}: P(Vk<=2)={r['p_soft_2']:.3f} mean={r['mean']:.2f} "
            f"fuel/same-speed={r['fuel_same_speed_ratio']:.4f}"
            for s, r in scores.items()
        ]
        print(path, " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
