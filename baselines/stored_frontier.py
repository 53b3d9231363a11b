"""Stored fuel-versus-safety curves of the classical laws too costly for the leaderboard's frontier.

    python -m baselines.stored_frontier [--policy convex-guidance] [--episodes 300] [--workers 2]

The leaderboard sweeps the ignition margin of the cheap guidance laws on 1000 validation scenarios
per level in every run (``softland.leaderboard.guidance_frontier``). ``convex-guidance`` costs
about 0.2 s of SOCPs an episode, so its curve is computed once, by this command, the same way on
the first ``--episodes`` scenarios of the same validation sets (x1 for the fuel, x3 for the
success), and stored beside this module (``frontier_data/<policy>.<env id>.json``) with a hash of
the code its figures depend on: the laws' modules and the env family's (as syntax trees without
docstrings: a comment or docstring edit leaves the curve current). :func:`load` returns
a curve only where that hash is today's: a change of the law or of the physics is never drawn
with an old curve (``softland leaderboard`` then says so, and names this command).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: The laws whose curve is stored, and the env they fly.
STORED_POLICIES = {"convex-guidance": "SoftLandingPlanar-v0"}
#: The ignition margins swept (the leaderboard's frontier sweeps twelve; these span them).
MARGINS = (0.85, 0.9, 0.93, 0.97, 1.0)
DEFAULT_EPISODES = 300
DATA_DIR = Path(__file__).with_name("frontier_data")
#: The sources a stored curve depends on, relative to the site of ``baselines`` and of
#: ``softland_env``: the laws, and the env family's physics, settings, scenarios and records.
SOURCES = {
    "baselines": ("cascade.py", "common.py", "convex.py", "guidance.py"),
    "softland_env": (
        "scoring.py",
        "summary.py",
        "planar/family.py",
        "planar/params.py",
        "planar/physics.py",
        "planar/records.py",
        "planar/reference.py",
        "planar/scenario.py",
        "planar/transition.py",
    ),
}


def sources_hash() -> str:
    """A hash of :data:`SOURCES`' code as this tree has it: each file's syntax tree without
    docstrings (:func:`softland_env.planar.reference_store.syntax_text`), so that comments,
    docstrings and formatting leave a stored curve current and any other edit makes it stale."""
    import baselines
    import softland_env
    from softland_env.planar.reference_store import syntax_text

    roots = {
        "baselines": Path(baselines.__file__).parent,
        "softland_env": Path(softland_env.__file__).parent,
    }
    digest = hashlib.sha256()
    for package, names in SOURCES.items():
        for name in names:
            digest.update(f"{package}/{name}\0".encode())
            digest.update(syntax_text((roots[package] / name).read_text()).encode())
    return digest.hexdigest()[:24]


def path_of(policy: str, env_id: str) -> Path:
    return DATA_DIR / f"{policy}.{env_id}.json"


def point(policy: str, env_id: str, margin: float, scale: float, episodes: int) -> dict:
    """``policy`` at one ignition margin on the first ``episodes`` of the 1000 validation
    scenarios at ``scale``: the summary figures a curve needs (P(success), the fuel figures, the
    policy's deadline misses and solver failures where it counts them)."""
    from baselines import BASELINES
    from softland_env.harness import ScenarioSet
    from softland_env.scoring import success

    ss = ScenarioSet(env_id, 1000, "validation", dispersion_scale=scale)
    law = next(b for b in BASELINES if b.name == policy).build(ss.params, ignition_margin=margin)
    summary = ss.evaluate(law, first=episodes).summary
    out = {"margin": margin, "scale": scale, "p_success": success(summary)}
    for key in ("fuel_reference_ratio", "fuel_mean"):
        if key in summary:
            out[key] = float(summary[key])
    for key in ("deadline_misses", "failures"):
        if hasattr(law, key):
            out[key] = int(getattr(law, key))
    return out


def compute(
    policy: str = "convex-guidance",
    episodes: int = DEFAULT_EPISODES,
    margins: Sequence[float] = MARGINS,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """The curve of ``policy``: per margin (fuel / reference at x1, P(success) at x3), flown
    over ``workers`` spawned processes (one margin and level each)."""
    if policy not in STORED_POLICIES:
        raise ValueError(f"no stored curve for {policy!r}; known: {sorted(STORED_POLICIES)}")
    if not 0 < episodes <= 1000:
        raise ValueError(f"episodes must be in 1..1000, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    env_id = STORED_POLICIES[policy]
    jobs = [(policy, env_id, float(m), s, episodes) for m in margins for s in (1.0, 3.0)]
    start = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), desc=f"{policy} frontier", unit="run")
    points = []
    if workers == 1:
        for job in jobs:
            points.append(point(*job))
            if bar is not None:
                bar.update(1)
    else:
        from concurrent.futures import as_completed

        from softland_env.processes import spawned_pool

        with spawned_pool(workers) as pool:
            for future in as_completed([pool.submit(point, *job) for job in jobs]):
                points.append(future.result())
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    at = {(p["margin"], p["scale"]): p for p in points}
    fuel_key = "fuel_reference_ratio" if "fuel_reference_ratio" in points[0] else "fuel_mean"
    curve = [[float(m), at[m, 1.0][fuel_key], at[m, 3.0]["p_success"]] for m in map(float, margins)]
    import softland_env

    return {
        "policy": policy,
        "env": env_id,
        "split": "validation",
        "episodes": episodes,
        "fuel_key": fuel_key,
        "curve": curve,
        "points": sorted(points, key=lambda p: (p["margin"], p["scale"])),
        "sources_hash": sources_hash(),
        "version": softland_env.__version__,
        "seconds": round(time.perf_counter() - start, 1),
        "command": f"python -m baselines.stored_frontier --policy {policy} --episodes {episodes}",
    }


def store(entry: dict[str, Any]) -> Path:
    from softland_env.io import write_json

    path = path_of(entry["policy"], entry["env"])
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, entry)
    return path


def load(env_id: str) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The stored curves that fly ``env_id`` and match today's sources (policy -> entry), and a
    line for each stored curve that does not (its sources changed since: recompute it)."""
    current: dict[str, dict[str, Any]] = {}
    stale: list[str] = []
    for policy, env in STORED_POLICIES.items():
        path = path_of(policy, env)
        if env != env_id or not path.is_file():
            continue
        entry = json.loads(path.read_text())
        if entry.get("sources_hash") == sources_hash():
            current[policy] = entry
        else:
            stale.append(
                f"{policy}'s stored curve ({path.name}, softland {entry.get('version')}) predates "
                f"a change of its sources: `{entry.get('command')}` computes it again"
            )
    return current, stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="convex-guidance", choices=sorted(STORED_POLICIES))
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        entry = compute(
            args.policy, args.episodes, workers=args.workers, progress=not args.no_progress
        )
    except ValueError as err:
        parser.error(str(err))
    path = store(entry)
    print(json.dumps({k: entry[k] for k in ("policy", "episodes", "curve", "seconds")}))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
