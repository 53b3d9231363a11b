"""The native vector env of any env family: N episodes stepped by one compiled call.

``gymnasium.make_vec("SoftLanding-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns a :class:`LandingVectorEnv` of the id's family. It runs the same kernels as the single env
(the family's), on N state rows at once, so N single envs seeded ``s .. s+N-1`` and one vector env
seeded ``s`` fly identical episodes, bit for bit.

:class:`softland_env.batch.EnvBatch` holds what every batched front end needs (the state rows,
each env's own random generator and scenario, resets, end-of-episode records);
:class:`LandingVectorEnv` (Gymnasium,
next-step autoreset) and :class:`softland_env.sb3_vec.SoftLandingVecEnv` (Stable-Baselines3,
same-step autoreset) are thin front ends over it.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softland_env.batch import EnvBatch, checked_actions, seed_list
from softland_env.family import EnvFamily


def add_reset_infos(batch: EnvBatch, infos: dict[str, Any], indices: np.ndarray) -> dict[str, Any]:
    """Add ``{"scenario": ...}`` of the envs just reset, in Gymnasium's vector info layout."""
    _put_scenarios(batch, infos, indices)
    return infos


def add_episode_infos(
    batch: EnvBatch, infos: dict[str, Any], indices: np.ndarray
) -> dict[str, Any]:
    """Add the end-of-episode record of the envs in ``indices``, vector-style.

    The same keys, values and dtypes as ``SyncVectorEnv`` builds from the single env's record (per
    key an array of length N, zero where masked out, and a ``_key`` mask), from the batch's record
    blocks (one per dtype), so a finishing step costs a handful of allocations.
    """
    floats, flags = batch.record_blocks(indices)
    n = batch.num_envs
    _put_block(infos, batch.family.record_float_keys, indices, floats, np.float64, n)
    _put_block(infos, batch.family.record_bool_keys, indices, flags, np.bool_, n)
    _put_scenarios(batch, infos, indices)
    return infos


def _put_scenarios(batch: EnvBatch, infos: dict[str, Any], indices: np.ndarray) -> None:
    nested = infos.get("scenario")
    if nested is None:
        nested = infos["scenario"] = {}
        infos["_scenario"] = np.zeros(batch.num_envs, dtype=np.bool_)
    values = batch.scenarios[indices].T
    _put_block(nested, batch.family.scenario_keys, indices, values, np.float64, batch.num_envs)
    infos["_scenario"][indices] = True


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
        block: np.ndarray = np.zeros((len(keys), n), dtype=dtype)
        block[:, indices] = values
        masks = np.zeros((len(keys), n), dtype=np.bool_)
        masks[:, indices] = True
        # Iterating a 2-D array yields its rows as views, in C.
        infos.update(zip(keys, block, strict=True))
        infos.update(zip(_mask_keys(keys), masks, strict=True))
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


class LandingVectorEnv(VectorEnv):
    """``num_envs`` envs of one family stepped together by one compiled call per cycle.

    Takes the arguments of :class:`softland_env.env.LandingEnv` (the family's settings and/or
    their fields as keywords, validated the same way) plus ``num_envs``;
    ``single_observation_space`` / ``single_action_space`` are the single env's,
    ``observation_space`` is ``Box((N, n_obs), float32)`` and ``action_space``
    ``Box(-1, 1, (N, A), float32)`` (for A = 1, actions of shape (N,) are accepted too).

    - Autoreset: next step (``metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP``), as
      Gymnasium's ``SyncVectorEnv``: the step after an env terminates or truncates resets it,
      ignores its action and returns its first observation with reward 0 and
      ``terminated == truncated == False``.
    - Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list of N seeds is accepted),
      each env has its own generator, and scenarios are drawn as the single env draws them.
    - ``reset(options=...)``: ``{"scenario": {...}}`` replays one scenario in every env being
      reset, ``{"scenarios": [N entries]}`` one per env (``None`` entries draw at random), and
      ``{"reset_mask": bool array (N,)}`` resets only some envs (the others keep their episode).
    - Infos: dicts of arrays with ``_key`` masks, as ``SyncVectorEnv`` gives. A step where some env
      finished carries its end-of-episode record (the family's record columns and ``scenario``);
      a step where some env was reset carries its ``scenario``; other steps return ``{}``.
    - Actions with NaN/inf values or a wrong shape raise ``ValueError`` before anything changes
      (all N actions are checked, those of envs being reset included).
    - ``render()`` draws env 0 only (``"rgb_array"``: an RGB array; ``"human"``: a window).
    - Returned arrays are fresh each call, never the env's internal buffers.
    - ``parallel``: ``True`` steps the rows over numba's threads, ``False`` in one thread, ``None``
      (default) picks threads for large N only (:func:`softland_env.batch.use_parallel`), once at
      construction; results are identical.
    """

    metadata = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 25,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    #: The family; None: taken from the type of ``params`` (default: the vertical family).
    family: ClassVar[EnvFamily | None] = None

    def __init__(
        self,
        num_envs: int = 1,
        params: Any = None,
        *,
        parallel: bool | None = None,
        render_mode: str | None = None,
        **settings: Any,
    ) -> None:
        self._batch = EnvBatch(
            num_envs,
            params,
            family=type(self).family,
            parallel=parallel,
            render_mode=render_mode,
            **settings,
        )
        self._action_dim = self._batch.family.action_dim
        self._n_obs = self._batch.family.n_obs
        self.num_envs = self._batch.num_envs
        self.render_mode = self._batch.render_mode
        self.single_observation_space: spaces.Box = self._batch.observation_space
        self.single_action_space: spaces.Box = self._batch.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        # Envs that finished on the last step, to be reset on the next one.
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._any_autoreset = False
        self._ready = False  # every row has been reset at least once

    @property
    def batch(self) -> EnvBatch:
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
                f"reset options: unknown key(s) {unknown}; "
                "known: ['reset_mask', 'scenario', 'scenarios']"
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
            one = self._batch.family.validate_scenario(options["scenario"])
            scenarios = [one] * len(indices)
        elif options.get("scenarios") is not None:
            given = options["scenarios"]
            if isinstance(given, Mapping) or not isinstance(given, Sequence) or len(given) != n:
                raise ValueError(f"options['scenarios'] must be a list of {n} scenarios (or None)")
            scenarios = [given[int(i)] for i in indices]
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        self._batch.reset_rows(indices, seeds=[seeds[i] for i in indices], scenarios=scenarios)
        self._autoreset[indices] = False
        self._any_autoreset = bool(self._autoreset.any())
        self._ready = bool(self._batch.initialized.all())
        obs = np.empty((n, self._n_obs), dtype=np.float32)
        self._batch.observe(obs)
        infos = add_reset_infos(self._batch, {}, indices)
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One cycle (0.04 s) of every env: ``(obs, rewards, terminated, truncated, infos)``.

        ``obs`` float32 (N, n_obs), ``rewards`` float64 (N,), the flags bool (N,).
        """
        batch = self._batch
        if not self._ready:
            raise RuntimeError("step() called before reset() of every env: call reset() first")
        acts = checked_actions(actions, self.num_envs, dim=self._action_dim)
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
            add_reset_infos(batch, infos, indices)
        done = np.logical_or(terminated, truncated, out=self._autoreset)
        self._any_autoreset = bool(done.any())
        if self._any_autoreset:
            add_episode_infos(batch, infos, np.flatnonzero(done))
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminated, truncated, infos

    def render(self) -> np.ndarray | None:  # type: ignore[override]  # env 0 only, not a tuple
        """Env 0 only: an RGB array (480, 360, 3) uint8 in ``"rgb_array"`` mode, None otherwise."""
        if self.render_mode is None:
            from gymnasium import logger

            logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self._batch.render(0)

    def close_extras(self, **kwargs: Any) -> None:
        self._batch.close()


__all__ = ["LandingVectorEnv", "add_episode_infos", "add_reset_infos"]
