"""Ship a trained model as a pretrained agent: copy it, score it on the TEST set, write its card.

::

    # one run
    python -m agents.make_card --name ppo --run runs/ppo --command "python -m agents.train ..."
    # a multi-seed run (softland train --seeds ...): ships the median seed, cards the spread
    python -m agents.make_card --name ppo --seeds-report runs/ppo-ft5/seeds_report.json \
        --command "softland train --algo ppo --seeds 0-4 ..."

Writes ``agents/pretrained/<stem>.zip`` (the run's ``best_model.zip``, chosen on the validation
set), ``<stem>.json`` (machine-readable: training record, seed statistics, time to solve and
test-set figures) and ``<stem>.md``. ``<stem>`` is ``--stem``, default the name on
SoftLanding-v0 and ``<name>-hard`` on SoftLandingHard-v0 (names are unique per env; the card's
``name`` and ``env`` say where the registry lists it). The test set is used here only, once a
model is chosen: never for training or model selection.

With ``--seeds-report`` the shipped seed is the median one: the seeds sorted by the project's
rank (:func:`softland_env.scoring.rank_key`) of their VALIDATION scores at x1, x2 and x3, the
middle one taken (``--seed`` overrides, and the card then says so).
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.policy import (
    PRETRAINED_DIR,
    default_stem,
    load,
    saved_action_transform,
    vecnormalize_path,
)
from softland_env import ENV_ID
from softland_env.scoring import rank_key

TEST_EPISODES = 1000
#: The first this many test scenarios of each scale are flown again by the tests
#: (tests/agents/test_agents_planar.py): the card records their figures at ship time.
CHECK_EPISODES = 200
DISPERSION_SCALES = (1.0, 2.0, 3.0)
#: The summary keys a card carries, those the env's family has (the vertical family's P(Vk <= 2)
#: and fuel bounds, the planar family's criteria; the planar reference's keys where stored).
CARD_KEYS = (
    "p_success",
    "p_soft_2",
    "p_soft_6",
    "mean",
    "std",
    "fuel_mean",
    "fuel_bound_ratio",
    "fuel_same_speed_ratio",
    "p99",
    "max",
    "landed",
    "episodes",
    "p_success_ci95",
    "p_soft_2_ci95",
    "p_soft_6_ci95",
    "p_soft_vertical",
    "p_soft_lateral",
    "p_on_pad",
    "p_upright",
    "p_steady",
    "lateral_speed_mean",
    "miss_distance_mean",
    "tilt_mean",
    "pitch_rate_mean",
    "rcs_impulse_mean",
    "return_mean",
    "p_reachable",
    "p_success_reachable",
    "fuel_reference_ratio",
)
#: The seed-report aggregates a card carries (metric_scale keys of softland.sweeps).
SEED_KEYS = (
    "p_soft_2_x1",
    "p_soft_2_x2",
    "p_soft_2_x3",
    "mean_x1",
    "fuel_same_speed_ratio_x1",
    "fuel_bound_ratio_x1",
    "time_to_solve_s",
)
#: The same for a family without P(Vk <= 2) as its success (the planar family).
SUCCESS_SEED_KEYS = (
    "p_success_x1",
    "p_success_x2",
    "p_success_x3",
    "p_success_reachable_x1",
    "p_success_reachable_x3",
    "mean_x1",
    "fuel_mean_x1",
    "fuel_reference_ratio_x1",
    "time_to_solve_s",
)


def test_figures(
    policy: Any, n: int = TEST_EPISODES, env_id: str = ENV_ID
) -> dict[str, dict[str, Any]]:
    """Test-set figures at each dispersion scale: the harness summary's :data:`CARD_KEYS` that the
    env's family has (same-speed bound included where it has a bound) plus the std of fuel, of
    fuel / bound and of fuel / same-speed bound (used by the tests' tolerances)."""
    from agents.evaluation import ScenarioSets
    from softland_env.harness import same_speed_ratios

    sets = ScenarioSets(n, DISPERSION_SCALES, env_id=env_id, split="test")
    out = {}
    for scale, res in sets.results(policy).items():
        fig = {k: _plain(res.summary[k]) for k in CARD_KEYS if k in res.summary}
        fuel = res.records["fuel_used"]
        fig["fuel_std"] = float(np.std(fuel, ddof=1))
        bound = sets.sets[scale].fuel_bound
        if bound is not None:
            fig["fuel_bound_ratio_std"] = float(np.std(fuel / bound, ddof=1))
        if "fuel_same_speed_bound" in res.records:
            ratios = same_speed_ratios(fuel, res.records["fuel_same_speed_bound"])
            fig["fuel_same_speed_ratio_std"] = float(np.std(ratios, ddof=1))
        out[f"{scale:g}"] = fig
    return out


def check_figures(
    policy: Any, n: int = CHECK_EPISODES, env_id: str = ENV_ID
) -> dict[str, dict[str, Any]]:
    """The figures of the first ``n`` of the 1000 test scenarios of each scale, flown as
    :func:`softland_env.harness.evaluate` flies a scenario array (noise seed 0), recorded at ship
    time for the tests to fly again and compare: the float64 inference (:mod:`agents.exact`)
    makes them the same on every machine."""
    from softland_env.harness import evaluate, scale_sets

    out = {}
    for scale, scenario_set in scale_sets(env_id, DISPERSION_SCALES, TEST_EPISODES, "test").items():
        res = evaluate(policy, scenario_set.scenarios[:n], params=scenario_set.params)
        out[f"{scale:g}"] = {k: _plain(res.summary[k]) for k in CHECK_KEYS if k in res.summary}
    return out


#: What :func:`check_figures` records (what the tests compare).
CHECK_KEYS = (
    "p_success",
    "p_soft_vertical",
    "p_soft_lateral",
    "p_on_pad",
    "p_upright",
    "p_steady",
    "p_soft_2",
    "mean",
    "max",
    "fuel_mean",
    "lateral_speed_mean",
    "miss_distance_mean",
    "landed",
    "episodes",
)


def _plain(x: Any) -> Any:
    """numpy scalars and tuples as JSON's numbers and lists."""
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return float(x) if isinstance(x, (np.floating, np.integer, float, int)) else x


def median_seed(report: Mapping[str, Any]) -> tuple[dict[str, Any], list[int]]:
    """The median seed of a seeds report by :func:`rank_key` of its validation scores, and the
    seeds in rank order (best first)."""
    per_seed = list(report["per_seed"])

    def key(r: Mapping[str, Any]) -> tuple[float, float, float]:
        return rank_key({float(k.lstrip("x")): v for k, v in r["scores"].items()})

    ordered = sorted(per_seed, key=key)
    return dict(ordered[(len(ordered) - 1) // 2]), [int(r["seed"]) for r in ordered]


def write_card(
    name: str,
    run_dir: Path,
    command: str,
    model: str = "best_model.zip",
    notes: str = "",
    seeds_report: Mapping[str, Any] | None = None,
    seed_choice: str = "",
    stem: str | None = None,
) -> dict[str, Any]:
    """Copy ``run_dir/model`` to ``agents/pretrained/<stem>.zip`` and write its card (json + md)."""
    from agents.train import time_to_solve

    run_dir = Path(run_dir)
    run = json.loads((run_dir / "run.json").read_text())
    algo, env_id = run["algo"], run.get("env", ENV_ID)
    stem = stem or default_stem(name, env_id)
    src = run_dir / model
    dst = PRETRAINED_DIR / f"{stem}.zip"
    PRETRAINED_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    stats = vecnormalize_path(src)
    if stats is not None:
        shutil.copyfile(stats, PRETRAINED_DIR / f"{stem}_vecnormalize.pkl")
    best = (
        json.loads((run_dir / "best.json").read_text()) if (run_dir / "best.json").is_file() else {}
    )
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    policy = load(dst, algo=algo)
    figures = test_figures(policy, env_id=env_id)
    check = check_figures(policy, env_id=env_id)
    import stable_baselines3
    import torch

    imitation = run_dir / "imitation"
    card: dict[str, Any] = {
        "name": name,
        "env": env_id,
        "algo": algo,
        "file": f"{stem}.zip",
        "command": command,
        "seed": run["seed"],
        "n_envs": run["n_envs"],
        "total_timesteps": run["total_timesteps"],
        "selected_model": model,
        "selected_at_timesteps": best.get("timesteps"),
        "validation_at_selection": best.get("by_scale")
        or {
            "1": {
                k: best.get(k) for k in ("p_success", "p_soft_2", "p_soft_6", "mean", "fuel_mean")
            }
        },
        "wall_time_s": round(run["wall_time_s"] + run.get("imitation_wall_time_s", 0.0), 1),
        "imitation_wall_time_s": round(run.get("imitation_wall_time_s", 0.0), 1),
        "time_to_solve": time_to_solve(run_dir),
        "machine": f"{platform.machine()}, 2 CPU cores, torch threads 1 "
        f"(torch {torch.__version__}, SB3 {stable_baselines3.__version__})",
        "hyperparameters": config,
        # what agents.load replays at inference (recorded in the zip's data; agents.policy)
        "action_transform": saved_action_transform(dst),
        "warm_start": None,
        "test_set": {
            "split": "test",
            "episodes": TEST_EPISODES,
            "by_dispersion_scale": figures,
            # what the tests fly again: the first CHECK_EPISODES scenarios of each scale
            "check": {"episodes": CHECK_EPISODES, "by_dispersion_scale": check},
        },
        "notes": notes,
    }
    if (imitation / "best.json").is_file():
        start = json.loads((imitation / "best.json").read_text())
        card["warm_start"] = {
            "method": json.loads((imitation / "run.json").read_text()).get("method"),
            "selected_round": start.get("round"),
            "validation_of_the_start": start.get("by_scale"),
        }
    if card["warm_start"] is not None:
        card["warm_start"]["rl_over_start"] = start_and_final(
            imitation / "best_model.zip", dst, env_id
        )
    if seeds_report is not None:
        agg = seeds_report["aggregate"]
        card["seeds"] = {
            "seeds": seeds_report["seeds"],
            "shipped_seed": run["seed"],
            "why": seed_choice,
            "evaluation": seeds_report["evaluation"],
            "method": seeds_report["method"],
            "wall_time_s": seeds_report.get("wall_time_s"),
            "backend": seeds_report.get("backend"),
            "workers": seeds_report.get("workers"),
            "aggregate": {k: agg[k] for k in seed_keys(env_id) if k in agg},
        }
    path = PRETRAINED_DIR / f"{stem}.json"
    path.write_text(json.dumps(_finite(card), indent=2) + "\n")
    (PRETRAINED_DIR / f"{stem}.md").write_text(markdown(card))
    return card


#: Validation scenarios per scale on which the imitation start and the shipped model are compared.
START_EPISODES = 1000
#: What that comparison records per scale.
START_KEYS = (
    "p_success",
    "p_soft_2",
    "p_soft_vertical",
    "p_soft_lateral",
    "p_on_pad",
    "mean",
    "fuel_mean",
    "fuel_same_speed_ratio",
    "fuel_reference_ratio",
)


def start_and_final(
    start: Path, final: Path, env_id: str, episodes: int = START_EPISODES
) -> dict[str, Any]:
    """What the RL phase added over its imitation start: both models on the same ``episodes``
    VALIDATION scenarios at x1, x2 and x3 (the seeds report's sets), ``{"episodes",
    "imitation_start": {scale: figures}, "shipped": {scale: figures}}``."""
    from agents.evaluation import ScenarioSets

    sets = ScenarioSets(episodes, DISPERSION_SCALES, env_id=env_id)
    out: dict[str, Any] = {"episodes": episodes, "split": "validation"}
    for label, path in (("imitation_start", start), ("shipped", final)):
        out[label] = {
            f"{scale:g}": {k: _plain(r.summary[k]) for k in START_KEYS if k in r.summary}
            for scale, r in sets.results(load(path)).items()
        }
    return out


def seed_keys(env_id: str) -> tuple[str, ...]:
    """The seed-report aggregates a card of ``env_id`` carries."""
    return SEED_KEYS if _vertical(env_id) else SUCCESS_SEED_KEYS


def _vertical(env_id: str) -> bool:
    from softland_env import family_of_id

    return family_of_id(env_id).name == "vertical"


def _finite(x: Any) -> Any:
    from softland_env.io import strict_json

    return strict_json(x)


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _num(x: float | None, fmt: str = ".4f") -> str:
    return "n/a" if x is None else format(x, fmt)


#: huggingface_sb3's tags (``package_to_hub``'s metadata), the env id added per card.
HF_TAGS = ("deep-reinforcement-learning", "reinforcement-learning")


def is_numpy_policy(card: Mapping[str, Any]) -> bool:
    """A card of an agent trained on the JAX twin: a numpy policy (agents.npz_policy), not an
    SB3 zip."""
    return str(card.get("file", "")).endswith(".npz")


def front_matter(card: Mapping[str, Any]) -> str:
    """The Hugging Face model card's YAML front matter, as huggingface_sb3 writes it
    (``library_name``, ``tags``, ``model-index`` with one result: task, dataset = the env, and
    the test-set metrics, ``verified: false``), so that its tools can push the card as it is."""
    env = card.get("env", ENV_ID)  # the cards before SoftLandingHard-v0 are SoftLanding-v0's
    figures = card["test_set"]["by_dispersion_scale"]
    success = "P(Vk <= 2 m/s)" if _vertical(env) else "P(success)"
    metrics = []
    for scale, f in figures.items():
        p = f.get("p_success", f.get("p_soft_2"))
        metrics.append(
            {
                "type": "success_rate",
                "value": round(100 * float(p), 1),
                "name": f"{success} [%], test set, dispersion x{scale}",
                "verified": False,
            }
        )
    first = figures[min(figures, key=float)]
    metrics.append(
        {
            "type": "mean_landing_speed",
            "value": round(float(first["mean"]), 3),
            "name": f"mean landing speed [m/s], test set, x{min(figures, key=float)}",
            "verified": False,
        }
    )
    ratio = "fuel_same_speed_ratio" if "fuel_same_speed_ratio" in first else None
    metrics.append(
        {
            "type": "fuel_same_speed_ratio" if ratio else "mean_fuel",
            "value": round(float(first[ratio]), 4)
            if ratio
            else round(float(first["fuel_mean"]), 1),
            "name": (
                "fuel / same-speed bound, test set, x1" if ratio else "mean fuel [kg], test set, x1"
            ),
            "verified": False,
        }
    )
    if "return_mean" in first:
        metrics.append(
            {
                "type": "mean_reward",
                "value": round(float(first["return_mean"]), 2),
                "name": "mean_reward",
                "verified": False,
            }
        )
    library = card.get("library") or ("jax" if is_numpy_policy(card) else "stable-baselines3")
    meta = {
        "library_name": library,
        "tags": [env, *HF_TAGS, library],
        "model-index": [
            {
                "name": card["algo"].upper(),
                "results": [
                    {
                        "task": {
                            "type": "reinforcement-learning",
                            "name": "reinforcement-learning",
                        },
                        "dataset": {"name": env, "type": env},
                        "metrics": metrics,
                    }
                ],
            }
        ],
    }
    return "---\n" + yaml.safe_dump(meta, sort_keys=False, allow_unicode=True) + "---\n"


#: The seed aggregates' labels in the card (label, shown as a percentage).
SEED_LABELS = {
    "p_soft_2_x1": ("P(Vk <= 2) x1", True),
    "p_soft_2_x2": ("P(Vk <= 2) x2", True),
    "p_soft_2_x3": ("P(Vk <= 2) x3", True),
    "p_success_x1": ("P(success) x1", True),
    "p_success_x2": ("P(success) x2", True),
    "p_success_x3": ("P(success) x3", True),
    "p_success_reachable_x1": ("P(success | reachable) x1", True),
    "p_success_reachable_x3": ("P(success | reachable) x3", True),
    "mean_x1": ("mean Vk x1 [m/s]", False),
    "fuel_same_speed_ratio_x1": ("fuel / same-speed bound x1", False),
    "fuel_bound_ratio_x1": ("fuel / bound x1", False),
    "fuel_mean_x1": ("mean fuel x1 [kg]", False),
    "fuel_reference_ratio_x1": ("fuel / reference x1", False),
    "time_to_solve_s": ("time to solve [s]", False),
}


def markdown(card: Mapping[str, Any]) -> str:
    """The human-readable model card: the Hugging Face front matter (:func:`front_matter`),
    then the card."""
    return front_matter(card) + "\n" + card_body(card)


def _test_rows(card: Mapping[str, Any]) -> list[str]:
    """The test-set table: the vertical family's speeds and fuel bounds, or the planar family's
    criteria (one column each) and fuel."""
    figures = card["test_set"]["by_dispersion_scale"]
    if _vertical(card.get("env", ENV_ID)):
        rows = [
            "| dispersion scale | P(Vk <= 2 m/s) [95 % CI] | P(Vk <= 6 m/s) | mean Vk [m/s] | "
            "q99 Vk [m/s] | mean fuel [kg] | fuel / bound | fuel / same-speed bound |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for scale, f in figures.items():
            lo, hi = f["p_soft_2_ci95"]
            rows.append(
                f"| {scale} | {100 * f['p_soft_2']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
                f"{100 * f['p_soft_6']:.1f} % | {f['mean']:.3f} | {f['p99']:.2f} | "
                f"{f['fuel_mean']:.1f} | {f['fuel_bound_ratio']:.4f} | "
                f"{f.get('fuel_same_speed_ratio', float('nan')):.4f} |"
            )
        return rows
    reach = any("p_success_reachable" in f for f in figures.values())
    rows = [
        "| dispersion scale | P(success) [95 % CI] | P(Vk <= 2) | P(vx <= 1) | P(on pad) | "
        "P(tilt <= 5) | P(rate <= 5) | mean Vk [m/s] | mean vx [m/s] | mean miss [m] | "
        "mean fuel [kg] |"
        + (" P(reachable) | P(success, reachable) | fuel / reference |" if reach else ""),
        "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|---|---|" if reach else ""),
    ]
    for scale, f in figures.items():
        lo, hi = f["p_success_ci95"]
        cells = [
            f"{100 * f['p_success']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]",
            *(
                _pct(f.get(k))
                for k in ("p_soft_vertical", "p_soft_lateral", "p_on_pad", "p_upright", "p_steady")
            ),
            f"{f['mean']:.3f}",
            _num(f.get("lateral_speed_mean"), ".3f"),
            _num(f.get("miss_distance_mean"), ".2f"),
            f"{f['fuel_mean']:.1f}",
        ]
        if reach:
            cells += [
                _pct(f.get("p_reachable")),
                _pct(f.get("p_success_reachable")),
                _num(f.get("fuel_reference_ratio")),
            ]
        rows.append(f"| {scale} | " + " | ".join(cells) + " |")
    return rows


def card_body(card: Mapping[str, Any]) -> str:
    """The card below its front matter."""
    vertical = _vertical(card.get("env", ENV_ID))
    success = "P(Vk <= 2)" if vertical else "P(success)"
    fuel_head = "fuel / same-speed bound" if vertical else "mean fuel [kg]"

    def fuel_cell(v: Mapping[str, Any]) -> str:
        return _num(v.get("fuel_same_speed_ratio")) if vertical else _num(v.get("fuel_mean"), ".1f")

    def success_of(v: Mapping[str, Any]) -> float | None:
        return v.get("p_soft_2") if vertical else v.get("p_success")

    hp = yaml.safe_dump(card["hyperparameters"], sort_keys=False).rstrip()
    solved = card.get("time_to_solve")
    solve_text = (
        f"never reached {success} >= 99 % at x1 on the validation set"
        if not solved
        else f"{solved['wall_s']:.0f} s ({solved['wall_s'] / 60:.1f} min) after the start, "
        f"in its {solved['phase']} phase"
        + (f" at {solved['timesteps']:,} RL steps" if solved.get("timesteps") else "")
    )
    val = card["validation_at_selection"]
    val_rows = [
        f"| x{s} | {_pct(success_of(v))} | {_num(v.get('mean'), '.2f')} | {fuel_cell(v)} |"
        for s, v in val.items()
    ]
    rank_text = (
        "worst P(Vk <= 2) over the scales, then P(Vk <= 2) at x1, then fuel / same-speed bound "
        "at x1"
        if vertical
        else "worst P(success) over the scales, then P(success) at x1, then mean fuel at x1"
    )
    parts = [
        f"# Pretrained {card['algo'].upper()} agent `{card['name']}` for {card['env']}",
        "",
        f"File: `agents/pretrained/{card['file']}` (`softland evaluate --env {card['env']} "
        f'--policy {card["name"]}`, or `agents.load("{Path(card["file"]).stem}")`; action '
        f"transform at inference: `{card['action_transform']}`).",
        f"Machine-readable card: `agents/pretrained/{Path(card['file']).stem}.json`.",
        "",
        "## Training",
        "",
        "```",
        card["command"],
        "```",
        "",
        f"- shipped: seed {card['seed']}, {card['n_envs']} envs, {card['total_timesteps']:,} "
        f"RL env steps; wall time {card['wall_time_s']:.0f} s "
        f"({card['wall_time_s'] / 60:.1f} min; imitation {card['imitation_wall_time_s']:.0f} s "
        f"of it) on {card['machine']}.",
        f"- time to solve: {solve_text}.",
        f"- selected: `{card['selected_model']}` of the run at {card['selected_at_timesteps']} "
        f"RL steps, by the project's rank ({rank_text}) on VALIDATION scenarios:",
        "",
        f"| validation | {success} | mean Vk [m/s] | {fuel_head} |",
        "|---|---|---|---|",
        *val_rows,
        "",
    ]
    if card.get("warm_start"):
        ws = card["warm_start"]
        start_rows = [
            f"| x{s} | {_pct(success_of(v))} | {_num(v.get('mean'), '.2f')} | {fuel_cell(v)} |"
            for s, v in (ws.get("validation_of_the_start") or {}).items()
        ]
        parts += [
            f"Warm start: `{ws['method']}` (agents.bc), round {ws['selected_round']} kept; "
            "what RL started from, as the imitation's own round choice scored it (the first of the "
            "same validation scenarios: the imitation's `eval_episodes` per scale):",
            "",
            f"| imitation start | {success} | mean Vk [m/s] | {fuel_head} |",
            "|---|---|---|---|",
            *start_rows,
            "",
        ]
    rl = (card.get("warm_start") or {}).get("rl_over_start")
    if rl:
        parts += [
            f"What RL added: the imitation start and the shipped model on the same "
            f"{rl['episodes']} VALIDATION scenarios per scale:",
            "",
            f"| model | scale | {success} | mean Vk [m/s] | {fuel_head} |"
            + ("" if vertical else " P(Vk <= 2) | P(vx <= 1) | P(on pad) |"),
            "|---|---|---|---|---|" + ("" if vertical else "---|---|---|"),
        ]
        for label in ("imitation_start", "shipped"):
            for scale, v in rl[label].items():
                extra = (
                    ""
                    if vertical
                    else " "
                    + " | ".join(
                        _pct(v.get(k)) for k in ("p_soft_vertical", "p_soft_lateral", "p_on_pad")
                    )
                    + " |"
                )
                parts.append(
                    f"| {label.replace('_', ' ')} | x{scale} | {_pct(success_of(v))} | "
                    f"{_num(v.get('mean'), '.2f')} | {fuel_cell(v)} |{extra}"
                )
        parts.append("")
    if card.get("seeds"):
        sd = card["seeds"]
        ev = sd["evaluation"]
        saved = "policy.npz" if is_numpy_policy(card) else "best_model.zip"
        parts += [
            f"## Over {len(sd['seeds'])} seeds ({', '.join(map(str, sd['seeds']))})",
            "",
            f"Each seed's `{saved}` on {ev['episodes_per_scale']} VALIDATION scenarios "
            f"per scale. Shipped: seed {sd['shipped_seed']}, {sd['why']}. {sd['method']}. "
            f"Backend {sd['backend']}"
            + (f", {sd['workers']} workers" if sd.get("workers") else "")
            + f", {_num(sd['wall_time_s'], '.0f')} s of training for all seeds"
            + (
                " (summed over the seeds)."
                if sd["backend"] == "scored from disk"
                else " (wall time of the command)."
            ),
            "",
            "| metric | IQM | 95 % CI | per seed |",
            "|---|---|---|---|",
        ]
        for key, a in sd["aggregate"].items():
            label, pct = SEED_LABELS[key]
            digits = (
                ".0f" if key == "time_to_solve_s" else ".1f" if key == "fuel_mean_x1" else ".4f"
            )

            def fmt(x: float | None, pct: bool = pct, digits: str = digits) -> str:
                return _pct(x) if pct else _num(x, digits)

            lo, hi = a["ci95"]
            parts.append(
                f"| {label} | {fmt(a['iqm'])} | {fmt(lo)} - {fmt(hi)} | "
                f"{', '.join(fmt(v) for v in a['values'])} |"
            )
        parts.append("")
    parts += [
        "Hyperparameters:",
        "",
        "```yaml",
        hp,
        "```",
        "",
        f"## Test set ({card['test_set']['episodes']} scenarios, "
        '`make_scenarios(1000, split="test", dispersion_scale=s, dispersion=env dispersion)`)',
        "",
        *_test_rows(card),
        "",
        card["notes"],
        "",
    ]
    return "\n".join(parts)


def rewrite(stem: str) -> Path:
    """Give ``agents/pretrained/<stem>.md`` the front matter of its JSON card (no training, no
    evaluation): a card written before the front matter existed keeps its body as it is, and
    gets the metadata in front; a card that has front matter gets it written again."""
    card = json.loads((PRETRAINED_DIR / f"{stem}.json").read_text())
    path = PRETRAINED_DIR / f"{stem}.md"
    body = path.read_text()
    if body.startswith("---\n"):
        body = body[body.index("\n---\n", 3) + len("\n---\n") :].lstrip("\n")
    path.write_text(front_matter(card) + "\n" + body)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--name", required=True, help="the agent's name in its env's registry")
    parser.add_argument("--stem", default=None, help="file stem (default: see the module doc)")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--run", help="one training run's output directory")
    where.add_argument(
        "--rewrite",
        action="store_true",
        help="give the markdown card of --stem (or --name) the front matter of its JSON card",
    )
    where.add_argument("--seeds-report", help="seeds_report.json of softland train --seeds")
    parser.add_argument("--seed", type=int, default=None, help="with --seeds-report: ship this")
    parser.add_argument("--command", default=None, help="the exact training command")
    parser.add_argument("--model", default="best_model.zip")
    parser.add_argument("--notes", default="")
    args = parser.parse_args(argv)
    if args.rewrite:
        try:
            print(rewrite(args.stem or args.name))
        except ValueError as exc:
            parser.error(str(exc))
        return 0
    if args.command is None:
        parser.error("--command is required (the exact training command)")
    import torch

    torch.set_num_threads(1)
    report, why = None, ""
    if args.seeds_report:
        report = json.loads(Path(args.seeds_report).read_text())
        median, order = median_seed(report)
        chosen = median
        why = (
            f"the median seed by the project's rank of the validation scores (order, best "
            f"first: {order})"
        )
        if args.seed is not None:
            matches = [r for r in report["per_seed"] if int(r["seed"]) == args.seed]
            if not matches:
                parser.error(f"--seed {args.seed} is not in the report's seeds {report['seeds']}")
            chosen = matches[0]
            why = f"chosen by hand (--seed {args.seed}); the median seed was {median['seed']}"
        run_dir = Path(chosen["model"]).parent
    else:
        run_dir = Path(args.run)
    card = write_card(
        args.name, run_dir, args.command, args.model, args.notes, report, why, args.stem
    )
    print(json.dumps(card["test_set"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
