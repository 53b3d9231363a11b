"""The Monte Carlo evaluation harness: fixed scenario sets, batched evaluation, the statistics.

Every policy in the project is scored here, on the same seeded scenarios, through the batch that
the vector envs step (:class:`softland_env.batch.StageBatch`, with a mask of the episodes still
flying): all scenarios advance together, one policy call per 0.04 s cycle.

A policy can be

- anything with SB3's ``predict(observation, state=None, episode_start=None, deterministic=True)``
  (SB3 models, the baselines in ``baselines/``); it is called with the whole batch of observations;
- a plain callable from one observation to one action (called row by row), or from a batch to a
  batch if it has the attribute ``batched = True``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from softland_env import transition as tr
from softland_env.batch import StageBatch, checked_actions
from softland_env.bound import fuel_bound as bound_fuel
from softland_env.config import (
    SCENARIO_KEYS,
    as_scenario_array,
    truncated_normals,
    validate_dispersion,
    validate_scenario,
)
from softland_env.io import atomic_write
from softland_env.params import EnvParams, make_params

#: Seeds of the two fixed scenario sets. The leaderboard scores on ``test``; training-time
#: evaluation and tuning of baselines use ``validation`` only.
SPLIT_SEEDS = {"test": 20260101, "validation": 20260202}
DEFAULT_EPISODES = 1000


# -- scenario sets -------------------------------------------------------------------------------


def make_scenarios(
    n: int = DEFAULT_EPISODES,
    split: str = "test",
    seed: int | None = None,
    dispersion_scale: float = 1.0,
    dispersion: Mapping[str, float] | None = None,
) -> np.ndarray:
    """A fixed scenario set: an (n, 7) array of relative deviations, columns in SCENARIO_KEYS order.

    The set is a pure function of (split or seed, n, dispersion): the same arguments give the same
    array on any machine. Sets with different ``dispersion_scale`` and the same seed hold the same
    underlying normal draws, scaled, so robustness columns compare the same episodes.
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n (episodes) must be a positive integer, got {n!r}")
    if seed is None:
        if split not in SPLIT_SEEDS:
            raise ValueError(f"split must be one of {sorted(SPLIT_SEEDS)}, got {split!r}")
        seed = SPLIT_SEEDS[split]
    sigma = validate_dispersion(dispersion, dispersion_scale)
    # Unit normals drawn variable by variable, scenario by scenario (sample_scenarios' order), so
    # the sequence of draws does not depend on the scale.
    keys = [j for j, k in enumerate(SCENARIO_KEYS) if sigma[k] > 0]
    rng = np.random.default_rng(seed)
    z = truncated_normals(rng, int(n) * len(keys)).reshape(int(n), len(keys))
    out = np.zeros((int(n), len(SCENARIO_KEYS)), dtype=np.float64)
    for col, j in enumerate(keys):
        out[:, j] = z[:, col] * sigma[SCENARIO_KEYS[j]]
    return out


def scenarios_to_dicts(scenarios: np.ndarray) -> list[dict[str, float]]:
    return [
        {k: float(row[i]) for i, k in enumerate(SCENARIO_KEYS)} for row in np.asarray(scenarios)
    ]


def scenarios_from_dicts(items: Sequence[Mapping[str, float]]) -> np.ndarray:
    rows = [validate_scenario(s) for s in items]
    return np.array([[r[k] for k in SCENARIO_KEYS] for r in rows], dtype=np.float64).reshape(
        -1, len(SCENARIO_KEYS)
    )


def load_scenario_file(path: str | os.PathLike) -> np.ndarray:
    """A JSON list of scenarios in the env's format (``[{"mass": 0.01, ...}, ...]``)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"scenario file {str(path)!r} does not exist")
    try:
        items = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"scenario file {str(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(items, list) or not items:
        raise ValueError(
            f"scenario file {str(path)!r} must hold a non-empty JSON list of scenarios"
        )
    try:
        return scenarios_from_dicts(items)
    except ValueError as exc:
        raise ValueError(f"scenario file {str(path)!r}: {exc}") from None


# -- statistics ----------------------------------------------------------------------------------


def moments(x: np.ndarray) -> dict[str, float]:
    """The study's four statistics: mean, standard deviation, skewness As, excess kurtosis Ex.

    With central moments mu_k = mean((x - M)^k): sigma = sqrt(mu_2 * n / (n - 1)) (unbiased
    variance), As = mu_3 / mu_2^1.5, Ex = mu_4 / mu_2^2 - 3.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    if n == 0:
        return {
            "mean": math.nan,
            "std": math.nan,
            "skewness": math.nan,
            "excess_kurtosis": math.nan,
        }
    mean = float(x.mean())
    d = x - mean
    mu2 = float(np.mean(d**2))
    mu3 = float(np.mean(d**3))
    mu4 = float(np.mean(d**4))
    std = math.sqrt(mu2 * n / (n - 1)) if n > 1 else 0.0
    skew = mu3 / mu2**1.5 if mu2 > 0 else 0.0
    kurt = mu4 / mu2**2 - 3.0 if mu2 > 0 else 0.0
    return {"mean": mean, "std": std, "skewness": skew, "excess_kurtosis": kurt}


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


#: Above this many values the interval of the mean is the normal approximation: the bootstrap
#: would draw resamples x n indices (2e8 at 10^5, ~2 s and 1.6 GB), and at such n the two agree
#: to a fraction of a percent of the interval's width.
BOOTSTRAP_MAX_VALUES = 20_000


def bootstrap_mean_interval(
    x: np.ndarray, resamples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean (fixed seed: repeatable); the normal
    approximation mean +- 1.96 s / sqrt(n) above :data:`BOOTSTRAP_MAX_VALUES` values."""
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return (math.nan, math.nan)
    if x.size > BOOTSTRAP_MAX_VALUES:
        half = 1.959963984540054 * float(x.std(ddof=1)) / math.sqrt(x.size)
        mean = float(x.mean())
        return (mean - half, mean + half)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return (float(lo), float(hi))


QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95, 0.99)


def summarize(
    landing_speed: np.ndarray,
    fuel_used: np.ndarray,
    fuel_bound: np.ndarray | None = None,
    same_speed_bound: np.ndarray | None = None,
) -> dict[str, Any]:
    """Summary of per-episode records. Episodes that did not land count as not soft.

    ``fuel_bound`` [kg]: the zero-speed perfect-knowledge bound per episode (adds
    ``fuel_bound_ratio``); ``same_speed_bound`` [kg]: the bound of a touchdown at each episode's
    own landing speed (adds ``fuel_same_speed_ratio``, the fair fuel score).
    """
    vk = np.asarray(landing_speed, dtype=np.float64)
    fuel = np.asarray(fuel_used, dtype=np.float64)
    n = vk.size
    landed = np.isfinite(vk)
    v = vk[landed]
    out: dict[str, Any] = {"episodes": int(n), "landed": int(landed.sum())}
    out.update(moments(v))
    out["mean_ci95"] = list(bootstrap_mean_interval(v))
    for thr, key in ((2.0, "p_soft_2"), (6.0, "p_soft_6")):
        k = int(np.sum(v <= thr))
        out[key] = k / n if n else math.nan
        out[key + "_ci95"] = list(wilson_interval(k, n))
    qs = np.quantile(v, QUANTILES) if v.size else [math.nan] * len(QUANTILES)
    out["quantiles"] = {
        f"q{int(q * 100):02d}": float(x) for q, x in zip(QUANTILES, qs, strict=True)
    }
    out["p99"] = out["quantiles"]["q99"]
    out["max"] = float(v.max()) if v.size else math.nan
    out["fuel_mean"] = float(fuel.mean()) if n else math.nan
    out["fuel_max"] = float(fuel.max()) if n else math.nan
    if fuel_bound is not None:
        bound = np.asarray(fuel_bound, dtype=np.float64)
        out["fuel_bound_mean"] = float(bound.mean())
        out["fuel_bound_ratio"] = float(np.mean(fuel / bound))
    if same_speed_bound is not None:
        same = np.asarray(same_speed_bound, dtype=np.float64)
        out["fuel_same_speed_mean"] = float(same.mean())
        out["fuel_same_speed_ratio"] = float(np.mean(same_speed_ratios(fuel, same)))
    return out


def same_speed_ratios(fuel_used: np.ndarray, same_speed_bound: np.ndarray) -> np.ndarray:
    """Per episode: fuel [kg] over the bound of a touchdown at the episode's own landing speed
    [kg] (the summary's ``fuel_same_speed_ratio`` is their mean)."""
    fuel = np.asarray(fuel_used, dtype=np.float64)
    same = np.asarray(same_speed_bound, dtype=np.float64)
    # a touchdown fast enough to need no burn has a bound of 0: met exactly by burning none
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(same > 0.0, fuel / same, np.where(fuel > 0.0, np.inf, 1.0))


# -- policies ------------------------------------------------------------------------------------


class _CallablePolicy:
    def __init__(self, func: Callable[[np.ndarray], Any], batched: bool) -> None:
        self.func = func
        self.batched = batched

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if self.batched:
            return np.asarray(self.func(observation), dtype=np.float64).reshape(-1, 1), state
        return (
            np.array(
                [np.asarray(self.func(o), dtype=np.float64).reshape(-1)[0] for o in observation]
            ).reshape(-1, 1),
            state,
        )


def as_policy(policy: Any) -> Any:
    """Anything with SB3's ``predict``; wraps plain callables."""
    if hasattr(policy, "predict"):
        return policy
    if callable(policy):
        return _CallablePolicy(policy, bool(getattr(policy, "batched", False)))
    raise TypeError(
        f"policy must have a predict() method or be callable, got {type(policy).__name__}"
    )


# -- evaluation ----------------------------------------------------------------------------------


@dataclass
class EvaluationResult:
    """Per-episode records (arrays, one entry per scenario) and their summary."""

    records: dict[str, np.ndarray]
    scenarios: np.ndarray
    summary: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)

    def rows(self) -> list[dict[str, Any]]:
        out = []
        for i in range(self.scenarios.shape[0]):
            row = {k: _plain(self.records[k][i]) for k in self.records}
            row.update({k: float(self.scenarios[i, j]) for j, k in enumerate(SCENARIO_KEYS)})
            out.append(row)
        return out

    def save(self, directory: str | os.PathLike, name: str = "evaluation") -> dict[str, Path]:
        """Write ``NAME.csv`` (a row per episode) and ``NAME.json`` (summary, meta), atomically."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        rows = self.rows()
        csv_path = directory / f"{name}.csv"
        json_path = directory / f"{name}.json"

        def write_csv(f: IO[str]) -> None:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

        atomic_write(csv_path, write_csv)
        atomic_write(
            json_path,
            lambda f: json.dump({"summary": self.summary, "meta": self.meta}, f, indent=2),
        )
        return {"csv": csv_path, "json": json_path}


def _plain(x: Any) -> Any:
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    return float(x)


def evaluate(
    policy: Any,
    scenarios: np.ndarray | Sequence[Mapping[str, float]] | None = None,
    *,
    params: EnvParams | None = None,
    stage: EnvParams | Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    fuel_bound: np.ndarray | None = None,
    noise_seed: int = 0,
    same_speed_bound: bool = False,
    progress: bool = False,
    summary: bool = True,
) -> EvaluationResult:
    """Fly ``policy`` on every scenario through the env's 0.04 s cycle, all as one batch.

    Parameters
    ----------
    policy:
        see the module docstring.
    scenarios:
        (N, 7) array (or (N, 5), the study's five) or a list of scenario dicts; default: the
        1000-scenario test set.
    params, stage, env_kwargs:
        the env's settings: an :class:`~softland_env.params.EnvParams`, and/or overrides of its
        fields (``env_kwargs={"max_ignitions": 2}``), as for ``gymnasium.make("SoftLanding-v0",
        ...)``. The dispersion settings do not apply: the scenarios are given.
    fuel_bound:
        per-scenario fuel floor [kg] (:func:`softland_env.bound.fuel_bound`); adds
        ``fuel_bound_ratio`` to the summary.
    noise_seed:
        with noisy sensors, episode ``i`` flies the noise of a single env reset with
        ``seed=noise_seed + i`` and ``options={"scenario": scenario i}`` (the scenario sets stay
        pure functions of split, n and dispersion; the noise, of this seed).
    same_speed_bound:
        also compute, per episode, the perfect-knowledge bound of a touchdown at the landing speed
        the policy reached (:func:`softland_env.bound.fuel_bound` with ``landing_speed``): adds
        the record ``fuel_same_speed_bound`` and the summary's ``fuel_same_speed_ratio``
        (~1 ms per episode).
    progress:
        show a progress bar over the episodes.
    summary:
        ``False``: leave ``result.summary`` empty, for callers that reduce the records themselves
        (:mod:`softland.campaign`); the summary's bootstrap interval costs ~0.14 s and ~160 MB
        per 5000 episodes.
    """
    if scenarios is None:
        scenarios = make_scenarios()
    elif not isinstance(scenarios, np.ndarray):
        scenarios = scenarios_from_dicts(scenarios)
    scenarios = as_scenario_array(scenarios)
    if scenarios.ndim != 2 or scenarios.shape[1] != len(SCENARIO_KEYS) or scenarios.shape[0] < 1:
        raise ValueError(
            f"scenarios must be an (N, {len(SCENARIO_KEYS)}) array (or (N, 5): the study's five), "
            f"N >= 1, columns {list(SCENARIO_KEYS)}, or a non-empty list of scenario dicts; "
            "got shape "
            f"{scenarios.shape}"
        )
    for j, key in enumerate(SCENARIO_KEYS):
        column = scenarios[:, j]
        if not np.all(np.isfinite(column)) or np.any(column <= -1.0):
            raise ValueError(f"scenario[{key!r}] must be finite and > -1 in every row")
    settings = make_params(params, stage=stage, **dict(env_kwargs or {}))
    n = scenarios.shape[0]
    batch = StageBatch(n, settings)
    batch.reset_scenarios(scenarios, noise_seeds=range(int(noise_seed), int(noise_seed) + n))
    obs = np.zeros((n, tr.N_OBS), dtype=np.float32)
    batch.observe(obs)
    rewards = np.zeros(n)
    terminated = np.zeros(n, dtype=np.bool_)
    truncated = np.zeros(n, dtype=np.bool_)
    active = np.ones(n, dtype=np.bool_)
    episode_return = np.zeros(n)
    pol = as_policy(policy)
    policy_state = None
    episode_start = np.ones(n, dtype=bool)
    max_steps = int(math.ceil(settings.max_time / settings.dt)) + 2
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, desc="episodes landed", unit="ep")
    for _ in range(max_steps):
        actions, policy_state = pol.predict(
            obs, state=policy_state, episode_start=episode_start, deterministic=deterministic
        )
        episode_start = np.zeros(n, dtype=bool)
        acts = checked_actions(actions, n, active, source="policy")
        batch.step(acts, obs, rewards, terminated, truncated, active)
        episode_return[active] += rewards[active]
        finished = active & (terminated | truncated)
        if finished.any():
            active &= ~finished
            if bar is not None:
                bar.update(int(finished.sum()))
        if not active.any():
            break
    if bar is not None:
        bar.close()
    rec = batch.records()
    landed = np.isfinite(rec["landing_speed"])
    records = {
        "landing_speed": rec["landing_speed"],
        "fuel_used": rec["fuel_used"],
        "touchdown_time": rec["touchdown_time"],
        "engine_stopped_above_ground": rec["engine_stopped_above_ground"],
        "stop_altitude": rec["stop_altitude"],
        "ignition_altitude": rec["ignition_altitude"],
        "burn_time": rec["burn_time"],
        "truncated": ~landed,
        "episode_return": episode_return,
    }
    if fuel_bound is not None:
        records["fuel_bound"] = np.asarray(fuel_bound, dtype=np.float64)
    same = None
    if same_speed_bound:
        same, _trigger = bound_fuel(settings, scenarios, landing_speed=records["landing_speed"])
        records["fuel_same_speed_bound"] = same
    stats: dict[str, Any] = {}
    if summary:
        stats = summarize(records["landing_speed"], records["fuel_used"], fuel_bound, same)
        stats["return_mean"] = float(episode_return.mean())
    meta = {"episodes": n, "params": settings.as_dict()}
    return EvaluationResult(records=records, scenarios=scenarios, summary=stats, meta=meta)
