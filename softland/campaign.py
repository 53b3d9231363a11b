"""Monte Carlo campaigns: millions of scenarios, in one process or over a Ray cluster, resumable.

A campaign flies one policy on ``episodes`` scenarios and streams their statistics, so memory stays
bounded (4 bytes per episode, see below), the work can be shared out over Ray workers, and an
interrupted campaign resumes where it stopped. The result is the same, number for number, whatever
the backend, the number of workers or the shard size.

Scenarios. Scenario ``i`` of a campaign is row ``i % BLOCK_SIZE`` of block ``b = i // BLOCK_SIZE``,
and block ``b`` is ``make_scenarios(BLOCK_SIZE, seed=[seed, b], env_id=..., ...)``: the harness's
own sampler for the env's family (its scenario variables, the env's own dispersion) on the
generator ``np.random.default_rng([seed, b])`` (``seed``: the split's seed of
:data:`softland_env.harness.SPLIT_SEEDS`, or the one given). The last block of a campaign whose
size is not a multiple of ``BLOCK_SIZE`` holds the first rows of its block (the sampler draws a
prefix-stable stream). So scenario ``i`` depends only on (split or seed, ``i``, dispersion), not
on the campaign's size. With noisy sensors, episode ``i`` flies the noise of seed
``noise_seed + i``, as in :func:`softland_env.harness.evaluate`. A campaign's scenarios are not the
1000-scenario test set of the leaderboard (a different stream of the same seed).

Work. A block is the unit of computation: it is flown as one batch by
:func:`softland_env.harness.evaluate` in one process, and its full records (every record column of
the family, the fuel bounds with ``fuel_bound=True``) are reduced there to one row of mergeable
sums, :func:`softland_env.summary.partials` (columns :func:`softland_env.summary.partial_fields`),
and its landing speeds as float32. A shard is ``shard_size / BLOCK_SIZE``
consecutive blocks: the unit of scheduling (one Ray task) and of storage (one file, written
atomically). Statistics are merged block by block in block order, so the shard split and the
order in which shards finish change nothing.

Aggregation. The summary is :func:`softland_env.summary.from_partials` of the blocks' rows, in
block order: the harness's own statistics, so a campaign's summary is the harness's on the same
scenarios up to float rounding. Counts are exact integers. The landing speed's mean and central
moments (to the fourth) are merged with Pébay's pairwise formulas, in block order; sums (fuel,
return, fuel / bound) are added with ``math.fsum`` (exactly rounded). Quantiles (and, up to
:data:`softland_env.summary.BOOTSTRAP_MAX_VALUES` landed episodes, the bootstrap interval of the
mean) are computed from the float32 landing speeds (relative rounding <= 2**-24 = 6e-8, i.e.
under 2e-6 m/s below 30 m/s, far under the sampling error of any quantile at any campaign size),
kept in one array of 4 bytes per episode: 40 MB at 10**7 episodes. The rates (P(success),
P(Vk <= 2), P(Vk <= 6)) are counted on the float64 records in the worker. To the summary the
campaign adds, for each rate, the count and share of the episodes that miss it and the exact
one-sided 95 % upper bound of that share (Clopper-Pearson,
:func:`softland_env.summary.clopper_pearson_upper`), and the worst episodes.

Backends. ``local``: the blocks one after another in this process (the harness's threaded kernel
where it uses it). ``ray``: one Ray task per shard (``num_cpus=1``; numba and torch on one thread;
``max_retries`` re-runs the task of a worker that died). Each worker process builds the policy and
loads the compiled kernels once (:func:`_worker_policy`), then reuses them for every shard it gets.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import socket
import sys
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from softland_env import ENV_ID
from softland_env import __version__ as SOFTLAND_VERSION
from softland_env.family import EnvFamily, env_params, family_of_id, resolve
from softland_env.harness import SPLIT_SEEDS, evaluate, make_scenarios
from softland_env.io import atomic_write, strict_json, write_json
from softland_env.summary import (
    BOOTSTRAP_MAX_VALUES,
    clopper_pearson_upper,
    from_partials,
    partial_fields,
    partials,
    stats_of,
)

#: Scenarios per block (the unit of computation and of merging). Part of a campaign's definition:
#: scenario ``i`` is row ``i % BLOCK_SIZE`` of block ``i // BLOCK_SIZE``.
BLOCK_SIZE = 5000
#: Episodes per shard by default (10 blocks: ~1 s of ``guidance`` on one core).
DEFAULT_SHARD_SIZE = 50_000
#: Ray task retries after a worker process dies (system failures; exceptions are not retried).
DEFAULT_MAX_RETRIES = 3
#: The on-disk format of ``campaign.json`` and the shard files. 2: a shard's ``stats`` are the
#: rows of :func:`softland_env.summary.partials` (1: the campaign's own 14 columns).
FORMAT = 2
#: The name of the rare event of each rate of the summary: the episodes that miss it (``n_<name>``,
#: ``p_<name>``, ``p_<name>_upper95``). A family's other rates ``p_X`` give ``not_X``.
RARE_EVENTS = {"p_success": "failure", "p_soft_2": "over_2", "p_soft_6": "over_6"}


class CampaignError(RuntimeError):
    """A campaign that cannot run as asked (mismatched resume folder, mismatched workers, ...)."""


# -- campaign definition ---------------------------------------------------------------------------


def block_scenarios(
    block: int,
    count: int = BLOCK_SIZE,
    *,
    seed: int,
    dispersion_scale: float = 1.0,
    dispersion: Mapping[str, float] | None = None,
    env_id: str | None = None,
) -> np.ndarray:
    """Block ``block`` of a campaign of seed ``seed``: its first ``count`` scenarios, an
    (count, K) array in the family's scenario order (:func:`softland_env.harness.make_scenarios`
    with ``env_id``; ``dispersion`` as there, default the family's default settings')."""
    if not 1 <= count <= BLOCK_SIZE:
        raise ValueError(f"count must be in [1, {BLOCK_SIZE}], got {count}")
    # make_scenarios hands ``seed`` to np.random.default_rng, which takes a sequence of integers
    return make_scenarios(
        int(count),
        seed=[int(seed), int(block)],  # type: ignore[arg-type]
        dispersion_scale=dispersion_scale,
        dispersion=dispersion,
        env_id=env_id,
    )


def campaign_scenarios(
    start: int,
    stop: int,
    *,
    env_id: str | None = None,
    split: str = "test",
    seed: int | None = None,
    dispersion_scale: float = 1.0,
    dispersion: Mapping[str, float] | None = None,
) -> np.ndarray:
    """Scenarios ``start .. stop - 1`` of a campaign of ``env_id`` (default SoftLanding-v0), to
    replay a rare failure, say. ``dispersion``: default the env's own, as its campaign flies."""
    if not 0 <= start < stop:
        raise ValueError(f"need 0 <= start < stop, got {start}, {stop}")
    seed = _campaign_seed(split, seed)
    env_id = env_id or ENV_ID
    if dispersion is None:
        dispersion = dict(env_params(env_id).dispersion)
    parts = []
    for b in range(start // BLOCK_SIZE, (stop - 1) // BLOCK_SIZE + 1):
        lo, hi = max(start - b * BLOCK_SIZE, 0), min(stop - b * BLOCK_SIZE, BLOCK_SIZE)
        rows = block_scenarios(
            b,
            hi,
            seed=seed,
            dispersion_scale=dispersion_scale,
            dispersion=dispersion,
            env_id=env_id,
        )
        parts.append(rows[lo:hi])
    return np.concatenate(parts)


def _campaign_seed(split: str | None, seed: int | None) -> int:
    if seed is not None:
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        return int(seed)
    if split not in SPLIT_SEEDS:
        raise ValueError(f"split must be one of {sorted(SPLIT_SEEDS)}, got {split!r}")
    return SPLIT_SEEDS[split]


def _policy_identity(policy: Any) -> Any:
    if isinstance(policy, str):
        path = Path(policy)
        if path.is_file():
            return {
                "path": str(path.resolve()),
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            }
        return policy
    cls = type(policy)
    return {"object": f"{cls.__module__}.{cls.__qualname__}", "name": getattr(policy, "name", None)}


def _kernel_hash() -> str:
    """A hash of every softland_env source (the kernels' cache key): equal code on every node."""
    from softland_env import _jit

    return _jit._package_hash()[:16]


def environment_fingerprint() -> dict[str, str]:
    """What must match between the driver and every worker for identical numbers."""
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:  # pragma: no cover
        numba_version = "none"
    return {
        "softland": SOFTLAND_VERSION,
        "kernel_sources": _kernel_hash(),
        "numpy": np.__version__,
        "numba": numba_version,
        "python": platform.python_version(),
    }


@dataclass(frozen=True)
class CampaignSpec:
    """Everything that defines a campaign's numbers (and the policy to build)."""

    policy: Any  # a registry name, a model path, or a picklable policy object
    env_id: str
    params: Any  # the settings of the env's family
    episodes: int
    seed: int
    split: str | None
    dispersion_scale: float
    dispersion: dict[str, float]  # the effective sigmas (scale included)
    noise_seed: int
    shard_size: int
    fuel_bound: bool  # the family's fuel bounds (zero-speed and same-speed) per scenario
    token: str = field(default_factory=lambda: uuid.uuid4().hex)  # this run, for worker caches

    @property
    def family(self) -> EnvFamily:
        return family_of_id(self.env_id)

    @property
    def n_blocks(self) -> int:
        return -(-self.episodes // BLOCK_SIZE)

    @property
    def blocks_per_shard(self) -> int:
        return self.shard_size // BLOCK_SIZE

    @property
    def n_shards(self) -> int:
        return -(-self.n_blocks // self.blocks_per_shard)

    def block_count(self, b: int) -> int:
        return min(BLOCK_SIZE, self.episodes - b * BLOCK_SIZE)

    def shard_blocks(self, s: int) -> range:
        k = self.blocks_per_shard
        return range(s * k, min((s + 1) * k, self.n_blocks))

    def identity(self) -> dict[str, Any]:
        """What a resumed campaign must share with the one that wrote the shards (the episode
        count may grow: shards of whole blocks stay valid)."""
        return {
            "format": FORMAT,
            "policy": _policy_identity(self.policy),
            "env": self.env_id,
            "params": self.params.as_dict(),
            "seed": self.seed,
            "split": self.split,
            "dispersion_scale": self.dispersion_scale,
            "dispersion": self.dispersion,
            "noise_seed": self.noise_seed,
            "block_size": BLOCK_SIZE,
            "shard_size": self.shard_size,
            "fuel_bound": self.fuel_bound,
            "softland": SOFTLAND_VERSION,
            "kernel_sources": _kernel_hash(),
        }

    def config_hash(self) -> str:
        text = json.dumps(self.identity(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:32]


# -- one block, one shard (in whichever process runs them) ---------------------------------------


def _build_policy(spec: CampaignSpec) -> Any:
    if isinstance(spec.policy, str):
        from softland.registry import make_policy

        return make_policy(spec.policy, spec.params, env_id=spec.env_id)
    return spec.policy


#: Per worker process: the policy of the campaign it is working for (built and warmed up once).
_WORKER: dict[str, Any] = {}


def _single_thread() -> None:
    """One core per Ray task: numba's kernels serial, torch on one thread (same numbers)."""
    try:
        import numba

        numba.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _worker_policy(spec: CampaignSpec, in_ray: bool) -> tuple[Any, float | None]:
    """The campaign's policy in this process, and the warm-up time if it was made now (else None):
    the policy is built and the kernels compiled (or loaded from numba's cache) once per process."""
    cached = _WORKER.get(spec.token)
    if cached is not None:
        return cached, None
    t0 = time.perf_counter()
    policy = _build_policy(spec)
    if in_ray:
        _single_thread()  # after the build: it may have imported torch
    warm = make_scenarios(
        4, seed=0, dispersion=spec.dispersion, dispersion_scale=1.0, env_id=spec.env_id
    )
    evaluate(policy, warm, params=spec.params, noise_seed=spec.noise_seed, summary=False)
    _WORKER.clear()
    _WORKER[spec.token] = policy
    return policy, time.perf_counter() - t0


def fly_block(policy: Any, spec: CampaignSpec, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Block ``b``: its row of :func:`softland_env.summary.partials` (columns
    :func:`softland_env.summary.partial_fields` of the family) and its float32 landing speeds."""
    family = spec.family
    count = spec.block_count(b)
    scenarios = block_scenarios(
        b, count, seed=spec.seed, dispersion=spec.dispersion, env_id=spec.env_id
    )
    bounds = spec.fuel_bound and family.fuel_bound is not None
    bound = family.fuel_bound(spec.params, scenarios)[0] if bounds else None
    result = evaluate(
        policy,
        scenarios,
        params=spec.params,
        fuel_bound=bound,
        noise_seed=spec.noise_seed + b * BLOCK_SIZE,
        same_speed_bound=bounds,
        summary=False,
    )
    rec = result.records
    return partials(rec, family), rec["landing_speed"].astype(np.float32)


def run_shard(spec: CampaignSpec, s: int, in_ray: bool = False) -> dict[str, Any]:
    """Fly shard ``s``: its blocks' statistics, landing speeds, and who flew it."""
    policy, warmup = _worker_policy(spec, in_ray)
    t0 = time.perf_counter()
    blocks = spec.shard_blocks(s)
    rows, speeds = [], []
    for b in blocks:
        row, v = fly_block(policy, spec, b)
        rows.append(row)
        speeds.append(v)
    try:
        import resource

        peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    except ImportError:  # pragma: no cover - not POSIX
        peak_rss = 0
    return {
        "shard": s,
        "config_hash": spec.config_hash(),
        "blocks": np.array(list(blocks), dtype=np.int64),
        "counts": np.array([spec.block_count(b) for b in blocks], dtype=np.int64),
        "stats": np.array(rows),
        "landing_speed": np.concatenate(speeds),
        "worker": {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "warmup_s": warmup,
            "shard_s": time.perf_counter() - t0,
            "peak_rss": peak_rss,
            **environment_fingerprint(),
        },
    }


def _ray_shard_task(spec: CampaignSpec, s: int) -> dict[str, Any]:
    return run_shard(spec, s, in_ray=True)


# -- the summary -----------------------------------------------------------------------------------


def rare_event_name(key: str) -> str:
    """The rare event of a summary rate: ``p_soft_2`` -> ``over_2`` (:data:`RARE_EVENTS`); a
    family's other ``p_X`` -> ``not_X``."""
    return RARE_EVENTS.get(key, "not_" + key.removeprefix("p_"))


def summarize_campaign(
    rows: np.ndarray, landing_speed: np.ndarray, family: EnvFamily | None = None
) -> dict[str, Any]:
    """The summary from the blocks' :func:`softland_env.summary.partials` rows in block order
    and the float32 landing speeds: :func:`softland_env.summary.from_partials` (the harness's
    keys), plus, for each rate of the family (``p_success``, ``p_soft_2``, ...), the episodes that
    miss it (episodes that did not land miss every landing-speed threshold): ``n_<event>``,
    ``p_<event>`` and the exact one-sided 95 % upper bound ``p_<event>_upper95``
    (:func:`rare_event_name`), and the ten ``worst_episodes`` (highest landing speeds, not landed
    first)."""
    if family is None:
        family = family_of_id(ENV_ID)
    rows = np.atleast_2d(np.asarray(rows, dtype=np.float64))
    out = from_partials(rows, landing_speed, family)
    fields = partial_fields(family)
    n = int(out["episodes"])
    for stat in stats_of(family):
        if stat.reduce != "rate":
            continue
        hits = int(round(math.fsum(rows[:, fields.index(f"{stat.key}:sum")])))
        name = rare_event_name(stat.key)
        out[f"n_{name}"] = n - hits
        out[f"p_{name}"] = (n - hits) / n if n else math.nan
        out[f"p_{name}_upper95"] = clopper_pearson_upper(n - hits, n)
    worst = _top_indices(landing_speed, min(10, n))
    out["worst_episodes"] = [
        {
            "index": int(i),
            "landing_speed": None if not np.isfinite(landing_speed[i]) else float(landing_speed[i]),
        }
        for i in worst
    ]
    return out


def _top_indices(v: np.ndarray, k: int) -> np.ndarray:
    """The indices of the ``k`` highest landing speeds (not landed first), highest first."""
    key = np.where(np.isfinite(v), v, np.inf)
    threshold = np.partition(key, key.size - k)[key.size - k]  # one copy, no index array
    idx = np.flatnonzero(key >= threshold)
    return idx[np.lexsort((idx, -key[idx]))][:k]


# -- the campaign ----------------------------------------------------------------------------------


@dataclass
class CampaignResult:
    """A campaign's summary (None while incomplete), its meta and the float32 landing speeds."""

    summary: dict[str, Any] | None
    meta: dict[str, Any]
    landing_speed: np.ndarray
    complete: bool
    shards_done: int
    shards_total: int


def _shard_path(directory: Path, s: int) -> Path:
    return directory / "shards" / f"shard-{s:06d}.npz"


def _save_shard(directory: Path, result: dict[str, Any]) -> None:
    arrays = {k: result[k] for k in ("blocks", "counts", "stats", "landing_speed")}
    arrays["config_hash"] = np.array(result["config_hash"])
    arrays["worker"] = np.array(json.dumps(result["worker"]))
    atomic_write(
        _shard_path(directory, result["shard"]), lambda f: np.savez(f, **arrays), mode="wb"
    )


def _load_shard(directory: Path, spec: CampaignSpec, s: int) -> dict[str, Any] | None:
    """A finished shard of this campaign from disk, or None (missing, foreign or unreadable)."""
    path = _shard_path(directory, s)
    if not path.is_file():
        return None
    blocks = spec.shard_blocks(s)
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["config_hash"]) != spec.config_hash():
                return None
            if list(z["blocks"]) != list(blocks):
                return None
            if list(z["counts"]) != [spec.block_count(b) for b in blocks]:
                return None
            out = {k: z[k] for k in ("blocks", "counts", "stats", "landing_speed")}
            out["worker"] = json.loads(str(z["worker"]))
    except (OSError, ValueError, KeyError, EOFError):
        return None
    width = len(partial_fields(spec.family))
    if out["stats"].shape != (len(blocks), width):
        return None
    if out["landing_speed"].shape != (int(sum(out["counts"])),):
        return None
    out["shard"] = s
    return out


def _prepare_output(directory: Path, spec: CampaignSpec, resume: bool) -> None:
    manifest = directory / "campaign.json"
    ident = spec.identity()
    if manifest.is_file():
        if not resume:
            raise CampaignError(
                f"{str(directory)!r} holds a campaign already: pass --resume (resume=True) to "
                "continue it, or choose another output folder"
            )
        try:
            old = json.loads(manifest.read_text())["identity"]
        except (ValueError, KeyError) as exc:
            raise CampaignError(f"{str(manifest)!r} is not a campaign manifest: {exc}") from None
        now = json.loads(json.dumps(ident, default=str))
        diff = sorted(k for k in set(old) | set(now) if old.get(k) != now.get(k))
        if diff:
            raise CampaignError(
                f"cannot resume: {str(directory)!r} holds a different campaign (differs in "
                f"{', '.join(diff)})"
            )
    elif (directory / "shards").is_dir() and any((directory / "shards").iterdir()) and not resume:
        raise CampaignError(
            f"{str(directory)!r} holds shards without a manifest: choose another folder"
        )
    write_json(
        manifest,
        {"identity": ident, "episodes": spec.episodes, "config_hash": spec.config_hash()},
        indent=2,
        default=str,
    )


def _check_worker(worker: Mapping[str, Any], mine: Mapping[str, str]) -> None:
    bad = {k: (worker.get(k), v) for k, v in mine.items() if worker.get(k) != v}
    if bad:
        detail = ", ".join(f"{k}: worker {w!r} vs driver {d!r}" for k, (w, d) in bad.items())
        raise CampaignError(
            f"worker on {worker.get('host')!r} runs different software ({detail}): install the "
            "same softland, numpy and numba on every node (docs/distributed.md)"
        )


def make_spec(
    policy: Any,
    env_id: str = ENV_ID,
    episodes: int = 1_000_000,
    *,
    split: str = "test",
    seed: int | None = None,
    dispersion_scale: float = 1.0,
    noise_seed: int = 0,
    shard_size: int = DEFAULT_SHARD_SIZE,
    fuel_bound: bool = False,
    params: Any = None,
) -> CampaignSpec:
    """A checked :class:`CampaignSpec` (``ValueError`` for a bad argument)."""
    if not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if (
        not isinstance(shard_size, (int, np.integer))
        or shard_size < BLOCK_SIZE
        or shard_size % BLOCK_SIZE
    ):
        raise ValueError(
            f"shard_size must be a positive multiple of the block size {BLOCK_SIZE}, "
            f"got {shard_size!r}"
        )
    if not isinstance(noise_seed, (int, np.integer)) or noise_seed < 0:
        raise ValueError(f"noise_seed must be an integer >= 0, got {noise_seed!r}")
    _, settings = resolve(env_id, params)  # an unknown id raises, listing the known ones
    if isinstance(dispersion_scale, bool) or not isinstance(dispersion_scale, (int, float)):
        raise ValueError(f"dispersion_scale must be a number, got {dispersion_scale!r}")
    sigma = dict(settings.replace(dispersion_scale=float(dispersion_scale)).sigma)
    return CampaignSpec(
        policy=policy,
        env_id=env_id,
        params=settings,
        episodes=int(episodes),
        seed=_campaign_seed(split, seed),
        split=None if seed is not None else split,
        dispersion_scale=float(dispersion_scale),
        dispersion=sigma,
        noise_seed=int(noise_seed),
        shard_size=int(shard_size),
        fuel_bound=bool(fuel_bound),
    )


def run_campaign(
    policy: Any,
    env_id: str = ENV_ID,
    episodes: int = 1_000_000,
    *,
    split: str = "test",
    seed: int | None = None,
    dispersion_scale: float = 1.0,
    noise_seed: int = 0,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    output_dir: str | os.PathLike | None = None,
    resume: bool = False,
    shard_size: int = DEFAULT_SHARD_SIZE,
    fuel_bound: bool = False,
    max_retries: int = DEFAULT_MAX_RETRIES,
    max_shards: int | None = None,
    params: Any = None,
    progress: bool = False,
) -> CampaignResult:
    """Fly ``policy`` on ``episodes`` campaign scenarios (see the module docstring).

    Parameters
    ----------
    policy:
        a registry name (``"guidance"``), the path of a saved SB3 model (readable on every node),
        or a policy object (pickled to the Ray workers).
    split, seed, dispersion_scale, noise_seed:
        the scenarios: scenario ``i`` depends on these and ``i`` only.
    backend, workers, address:
        ``"local"`` (this process) or ``"ray"``: with no ``address``, a local Ray instance of
        ``workers`` CPUs (default: all cores) is started and stopped; with ``address``
        (``"auto"``, ``"ray://host:10001"``, ``"host:6379"``) an existing cluster is joined and at
        most ``workers`` shards (default: its CPUs) run at once. An already initialised Ray is used
        as it is.
    output_dir, resume:
        finished shards go to ``output_dir/shards/`` (atomically), with ``campaign.json`` and,
        when complete, ``summary.json``; ``resume=True`` reuses the shards of an interrupted (or
        shorter) campaign there with the same definition.
    shard_size:
        episodes per shard (a multiple of :data:`BLOCK_SIZE`); no effect on the numbers.
    fuel_bound:
        also compute each scenario's perfect-knowledge fuel bound, at touchdown at 0 m/s and at the
        landing speed reached, where the env's family has one (adds ``fuel_bound_ratio`` and
        ``fuel_same_speed_ratio``, as the harness's :class:`~softland_env.harness.ScenarioSet`
        scores; ~2 ms per scenario and bound, ten times the flight of ``guidance``).
    max_retries:
        Ray re-runs a shard whose worker process died up to this many times.
    max_shards:
        fly at most this many missing shards, then return (``complete`` False unless none is left).
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if backend == "local" and (address is not None or (workers is not None and workers != 1)):
        raise ValueError(
            "the local backend runs in this process: --workers and --address need --backend ray"
        )
    if workers is not None and (not isinstance(workers, (int, np.integer)) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if resume and output_dir is None:
        raise ValueError("resume needs an output folder (--output)")
    spec = make_spec(
        policy,
        env_id,
        episodes,
        split=split,
        seed=seed,
        dispersion_scale=dispersion_scale,
        noise_seed=noise_seed,
        shard_size=shard_size,
        fuel_bound=fuel_bound,
        params=params,
    )
    if isinstance(policy, str):
        from softland.registry import resolve_policy

        resolve_policy(policy, spec.env_id)  # here, not after the workers have started
    directory = Path(output_dir) if output_dir is not None else None
    if directory is not None:
        _prepare_output(directory, spec, resume)
    mine = environment_fingerprint()
    stats = np.zeros((spec.n_blocks, len(partial_fields(spec.family))))
    speeds = np.full(spec.episodes, np.nan, dtype=np.float32)
    done: set[int] = set()
    workers_seen: dict[tuple[str, int], dict[str, Any]] = {}

    def accept(result: dict[str, Any], fresh: bool) -> None:
        blocks = list(result["blocks"])
        stats[blocks[0] : blocks[-1] + 1] = result["stats"]
        start = blocks[0] * BLOCK_SIZE
        speeds[start : start + result["landing_speed"].size] = result["landing_speed"]
        done.add(int(result["shard"]))
        if fresh:
            w = result["worker"]
            _check_worker(w, mine)
            if directory is not None:
                _save_shard(directory, result)
            seen = workers_seen.setdefault(
                (w["host"], w["pid"]),
                {
                    "host": w["host"],
                    "pid": w["pid"],
                    "warmups": 0,
                    "warmup_s": 0.0,
                    "shards": 0,
                    "shard_s": 0.0,
                    "peak_rss": 0,
                },
            )
            seen["shards"] += 1
            seen["shard_s"] += w["shard_s"]
            seen["peak_rss"] = max(seen["peak_rss"], w["peak_rss"])
            if w["warmup_s"] is not None:
                seen["warmups"] += 1
                seen["warmup_s"] += w["warmup_s"]
        if bar is not None:
            bar.update(1)

    bar = None
    resumed = 0
    if directory is not None and resume:
        for s in range(spec.n_shards):
            old = _load_shard(directory, spec, s)
            if old is not None:
                accept(old, fresh=False)
                resumed += 1
    todo = [s for s in range(spec.n_shards) if s not in done]
    if max_shards is not None:
        todo = todo[: max(0, int(max_shards))]
    if progress:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=spec.n_shards, initial=len(done), desc="shards", unit="shard")
        except ImportError:  # pragma: no cover
            bar = None
    t0 = time.perf_counter()
    ray_info: dict[str, Any] = {}
    try:
        if backend == "local":
            _local(spec, todo, accept)
        elif todo:
            ray_info = _run_ray(spec, todo, accept, workers, address, max_retries)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    complete = len(done) == spec.n_shards
    import resource

    meta = {
        "policy": spec.policy if isinstance(spec.policy, str) else _policy_identity(spec.policy),
        "env": spec.env_id,
        "split": spec.split,
        "seed": spec.seed,
        "dispersion_scale": spec.dispersion_scale,
        "noise_seed": spec.noise_seed,
        "episodes": spec.episodes,
        "block_size": BLOCK_SIZE,
        "shard_size": spec.shard_size,
        "shards": spec.n_shards,
        "shards_resumed": resumed,
        "shards_run": len(done) - resumed,
        "backend": backend,
        "wall_s": wall,
        "quantile_method": "exact, float32 landing speeds",
        "mean_ci95_method": "percentile bootstrap of the float32 landing speeds up to "
        f"{BOOTSTRAP_MAX_VALUES} landed episodes, normal approximation above",
        "params": spec.params.as_dict(),
        "software": mine,
        "workers": list(workers_seen.values()),
        "driver_peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        **ray_info,
    }
    summary = summarize_campaign(stats, speeds, spec.family) if complete else None
    if complete and directory is not None:
        write_json(
            directory / "summary.json", strict_json({"summary": summary, "meta": meta}), indent=2
        )
    return CampaignResult(
        summary=summary,
        meta=meta,
        landing_speed=speeds,
        complete=complete,
        shards_done=len(done),
        shards_total=spec.n_shards,
    )


def _local(spec: CampaignSpec, todo: list[int], accept: Any) -> None:
    """The shards one after another in this process; torch (if a policy uses it) on one thread,
    as in the Ray workers, so that an agent's numbers do not depend on the backend."""
    if not todo:
        return
    _, warmup = _worker_policy(spec, in_ray=False)
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else None
    try:
        if torch is not None:
            torch.set_num_threads(1)
        for s in todo:
            result = run_shard(spec, s, in_ray=False)
            if warmup is not None:  # made just above: count it with the first shard
                result["worker"]["warmup_s"], warmup = warmup, None
            accept(result, fresh=True)
    finally:
        if torch is not None:
            torch.set_num_threads(threads)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise CampaignError(
            f"--backend ray needs Ray ({exc}): pip install 'softland[distributed]'"
        ) from None
    return ray


def _run_ray(
    spec: CampaignSpec,
    todo: list[int],
    accept: Any,
    workers: int | None,
    address: str | None,
    max_retries: int,
) -> dict[str, Any]:
    """The shards of ``todo`` as Ray tasks, at most ``workers`` in flight, results in any order."""
    ray = _import_ray()
    owned = False
    t0 = time.perf_counter()
    if not ray.is_initialized():
        if address is None:
            ray.init(
                num_cpus=workers or os.cpu_count() or 1,
                include_dashboard=False,
                logging_level="warning",
            )
        else:
            ray.init(address=address, logging_level="warning")
        owned = True
    init_s = time.perf_counter() - t0
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        limit = max(1, workers or cpus)
        task = ray.remote(_ray_shard_task).options(
            num_cpus=1, max_retries=int(max_retries), retry_exceptions=False
        )
        spec_ref = ray.put(spec)
        pending: dict[Any, int] = {}
        queue = list(todo)
        first_result_s = first_shard_s = None
        try:
            while queue or pending:
                while queue and len(pending) < limit:
                    s = queue.pop(0)
                    pending[task.remote(spec_ref, s)] = s
                # with a timeout: Ctrl-C is seen between waits (a wait without one blocks it)
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
                for ref in ready:
                    pending.pop(ref)
                    result = ray.get(ref)
                    accept(result, fresh=True)
                    if first_result_s is None:
                        first_result_s = time.perf_counter() - t0
                        first_shard_s = result["worker"]["shard_s"]
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        return {
            "ray_init_s": init_s,
            "ray_cpus": cpus,
            "ray_workers": limit,
            # from the start to the first shard back, and that shard's own flying time: the
            # difference is the start-up (ray.init, worker processes, imports, kernels)
            "ray_first_result_s": first_result_s,
            "ray_first_shard_s": first_shard_s,
            "ray_address": address,
        }
    finally:
        if owned:
            ray.shutdown()


__all__ = [
    "BLOCK_SIZE",
    "DEFAULT_SHARD_SIZE",
    "FORMAT",
    "RARE_EVENTS",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "block_scenarios",
    "campaign_scenarios",
    "clopper_pearson_upper",
    "environment_fingerprint",
    "fly_block",
    "make_spec",
    "rare_event_name",
    "run_campaign",
    "summarize_campaign",
]
