"""Monte Carlo campaigns: millions of scenarios, in one process or over a Ray cluster, resumable.

A campaign flies one policy on ``episodes`` scenarios and streams their statistics, so memory stays
bounded (4 bytes per episode, see below), the work can be shared out over Ray workers, and an
interrupted campaign resumes where it stopped. The result is the same, number for number, whatever
the backend, the number of workers or the shard size.

Scenarios. Scenario ``i`` of a campaign is row ``i % BLOCK_SIZE`` of block ``b = i // BLOCK_SIZE``,
and block ``b`` is ``make_scenarios(BLOCK_SIZE, seed=[seed, b], ...)``: the harness's own sampler
on the generator ``np.random.default_rng([seed, b])`` (``seed``: the split's seed of
:data:`softland_env.harness.SPLIT_SEEDS`, or the one given). The last block of a campaign whose
size is not a multiple of ``BLOCK_SIZE`` holds the first rows of its block (the sampler draws a
prefix-stable stream). So scenario ``i`` depends only on (split or seed, ``i``, dispersion), not
on the campaign's size. With noisy sensors, episode ``i`` flies the noise of seed
``noise_seed + i``, as in :func:`softland_env.harness.evaluate`. A campaign's scenarios are not the
1000-scenario test set of the leaderboard (a different stream of the same seed).

Work. A block is the unit of computation: it is flown as one batch by
:func:`softland_env.harness.evaluate` in one process, and reduced there to a few exact statistics
(:data:`STAT_FIELDS`) and its landing speeds as float32. A shard is ``shard_size / BLOCK_SIZE``
consecutive blocks: the unit of scheduling (one Ray task) and of storage (one file, written
atomically). Statistics are merged block by block in block order, so the shard split and the
order in which shards finish change nothing.

Aggregation. Counts are exact integers. The landing speed's mean and central moments (to the
fourth) are merged with Pébay's pairwise formulas (Chan et al. for the first two), in block order;
sums (fuel, return, fuel / bound) are added with ``math.fsum`` (exactly rounded). Quantiles are
exact order statistics of the float32 landing speeds (relative rounding <= 2**-24 = 6e-8, i.e.
under 2e-6 m/s below 30 m/s, far under the sampling error of any quantile at any campaign size),
kept in one array of 4 bytes per episode: 40 MB at 10**7 episodes. The thresholds of
P(Vk <= 2), P(Vk <= 6) are counted on the float64 speeds in the worker.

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

from softland_env import ENV_ID, env_params
from softland_env import __version__ as SOFTLAND_VERSION
from softland_env.bound import fuel_bound as bound_fuel
from softland_env.config import validate_dispersion
from softland_env.harness import QUANTILES, SPLIT_SEEDS, evaluate, make_scenarios, wilson_interval
from softland_env.io import atomic_write, strict_json, write_json
from softland_env.params import EnvParams

#: Scenarios per block (the unit of computation and of merging). Part of a campaign's definition:
#: scenario ``i`` is row ``i % BLOCK_SIZE`` of block ``i // BLOCK_SIZE``.
BLOCK_SIZE = 5000
#: Episodes per shard by default (10 blocks: ~1 s of ``guidance`` on one core).
DEFAULT_SHARD_SIZE = 50_000
#: Ray task retries after a worker process dies (system failures; exceptions are not retried).
DEFAULT_MAX_RETRIES = 3
#: The on-disk format of ``campaign.json`` and the shard files.
FORMAT = 1

#: Per-block statistics, one float64 each (counts are exact below 2**53).
STAT_FIELDS = (
    "episodes",  # scenarios flown
    "landed",  # touched down before the time limit
    "soft_2",  # landed with Vk <= 2 m/s
    "soft_6",  # landed with Vk <= 6 m/s
    "v_mean",  # landing speed of the landed: mean
    "v_m2",  # sums of (v - mean)**p, p = 2, 3, 4
    "v_m3",
    "v_m4",
    "v_max",
    "fuel_sum",
    "fuel_max",
    "return_sum",
    "bound_sum",  # with fuel_bound=True, else 0
    "ratio_sum",  # sum of fuel / bound, with fuel_bound=True, else 0
)
_F = {name: j for j, name in enumerate(STAT_FIELDS)}
#: z of the two-sided 95 % normal interval
_Z95 = 1.959963984540054


class CampaignError(RuntimeError):
    """A campaign that cannot run as asked (mismatched resume folder, mismatched workers, ...)."""


# -- the rare-event bound --------------------------------------------------------------------------


def _log_gamma_correction(x: float) -> float:
    """lgamma(x) - Stirling's (x - 1/2) log x - x + log sqrt(2 pi), for x >= 10 (error < 1e-16)."""
    x2 = 1.0 / (x * x)
    return (
        1.0
        / x
        * (
            1 / 12
            - x2
            * (1 / 360 - x2 * (1 / 1260 - x2 * (1 / 1680 - x2 * (1 / 1188 - x2 * 691 / 360360))))
        )
    )


def _log_beta(a: float, b: float) -> float:
    """log B(a, b), accurate for large arguments (no cancellation of lgamma(a + b) ~ 1e8)."""
    p, q = min(a, b), max(a, b)
    if p >= 10.0:
        corr = _log_gamma_correction(p) + _log_gamma_correction(q) - _log_gamma_correction(p + q)
        return (
            -0.5 * math.log(q)
            + 0.5 * math.log(2 * math.pi)
            + corr
            + (p - 0.5) * math.log(p / (p + q))
            + q * math.log1p(-p / (p + q))
        )
    if q >= 10.0:
        corr = _log_gamma_correction(q) - _log_gamma_correction(p + q)
        return (
            math.lgamma(p) + corr + p - p * math.log(p + q) + (q - 0.5) * math.log1p(-p / (p + q))
        )
    return math.lgamma(p) + math.lgamma(q) - math.lgamma(p + q)


def _beta_cf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 100_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            return h
    raise ArithmeticError(
        f"incomplete beta: no convergence for a={a}, b={b}, x={x}"
    )  # pragma: no cover


def beta_cdf(x: float, a: float, b: float) -> float:
    """The regularized incomplete beta function I_x(a, b): the Beta(a, b) distribution function."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(a * math.log(x) + b * math.log1p(-x) - _log_beta(a, b))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_cf(a, b, x) / a
    return 1.0 - front * _beta_cf(b, a, 1.0 - x) / b


def _beta_pdf(x: float, a: float, b: float) -> float:
    return math.exp((a - 1.0) * math.log(x) + (b - 1.0) * math.log1p(-x) - _log_beta(a, b))


def clopper_pearson_upper(failures: int, n: int, confidence: float = 0.95) -> float:
    """The exact one-sided upper confidence bound of a binomial rate (Clopper-Pearson).

    The ``p`` for which ``failures`` or fewer in ``n`` has probability ``1 - confidence``: the
    ``confidence`` quantile of Beta(failures + 1, n - failures). For 0 failures, in closed form,
    ``1 - (1 - confidence)**(1 / n)`` (about 3 / n at 95 %: the "rule of three"); 1 for n failures.
    Solved here by safeguarded Newton steps on the incomplete beta function (no scipy needed).
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not (isinstance(failures, (int, np.integer)) and 0 <= failures <= n):
        raise ValueError(f"failures must be an integer in [0, n], got {failures!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    k, n = int(failures), int(n)
    if k == n:
        return 1.0
    if k == 0:
        return -math.expm1(math.log1p(-confidence) / n)
    a, b = k + 1.0, float(n - k)
    lo, hi = k / n, 1.0  # the bound lies above the observed rate
    # start: the Wilson upper limit (one-sided z), inside the bracket
    z = 1.6448536269514722
    p = k / n
    x = min(
        0.999999,
        (p + z * z / (2 * n) + z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)))
        / (1 + z * z / n),
    )
    x = max(x, lo + (hi - lo) * 1e-3)
    for _ in range(200):
        f = beta_cdf(x, a, b) - confidence
        if f > 0:
            hi = x
        else:
            lo = x
        pdf = _beta_pdf(x, a, b)
        step = f / pdf if pdf > 0 else math.inf
        new = x - step
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - x) <= 1e-15 * x or hi - lo <= 1e-16 * hi:
            return new
        x = new
    return x  # pragma: no cover


# -- campaign definition ---------------------------------------------------------------------------


def block_scenarios(
    block: int,
    count: int = BLOCK_SIZE,
    *,
    seed: int,
    dispersion_scale: float = 1.0,
    dispersion: Mapping[str, float] | None = None,
) -> np.ndarray:
    """Block ``block`` of a campaign of seed ``seed``: its first ``count`` scenarios, (count, 7)."""
    if not 1 <= count <= BLOCK_SIZE:
        raise ValueError(f"count must be in [1, {BLOCK_SIZE}], got {count}")
    # make_scenarios hands ``seed`` to np.random.default_rng, which takes a sequence of integers
    return make_scenarios(
        int(count),
        seed=[int(seed), int(block)],  # type: ignore[arg-type]
        dispersion_scale=dispersion_scale,
        dispersion=dispersion,
    )


def campaign_scenarios(
    start: int,
    stop: int,
    *,
    split: str = "test",
    seed: int | None = None,
    dispersion_scale: float = 1.0,
    dispersion: Mapping[str, float] | None = None,
) -> np.ndarray:
    """Scenarios ``start .. stop - 1`` of a campaign (to replay a rare failure, say)."""
    if not 0 <= start < stop:
        raise ValueError(f"need 0 <= start < stop, got {start}, {stop}")
    seed = _campaign_seed(split, seed)
    parts = []
    for b in range(start // BLOCK_SIZE, (stop - 1) // BLOCK_SIZE + 1):
        lo, hi = max(start - b * BLOCK_SIZE, 0), min(stop - b * BLOCK_SIZE, BLOCK_SIZE)
        rows = block_scenarios(
            b, hi, seed=seed, dispersion_scale=dispersion_scale, dispersion=dispersion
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
    params: EnvParams
    episodes: int
    seed: int
    split: str | None
    dispersion_scale: float
    dispersion: dict[str, float]  # the effective sigmas (scale included)
    noise_seed: int
    shard_size: int
    fuel_bound: bool
    token: str = field(default_factory=lambda: uuid.uuid4().hex)  # this run, for worker caches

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
    warm = make_scenarios(4, seed=0, dispersion=spec.dispersion, dispersion_scale=1.0)
    evaluate(policy, warm, params=spec.params, noise_seed=spec.noise_seed, summary=False)
    _WORKER.clear()
    _WORKER[spec.token] = policy
    return policy, time.perf_counter() - t0


def fly_block(policy: Any, spec: CampaignSpec, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Block ``b``: its statistics (one row of :data:`STAT_FIELDS`) and float32 landing speeds."""
    count = spec.block_count(b)
    scenarios = block_scenarios(b, count, seed=spec.seed, dispersion=spec.dispersion)
    bound = bound_fuel(spec.params, scenarios)[0] if spec.fuel_bound else None
    result = evaluate(
        policy,
        scenarios,
        params=spec.params,
        fuel_bound=bound,
        noise_seed=spec.noise_seed + b * BLOCK_SIZE,
        summary=False,
    )
    rec = result.records
    row = block_stats(rec["landing_speed"], rec["fuel_used"], rec["episode_return"], bound)
    return row, rec["landing_speed"].astype(np.float32)


def block_stats(
    landing_speed: np.ndarray,
    fuel_used: np.ndarray,
    episode_return: np.ndarray,
    fuel_bound: np.ndarray | None = None,
) -> np.ndarray:
    """One block's row of :data:`STAT_FIELDS` (float64; NaN speed: did not land)."""
    vk = np.asarray(landing_speed, dtype=np.float64)
    fuel = np.asarray(fuel_used, dtype=np.float64)
    v = vk[np.isfinite(vk)]
    row = np.zeros(len(STAT_FIELDS))
    row[_F["episodes"]] = vk.size
    row[_F["landed"]] = v.size
    row[_F["soft_2"]] = np.count_nonzero(v <= 2.0)
    row[_F["soft_6"]] = np.count_nonzero(v <= 6.0)
    if v.size:
        mean = float(v.mean())
        d = v - mean
        d2 = d * d
        row[_F["v_mean"]] = mean
        row[_F["v_m2"]] = float(d2.sum())
        row[_F["v_m3"]] = float((d2 * d).sum())
        row[_F["v_m4"]] = float((d2 * d2).sum())
        row[_F["v_max"]] = float(v.max())
    else:
        row[_F["v_max"]] = -math.inf
    row[_F["fuel_sum"]] = float(fuel.sum())
    row[_F["fuel_max"]] = float(fuel.max()) if fuel.size else -math.inf
    row[_F["return_sum"]] = float(np.sum(episode_return))
    if fuel_bound is not None:
        bound = np.asarray(fuel_bound, dtype=np.float64)
        row[_F["bound_sum"]] = float(bound.sum())
        row[_F["ratio_sum"]] = float(np.sum(fuel / bound))
    return row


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


# -- merging ---------------------------------------------------------------------------------------


def merge_moments(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pébay's pairwise update of (count, mean, M2, M3, M4), M_p the sums of (x - mean)**p."""
    na, ma, m2a, m3a, m4a = a
    nb, mb, m2b, m3b, m4b = b
    if nb == 0:
        return a.copy()
    if na == 0:
        return b.copy()
    n = na + nb
    delta = mb - ma
    d_n = delta / n
    d_n2 = d_n * d_n
    term = delta * d_n * na * nb
    mean = ma + nb * d_n
    m2 = m2a + m2b + term
    m3 = m3a + m3b + term * d_n * (na - nb) + 3.0 * d_n * (na * m2b - nb * m2a)
    m4 = (
        m4a
        + m4b
        + term * d_n2 * (na * na - na * nb + nb * nb)
        + 6.0 * d_n2 * (na * na * m2b + nb * nb * m2a)
        + 4.0 * d_n * (na * m3b - nb * m3a)
    )
    return np.array([n, mean, m2, m3, m4])


def _order_statistics_quantiles(v: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """``np.quantile(v, qs)`` (linear interpolation) from a partial sort of ``v``: one copy."""
    m = v.size
    h = [(m - 1) * q for q in qs]
    lo = [int(math.floor(x)) for x in h]
    hi = [min(i + 1, m - 1) for i in lo]
    part = np.partition(v, sorted(set(lo + hi)))
    out = []
    for x, i, j in zip(h, lo, hi, strict=True):
        a, b = float(part[i]), float(part[j])
        t = x - i
        out.append(a + (b - a) * t if t < 0.5 else b - (b - a) * (1.0 - t))
    return out


def summarize_campaign(
    stats: np.ndarray, landing_speed: np.ndarray, fuel_bound: bool
) -> dict[str, Any]:
    """The summary (the keys of :func:`softland_env.harness.summarize`, plus the rare-event
    bounds) from the per-block statistics in block order and the float32 landing speeds."""
    col = {name: stats[:, j] for j, name in enumerate(STAT_FIELDS)}
    n = int(col["episodes"].sum())
    landed = int(col["landed"].sum())
    acc = np.zeros(5)
    for row in stats:  # block order: the same arithmetic whatever the shard split
        acc = merge_moments(
            acc, row[[_F["landed"], _F["v_mean"], _F["v_m2"], _F["v_m3"], _F["v_m4"]]]
        )
    _, mean, m2, m3, m4 = acc
    out: dict[str, Any] = {"episodes": n, "landed": landed}
    if landed:
        mu2, mu3, mu4 = m2 / landed, m3 / landed, m4 / landed
        std = math.sqrt(m2 / (landed - 1)) if landed > 1 else 0.0
        out.update(
            {
                "mean": float(mean),
                "std": std,
                "skewness": mu3 / mu2**1.5 if mu2 > 0 else 0.0,
                "excess_kurtosis": mu4 / mu2**2 - 3.0 if mu2 > 0 else 0.0,
            }
        )
        half = _Z95 * std / math.sqrt(landed)
        out["mean_ci95"] = [float(mean) - half, float(mean) + half]
    else:
        out.update(
            {
                "mean": math.nan,
                "std": math.nan,
                "skewness": math.nan,
                "excess_kurtosis": math.nan,
                "mean_ci95": [math.nan, math.nan],
            }
        )
    for thr, key in ((2, "p_soft_2"), (6, "p_soft_6")):
        k = int(col[f"soft_{thr}"].sum())
        out[key] = k / n
        out[key + "_ci95"] = list(wilson_interval(k, n))
    v = landing_speed[np.isfinite(landing_speed)]
    qs = _order_statistics_quantiles(v, QUANTILES) if v.size else [math.nan] * len(QUANTILES)
    out["quantiles"] = {f"q{int(q * 100):02d}": x for q, x in zip(QUANTILES, qs, strict=True)}
    out["p99"] = out["quantiles"]["q99"]
    out["max"] = float(col["v_max"].max()) if landed else math.nan
    out["fuel_mean"] = math.fsum(col["fuel_sum"]) / n
    out["fuel_max"] = float(col["fuel_max"].max())
    if fuel_bound:
        out["fuel_bound_mean"] = math.fsum(col["bound_sum"]) / n
        out["fuel_bound_ratio"] = math.fsum(col["ratio_sum"]) / n
    out["return_mean"] = math.fsum(col["return_sum"]) / n
    # rare events: episodes that did not land count as over either threshold
    for thr in (2, 6):
        failures = n - int(col[f"soft_{thr}"].sum())
        out[f"n_over_{thr}"] = failures
        out[f"p_over_{thr}"] = failures / n
        out[f"p_over_{thr}_upper95"] = clopper_pearson_upper(failures, n)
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
    if out["stats"].shape != (len(blocks), len(STAT_FIELDS)) or out["landing_speed"].shape != (
        int(sum(out["counts"])),
    ):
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
    params: EnvParams | None = None,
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
    settings = params if params is not None else env_params(env_id)
    sigma = validate_dispersion(dict(settings.dispersion), dispersion_scale)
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
    params: EnvParams | None = None,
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
        also compute each scenario's perfect-knowledge fuel bound (adds ``fuel_bound_ratio``; ~2 ms
        per scenario, ten times the flight of ``guidance``).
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
    stats = np.zeros((spec.n_blocks, len(STAT_FIELDS)))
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
        "mean_ci95_method": "normal approximation",
        "params": spec.params.as_dict(),
        "software": mine,
        "workers": list(workers_seen.values()),
        "driver_peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        **ray_info,
    }
    summary = summarize_campaign(stats, speeds, spec.fuel_bound) if complete else None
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
    "STAT_FIELDS",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "beta_cdf",
    "block_scenarios",
    "block_stats",
    "campaign_scenarios",
    "clopper_pearson_upper",
    "environment_fingerprint",
    "fly_block",
    "make_spec",
    "merge_moments",
    "run_campaign",
    "summarize_campaign",
]
