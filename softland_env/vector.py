"""A native vector env for SoftLanding-v0: N stages stepped by one compiled call.

``gymnasium.make_vec("SoftLanding-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns :class:`SoftLandingVectorEnv`. It runs the same kernels as the single env
(:mod:`softland_env.transition`), on N state rows at once, so N single envs seeded ``s .. s+N-1``
and one vector env seeded ``s`` fly identical episodes, bit for bit.

:class:`StageBatch` holds what every batched front end needs (the state rows, each env's own random
generator and scenario, resets, end-of-episode records); :class:`SoftLandingVectorEnv` (Gymnasium,
next-step autoreset) and :class:`softland_env.sb3_vec.SoftLandingVecEnv` (Stable-Baselines3,
same-step autoreset) are thin front ends over it.
"""

from __future__ import annotations

import math
import numbers
import operator
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softland_env import transition as tr
from softland_env.config import (
    SCENARIO_KEYS,
    TRUNCATION_SIGMAS,
    validate_dispersion,
    validate_scenario,
)
from softland_env.env import SoftLandingEnv, check_action_value, episode_record
from softland_env.physics import njit

#: Attributes of the env's settings that are the same for every env of a batch.
SHARED_ATTRIBUTES = (
    "stage",
    "max_ignitions",
    "max_time",
    "metadata",
    "observation_space",
    "action_space",
)

#: Per-env attributes that may be changed while running; both are read at the next reset / episode
#: end, as on the single env (``sigma``: effective sigma per variable; ``soft_landing_speed`` [m/s]).
SETTABLE_ATTRIBUTES = ("sigma", "soft_landing_speed")

#: Everything :meth:`StageBatch.get_attr` answers.
READABLE_ATTRIBUTES = (
    ("np_random", "np_random_seed", "scenario", "state_vector", "render_mode")
    + SETTABLE_ATTRIBUTES
    + SHARED_ATTRIBUTES
)


#: A scenario dict's values in SCENARIO_KEYS order, as a tuple.
_scenario_values = operator.itemgetter(*SCENARIO_KEYS)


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


#: From this many envs on, ``parallel=None`` may step the rows over numba's threads (when numba runs
#: with more than one thread): it times both kernels now and then and keeps the faster (see
#: :meth:`StageBatch.step`); below it, always the serial kernel. On 2 idle cores the threaded
#: kernel takes ~0.4x the serial time at N=4096, but with another process keeping a core busy
#: (GNU OpenMP's threads then wait for their time slice) it took 10-20x longer.
PARALLEL_MIN_ENVS = 1024

#: With ``parallel=None``: calls of each kernel timed per probe, and calls from probe to probe.
PROBE_CALLS = 5
PROBE_EVERY = 5000


def use_parallel(num_envs: int) -> bool:
    """What ``parallel=None`` picks for ``num_envs`` envs: threads only where they pay off."""
    if not tr.HAVE_NUMBA or num_envs < PARALLEL_MIN_ENVS:
        return False
    import numba

    return numba.get_num_threads() > 1


@njit
def _copy_finite(src, out):
    """``out[:] = src`` (as float64); False, with ``out`` partly written, at a NaN or infinity."""
    for i in range(src.shape[0]):
        x = src[i]
        if not math.isfinite(x):
            return False
        out[i] = x
    return True


_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def checked_actions(actions: Any, num_envs: int) -> np.ndarray:
    """:func:`softland_env.env.check_action_value` for N actions, in one pass for float arrays.

    A float32/float64 array of shape (N,) or (N, 1) with finite values is copied to float64 by
    one compiled loop; anything else (and any bad value) goes through ``check_action_value``,
    which returns or raises exactly as for the single env.
    """
    if (
        type(actions) is np.ndarray
        and actions.dtype in _FLOAT_DTYPES
        and (actions.shape == (num_envs,) or actions.shape == (num_envs, 1))
    ):
        out = np.empty(num_envs, dtype=np.float64)
        if _copy_finite(actions.reshape(num_envs), out):
            return out
    return check_action_value(actions, num_envs)


class StageBatch:
    """N independent SoftLanding-v0 episodes held as row arrays.

    What is per env and rare stays in Python (seeding, drawing a scenario's normals from the env's
    generator, ~1 us per reset); filling the reset rows is one call of
    :func:`softland_env.transition.reset_rows_batch`, and every cycle is one call of
    :func:`softland_env.transition.step_rows` (or its threaded copy) over all rows: the single
    env's :func:`~softland_env.transition.env_step` and ``observe``, compiled inline.

    Parameters
    ----------
    num_envs:
        N, the number of envs (rows).
    parallel:
        step the rows over numba's threads (``True``), in one thread (``False``), or pick by N
        (``None``: threads from :data:`PARALLEL_MIN_ENVS` envs on, see :func:`use_parallel`). The
        results are the same, bit for bit: rows are independent.
    env_kwargs:
        the keyword arguments of :class:`softland_env.env.SoftLandingEnv` (``stage``,
        ``dispersion``, ``dispersion_scale``, ``max_ignitions``, ``max_time``,
        ``soft_landing_speed``, the reward weights, ``render_mode``). They are validated by building
        one ``SoftLandingEnv`` (:attr:`template`), whose settings vector and spaces are then shared.
    """

    def __init__(self, num_envs: int, *, parallel: bool | None = None, **env_kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if parallel is not None and not isinstance(parallel, (bool, np.bool_)):
            raise ValueError(f"parallel must be True, False or None, got {parallel!r}")
        n = int(num_envs)
        self.num_envs = n
        #: Whether :meth:`step` shares the rows out over numba's threads now (same results either
        #: way). With ``parallel=None`` and a large N it follows the timings (see :meth:`step`).
        self.parallel = bool(parallel) if parallel is not None else False
        self._auto = parallel is None and use_parallel(n)
        self._step_kernel = tr.step_rows_parallel if self.parallel else tr.step_rows
        self._step_calls = 0
        self._probe_times: tuple[list[float], list[float]] = ([], [])
        # Building one single env validates every argument exactly as gym.make would.
        self.template = SoftLandingEnv(**env_kwargs)
        self.render_mode: str | None = self.template.render_mode
        self.stage = self.template.stage
        self.max_ignitions = self.template.max_ignitions
        self.max_time = self.template.max_time
        # The settings vector is the single env's own, so rewards and limits cannot drift apart.
        self.cfg = np.ascontiguousarray(self.template._cfg, dtype=np.float64).copy()
        self.state = np.zeros((n, tr.N_STATE), dtype=np.float64)
        self.params = np.zeros((n, tr.N_PARAMS), dtype=np.float64)
        #: Each env's scenario: relative deviations in SCENARIO_KEYS order.
        self.scenarios = np.zeros((n, len(SCENARIO_KEYS)), dtype=np.float64)
        self.sigma: list[dict[str, float]] = [dict(self.template.sigma) for _ in range(n)]
        # The same sigmas as rows (SCENARIO_KEYS order) and how many normals a draw takes.
        self._sigma_rows = np.tile(
            np.array(_scenario_values(self.template.sigma), dtype=np.float64), (n, 1)
        )
        self._draw_counts = [int(np.count_nonzero(self._sigma_rows[0]))] * n
        self.soft_landing_speed = np.full(n, self.template.soft_landing_speed, dtype=np.float64)
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.rng_seeds: list[int | None] = [None] * n
        self.initialized = np.zeros(n, dtype=np.bool_)
        self._renderer = None

    # -- stepping and resetting ----------------------------------------------------------------

    def step(
        self,
        actions: np.ndarray,
        obs: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        """Advance every row by one cycle (``dt`` = 0.04 s); outputs are written in place.

        ``actions``: float64 of shape (N,), already checked (see ``check_action_value``).

        With ``parallel=None`` and N >= :data:`PARALLEL_MIN_ENVS` (numba with several threads),
        every :data:`PROBE_EVERY` calls the serial and the threaded kernel are timed in turns for
        a few calls and the one with the lower median is used until the next probe: threads pay
        off on an idle machine (~2.7x on 2 cores) but can cost many times the serial time when
        another process keeps a core busy. Both give the same results, bit for bit.
        """
        actions = np.ascontiguousarray(actions, dtype=np.float64)
        if not self._auto:
            self._step_kernel(
                self.state, self.params, self.cfg, actions, obs, rewards, terminated, truncated
            )
            return
        phase = self._step_calls % PROBE_EVERY
        self._step_calls += 1
        if phase >= 2 * PROBE_CALLS:
            self._step_kernel(
                self.state, self.params, self.cfg, actions, obs, rewards, terminated, truncated
            )
            return
        threaded = phase % 2 == 1
        kernel = tr.step_rows_parallel if threaded else tr.step_rows
        t0 = time.perf_counter()
        kernel(self.state, self.params, self.cfg, actions, obs, rewards, terminated, truncated)
        elapsed = time.perf_counter() - t0
        times = self._probe_times[int(threaded)]
        if phase < 2:
            times.clear()
        times.append(elapsed)
        if phase == 2 * PROBE_CALLS - 1:
            serial, parallel = (sorted(t)[len(t) // 2] for t in self._probe_times)
            self.parallel = parallel < serial
            self._step_kernel = tr.step_rows_parallel if self.parallel else tr.step_rows

    def step_fresh(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` into new output arrays ``(obs, rewards, terminated, truncated)``.

        Fresh each call (``np.empty`` costs ~nothing), so callers may keep them.
        """
        n = self.num_envs
        obs = np.empty((n, tr.N_OBS), dtype=np.float32)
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
        """Start a new episode in each row of ``indices``, as ``SoftLandingEnv.reset`` does.

        ``seeds[k]`` (if given and not None) reseeds env ``indices[k]`` first; ``scenarios[k]`` (if
        given and not None) replays that scenario, else one is drawn from the env's generator as
        :func:`softland_env.config.sample_scenarios` draws it. Everything is validated before any
        row changes. The draws are made in Python, env by env (~1 us each); the rows are filled
        by one call of :func:`softland_env.transition.reset_rows_batch`.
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
            fixed = [None if s is None else validate_scenario(s) for s in scenarios]
        new_rngs: list[tuple[np.random.Generator, int] | None] | None = None
        if seeds is not None:
            if len(seeds) != count:
                raise ValueError(f"expected {count} seeds, got {len(seeds)}")
            new_rngs = [None if s is None else seeding.np_random(int(s)) for s in seeds]
        # Python draws each env's normals from its own generator (what sample_scenarios draws,
        # in the same order); one compiled call then fills every row (initial_rows' arithmetic).
        values = np.zeros((count, len(SCENARIO_KEYS)), dtype=np.float64)
        drawn = np.ones(count, dtype=np.bool_)
        rngs, draw_counts = self.rngs, self._draw_counts
        full = len(SCENARIO_KEYS)
        for k, i in enumerate(index_array.tolist()):
            if new_rngs is not None and new_rngs[k] is not None:
                rngs[i], self.rng_seeds[i] = new_rngs[k]
            if fixed is not None and fixed[k] is not None:
                values[k] = _scenario_values(fixed[k])
                drawn[k] = False
                continue
            rng = rngs[i]
            if rng is None:
                rng = self.rng(i)
            m = draw_counts[i]
            if m == full:
                rng.standard_normal(out=values[k])
            elif m:
                rng.standard_normal(out=values[k, :m])
        # Truncation at +-4 sigma by redrawing (rare: ~3e-4 per scenario): the accepted normals
        # of sample_scenarios are the stream's draws with |z| <= 4, in order.
        bad = np.flatnonzero((np.abs(values) > TRUNCATION_SIGMAS).any(axis=1) & drawn)
        for k in bad.tolist():
            i = int(index_array[k])
            m = draw_counts[i]
            kept = [z for z in values[k, :m] if abs(z) <= TRUNCATION_SIGMAS]
            while len(kept) < m:
                z = rngs[i].standard_normal()
                if abs(z) <= TRUNCATION_SIGMAS:
                    kept.append(z)
            values[k, :m] = kept
        tr.reset_rows_batch(
            index_array, values, drawn, self._sigma_rows, self.cfg,
            self.state, self.params, self.scenarios,
        )
        self.initialized[index_array] = True

    def observe(self, obs: np.ndarray, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """Write the observations of ``indices`` (all rows if None) into ``obs`` (N, 7) float32."""
        if indices is None:
            tr.observe_batch(self.state, self.cfg, obs)
        else:
            tr.observe_rows(self.state, self.cfg, np.asarray(indices, dtype=np.int64), obs)

    # -- records -------------------------------------------------------------------------------

    def scenario_dict(self, i: int) -> dict[str, float]:
        """Env ``i``'s scenario as ``SoftLandingEnv.scenario`` holds it."""
        row = self.scenarios[i]
        return {key: float(row[k]) for k, key in enumerate(SCENARIO_KEYS)}

    def episode_record(self, i: int) -> dict[str, Any]:
        """Env ``i``'s end-of-episode info, exactly the single env's (``env.episode_record``)."""
        return episode_record(
            self.state[i], self.scenario_dict(i), float(self.soft_landing_speed[i])
        )

    def add_reset_infos(self, infos: dict[str, Any], indices: np.ndarray) -> dict[str, Any]:
        """Add ``{"scenario": ...}`` of the envs just reset, in Gymnasium's vector info layout."""
        self._put_scenarios(infos, indices)
        return infos

    def add_episode_infos(self, infos: dict[str, Any], indices: np.ndarray) -> dict[str, Any]:
        """Add the end-of-episode record of the envs in ``indices``, vector-style.

        The same keys, values and dtypes as ``SyncVectorEnv`` builds from the single env's
        ``episode_record`` (per key an array of length N, zero where masked out, and a ``_key``
        mask), but from a few numpy operations on the finished rows instead of a Python loop: the
        arrays are rows of one block per dtype, so a finishing step costs a handful of allocations.
        """
        # (6, m) view of the finished rows' columns in _RECORD_FLOAT_KEYS order, then the NaNs that
        # episode_record puts where a quantity does not apply.
        floats = self.state[indices][:, _RECORD_STATE_COLUMNS].T
        speed, stop, ignition = floats[0], floats[3], floats[4]
        landed = speed >= 0.0
        flags = np.empty((2, len(indices)), dtype=np.bool_)
        np.logical_and(landed, speed <= self.soft_landing_speed[indices], out=flags[0])
        np.greater(stop, 0.0, out=flags[1])
        not_landed = ~landed
        floats[0, not_landed] = np.nan
        floats[2, not_landed] = np.nan
        floats[3, stop < 0.0] = np.nan
        floats[4, ignition < 0.0] = np.nan
        _put_block(infos, _RECORD_FLOAT_KEYS, indices, floats, np.float64, self.num_envs)
        _put_block(infos, _RECORD_BOOL_KEYS, indices, flags, np.bool_, self.num_envs)
        self._put_scenarios(infos, indices)
        return infos

    def _put_scenarios(self, infos: dict[str, Any], indices: np.ndarray) -> None:
        nested = infos.get("scenario")
        if nested is None:
            nested = infos["scenario"] = {}
            infos["_scenario"] = np.zeros(self.num_envs, dtype=np.bool_)
        values = self.scenarios[indices].T
        _put_block(nested, SCENARIO_KEYS, indices, values, np.float64, self.num_envs)
        infos["_scenario"][indices] = True

    # -- per-env attributes (for get_attr / set_attr style access) --------------------------------

    def get_attr(self, name: str, i: int) -> Any:
        """Env ``i``'s value of an attribute of the single env; ``AttributeError`` if unsupported."""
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
            return getattr(self.template, name)
        raise AttributeError(
            f"SoftLanding batch has no per-env attribute {name!r}; supported: {list(READABLE_ATTRIBUTES)}"
        )

    def set_attr(self, name: str, value: Any, i: int) -> None:
        """Set a :data:`SETTABLE_ATTRIBUTES` entry of env ``i`` (validated).

        As on the single env, ``sigma`` is read at the env's next reset and ``soft_landing_speed``
        [m/s] at its next episode end.
        """
        if name == "sigma":
            if not isinstance(value, Mapping) or set(value) != set(SCENARIO_KEYS):
                raise ValueError(f"sigma must be a mapping of all of {list(SCENARIO_KEYS)}")
            self.sigma[i] = validate_dispersion(value, 1.0)
            self._sigma_rows[i] = _scenario_values(self.sigma[i])
            self._draw_counts[i] = int(np.count_nonzero(self._sigma_rows[i]))
        elif name == "soft_landing_speed":
            value = float(value)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"soft_landing_speed must be a positive finite number, got {value!r}")
            self.soft_landing_speed[i] = value
        else:
            raise AttributeError(
                f"cannot set {name!r} on a SoftLanding batch; settable: {list(SETTABLE_ATTRIBUTES)}"
            )

    # -- rendering -----------------------------------------------------------------------------

    def render(self, i: int = 0) -> np.ndarray | None:
        """Draw env ``i`` (an RGB array (480, 360, 3) uint8, or None in ``"human"`` mode)."""
        from softland_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.stage, human=self.render_mode == "human")
        return self._renderer.draw(self.state[i], self.cfg)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.template.close()


#: The keys of ``env.episode_record`` by dtype (``scenario`` is added separately), and the state
#: columns the float ones come from.
_RECORD_FLOAT_KEYS = (
    "landing_speed",
    "fuel_used",
    "touchdown_time",
    "stop_altitude",
    "ignition_altitude",
    "burn_time",
)
_RECORD_BOOL_KEYS = ("is_success", "engine_stopped_above_ground")
_RECORD_STATE_COLUMNS = np.array(
    [
        tr.S_LANDING_SPEED,
        tr.S_FUEL_USED,
        tr.S_TIME,
        tr.S_STOP_ALTITUDE,
        tr.S_IGNITION_ALTITUDE,
        tr.S_BURN_TIME,
    ]
)


def _put_block(
    infos: dict[str, Any],
    keys: Sequence[str],
    indices: np.ndarray,
    values: np.ndarray,
    dtype: type,
    n: int,
) -> None:
    """Set ``infos[key][indices] = values[k]`` and the ``_key`` masks, for each ``keys[k]``.

    Missing keys get rows of one zero block of shape (len(keys), n) (one allocation for all keys,
    one for their masks); keys already present (a reset and an episode end in the same step) are
    updated in place.
    """
    if keys[0] not in infos:
        block = np.zeros((len(keys), n), dtype=dtype)
        block[:, indices] = values
        masks = np.zeros((len(keys), n), dtype=np.bool_)
        masks[:, indices] = True
        # Iterating a 2-D array yields its rows as views, in C.
        infos.update(zip(keys, block))
        infos.update(zip(_mask_keys(keys), masks))
        return
    for k, key in enumerate(keys):
        infos[key][indices] = values[k]
        infos["_" + key][indices] = True


_MASK_KEYS: dict[tuple[str, ...], tuple[str, ...]] = {}


def _mask_keys(keys: Sequence[str]) -> tuple[str, ...]:
    """``("_a", "_b")`` for ``("a", "b")``, memoised."""
    keys = tuple(keys)
    out = _MASK_KEYS.get(keys)
    if out is None:
        out = _MASK_KEYS[keys] = tuple("_" + key for key in keys)
    return out


class SoftLandingVectorEnv(VectorEnv):
    """``num_envs`` SoftLanding-v0 envs stepped together by one compiled call per cycle.

    Takes the keyword arguments of :class:`softland_env.env.SoftLandingEnv` (validated the same
    way) plus ``num_envs``; ``single_observation_space`` / ``single_action_space`` are the single
    env's, ``observation_space`` is ``Box((N, 7), float32)`` and ``action_space`` ``Box(-1, 1,
    (N, 1), float32)`` (actions of shape (N,) are accepted too).

    - Autoreset: next step (``metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP``), as
      Gymnasium's ``SyncVectorEnv``: the step after an env terminates or truncates resets it,
      ignores its action and returns its first observation with reward 0 and
      ``terminated == truncated == False``.
    - Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list of N seeds is accepted), each
      env has its own generator, and scenarios are drawn as the single env draws them.
    - ``reset(options=...)``: ``{"scenario": {...}}`` replays one scenario in every env being
      reset, ``{"scenarios": [N entries]}`` one per env (``None`` entries draw at random), and
      ``{"reset_mask": bool array (N,)}`` resets only some envs (the others keep their episode).
    - Infos: dicts of arrays with ``_key`` masks, as ``SyncVectorEnv`` gives. A step where some env
      finished carries its end-of-episode record (``landing_speed`` [m/s], ``fuel_used`` [kg],
      ``touchdown_time`` [s], ``is_success``, ``engine_stopped_above_ground``,
      ``stop_altitude`` [m], ``ignition_altitude`` [m], ``burn_time`` [s], ``scenario``); a step
      where some env was reset carries its ``scenario``; other steps return ``{}``.
    - Actions with NaN/inf values or a wrong shape raise ``ValueError`` before anything changes
      (all N actions are checked, those of envs being reset included).
    - ``render()`` draws env 0 only (``"rgb_array"``: an RGB array; ``"human"``: a window).
    - Returned arrays are fresh each call, never the env's internal buffers.
    - ``parallel``: ``True`` steps the rows over numba's threads, ``False`` in one thread, ``None``
      (default) picks threads for large N only (:func:`use_parallel`); results are identical.
    """

    metadata = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 25,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(self, num_envs: int = 1, *, parallel: bool | None = None, **env_kwargs: Any) -> None:
        self._batch = StageBatch(num_envs, parallel=parallel, **env_kwargs)
        self.num_envs = self._batch.num_envs
        self.render_mode = self._batch.render_mode
        self.single_observation_space: spaces.Box = self._batch.template.observation_space
        self.single_action_space: spaces.Box = self._batch.template.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        # Envs that finished on the last step, to be reset on the next one.
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._any_autoreset = False
        self._ready = False  # every row has been reset at least once

    @property
    def batch(self) -> StageBatch:
        """The underlying rows (state, scenarios, generators); read-only use, please."""
        return self._batch

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs (or those of ``options["reset_mask"]``); see the class docstring."""
        n = self.num_envs
        seeds = seed_list(seed, n)
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario", "scenarios", "reset_mask"})
        if unknown:
            raise ValueError(
                f"reset options: unknown key(s) {unknown}; known: ['reset_mask', 'scenario', 'scenarios']"
            )
        mask = options.get("reset_mask")
        if mask is None:
            indices = np.arange(n)
        else:
            # The same checks, and exception types, as SyncVectorEnv.
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
            if mask.shape != (n,):
                raise ValueError(
                    f"`options['reset_mask']` must have shape `({n},)`, got {mask.shape}"
                )
            if mask.dtype != np.bool_:
                raise TypeError(
                    f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}"
                )
            if not mask.any():
                raise ValueError("`options['reset_mask']` must contain at least one True value")
            indices = np.flatnonzero(mask)
        scenarios: list[Mapping[str, float] | None] | None = None
        if options.get("scenario") is not None and options.get("scenarios") is not None:
            raise ValueError("reset options: give either 'scenario' or 'scenarios', not both")
        if options.get("scenario") is not None:
            one = validate_scenario(options["scenario"])
            scenarios = [one] * len(indices)
        elif options.get("scenarios") is not None:
            given = options["scenarios"]
            if isinstance(given, Mapping) or not isinstance(given, Sequence) or len(given) != n:
                raise ValueError(f"options['scenarios'] must be a list of {n} scenarios (or None)")
            scenarios = [given[i] for i in indices]
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        self._batch.reset_rows(indices, seeds=[seeds[i] for i in indices], scenarios=scenarios)
        self._autoreset[indices] = False
        self._any_autoreset = bool(self._autoreset.any())
        self._ready = bool(self._batch.initialized.all())
        obs = np.empty((n, tr.N_OBS), dtype=np.float32)
        self._batch.observe(obs)
        infos = self._batch.add_reset_infos({}, indices)
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One cycle (0.04 s) of every env: ``(obs, rewards, terminated, truncated, infos)``.

        ``obs`` float32 (N, 7), ``rewards`` float64 (N,), the flags bool (N,).
        """
        batch = self._batch
        if not self._ready:
            raise RuntimeError("step() called before reset() of every env: call reset() first")
        acts = checked_actions(actions, self.num_envs)
        n = self.num_envs
        # Rows that finished last step are stepped too (cheap, at most a few) and overwritten below.
        obs, rewards, terminated, truncated = batch.step_fresh(acts)
        infos: dict[str, Any] = {}
        if self._any_autoreset:
            indices = np.flatnonzero(self._autoreset)
            batch.reset_rows(indices)
            batch.observe(obs, indices)
            rewards[indices] = 0.0
            terminated[indices] = False
            truncated[indices] = False
            batch.add_reset_infos(infos, indices)
        done = np.logical_or(terminated, truncated, out=self._autoreset)
        self._any_autoreset = bool(done.any())
        if self._any_autoreset:
            batch.add_episode_infos(infos, np.flatnonzero(done))
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminated, truncated, infos

    def render(self) -> np.ndarray | None:
        """Env 0 only: an RGB array (480, 360, 3) uint8 in ``"rgb_array"`` mode, None otherwise."""
        if self.render_mode is None:
            from gymnasium import logger

            logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self._batch.render(0)

    def close_extras(self, **kwargs: Any) -> None:
        self._batch.close()


__all__ = [
    "READABLE_ATTRIBUTES",
    "SETTABLE_ATTRIBUTES",
    "SHARED_ATTRIBUTES",
    "SoftLandingVectorEnv",
    "StageBatch",
    "seed_list",
    "use_parallel",
    "PARALLEL_MIN_ENVS",
]
