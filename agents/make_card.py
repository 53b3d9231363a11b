"""Ship a trained model as a pretrained agent: copy it, score it on the TEST set, write its card.

::

    python -m agents.make_card --algo ppo --run runs/ppo \
        --command "python -m agents.train --algo ppo"

Writes ``agents/pretrained/<algo>.zip`` (the run's ``best_model.zip``, chosen on the validation
set), ``<algo>.json`` (machine-readable: training record and test-set figures) and ``<algo>.md``.
The test set is used here only, once a model is chosen: never for training or model selection.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.policy import (
    PRETRAINED_DIR,
    load,
    saved_action_transform,
    vecnormalize_path,
)

TEST_EPISODES = 1000
DISPERSION_SCALES = (1.0, 2.0)
CARD_KEYS = (
    "p_soft_2",
    "p_soft_6",
    "mean",
    "std",
    "fuel_mean",
    "fuel_bound_ratio",
    "p99",
    "max",
    "landed",
    "episodes",
    "p_soft_2_ci95",
    "p_soft_6_ci95",
)


def test_figures(policy: Any, n: int = TEST_EPISODES) -> dict[str, dict[str, Any]]:
    """Test-set figures at each dispersion scale: the harness summary plus the std of fuel and of
    fuel / bound (used by the tests' tolerances)."""
    from softland_env.bound import fuel_bound
    from softland_env.harness import evaluate, make_scenarios
    from softland_env.params import EnvParams

    out = {}
    for scale in DISPERSION_SCALES:
        scenarios = make_scenarios(n, split="test", dispersion_scale=scale)
        bound, _ = fuel_bound(EnvParams(), scenarios)
        res = evaluate(policy, scenarios, fuel_bound=bound)
        fig = {k: res.summary[k] for k in CARD_KEYS}
        fig["fuel_std"] = float(np.std(res.records["fuel_used"], ddof=1))
        fig["fuel_bound_ratio_std"] = float(np.std(res.records["fuel_used"] / bound, ddof=1))
        out[f"{scale:g}"] = fig
    return out


def write_card(
    algo: str, run_dir: Path, command: str, model: str = "best_model.zip", notes: str = ""
) -> dict[str, Any]:
    """Copy ``run_dir/model`` to ``agents/pretrained/<algo>.zip`` and write its card (json + md)."""
    run_dir = Path(run_dir)
    src = run_dir / model
    dst = PRETRAINED_DIR / f"{algo}.zip"
    PRETRAINED_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    stats = vecnormalize_path(src)
    if stats is not None:
        shutil.copyfile(stats, PRETRAINED_DIR / f"{algo}_vecnormalize.pkl")
    run = json.loads((run_dir / "run.json").read_text())
    best = (
        json.loads((run_dir / "best.json").read_text()) if (run_dir / "best.json").is_file() else {}
    )
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    figures = test_figures(load(dst, algo=algo))
    import stable_baselines3
    import torch

    card = {
        "name": algo,
        "algo": algo,
        "file": f"{algo}.zip",
        "command": command,
        "seed": run["seed"],
        "n_envs": run["n_envs"],
        "total_timesteps": run["total_timesteps"],
        "selected_model": model,
        "selected_at_timesteps": best.get("timesteps"),
        "validation_at_selection": {
            k: best.get(k)
            for k in ("p_soft_2", "p_soft_6", "mean", "fuel_mean", "fuel_bound_ratio")
        },
        "wall_time_s": round(run["wall_time_s"], 1),
        "machine": f"{platform.machine()}, 2 CPU cores, torch threads 1 "
        f"(torch {torch.__version__}, SB3 {stable_baselines3.__version__})",
        "hyperparameters": config,
        # what agents.load replays at inference (recorded in the zip's data; agents.policy)
        "action_transform": saved_action_transform(dst),
        "test_set": {"split": "test", "episodes": TEST_EPISODES, "by_dispersion_scale": figures},
        "notes": notes,
    }
    (PRETRAINED_DIR / f"{algo}.json").write_text(json.dumps(card, indent=2) + "\n")
    (PRETRAINED_DIR / f"{algo}.md").write_text(markdown(card))
    return card


def markdown(card: dict[str, Any]) -> str:
    """The human-readable model card."""
    rows = []
    for scale, f in card["test_set"]["by_dispersion_scale"].items():
        lo, hi = f["p_soft_2_ci95"]
        rows.append(
            f"| {scale} | {100 * f['p_soft_2']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
            f"{100 * f['p_soft_6']:.1f} % | {f['mean']:.3f} | {f['p99']:.2f} | "
            f"{f['fuel_mean']:.1f} | {f['fuel_bound_ratio']:.4f} |"
        )
    hp = yaml.safe_dump(card["hyperparameters"], sort_keys=False).rstrip()
    v = card["validation_at_selection"]
    return f"""# Pretrained {card["algo"].upper()} agent for SoftLanding-v0

File: `agents/pretrained/{card["file"]}` (load with `agents.load("{card["name"]}")`; action
transform at inference: `{card["action_transform"]}`).
Machine-readable card: `agents/pretrained/{card["name"]}.json`.

## Training

```
{card["command"]}
```

- seed {card["seed"]}, {card["n_envs"]} envs, {card["total_timesteps"]:,} env steps;
  wall time {card["wall_time_s"]:.0f} s ({card["wall_time_s"] / 60:.1f} min) on {card["machine"]}.
- Shipped model: `{card["selected_model"]}` of the run, chosen on 200 VALIDATION scenarios
  (rank: P(Vk <= 2 m/s), then fuel / bound) at {card["selected_at_timesteps"]} steps:
  validation p_soft_2 {v["p_soft_2"]}, mean Vk {v["mean"]}, fuel ratio {v["fuel_bound_ratio"]}.

Hyperparameters (rl-zoo3 format):

```yaml
{hp}
```

## Test set (1000 scenarios, `make_scenarios(1000, split="test", dispersion_scale=s)`)

| dispersion scale | P(Vk <= 2 m/s) [95 % CI] | P(Vk <= 6 m/s) | mean Vk [m/s] | q99 Vk [m/s] | mean fuel [kg] | fuel / bound |
|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Targets of the issue: P(Vk <= 2) >= 99.9 % at scale 1 and >= 99 % at scale 2, fuel / bound <= 1.03.

{card["notes"]}
"""  # noqa: E501 - the markdown table of the card is one line a row


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", required=True)
    parser.add_argument("--run", required=True, help="the training run's output directory")
    parser.add_argument("--command", required=True, help="the exact training command")
    parser.add_argument("--model", default="best_model.zip")
    parser.add_argument("--notes", default="")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    card = write_card(args.algo, Path(args.run), args.command, args.model, args.notes)
    print(json.dumps(card["test_set"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
