"""``softland frontier``: where policies stand against the classical laws' fuel-versus-safety
curves.

    softland frontier POLICY [POLICY ...] [--env SoftLandingPlanar-v0] [--episodes 1000]
        [--plot FILE.png] [--json FILE.json] [--no-progress]

Each POLICY is a baseline, a shipped agent, ``MODULE:FACTORY``, a saved model, or the folder of
a training run whose seeds saved snapshots (``softland train --backend jax --snapshots``: every
``seed_<s>/snapshots/<steps>.npz``, in step order). Each is flown on the first ``--episodes`` of
the env's VALIDATION scenarios at x1 and x3, the leaderboard's frontier axes: the fuel figure at
x1 (against the stored reference where the set has one, as the planar env's 1000 scenarios do,
else in kg) and success at x3. Each is judged against every classical curve by the
leaderboard's rule (:meth:`softland.leaderboard.Frontier.verdict`). The curves are swept here,
on the same scenarios with the code in use (:func:`softland.leaderboard.guidance_frontier`),
beside the stored curves of the costly laws (:mod:`baselines.stored_frontier`). A run folder is
drawn as one path per seed: the trade-off the run passed through (e.g. along a fuel-price ramp).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from softland_env.io import strict_json, write_text


def snapshot_paths(run_dir: Path, every: int = 1, from_step: int = 0) -> dict[str, list[Path]]:
    """A run folder's snapshots, ``"<folder>/seed_<s>"`` -> its ``.npz`` files (named by their
    env steps) in step order, from ``from_step`` on: every ``every``-th counted back from the
    last, which is always kept."""
    seeds = sorted(run_dir.glob("seed_*/snapshots"), key=lambda p: p.parent.name)
    out = {}
    for d in seeds:
        files = sorted(
            f for f in d.glob("*.npz") if not f.stem.isdigit() or int(f.stem) >= from_step
        )
        if files:
            out[f"{run_dir.name}/{d.parent.name}"] = files[::-1][::every][::-1]
    if not out:
        raise ValueError(
            f"{run_dir} is a folder with no seed_<s>/snapshots/*.npz (from --from-step on): "
            "train it with softland train --backend jax --snapshots, or give a policy's name "
            "or file"
        )
    return out


def judge(
    policies: list[str],
    env_id: str,
    episodes: int = 1000,
    progress: bool = True,
    every: int = 1,
    from_step: int = 0,
) -> dict[str, Any]:
    """Fly ``policies`` (see the module docstring) on the frontier's scenarios; returns the
    frontier (its curves, and the single policies as its points), the runs' paths
    (label -> ``[(snapshot, fuel, P)]``) and every verdict."""
    from softland.leaderboard import (
        frontier_point,
        frontier_sets,
        guidance_frontier,
        with_stored_curves,
    )
    from softland.registry import make_policy
    from softland_env import env_params

    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if every < 1:
        raise ValueError(f"--every must be >= 1, got {every}")
    singles: list[str] = []
    runs: dict[str, list[Path]] = {}
    for spec in policies:
        path = Path(spec)
        if path.is_dir():
            runs.update(snapshot_paths(path, every, from_step))
        else:
            singles.append(spec)
    params = env_params(env_id)
    built = {spec: make_policy(spec, params, env_id=env_id) for spec in singles}  # fail early
    frontier = with_stored_curves(guidance_frontier([], env_id, episodes=episodes), env_id)
    x1_set, x3_set = frontier_sets(env_id, episodes)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        total = len(singles) + sum(len(v) for v in runs.values())
        bar = tqdm(total=total, desc="policies on the frontier", unit="policy")
    for spec, policy in built.items():
        fuel, p, _ = frontier_point(policy, x1_set, x3_set, frontier.fuel_key)
        frontier.points.append((spec, fuel, p))
        if bar is not None:
            bar.update(1)
    paths: dict[str, list[tuple[str, float, float]]] = {}
    for label, files in runs.items():
        paths[label] = []
        for file in files:
            policy = make_policy(str(file), params, env_id=env_id)
            fuel, p, _ = frontier_point(policy, x1_set, x3_set, frontier.fuel_key)
            paths[label].append((file.stem, fuel, p))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()

    def verdicts(fuel: float, p: float) -> dict[str, str]:
        return {c: frontier.verdict(c, fuel, p) for c in frontier.judged}

    return {
        "frontier": frontier,
        "paths": paths,
        "points": [
            {"policy": n, "fuel": f, "p_success_x3": p, "beats": verdicts(f, p)}
            for n, f, p in frontier.points
        ],
        "path_points": {
            label: [
                {"snapshot": s, "fuel": f, "p_success_x3": p, "beats": verdicts(f, p)}
                for s, f, p in pts
            ]
            for label, pts in paths.items()
        },
    }


def markdown(result: dict[str, Any], figure: str | None) -> str:
    """The curves and the single policies' verdicts (the leaderboard's tables), then one table
    per run: each snapshot's point and verdicts."""
    from softland.leaderboard import frontier_markdown

    frontier = result["frontier"]
    text = frontier_markdown(frontier, figure or "no figure asked for: --plot FILE.png")
    fuel = "{:.0f}" if frontier.fuel_key == "fuel_mean" else "{:.4f}"
    for label, rows in result["path_points"].items():
        text += (
            f"\n{label}: its snapshots\n\n"
            f"| snapshot | {frontier.fuel_names[1]} | {frontier.success_names[1]} % | "
            + " | ".join(f"beats {c}" for c in frontier.judged)
            + " |\n|---|---|---|"
            + "---|" * len(frontier.judged)
            + "\n"
        )
        for r in rows:
            verdicts = " | ".join(r["beats"][c] for c in frontier.judged)
            text += (
                f"| {r['snapshot']} | {fuel.format(r['fuel'])} | "
                f"{100 * r['p_success_x3']:.1f} | {verdicts} |\n"
            )
    return text


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``frontier`` subcommand to an argparse ``subparsers`` object."""
    from softland_env import ENV_ID

    parser = subparsers.add_parser(
        "frontier",
        help="judge policies against the classical fuel-versus-safety curves (validation set)",
        description=__doc__.split("\n\n", 2)[2].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "policies",
        nargs="+",
        metavar="POLICY",
        help="a baseline, a shipped agent, MODULE:FACTORY, a saved model, or a run folder "
        "with seed_<s>/snapshots/",
    )
    parser.add_argument("--env", default=ENV_ID, help=f"a registered env id (default {ENV_ID})")
    parser.add_argument(
        "--episodes",
        type=int,
        default=1000,
        help="validation scenarios per level (default 1000, the leaderboard's)",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=1,
        help="of a run's snapshots, fly every N-th counted back from the last (default 1: all)",
    )
    parser.add_argument(
        "--from-step",
        type=int,
        default=0,
        help="of a run's snapshots, only those at this many env steps or more (default 0)",
    )
    parser.add_argument("--plot", metavar="FILE.png", help="draw the curves, points and paths")
    parser.add_argument("--json", metavar="FILE.json", help="write the points and verdicts")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def run(args: argparse.Namespace) -> int:
    from softland import plots
    from softland_env import family_of_id

    family_of_id(args.env)  # an unknown env id raises here
    if not _has_frontier(args.env):
        raise ValueError(f"{args.env} has no classical frontier policies to judge against")
    result = judge(
        args.policies,
        args.env,
        args.episodes,
        progress=not args.no_progress,
        every=args.every,
        from_step=args.from_step,
    )
    frontier = result["frontier"]
    if args.plot:
        plots.plot_frontier(
            frontier.labelled_curves(),
            frontier.points,
            args.plot,
            f"{args.env}: policies against the classical frontiers (validation set)",
            xlabel=frontier.fuel_names[3],
            ylabel=frontier.success_names[3],
            paths={k: [(f, p) for _s, f, p in v] for k, v in result["paths"].items()},
        )
    if args.json:
        record = {
            **frontier.record(),
            "policies": result["points"],
            "runs": result["path_points"],
        }
        write_text(args.json, json.dumps(strict_json(record), indent=1, sort_keys=True) + "\n")
    print(markdown(result, args.plot), end="")
    for written in (args.plot, args.json):
        if written:
            print(f"wrote {written}")
    return 0


def _has_frontier(env_id: str) -> bool:
    from baselines import frontier_policies

    return bool(frontier_policies(env_id))
