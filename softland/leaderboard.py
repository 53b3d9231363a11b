"""The leaderboard: every registered policy on one test set per env, at 1x, 2x and 3x dispersion.

A section per env (``SoftLanding-v0``, ``SoftLandingHard-v0``), each ranked by the same rule
(:func:`softland_env.scoring.rank_key`): higher worst-case P(Vk <= 2 m/s) over x1, x2 and x3
first, then higher P(Vk <= 2 m/s) at x1, then lower ``fuel_same_speed_ratio`` at x1 (fuel over
the perfect-knowledge bound of a touchdown at the speed actually reached). The row
"lqr (no mass scatter)" is the study's case 3: the LQR flown on the same scenarios with the mass
deviation removed, so it is an easier problem, listed for reference and marked as such.
"""

from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines import frontier_policies
from softland import registry
from softland_env import ENV_ID, env_params, family_of_id
from softland_env.harness import DEFAULT_EPISODES, ScenarioSet, scale_sets
from softland_env.io import atomic_write, stored_figure, stored_figures, write_json, write_text
from softland_env.scoring import rank_key as summary_rank_key
from softland_env.scoring import success

DEFAULT_SCALES = (1.0, 2.0, 3.0)


def columns(env_id: str) -> tuple[str, ...]:
    """The summary keys of ``env_id``'s table (its family's ``leaderboard_columns``)."""
    return family_of_id(env_id).leaderboard_columns


def header(env_id: str, key: str) -> str:
    return family_of_id(env_id).column_headers.get(key, key)


@dataclass
class Entry:
    name: str
    kind: str  # "baseline", "agent", "hybrid", "reference", "model"
    policy: Any
    scenario_transform: Any = None
    note: str = ""
    results: dict[float, dict[str, Any]] = field(default_factory=dict)
    landing_speeds: dict[float, np.ndarray] = field(default_factory=dict)
    seconds: float = 0.0
    max_episodes: int | None = None  # flown on the set's first max_episodes scenarios only
    subset: int | None = None  # the scenarios it was flown on, where fewer than the set's

    def first(self, episodes: int) -> int | None:
        """How many of a set of ``episodes`` scenarios it flies (None: all)."""
        if self.max_episodes is None or self.max_episodes >= episodes:
            return None
        return self.max_episodes

    @property
    def ranked(self) -> bool:
        """Ranked with the others: flown on the whole sets, and not a reference case (an entry
        flown on fewer scenarios is listed beside the row of the best policy on the same ones)."""
        return self.kind != "reference" and self.subset is None


def default_entries(
    extra_paths: list[str] | None = None,
    include_agents: bool = True,
    params: Any = None,
    env_id: str = ENV_ID,
) -> list[Entry]:
    """An entry per policy of the registry (:func:`softland.registry.entries`) for ``env_id``,
    built for ``params``. Shipped agents are left out when the training extras are not installed."""
    params = params or env_params(env_id)
    out = []
    for spec in registry.entries(
        include_agents=include_agents, extra_paths=extra_paths, env_id=env_id
    ):
        try:
            policy = spec.build(params)
        except ImportError:
            if spec.kind in ("agent", "hybrid"):
                continue
            raise
        note = spec.note
        if spec.max_episodes is not None:
            note += f" (first {spec.max_episodes} scenarios of each set: its cost)"
        out.append(
            Entry(
                spec.name,
                spec.kind,
                policy,
                spec.scenario_transform,
                note=note,
                max_episodes=spec.max_episodes,
            )
        )
    return out


def rank_key(entry: Entry) -> tuple:
    """References last, then the project's one rule on the entry's summaries at every scale."""
    return (not entry.ranked, *summary_rank_key(entry.results))


def run_leaderboard(
    episodes: int = DEFAULT_EPISODES,
    scales: tuple[float, ...] = DEFAULT_SCALES,
    extra_paths: list[str] | None = None,
    include_agents: bool = True,
    entries: list[Entry] | None = None,
    progress: bool = True,
    env_id: str = ENV_ID,
    settings: dict[str, Any] | None = None,
) -> list[Entry]:
    """Evaluate every entry on the env's test set at each dispersion scale; returns them ranked.

    ``env_id``: a registered env; ``settings``: overrides of its settings. The scenario sets
    (:class:`softland_env.harness.ScenarioSet`), the policies and the fuel bounds all use them.
    """
    sets = scale_sets(env_id, scales, episodes, "test", settings=settings or {})
    for scenario_set in sets.values():
        missing = scenario_set.reference_missing  # a lookup: the reference is never computed here
        if missing:
            scale = scenario_set.dispersion_scale
            print(f"softland leaderboard: {env_id} x{scale:g}: {missing}", file=sys.stderr)
    if entries is None:
        params = next(iter(sets.values())).params
        entries = default_entries(extra_paths, include_agents, params, env_id)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(entries) * len(scales), desc=f"leaderboard {env_id}", unit="eval")
    for scale, scenario_set in sets.items():
        for entry in entries:
            t0 = time.perf_counter()
            entry.subset = entry.first(scenario_set.episodes)
            result = scenario_set.evaluate(
                entry.policy, scenario_transform=entry.scenario_transform, first=entry.subset
            )
            entry.seconds += time.perf_counter() - t0
            entry.results[scale] = result.summary
            entry.landing_speeds[scale] = result.records["landing_speed"]
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    ranked = sorted(entries, key=rank_key)
    return ranked + _same_scenarios_rows(ranked, sets)


def _same_scenarios_rows(ranked: list[Entry], sets: dict[float, ScenarioSet]) -> list[Entry]:
    """For each number of scenarios some entry was flown on instead of the whole sets: the best
    ranked entry on those same scenarios, as an unranked row (the comparison that holds)."""
    best = next((e for e in ranked if e.ranked and e.kind == "baseline"), None)
    subsets = sorted({e.subset for e in ranked if e.subset is not None})
    rows = []
    for n in subsets if best is not None else []:
        flown = ", ".join(e.name for e in ranked if e.subset == n)
        row = Entry(
            f"{best.name}, first {n}",
            "reference",
            best.policy,
            best.scenario_transform,
            note=f"the {n} scenarios {flown} flew: compare those rows with this one",
        )
        for scale, scenario_set in sets.items():
            result = scenario_set.evaluate(
                best.policy, scenario_transform=row.scenario_transform, first=n
            )
            row.results[scale] = result.summary
            row.landing_speeds[scale] = result.records["landing_speed"]
        rows.append(row)
    return rows


#: The frontier's fuel figure at x1, best first (against the same-speed bound where the env has
#: one, against the reference optimum where the summary has it, else the fuel in kg), with its
#: names: in the curve table's header, the policy table's header, the prose, the plot's axis.
FRONTIER_FUEL_KEYS: dict[str, tuple[str, str, str, str]] = {
    "fuel_same_speed_ratio": (
        "fuel/same-speed x1",
        "fuel/same-speed bound x1",
        "fuel / same-speed bound at x1",
        "fuel / same-speed bound, x1 (lower is better)",
    ),
    "fuel_reference_ratio": (
        "fuel/reference x1",
        "fuel/reference x1",
        "fuel / reference optimum at x1",
        "fuel / reference optimum, x1 (lower is better)",
    ),
    "fuel_mean": (
        "fuel kg x1",
        "fuel kg x1",
        "mean fuel [kg] at x1",
        "mean fuel [kg], x1 (lower is better)",
    ),
}
#: The success figure at x3 per family kind: the same four names.
FRONTIER_SUCCESS_NAMES: dict[bool, tuple[str, str, str, str]] = {
    True: (
        "P(Vk<=2) x3",
        "P(Vk<=2) x3",
        "P(Vk <= 2 m/s) at x3",
        "P(Vk <= 2 m/s), x3 (higher is better)",
    ),
    False: (
        "P(success) x3",
        "P(success) x3",
        "P(success) at x3",
        "P(success), x3 (higher is better)",
    ),
}

#: Ignition margins of the guidance's trade-off curve (the tuned default is 0.93).
FRONTIER_MARGINS = (0.85, 0.88, 0.9, 0.92, 0.93, 0.94, 0.95, 0.96, 0.97, 0.98, 0.99, 1.0)


@dataclass
class Frontier:
    """The classical policies' fuel-versus-safety curves on the validation set, and the other
    policies' points on the same scenarios: per classical policy ``(margin,
    fuel_same_speed_ratio at x1, P(Vk <= 2) at x3)``, and ``(name, fuel_same_speed_ratio at x1,
    P(Vk <= 2) at x3)``."""

    curves: dict[str, list[tuple[float, float, float]]]
    points: list[tuple[str, float, float]]
    episodes: int
    #: the fuel figure at x1 (the first of FRONTIER_FUEL_KEYS the env's summary has); success at
    #: x3 is P(Vk <= 2 m/s) on the vertical family, every criterion at once elsewhere
    fuel_key: str = "fuel_same_speed_ratio"
    vertical: bool = True
    #: policies not flown here: too costly for the curves' scenario count (Baseline.max_episodes)
    left_out: list[str] = field(default_factory=list)
    #: wall time of the sweep and of the other policies' flights [s]
    seconds: float = 0.0
    #: the costly laws' curves, computed once and stored (:mod:`baselines.stored_frontier`):
    #: policy -> its stored entry ("curve", "episodes", "command", ...), on the same axes
    stored: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: a line per stored curve left out because its sources changed since it was computed
    stale: list[str] = field(default_factory=list)

    def curve(self, classical: str) -> list[tuple[float, float, float]]:
        """The curve of ``classical``: swept here, else stored."""
        if classical in self.curves:
            return self.curves[classical]
        return [(float(m), float(f), float(p)) for m, f, p in self.stored[classical]["curve"]]

    def labelled_curves(self) -> dict[str, list[tuple[float, float, float]]]:
        """Every curve as the frontier plot labels it: swept here, stored, and the swept laws
        again on a stored curve's scenarios."""
        curves = {f"{c}, ignition margin swept": curve for c, curve in self.curves.items()}
        for policy, entry in self.stored.items():
            n = entry["episodes"]
            curves[f"{policy}, ignition margin swept (first {n}, stored)"] = self.curve(policy)
            for c, same in entry.get("same_scenarios", {}).items():
                curves[f"{c}, the same first {n}"] = same
        return curves

    @property
    def judged(self) -> list[str]:
        """The classical laws every policy is judged against: swept here, then stored."""
        return list(self.curves) + list(self.stored)

    @property
    def not_flown(self) -> list[str]:
        """The costly policies left out of the sweep that have no stored curve either."""
        return [n for n in self.left_out if n not in self.stored]

    @property
    def fuel_names(self) -> tuple[str, str, str, str]:
        return FRONTIER_FUEL_KEYS[self.fuel_key]

    @property
    def success_names(self) -> tuple[str, str, str, str]:
        return FRONTIER_SUCCESS_NAMES[self.vertical]

    def verdict(self, classical: str, fuel: float, p_soft: float) -> str:
        """The verdict of a policy at (``fuel``, ``p_soft``) against ``classical``'s curve: "yes"
        where it beats it (some point of it is both thirstier and no safer, one of them strictly,
        and none dominates it), "no" where a curve point dominates it, "no (less safe than all
        of it)" below the curve's least safe point (cheaper only by landing hard), else "on it".
        """
        curve = self.curve(classical)
        if p_soft < min(cp for _m, _cf, cp in curve):
            return "no (less safe than all of it)"
        beats = any(
            cf >= fuel and cp <= p_soft and (cf > fuel or cp < p_soft) for _m, cf, cp in curve
        )
        dominated = any(
            cf <= fuel and cp >= p_soft and (cf < fuel or cp > p_soft) for _m, cf, cp in curve
        )
        return "yes" if beats and not dominated else ("no" if dominated else "on it")

    def record(self) -> dict[str, Any]:
        """The frontier as data (results/frontier.json): the axes, each curve (swept here or
        stored) and each policy's point with its verdict against every curve. No wall times: the
        same leaderboard gives the same bytes."""

        def points(curve: list[tuple[float, float, float]]) -> list[dict[str, float]]:
            return [{"ignition_margin": m, "fuel": f, "p_success_x3": p} for m, f, p in curve]

        return {
            "validation_episodes": self.episodes,
            "fuel": {"key": self.fuel_key, "label": self.fuel_names[3], "at": "x1"},
            "success": {"label": self.success_names[3], "at": "x3"},
            "curves": {
                c: {"scenarios": self.episodes, "points": points(self.curves[c])}
                for c in self.curves
            },
            "stored_curves": {
                c: {
                    "scenarios": entry["episodes"],
                    "command": entry["command"],
                    "version": entry["version"],
                    "points": points(self.curve(c)),
                    "same_scenarios": {
                        other: points(curve)
                        for other, curve in entry.get("same_scenarios", {}).items()
                    },
                }
                for c, entry in self.stored.items()
            },
            "policies": {
                name: {
                    "fuel": f,
                    "p_success_x3": p,
                    "beats": {c: self.verdict(c, f, p) for c in self.judged},
                }
                for name, f, p in self.points
            },
            "not_flown": self.not_flown,
            "not_drawn": list(self.stale),
        }


def frontier_sets(env_id: str, episodes: int) -> tuple[ScenarioSet, ScenarioSet]:
    """The frontier's scenarios: the first ``episodes`` of the VALIDATION set at x1 and at x3
    (never the test set)."""
    x1_set = ScenarioSet(env_id, episodes, "validation", dispersion_scale=1.0)
    x3_set = ScenarioSet(env_id, episodes, "validation", dispersion_scale=3.0, bounds=False)
    return x1_set, x3_set


def frontier_point(
    policy: Any, x1_set: ScenarioSet, x3_set: ScenarioSet, fuel_key: str | None = None
) -> tuple[float, float, str]:
    """A policy's point on the frontier's axes, ``(fuel figure at x1, success at x3, the fuel
    figure's key)``; ``fuel_key`` None: the first of :data:`FRONTIER_FUEL_KEYS` the env has."""
    x1 = x1_set.evaluate(policy).summary
    x3 = x3_set.evaluate(policy).summary
    key = fuel_key or next(k for k in FRONTIER_FUEL_KEYS if k in x1)
    return float(x1[key]), success(x3), key


def guidance_frontier(
    entries: list[Entry],
    env_id: str = ENV_ID,
    episodes: int = DEFAULT_EPISODES,
    margins: tuple[float, ...] = FRONTIER_MARGINS,
    progress: bool = False,
    classical: tuple[str, ...] | None = None,
) -> Frontier:
    """Sweep the ignition margin of each of ``classical`` (default: the env's frontier policies,
    :func:`baselines.frontier_policies`: "guidance" and "two-phase-guidance" on v0, the filtered
    ones on Hard, where the plain guidance does not land) on the VALIDATION set (never the test
    set), and fly every other ranked policy of ``entries`` on the same scenarios."""
    start = time.perf_counter()
    if classical is None:
        classical = frontier_policies(env_id)
    elif isinstance(classical, str):
        classical = (classical,)
    from baselines import classical as build

    params = env_params(env_id)
    for name in classical:
        build(name, params)  # an unknown name raises here, before any flight
    x1_set, x3_set = frontier_sets(env_id, episodes)

    fuel_key: list[str] = []  # fixed by the first flight: every point on the same axis

    def fly(policy: Any) -> tuple[float, float]:
        point = frontier_point(policy, x1_set, x3_set, fuel_key[0] if fuel_key else None)
        if not fuel_key:
            fuel_key.append(point[2])
        return point[0], point[1]

    others = [
        e
        for e in entries
        if e.kind in ("agent", "hybrid", "model")
        or (e.kind == "baseline" and e.name not in classical)
    ]
    # a policy flown on fewer scenarios than the curves would not compare with them
    left_out = [e.name for e in others if e.first(episodes) is not None]
    others = [e for e in others if e.first(episodes) is None]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        total = len(margins) * len(classical) + len(others)
        bar = tqdm(total=total, desc="classical frontiers", unit="policy")
    curves: dict[str, list[tuple[float, float, float]]] = {}
    for name in classical:
        curves[name] = []
        for margin in margins:
            curves[name].append((margin, *fly(build(name, params, ignition_margin=margin))))
            if bar is not None:
                bar.update(1)
    points = []
    for e in others:
        points.append((e.name, *fly(e.policy)))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    key = fuel_key[0] if fuel_key else "fuel_same_speed_ratio"
    vertical = family_of_id(env_id).name == "vertical"
    return Frontier(
        curves,
        points,
        episodes,
        fuel_key=key,
        vertical=vertical,
        left_out=left_out,
        seconds=time.perf_counter() - start,
    )


def ranking_section(
    env_id: str,
    episodes: int = DEFAULT_EPISODES,
    scales: tuple[float, ...] = DEFAULT_SCALES,
    extra_paths: list[str] | None = None,
    include_agents: bool = True,
    progress: bool = False,
) -> list[Entry]:
    """:func:`run_leaderboard` of one env, its entries without their policies (only their
    figures), so that a section computed in a worker process travels back to the one that
    writes the files."""
    ranked = run_leaderboard(
        episodes=episodes,
        scales=scales,
        extra_paths=extra_paths,
        include_agents=include_agents,
        progress=progress,
        env_id=env_id,
    )
    for entry in ranked:
        entry.policy = None
        entry.scenario_transform = None
    return ranked


def frontier_section(
    env_id: str,
    episodes: int = DEFAULT_EPISODES,
    extra_paths: list[str] | None = None,
    include_agents: bool = True,
    progress: bool = False,
) -> Frontier | None:
    """:func:`guidance_frontier` of one env over the leaderboard's own entries
    (:func:`default_entries`), or None where the env has no frontier policies."""
    if not frontier_policies(env_id):
        return None
    params = env_params(env_id)
    entries = default_entries(extra_paths, include_agents, params, env_id)
    frontier = guidance_frontier(entries, env_id, episodes=episodes, progress=progress)
    return with_stored_curves(frontier, env_id)


def with_stored_curves(frontier: Frontier, env_id: str) -> Frontier:
    """``frontier`` with the env's stored curves of costly laws on the same axes
    (:mod:`baselines.stored_frontier`; one that its sources' changes made stale is left out and
    named in ``frontier.stale``), each beside the frontier policies' curves on its scenarios."""
    from baselines import stored_frontier

    stored, frontier.stale = stored_frontier.load(env_id)
    for policy, entry in stored.items():
        if entry.get("fuel_key") == frontier.fuel_key:  # on the same axes only
            entry["same_scenarios"] = same_scenario_curves(env_id, entry, frontier.fuel_key)
            frontier.stored[policy] = entry
    return frontier


def same_scenario_curves(
    env_id: str, entry: dict[str, Any], fuel_key: str
) -> dict[str, list[tuple[float, float, float]]]:
    """The env's frontier policies swept at a stored curve's margins on its own scenarios (the
    first ``entry["episodes"]`` of the 1000 validation scenarios per level): the like-for-like
    comparison with the stored curve (cheap: these laws fly in batch)."""
    from baselines.stored_frontier import point

    n = int(entry["episodes"])
    curves: dict[str, list[tuple[float, float, float]]] = {}
    for name in frontier_policies(env_id):
        curves[name] = []
        for margin, _fuel, _p in entry["curve"]:
            x1 = point(name, env_id, float(margin), 1.0, n)
            x3 = point(name, env_id, float(margin), 3.0, n)
            curves[name].append((float(margin), float(x1[fuel_key]), x3["p_success"]))
    return curves


def _known_when_spawned(env_id: str) -> bool:
    """Whether a fresh interpreter knows ``env_id`` on importing softland: its family is one of
    the package's own (registered by ``softland_env``'s import), not one registered at run time."""
    return family_of_id(env_id).params_class.__module__.startswith("softland_env.")


def leaderboard_sections(
    env_ids: list[str],
    workers: int = 1,
    progress: bool = False,
    episodes: int = DEFAULT_EPISODES,
    scales: tuple[float, ...] = DEFAULT_SCALES,
    extra_paths: list[str] | None = None,
    include_agents: bool = True,
    frontier: bool = True,
) -> dict[str, tuple[list[Entry], Frontier | None]]:
    """Each env's ranked entries (:func:`ranking_section`) and frontier (:func:`frontier_section`,
    None where it has none or ``frontier`` is off), in ``env_ids``' order: in this process
    (``workers`` 1) or as separate jobs (an env's ranking, an env's frontier) over up to
    ``workers`` spawned processes. The figures are the same either way: every flight is seeded
    by its scenario set, and convex-guidance's SOCPs depend neither on the process's earlier
    solves nor on the wall clock (its deadline is an iteration budget)."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    common = {"episodes": episodes, "extra_paths": extra_paths, "include_agents": include_agents}
    jobs: list[tuple[str, str, Any, dict[str, Any]]] = [
        (env_id, "ranking", ranking_section, {**common, "scales": scales}) for env_id in env_ids
    ]
    if frontier:
        jobs += [(env_id, "frontier", frontier_section, common) for env_id in env_ids]
    # a family registered at run time (a user's, a test's) is unknown to a fresh interpreter:
    # its jobs run here
    spread = [j for j in jobs if _known_when_spawned(j[0])]
    here = [j for j in jobs if not _known_when_spawned(j[0])]
    workers = min(workers, len(spread))
    done: dict[tuple[str, str], Any] = {}
    if workers <= 1:
        for env_id, part, job, kwargs in jobs:
            done[env_id, part] = job(env_id, progress=progress, **kwargs)
    else:
        from concurrent.futures import as_completed

        from softland_env.processes import spawned_pool

        with spawned_pool(workers) as pool:
            futures = {
                pool.submit(job, env_id, **kwargs): (env_id, part)
                for env_id, part, job, kwargs in spread
            }
            for env_id, part, job, kwargs in here:  # while the workers fly theirs
                done[env_id, part] = job(env_id, **kwargs)
            bar = None
            if progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=len(futures), desc=f"leaderboard ({workers} workers)")
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
    out = {}
    for env_id in env_ids:
        ranked, curves = done[env_id, "ranking"], done.get((env_id, "frontier"))
        if curves is not None:  # its policies in the ranking's order, as the tables list them
            order = {e.name: i for i, e in enumerate(ranked)}
            curves.points.sort(key=lambda point: order.get(point[0], len(order)))
        out[env_id] = (ranked, curves)
    return out


def frontier_markdown(frontier: Frontier, figure: str = "results/frontier.png") -> str:
    """The frontier as tables: each classical curve, then each policy and, per curve, whether it
    beats it (:meth:`Frontier.verdict`)."""
    names = list(frontier.curves)
    lines = [
        f"\n### Fuel versus safety against the classical frontiers (validation set, "
        f"{frontier.episodes} scenarios per level)\n",
        f"The ignition margin of {', '.join(names)} swept; {frontier.fuel_names[2]}, "
        f"{frontier.success_names[2]}. "
        "A policy beats a classical policy where it sits above and to the left of its curve "
        f"({figure}).\n",
        "| margin | "
        + " | ".join(
            f"{c}: {frontier.fuel_names[0]} | {c}: {frontier.success_names[0]} %" for c in names
        )
        + " |",
        "|---|" + "---|---|" * len(names),
    ]
    fuel = "{:.0f}" if frontier.fuel_key == "fuel_mean" else "{:.4f}"
    for i, margin in enumerate(frontier.curves[names[0]]):
        cells = " | ".join(
            f"{fuel.format(frontier.curves[c][i][1])} | {100 * frontier.curves[c][i][2]:.1f}"
            for c in names
        )
        lines.append(f"| {margin[0]:g} | {cells} |")
    for policy, entry in frontier.stored.items():
        lines += [
            "",
            f"{policy}'s curve, stored: its ignition margin swept on the first "
            f"{entry['episodes']} of the same validation scenarios per level (too costly for "
            f"{frontier.episodes} in each leaderboard run; `{entry['command']}`, softland "
            f"{entry['version']}, {entry['seconds']:.0f} s). Its verdicts below compare figures "
            "on those scenarios with figures on all of them.",
            "",
            f"| margin | {policy}: {frontier.fuel_names[0]} | {policy}: "
            f"{frontier.success_names[0]} % | "
            + " | ".join(
                f"{c}, same scenarios: {frontier.fuel_names[0]} | {c}, same scenarios: "
                f"{frontier.success_names[0]} %"
                for c in entry.get("same_scenarios", {})
            )
            + " |",
            "|---|---|---|" + "---|---|" * len(entry.get("same_scenarios", {})),
        ]
        for i, (level, stored_fuel, stored_p) in enumerate(frontier.curve(policy)):
            same = "".join(
                f" {fuel.format(curve[i][1])} | {100 * curve[i][2]:.1f} |"
                for curve in entry.get("same_scenarios", {}).values()
            )
            lines.append(f"| {level:g} | {fuel.format(stored_fuel)} | {100 * stored_p:.1f} |{same}")
    judged = frontier.judged
    lines += [
        "",
        f"| policy | {frontier.fuel_names[1]} | {frontier.success_names[1]} % | "
        + " | ".join(f"beats {c}" for c in judged)
        + " |",
        "|---|---|---|" + "---|" * len(judged),
    ]
    for name, f, p in frontier.points:
        verdicts = " | ".join(frontier.verdict(c, f, p) for c in judged)
        lines.append(f"| {name} | {fuel.format(f)} | {100 * p:.1f} | {verdicts} |")
    if frontier.not_flown:
        lines.append(
            f"\nNot flown here: {', '.join(frontier.not_flown)} (too costly for "
            f"{frontier.episodes} scenarios per level; the leaderboard's rows above compare it "
            "with the best policy on the scenarios it flew)."
        )
    for line in frontier.stale:
        lines.append(f"\nNot drawn: {line}.")
    return "\n".join(lines) + "\n"


def _cell(key: str, summary: dict[str, Any]) -> str:
    """A table cell: the key's figure, or "n/a" where the summary has no such key (the reference
    optimum's keys where it is not stored for the set)."""
    return _fmt(key, summary[key]) if key in summary else "n/a"


def _fmt(key: str, value: float) -> str:
    if key.startswith("p_"):
        return f"{100 * value:.1f}"
    if key.endswith("_ratio"):
        return f"{value:.4f}"
    if key == "fuel_mean":
        return f"{value:.0f}"
    return f"{value:.2f}"


def markdown_table(entries: list[Entry], scales: tuple[float, ...], env_id: str = ENV_ID) -> str:
    cols = columns(env_id)
    lines = []
    for scale in scales:
        lines.append(f"\n**Dispersion x{scale:g}** (landing speeds in m/s)\n")
        lines.append(
            "| rank | policy | " + " | ".join(header(env_id, c) for c in cols) + " | note |"
        )
        lines.append("|" + "---|" * (len(cols) + 3))
        rank = 0
        for e in entries:
            s = e.results[scale]
            rank_str = str(rank := rank + 1) if e.ranked else "-"
            cells = " | ".join(_cell(c, s) for c in cols)
            lines.append(f"| {rank_str} | {e.name} | {cells} | {e.note} |")
    return "\n".join(lines)


#: What each env's section says about it, and the suffix of its plot files.
ENV_NOTES = {
    "SoftLanding-v0": ("the study's model", ""),
    "SoftLandingHard-v0": (
        "engine ignition delay and lag, noisy sensors one cycle late (docs/physics.md); agents "
        "trained for it by name, the v0 agents flown as they are as name@SoftLanding-v0",
        "_hard",
    ),
    "SoftLandingPlanar-v0": (
        "the stage in a vertical plane: attitude, a gimballed engine, cold-gas thrusters, wind and "
        "gusts (docs/physics.md); success is every touchdown criterion at once. P(reachable) is "
        "the share of the scenarios that some one-burn landing, with perfect knowledge of the "
        "drawn parameters, puts on the pad (the convex fuel reference's least miss within "
        'pad_radius; docs/baselines.md, "The convex fuel reference"), the same for every '
        "policy; P(success, reachable) is the success rate among those scenarios alone; "
        "fuel/reference is the mean, over the successful landings of reachable scenarios, of the "
        "fuel over that scenario's reference fuel (a reference, not a bound: a policy may land "
        "on less)",
        "_planar",
    ),
}


def write_outputs(
    sections: dict[str, list[Entry]],
    scales: tuple[float, ...],
    output_dir: str | Path,
    episodes: int,
    command: str,
    frontiers: dict[str, Frontier] | None = None,
) -> dict[str, Path]:
    """Write the leaderboard of each env of ``sections`` (env id -> ranked entries): one markdown
    file with a section per env, one CSV and one JSON with an ``env`` level, and per env a
    landing-speed CDF and a fuel-versus-soft-landing plot; with ``frontiers``, their plots and
    ``frontier.json`` (:meth:`Frontier.record` per env)."""
    from softland import plots

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = (
        f"# Leaderboard\n\nGenerated by `{command}`: {episodes} test scenarios per dispersion "
        "level and env, every policy through the env's 0.04 s cycle.\n\nRanking, in every env: "
        "the worst P(success) over the dispersion levels (on the vertical envs a touchdown at "
        "or below 2 m/s: P(Vk <= 2 m/s); on the planar env every touchdown criterion at once), "
        "then P(success) at x1, then fuel / same-speed bound at x1 where the env has a bound (the "
        "perfect-knowledge bound of a touchdown at the speed the policy reached: landing harder "
        "does not look frugal), else fuel. fuel/bound is against a zero-speed touchdown.\n"
    )
    for env_id, entries in sections.items():
        note, suffix = ENV_NOTES.get(env_id, ("", "_" + env_id.lower()))
        md += (
            f"\n## {env_id}\n\n{(note[:1].upper() + note[1:] + '.') if note else ''}\n"
            + markdown_table(entries, scales, env_id)
            + "\n"
        )
        if frontiers and env_id in frontiers:
            md += frontier_markdown(frontiers[env_id], f"results/frontier{suffix}.png")
    paths = {
        "md": out / "leaderboard.md",
        "csv": out / "leaderboard.csv",
        "json": out / "leaderboard.json",
    }
    write_text(paths["md"], md)

    def write_csv(f):
        w = csv.writer(f)
        every = list(dict.fromkeys(c for env_id in sections for c in columns(env_id)))
        w.writerow(["env", "policy", "kind", "dispersion_scale", *every, "note"])
        for env_id, entries in sections.items():
            for e in entries:
                for scale in scales:
                    s = e.results[scale]
                    w.writerow(
                        [
                            env_id,
                            e.name,
                            e.kind,
                            scale,
                            *[stored_figure(c, float(s.get(c, math.nan))) for c in every],
                            e.note,
                        ]
                    )

    atomic_write(paths["csv"], write_csv)
    write_json(
        paths["json"],
        stored_figures(
            {
                env_id: {e.name: {str(k): v for k, v in e.results.items()} for e in entries}
                for env_id, entries in sections.items()
            }
        ),
        indent=2,
        sort_keys=True,
    )
    if frontiers:
        paths["frontier_json"] = out / "frontier.json"
        write_json(
            paths["frontier_json"],
            stored_figures({env_id: fr.record() for env_id, fr in frontiers.items()}),
            indent=2,
            sort_keys=True,
        )
    scale = scales[0]
    for env_id, entries in sections.items():
        _note, suffix = ENV_NOTES.get(env_id, ("", "_" + env_id.lower()))
        paths["cdf" + suffix] = plots.plot_cdfs(
            {e.name: e.landing_speeds[scale] for e in entries},
            out / f"leaderboard{suffix}_cdf.png",
            f"Landing-speed CDF, {env_id}, test set, dispersion x{scale:g}",
            log_x=True,
        )
        bounded = family_of_id(env_id).fuel_bound is not None
        fuel_key = "fuel_bound_ratio" if bounded else "fuel_mean"
        paths["fuel" + suffix] = plots.plot_fuel_vs_soft(
            [
                (e.name, sc, e.results[sc][fuel_key], success(e.results[sc]))
                for e in entries
                if e.kind != "reference"
                for sc in scales
            ],
            out / f"fuel_vs_soft{suffix}.png",
            f"Fuel versus success ({env_id}, test set)",
            xlabel="mean fuel / perfect-knowledge bound" if bounded else "mean fuel [kg]",
            ylabel="P(Vk <= 2 m/s)" if bounded else "P(success)",
        )
        if frontiers and env_id in frontiers:
            fr = frontiers[env_id]
            paths["frontier" + suffix] = plots.plot_frontier(
                fr.labelled_curves(),
                fr.points,
                out / f"frontier{suffix}.png",
                f"{env_id}: policies against the classical frontiers (validation set)",
                xlabel=fr.fuel_names[3],
                ylabel=fr.success_names[3],
            )
    return paths


def terminal_table(entries: list[Entry], scales: tuple[float, ...], env_id: str = ENV_ID) -> str:
    cols = columns(env_id)
    rows = []
    head = f"{'policy':24s} {'x':>3s} " + " ".join(f"{header(env_id, c):>11s}" for c in cols)
    rows.append(head)
    rows.append("-" * len(head))
    for e in entries:
        for scale in scales:
            s = e.results[scale]
            rows.append(
                f"{e.name:24s} {scale:>3g} " + " ".join(f"{_cell(c, s):>11s}" for c in cols)
            )
    return "\n".join(rows)
