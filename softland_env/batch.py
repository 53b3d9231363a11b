"""N episodes of one env family as row arrays: the one batched stepper under every front end.

:class:`EnvBatch` holds the state rows, each env's own random generator and scenario, resets,
the one action check and the end-of-episode records, all as the env's family declares them
(:mod:`softland_env.family`). The Gymnasium vector env (:mod:`softland_env.vector`), the SB3 VecEnv
(:mod:`softland_env.sb3_vec`) and the Monte Carlo harness (:mod:`softland_env.harness`, with an
active mask) are thin front ends over it. Each cycle is one call of the family's compiled
``step_rows`` (or its threaded copy, chosen once at construction) over all rows.
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from softland_env._jit import HAVE_NUMBA, THREADING_LAYER, njit
from softland_env.config import TRUNCATION_SIGMAS, complete_truncated
from softland_env.family import EnvFamily, family_of_params, resolve
from softland_env.spaces import METADATA, check_render_mode

#: Per-env attributes that may be changed while running; both are read at the next reset / episode
#: end, as on the single env (``sigma``: effective sigma per variable; ``soft_landing_speed``
#: [m/s]).
SETTABLE_ATTRIBUTES = ("sigma", "soft_landing_speed")

#: Attributes of the env's settings that are the same for every env of a batch.
SHARED_ATTRIBUTES = (
    "params",
    "max_ignitions",
    "max_time",
    "metadata",
    "observation_space",
    "action_space",
)

#: Everything :meth:`StageBatch.get_attr` answers.
READABLE_ATTRIBUTES = (
    ("np_random", "np_random_seed", "scenario", "state_vector", "render_mode")
    + SETTABLE_ATTRIBUTES
    + SHARED_ATTRIBUTES
)

#: From this many envs on, ``parallel=None`` steps the rows over numba's threads (when numba runs
#: with more than one thread); below it, the serial kernel. On TBB a parallel launch costs ~7 us,
#: and two threads already beat one at N = 256 (1.2-1.3x); on numba's workqueue layer a launch
#: costs 165-320 us, and threads do not pay below ~16k rows (benchmarks/RESULTS.md). The choice is
#: made once, at construction.
PARALLEL_MIN_ENVS = 256 if THREADING_LAYER == "tbb" else 16384


def use_parallel(num_envs: int) -> bool:
    """What ``parallel=None`` picks for ``num_envs`` envs: threads only where they pay off."""
    if not HAVE_NUMBA or num_envs < PARALLEL_MIN_ENVS:
        return False
    import numba

    return numba.get_num_threads() > 1


def seed_list(seed: int | Sequence[int | None] | None, num_envs: int) -> list[int | None]:
    """Per-env seeds as :class:`gymnasium.vector.SyncVectorEnv` derives them.

    ``None``: no new seed for any env; an int ``s``: env ``i`` gets ``s + i``; a list: one seed (or
    ``None``) per env.
    """
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(num_envs)]
    if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence):
        raise ValueError(f"seed must be None, an int or a list of {num_envs} ints, got {seed!r}")
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(
            f"if seeds are passed as a list the length must match num_envs={num_envs}, "
            f"got length={len(seeds)}"
        )
    out: list[int | None] = []
    for s in seeds:
        if s is None:
            out.append(None)
        elif isinstance(s, numbers.Integral) and not isinstance(s, bool) and s >= 0:
            out.append(int(s))
        else:
            raise ValueError(f"each seed must be None or an int >= 0, got {s!r}")
    return out


# -- the one action check ------------------------------------------------------------------------


def check_action_value(action: Any, num: int | None = None, dim: int = 1) -> np.ndarray:
    """Actions as a float64 array, finite: for one env ``()``-shaped (``dim`` 1) or ``(dim,)``;
    for ``num`` envs ``(num,)`` (``dim`` 1) or ``(num, dim)``.

    Raises ``ValueError`` for a wrong shape or a NaN/infinite value, before anything is changed.
    Values beyond [-1, 1] are accepted: the kernel clips them (``a > 1`` is full throttle, any
    ``a <= 0`` is off).
    """
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numeric, got {action!r}") from None
    if num is None:
        if dim == 1:
            if arr.size != 1 or arr.ndim > 1:
                raise ValueError(f"action must have shape (1,), got shape {arr.shape}")
            arr = arr.reshape(())
        elif arr.shape != (dim,):
            raise ValueError(f"action must have shape ({dim},), got shape {arr.shape}")
    elif dim == 1:
        if arr.shape not in ((num,), (num, 1)):
            raise ValueError(f"actions must have shape ({num}, 1), got shape {arr.shape}")
        arr = arr.reshape(num)
    elif arr.shape != (num, dim):
        raise ValueError(f"actions must have shape ({num}, {dim}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite, got {action!r}")
    return arr if arr.ndim < 2 else np.ascontiguousarray(arr)


@njit
def _copy_finite(src: np.ndarray, out: np.ndarray) -> bool:
    """``out[:] = src`` (as float64); False, with ``out`` partly written, at a NaN or infinity."""
    for i in range(src.shape[0]):
        x = src[i]
        if not math.isfinite(x):
            return False
        out[i] = x
    return True


_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def checked_actions(
    actions: Any,
    num_envs: int,
    active: np.ndarray | None = None,
    source: str | None = None,
    dim: int = 1,
) -> np.ndarray:
    """:func:`check_action_value` for N actions, in one compiled pass for float arrays.

    Returns (N,) float64 for ``dim`` 1, else (N, dim). With ``active``, only those rows' values
    must be finite (the others are never applied, and a policy may leave them NaN); they are set
    to 0 in the returned copy. ``source`` names who gave the actions in the error messages (the
    harness says "policy").
    """
    shape = (num_envs,) if dim == 1 else (num_envs, dim)
    if (
        active is None
        and type(actions) is np.ndarray
        and actions.dtype in _FLOAT_DTYPES
        and (actions.shape == shape or actions.shape == (num_envs, 1))
        and actions.size == num_envs * dim
    ):
        out = np.empty(shape, dtype=np.float64)
        if _copy_finite(actions.reshape(-1), out.reshape(-1)):
            return out
    if active is None and source is None:
        return check_action_value(actions, num_envs, dim)
    who = source or "caller"
    try:
        arr = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{who} returned non-numeric actions: {actions!r}") from None
    accepted = ((num_envs,), (num_envs, 1)) if dim == 1 else ((num_envs, dim),)
    if arr.shape not in accepted:
        raise ValueError(
            f"{who} returned actions of shape {arr.shape} for {num_envs} observations; "
            f"expected {' or '.join(str(a) for a in accepted)}"
        )
    arr = arr.reshape(shape)
    if active is not None:
        arr = np.where(active if dim == 1 else active[:, None], arr, 0.0)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} returned a NaN or infinite action")
    return np.ascontiguousarray(arr)


#: Sensor-noise keys are integers below this (exact in a float64 state column).
NOISE_KEY_BOUND = 2**52


def draw_noise_key(rng: np.random.Generator) -> int:
    """An episode's sensor-noise key, drawn from the env's generator after its scenario."""
    return int(rng.integers(1, NOISE_KEY_BOUND))


def seed_noise_key(seed: int) -> int:
    """The noise key of a single env reset with ``seed`` on an explicit scenario (no scenario is
    drawn, so the key is the generator's first draw): what the harness gives its episode with
    that noise seed."""
    return draw_noise_key(seeding.np_random(int(seed))[0])


def initial_rows(
    family: EnvFamily,
    cfg: np.ndarray,
    scenario: Mapping[str, float],
    state: np.ndarray,
    physical: np.ndarray,
    noise_key: int = 0,
) -> None:
    """Fill one state row and one physical-values row for the start of an episode, in place,
    through the family's ``reset_rows_batch``, as every batch starts its episodes."""
    s = family.validate_scenario(scenario)
    values = np.array([[s[k] for k in family.scenario_keys]], dtype=np.float64)
    family.kernels.reset_rows_batch(
        np.zeros(1, dtype=np.int64),
        values,
        np.zeros(1, dtype=np.bool_),
        np.array([float(noise_key)]),
        np.zeros((1, family.n_scenario)),
        cfg,
        state.reshape(1, -1),
        physical.reshape(1, -1),
        np.empty((1, family.n_scenario)),
    )


def episode_record(
    family: EnvFamily,
    params: Any,
    state: np.ndarray,
    scenario: Mapping[str, float],
    soft_landing_speed: float,
) -> dict[str, Any]:
    """The ``info`` of an episode's last step, from its final state row (plain Python values)."""
    floats, flags = family.record_blocks(state.reshape(1, -1), params, soft_landing_speed)
    out: dict[str, Any] = {
        k: float(v[0]) for k, v in zip(family.record_float_keys, floats, strict=True)
    }
    out.update({k: bool(v[0]) for k, v in zip(family.record_bool_keys, flags, strict=True)})
    out["scenario"] = dict(scenario)
    return out


class EnvBatch:
    """N independent episodes of one env family held as row arrays.

    Parameters
    ----------
    num_envs:
        N, the number of envs (rows).
    params:
        the settings: an instance of a family's settings class (``EnvParams`` for the vertical
        family), which picks the family; keyword ``settings`` build or override one (the env's
        keyword arguments, validated the same way).
    family:
        the env family, when ``params`` is None or a mapping (default: the vertical family).
    parallel:
        step the rows over numba's threads (``True``), in one thread (``False``), or pick by N
        (``None``: threads from :data:`PARALLEL_MIN_ENVS` envs on, see :func:`use_parallel`). Chosen
        once, here; the results are the same bit for bit either way, since rows are independent.
    render_mode:
        ``"rgb_array"``, ``"human"`` or None.
    """

    def __init__(
        self,
        num_envs: int,
        params: Any = None,
        *,
        family: EnvFamily | None = None,
        parallel: bool | None = None,
        render_mode: str | None = None,
        **settings: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if parallel is not None and not isinstance(parallel, (bool, np.bool_)):
            raise ValueError(f"parallel must be True, False or None, got {parallel!r}")
        n = int(num_envs)
        self.num_envs: int = n
        if family is None:
            family = (
                resolve(params=params)[0]
                if params is None or isinstance(params, Mapping)
                else family_of_params(params)
            )
        #: The env family (its kernels, spaces, scenario keys and records).
        self.family: EnvFamily = family
        self.params: Any = family.make_params(params, **settings)
        self.render_mode: str | None = check_render_mode(render_mode)
        #: Whether :meth:`step` shares the rows out over numba's threads (same results either way).
        self.parallel: bool = bool(parallel) if parallel is not None else use_parallel(n)
        kernels = family.kernels
        self._reset_kernel: Any = kernels.reset_rows_batch
        self._observe_batch: Any = kernels.observe_batch
        self._observe_rows: Any = kernels.observe_rows
        self._step_kernel: Any = kernels.step_rows_parallel if self.parallel else kernels.step_rows
        self.observation_space: spaces.Box = family.observation_space(self.params)
        self.action_space: spaces.Box = family.action_space(self.params)
        self.metadata: dict[str, Any] = METADATA
        self.cfg: np.ndarray = self.params.kernel_vector()
        self.state: np.ndarray = np.zeros((n, family.state_width(self.params)), dtype=np.float64)
        #: Whether each episode draws a sensor-noise key (after its scenario, from its generator).
        self.noisy: bool = self.params.noisy
        #: Each env's physical values (the family's ``P_*`` columns).
        self.physical: np.ndarray = np.zeros((n, family.n_physical), dtype=np.float64)
        #: Each env's scenario, in the family's ``scenario_keys`` order.
        self.scenarios: np.ndarray = np.zeros((n, family.n_scenario), dtype=np.float64)
        self._scenario_values: Any = operator.itemgetter(*family.scenario_keys)
        sigma = self.params.sigma
        self.sigma: list[dict[str, float]] = [dict(sigma) for _ in range(n)]
        # The same sigmas as rows (scenario_keys order) and how many normals a draw takes.
        self._sigma_rows: np.ndarray = np.tile(
            np.array(self._scenario_values(sigma), dtype=np.float64), (n, 1)
        )
        self._draw_counts: list[int] = [int(np.count_nonzero(self._sigma_rows[0]))] * n
        self.soft_landing_speed: np.ndarray = np.full(
            n, self.params.soft_landing_speed, dtype=np.float64
        )
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.rng_seeds: list[int | None] = [None] * n
        self.initialized: np.ndarray = np.zeros(n, dtype=np.bool_)
        self._every_row: np.ndarray = np.zeros(0, dtype=np.bool_)  # an empty mask: step every row
        self._renderer: Any = None

    @property
    def max_ignitions(self) -> int:
        return self.params.max_ignitions

    @property
    def max_time(self) -> float:
        return self.params.max_time

    # -- stepping and resetting ----------------------------------------------------------------

    def step(
        self,
        actions: np.ndarray,
        obs: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        active: np.ndarray | None = None,
    ) -> None:
        """Advance the rows by one cycle (``dt`` = 0.04 s); outputs are written in place.

        ``actions``: float64 of shape (N,) (or (N, A)), already checked (:func:`checked_actions`).
        ``active``: a bool mask of the rows to step (default all); the others, and their outputs,
        are untouched.
        """
        self._step_kernel(
            self.state,
            self.physical,
            self.cfg,
            np.ascontiguousarray(actions, dtype=np.float64),
            self._every_row if active is None else active,
            obs,
            rewards,
            terminated,
            truncated,
        )

    def step_fresh(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` of every row into new arrays ``(obs, rewards, terminated, truncated)``.

        Fresh each call (``np.empty`` costs ~nothing), so callers may keep them.
        """
        n = self.num_envs
        obs = np.empty((n, self.family.n_obs), dtype=np.float32)
        rewards = np.empty(n, dtype=np.float64)
        terminated = np.empty(n, dtype=np.bool_)
        truncated = np.empty(n, dtype=np.bool_)
        self.step(actions, obs, rewards, terminated, truncated)
        return obs, rewards, terminated, truncated

    def rng(self, i: int) -> np.random.Generator:
        """Env ``i``'s generator, created unseeded on first use like ``gymnasium.Env.np_random``."""
        rng = self.rngs[i]
        if rng is None:
            rng, self.rng_seeds[i] = seeding.np_random()
            self.rngs[i] = rng
        return rng

    def reset_rows(
        self,
        indices: Sequence[int] | np.ndarray,
        seeds: Sequence[int | None] | None = None,
        scenarios: Sequence[Mapping[str, float] | None] | None = None,
    ) -> None:
        """Start a new episode in each row of ``indices``, as ``LandingEnv.reset`` does.

        ``seeds[k]`` (if given and not None) reseeds env ``indices[k]`` first; ``scenarios[k]`` (if
        given and not None) replays that scenario, else one is drawn from the env's generator by
        :func:`softland_env.config.truncated_normals`, as the single env draws it. Everything is
        validated before any row changes; one compiled call then fills every row.
        """
        index_array = np.asarray(indices, dtype=np.int64).reshape(-1)
        count = len(index_array)
        if count and (index_array.min() < 0 or index_array.max() >= self.num_envs):
            # Python's indexing rules (negative from the end, IndexError beyond), as before.
            index_array = np.arange(self.num_envs)[index_array]
        fixed: list[dict[str, float] | None] | None = None
        if scenarios is not None:
            if len(scenarios) != count:
                raise ValueError(f"expected {count} scenarios, got {len(scenarios)}")
            check = self.family.validate_scenario
            fixed = [None if s is None else check(s) for s in scenarios]
        new_rngs: list[tuple[np.random.Generator, int] | None] | None = None
        if seeds is not None:
            if len(seeds) != count:
                raise ValueError(f"expected {count} seeds, got {len(seeds)}")
            new_rngs = [None if s is None else seeding.np_random(int(s)) for s in seeds]
        values = np.zeros((count, self.family.n_scenario), dtype=np.float64)
        drawn = np.ones(count, dtype=np.bool_)
        keys = np.zeros(count, dtype=np.float64)
        rngs, draw_counts, noisy = self.rngs, self._draw_counts, self.noisy
        for k, i in enumerate(index_array.tolist()):
            new_rng = new_rngs[k] if new_rngs is not None else None
            if new_rng is not None:
                rngs[i], self.rng_seeds[i] = new_rng
            rng = rngs[i]
            if rng is None:
                rng = self.rng(i)
            scenario = fixed[k] if fixed is not None else None
            if scenario is not None:
                values[k] = self._scenario_values(scenario)
                drawn[k] = False
            else:
                m = draw_counts[i]
                if m:
                    rng.standard_normal(out=values[k, :m])
                    # The rare redraw beyond 4 sigma (~3e-4 per scenario) must come before the
                    # noise key is drawn: with noise, check this row now; without, one check
                    # of all rows below (a check per row cost ~10 % of a vector step).
                    if noisy and abs(values[k, :m]).max() > TRUNCATION_SIGMAS:
                        complete_truncated(rng, values[k, :m])
            if noisy:
                keys[k] = draw_noise_key(rng)
        if not noisy:
            bad = np.flatnonzero((np.abs(values) > TRUNCATION_SIGMAS).any(axis=1) & drawn)
            for k in bad.tolist():
                i = int(index_array[k])
                m = draw_counts[i]
                rng = rngs[i]
                assert rng is not None
                complete_truncated(rng, values[k, :m])
        self._fill(index_array, values, drawn, keys)

    def reset_scenarios(
        self, scenarios: np.ndarray, noise_seeds: Sequence[int] | None = None
    ) -> None:
        """Start every row on the given scenarios, an (N, K) array in the family's scenario_keys
        order (the harness; the family's ``check_scenario_array`` accepts it). With per-episode
        noise, row ``i``'s noise key is what a single env reset with ``seed=noise_seeds[i]`` and
        this scenario draws, so both fly the same noise."""
        rows = np.ascontiguousarray(self.family.check_scenario_array(scenarios))
        if rows.shape != (self.num_envs, self.family.n_scenario):
            raise ValueError(
                f"scenarios must have shape ({self.num_envs}, {self.family.n_scenario})"
            )
        keys = np.zeros(self.num_envs, dtype=np.float64)
        if self.noisy:
            if noise_seeds is None or len(noise_seeds) != self.num_envs:
                raise ValueError(f"noisy sensors need {self.num_envs} noise seeds")
            for i, seed in enumerate(noise_seeds):
                keys[i] = seed_noise_key(seed)
        self._fill(np.arange(self.num_envs), rows, np.zeros(self.num_envs, dtype=np.bool_), keys)

    def _fill(
        self, indices: np.ndarray, values: np.ndarray, drawn: np.ndarray, keys: np.ndarray
    ) -> None:
        self._reset_kernel(
            indices,
            values,
            drawn,
            keys,
            self._sigma_rows,
            self.cfg,
            self.state,
            self.physical,
            self.scenarios,
        )
        self.initialized[indices] = True

    def observe(self, obs: np.ndarray, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """Write the observations of ``indices`` (all rows if None) into ``obs`` (N, n_obs)."""
        if indices is None:
            self._observe_batch(self.state, self.cfg, obs)
        else:
            self._observe_rows(self.state, self.cfg, np.asarray(indices, dtype=np.int64), obs)

    # -- records -------------------------------------------------------------------------------

    def scenario_dict(self, i: int | np.integer) -> dict[str, float]:
        """Env ``i``'s scenario as ``LandingEnv.scenario`` holds it."""
        return self.family.scenario_dict(self.scenarios[i])

    def record_blocks(self, indices: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """End-of-episode records of ``indices`` (all rows if None) as the family's two blocks,
        floats and flags (``family.record_float_keys``, ``family.record_bool_keys``)."""
        if indices is None:
            return self.family.record_blocks(self.state, self.params, self.soft_landing_speed)
        return self.family.record_blocks(
            self.state[indices], self.params, self.soft_landing_speed[indices]
        )

    def records(self, indices: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """End-of-episode records of ``indices`` (all rows if None), a dict of arrays."""
        floats, flags = self.record_blocks(indices)
        out = dict(zip(self.family.record_float_keys, floats, strict=True))
        out.update(zip(self.family.record_bool_keys, flags, strict=True))
        return out

    def episode_record(self, i: int | np.integer) -> dict[str, Any]:
        """Env ``i``'s end-of-episode info, exactly the single env's."""
        return episode_record(
            self.family,
            self.params,
            self.state[i],
            self.scenario_dict(i),
            float(self.soft_landing_speed[i]),
        )

    # -- per-env attributes (for get_attr / set_attr style access) --------------------------------

    def get_attr(self, name: str, i: int) -> Any:
        """Env ``i``'s value of a single-env attribute; ``AttributeError`` if unsupported."""
        if name == "np_random":
            return self.rng(i)
        if name == "np_random_seed":
            self.rng(i)
            return self.rng_seeds[i]
        if name == "scenario":
            return self.scenario_dict(i)
        if name == "sigma":
            return self.sigma[i]
        if name == "soft_landing_speed":
            return float(self.soft_landing_speed[i])
        if name == "state_vector":
            return self.state[i].copy()
        if name == "render_mode":
            return self.render_mode
        if name in SHARED_ATTRIBUTES:
            return getattr(self, name)
        raise AttributeError(
            f"{self.family.name} batch has no per-env attribute {name!r}; "
            f"supported: {list(READABLE_ATTRIBUTES)}"
        )

    def set_attr(self, name: str, value: Any, i: int) -> None:
        """Set a :data:`SETTABLE_ATTRIBUTES` entry of env ``i`` (validated).

        As on the single env, ``sigma`` is read at the env's next reset and ``soft_landing_speed``
        [m/s] at its next episode end.
        """
        if name == "sigma":
            keys = self.family.scenario_keys
            if not isinstance(value, Mapping):
                raise ValueError(f"sigma must be a mapping of sigmas of {list(keys)} (missing: 0)")
            # validated as the settings validate a dispersion (unknown keys, bad values raise)
            self.sigma[i] = self.params.replace(
                dispersion={**dict.fromkeys(keys, 0.0), **value}, dispersion_scale=1.0
            ).sigma
            self._sigma_rows[i] = self._scenario_values(self.sigma[i])
            self._draw_counts[i] = int(np.count_nonzero(self._sigma_rows[i]))
        elif name == "soft_landing_speed":
            value = float(value)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(
                    f"soft_landing_speed must be a positive finite number, got {value!r}"
                )
            self.soft_landing_speed[i] = value
        else:
            raise AttributeError(
                f"cannot set {name!r} on a {self.family.name} batch; "
                f"settable: {list(SETTABLE_ATTRIBUTES)}"
            )

    # -- rendering -----------------------------------------------------------------------------

    def render(self, i: int = 0) -> np.ndarray | None:
        """Draw env ``i`` (an RGB array (480, 360, 3) uint8, or None in ``"human"`` mode)."""
        if self._renderer is None:
            if self.family.renderer is None:
                raise NotImplementedError(f"the {self.family.name} family has no renderer")
            self._renderer = self.family.renderer(self.params, self.render_mode == "human")
        return self._renderer.draw(self.state[i], self.cfg, self.physical[i])

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


__all__ = [
    "PARALLEL_MIN_ENVS",
    "READABLE_ATTRIBUTES",
    "SETTABLE_ATTRIBUTES",
    "SHARED_ATTRIBUTES",
    "EnvBatch",
    "check_action_value",
    "checked_actions",
    "episode_record",
    "initial_rows",
    "seed_list",
    "use_parallel",
]
