"""The Monte Carlo evaluation harness: fixed scenario sets, batched evaluation, the study's statistics.

Every policy in the project is scored here, on the same seeded scenarios, through the env's own
transition kernel (:func:`softland_env.transition.step_active`): all scenarios advance together as
one batch, one policy call per 0.04 s cycle.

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
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from softland_env import transition as tr
from softland_env.config import (
    SCENARIO_KEYS,
    StageParameters,
    sample_scenarios,
    validate_dispersion,
    validate_scenario,
)
from softland_env.env import SOFT_LANDING_SPEED, SoftLandingEnv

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
    """A fixed scenario set: an (n, 5) array of relative deviations, columns in SCENARIO_KEYS order.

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
    # draw at unit scale so the sequence of draws does not depend on the scale
    unit = {k: (1.0 if sigma[k] > 0 else 0.0) for k in SCENARIO_KEYS}
    rng = np.random.default_rng(seed)
    draws = sample_scenarios(rng, unit, int(n))
    return np.array([[d[k] * sigma[k] for k in SCENARIO_KEYS] for d in draws], dtype=np.float64)


def scenarios_to_dicts(scenarios: np.ndarray) -> list[dict[str, float]]:
    return [{k: float(row[i]) for i, k in enumerate(SCENARIO_KEYS)} for row in np.asarray(scenarios)]


def scenarios_from_dicts(items: Sequence[Mapping[str, float]]) -> np.ndarray:
    rows = [validate_scenario(s) for s in items]
    return np.array([[r[k] for k in SCENARIO_KEYS] for r in rows], dtype=np.float64).reshape(-1, 5)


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
        raise ValueError(f"scenario file {str(path)!r} must hold a non-empty JSON list of scenarios")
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
        return {"mean": math.nan, "std": math.nan, "skewness": math.nan, "excess_kurtosis": math.nan}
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


def bootstrap_mean_interval(
    x: np.ndarray, resamples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean (fixed seed: repeatable)."""
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return (float(lo), float(hi))


QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95, 0.99)


def summarize(
    landing_speed: np.ndarray, fuel_used: np.ndarray, fuel_bound: np.ndarray | None = None
) -> dict[str, Any]:
    """Summary of per-episode records. Episodes that did not land count as not soft."""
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
    out["quantiles"] = {f"q{int(q * 100):02d}": float(x) for q, x in zip(QUANTILES, qs)}
    out["p99"] = out["quantiles"]["q99"]
    out["max"] = float(v.max()) if v.size else math.nan
    out["fuel_mean"] = float(fuel.mean()) if n else math.nan
    out["fuel_max"] = float(fuel.max()) if n else math.nan
    if fuel_bound is not None:
        bound = np.asarray(fuel_bound, dtype=np.float64)
        out["fuel_bound_mean"] = float(bound.mean())
        out["fuel_bound_ratio"] = float(np.mean(fuel / bound))
    return out


# -- policies ------------------------------------------------------------------------------------


class _CallablePolicy:
    def __init__(self, func: Callable[[np.ndarray], Any], batched: bool) -> None:
        self.func = func
        self.batched = batched

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self.batched:
            return np.asarray(self.func(observation), dtype=np.float64).reshape(-1, 1), state
        return (
            np.array([np.asarray(self.func(o), dtype=np.float64).reshape(-1)[0] for o in observation])
            .reshape(-1, 1),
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

RECORD_FIELDS = (
    "landing_speed",
    "fuel_used",
    "touchdown_time",
    "engine_stopped_above_ground",
    "stop_altitude",
    "ignition_altitude",
    "burn_time",
    "truncated",
)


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
        """Write ``NAME.csv`` (one row per episode) and ``NAME.json`` (summary and meta), atomically."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        rows = self.rows()
        csv_path = directory / f"{name}.csv"
        json_path = directory / f"{name}.json"

        def write_csv(f):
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


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None], mode: str = "w") -> None:
    """Write a file through a temporary in the same folder and rename it: all or nothing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({"newline": ""} if "b" not in mode else {})) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def evaluate(
    policy: Any,
    scenarios: np.ndarray | Sequence[Mapping[str, float]] | None = None,
    *,
    stage: StageParameters | Mapping[str, float] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    fuel_bound: np.ndarray | None = None,
    progress: bool = False,
    soft_landing_speed: float = SOFT_LANDING_SPEED,
) -> EvaluationResult:
    """Fly ``policy`` on every scenario through the env's 0.04 s cycle, all as one batch.

    Parameters
    ----------
    policy:
        see the module docstring.
    scenarios:
        (N, 5) array or a list of scenario dicts; default: the 1000-scenario test set.
    stage, env_kwargs:
        the env's stage parameters and other constructor arguments (``max_ignitions``,
        ``max_time``, ...), as for ``gymnasium.make("SoftLanding-v0", ...)``.
    fuel_bound:
        per-scenario fuel floor [kg] (``baselines.programme.fuel_bound``); adds
        ``fuel_bound_ratio`` to the summary.
    progress:
        show a progress bar over the cycles.
    """
    if scenarios is None:
        scenarios = make_scenarios()
    elif not isinstance(scenarios, np.ndarray):
        scenarios = scenarios_from_dicts(scenarios)
    scenarios = np.asarray(scenarios, dtype=np.float64)
    if scenarios.ndim != 2 or scenarios.shape[1] != len(SCENARIO_KEYS) or scenarios.shape[0] < 1:
        raise ValueError(
            f"scenarios must be an (N, {len(SCENARIO_KEYS)}) array, N >= 1, columns "
            f"{list(SCENARIO_KEYS)}, or a non-empty list of scenario dicts; got shape "
            f"{scenarios.shape}"
        )
    kwargs = dict(env_kwargs or {})
    if stage is not None:
        kwargs["stage"] = stage
    kwargs.setdefault("soft_landing_speed", soft_landing_speed)
    env = SoftLandingEnv(**kwargs)  # validates the arguments and builds the settings vector
    cfg = env._cfg
    n = scenarios.shape[0]
    state = np.zeros((n, tr.N_STATE))
    params = np.zeros((n, tr.N_PARAMS))
    for i, row in enumerate(scenarios_to_dicts(scenarios)):
        tr.initial_rows(cfg, row, state[i], params[i])
    obs = np.zeros((n, tr.N_OBS), dtype=np.float32)
    tr.observe_batch(state, cfg, obs)
    rewards = np.zeros(n)
    terminated = np.zeros(n, dtype=np.bool_)
    truncated = np.zeros(n, dtype=np.bool_)
    active = np.ones(n, dtype=np.bool_)
    episode_return = np.zeros(n)
    pol = as_policy(policy)
    policy_state = None
    episode_start = np.ones(n, dtype=bool)
    max_steps = int(math.ceil(env.max_time / env.stage.dt)) + 2
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, desc="episodes landed", unit="ep")
    for _ in range(max_steps):
        actions, policy_state = pol.predict(
            obs, state=policy_state, episode_start=episode_start, deterministic=deterministic
        )
        episode_start = np.zeros(n, dtype=bool)
        acts = np.asarray(actions, dtype=np.float64)
        if acts.shape not in ((n,), (n, 1)):
            raise ValueError(
                f"policy returned actions of shape {acts.shape} for {n} observations; "
                f"expected ({n}, 1) or ({n},)"
            )
        acts = acts.reshape(n)
        if not np.all(np.isfinite(acts[active])):
            raise ValueError("policy returned a NaN or infinite action")
        acts = np.clip(acts, -1.0, 1.0)
        tr.step_active(state, params, cfg, acts, active, obs, rewards, terminated, truncated)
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
    landed = state[:, tr.S_LANDING_SPEED] >= 0
    stop = state[:, tr.S_STOP_ALTITUDE]
    ign = state[:, tr.S_IGNITION_ALTITUDE]
    records = {
        "landing_speed": np.where(landed, state[:, tr.S_LANDING_SPEED], np.nan),
        "fuel_used": state[:, tr.S_FUEL_USED].copy(),
        "touchdown_time": np.where(landed, state[:, tr.S_TIME], np.nan),
        "engine_stopped_above_ground": stop > 0,
        "stop_altitude": np.where(stop >= 0, stop, np.nan),
        "ignition_altitude": np.where(ign >= 0, ign, np.nan),
        "burn_time": state[:, tr.S_BURN_TIME].copy(),
        "truncated": ~landed,
        "episode_return": episode_return,
    }
    if fuel_bound is not None:
        records["fuel_bound"] = np.asarray(fuel_bound, dtype=np.float64)
    summary = summarize(records["landing_speed"], records["fuel_used"], fuel_bound)
    summary["return_mean"] = float(episode_return.mean())
    meta = {"episodes": n, "env_kwargs": {k: v for k, v in kwargs.items() if k != "stage"},
            "stage": env.stage.as_dict()}
    return EvaluationResult(records=records, scenarios=scenarios, summary=summary, meta=meta)
