"""A native Stable-Baselines3 ``VecEnv`` for any env family (SB3 cannot take a Gymnasium VectorEnv).

:class:`SoftLandingVecEnv` steps all N episodes with one compiled call, like
:class:`softland_env.vector.LandingVectorEnv`, over the same
:class:`~softland_env.batch.EnvBatch` rows, but with SB3's conventions:

- same-step autoreset: when an env finishes, the returned observation is already the first one of
  its next episode; ``infos[i]["terminal_observation"]`` holds the last one;
- ``infos[i]["TimeLimit.truncated"] = truncated and not terminated`` (every step, as DummyVecEnv);
- the episode's last ``infos[i]`` also holds the single env's end-of-episode record
  (``landing_speed`` [m/s], ``fuel_used`` [kg], ``is_success`` for ``EvalCallback``, ...) and
  ``"episode": {"r": return, "l": length [steps], "t": wall time since creation [s]}``, exactly
  what SB3's ``Monitor`` adds (``env_is_wrapped(Monitor)`` answers True). SB3 therefore logs
  ``rollout/ep_rew_mean`` and ``ep_len_mean`` and ``evaluate_policy`` / ``EvalCallback`` read
  episode returns and ``is_success`` with no ``Monitor``/``VecMonitor`` wrapper; wrapping in
  ``VecMonitor`` works too (it warns that it overwrites ``"episode"``, with the same figures).

Seeding follows ``make_vec_env``: ``SoftLandingVecEnv(n, seed=s)`` (or ``venv.seed(s)`` before a
``reset()``) seeds env ``i`` with ``s + i``, so it flies the same episodes as a ``DummyVecEnv`` of
``gym.make("SoftLanding-v0")`` envs seeded ``s + i``.

```python
from stable_baselines3 import PPO
from softland_env.sb3_vec import SoftLandingVecEnv
venv = SoftLandingVecEnv(64, seed=0, dispersion_scale=1.0)
model = PPO("MlpPolicy", venv).learn(100_000)
```
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from softland_env.batch import EnvBatch, checked_actions
from softland_env.family import EnvFamily


class SoftLandingVecEnv(VecEnv):
    """N envs of one family as one SB3 ``VecEnv`` (see the module docstring); the family is the
    one of ``params`` (or ``family``; default: the vertical family, SoftLanding-v0).

    Parameters
    ----------
    num_envs:
        N, the number of envs.
    seed:
        if given, env ``i`` is seeded with ``seed + i`` at the first ``reset()``.
    parallel:
        step the rows over numba's threads (``True``), in one thread (``False``) or pick by N
        (``None``, see :func:`softland_env.batch.use_parallel`); the results are identical.
    params, **settings:
        the settings (the family's settings class and/or its fields as keywords), as for
        :class:`softland_env.env.LandingEnv`.
    render_mode:
        ``"rgb_array"`` for ``get_images`` / ``render``, or None.
    """

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = None,
        *,
        params: Any = None,
        family: EnvFamily | None = None,
        parallel: bool | None = None,
        render_mode: str | None = None,
        **settings: Any,
    ) -> None:
        self._batch = EnvBatch(
            num_envs,
            params,
            family=family,
            parallel=parallel,
            render_mode=render_mode,
            **settings,
        )
        self._action_dim = self._batch.family.action_dim
        self._n_obs = self._batch.family.n_obs
        n = self._batch.num_envs
        super().__init__(n, self._batch.observation_space, self._batch.action_space)
        self._actions: np.ndarray | None = None
        self._ready = False
        # Monitor-style episode statistics, per env.
        self._t_start = time.time()
        self._ep_return = np.zeros(n, dtype=np.float64)
        self._ep_length = np.zeros(n, dtype=np.int64)
        if seed is not None:
            self.seed(seed)

    @property
    def batch(self) -> EnvBatch:
        """The underlying rows (state, scenarios, generators); read-only use, please."""
        return self._batch

    # -- VecEnv API ----------------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        """Reset every env, with the seeds of :meth:`seed` and the options of ``set_options``.

        Options per env: ``{"scenario": {...}}`` replays that scenario (as the single env's
        ``reset(options=...)``).
        """
        n = self.num_envs
        scenarios = []
        for options in self._options:
            unknown = sorted(set(options or {}) - {"scenario"})
            if unknown:
                raise ValueError(f"reset options: unknown key(s) {unknown}; known: ['scenario']")
            scenarios.append((options or {}).get("scenario"))
        indices = np.arange(n)
        self._batch.reset_rows(indices, seeds=list(self._seeds), scenarios=scenarios)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{"scenario": self._batch.scenario_dict(i)} for i in range(n)]
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        self._ready = True
        obs = np.empty((n, self._n_obs), dtype=np.float32)
        self._batch.observe(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """One cycle (0.04 s) of every env: ``(obs float32 (N, 7), rewards float32 (N,), dones,
        infos)``."""
        if not self._ready:
            raise RuntimeError("step() called before reset(): call reset() first")
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        acts = checked_actions(self._actions, self.num_envs, dim=self._action_dim)
        self._actions = None
        n = self.num_envs
        batch = self._batch
        obs, rewards, terminated, truncated = batch.step_fresh(acts)
        self._ep_return += rewards
        self._ep_length += 1
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(n)]
        if dones.any():
            indices = np.flatnonzero(dones)
            now = time.time()
            for i in indices:
                info = batch.episode_record(i)
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info["terminal_observation"] = obs[i].copy()
                # The same rounding as SB3's Monitor.
                info["episode"] = {
                    "r": round(float(self._ep_return[i]), 6),
                    "l": int(self._ep_length[i]),
                    "t": round(now - self._t_start, 6),
                }
                infos[i] = info
            self._ep_return[indices] = 0.0
            self._ep_length[indices] = 0
            batch.reset_rows(indices)
            batch.observe(obs, indices)
            for i in indices:
                self.reset_infos[i] = {"scenario": batch.scenario_dict(i)}
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self._batch.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds for the next ``reset()``: env ``i`` gets ``seed + i`` (random base if None)."""
        return super().seed(seed)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per-env values of an attribute of the single env.

        Supported: ``np_random``, ``np_random_seed``, ``scenario``, ``sigma``,
        ``soft_landing_speed``, ``state_vector``, ``render_mode`` and the shared settings
        (``stage``, ``max_ignitions``, ``max_time``, ``metadata``, spaces); others raise
        ``AttributeError``.
        """
        return [self._batch.get_attr(attr_name, i) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``sigma`` (effective sigma per variable) or ``soft_landing_speed`` [m/s] per env.

        Both take effect as on the single env: ``sigma`` at the env's next reset (e.g. for a
        curriculum), ``soft_landing_speed`` at its next episode end. Others raise
        ``AttributeError``.
        """
        for i in self._get_indices(indices):
            self._batch.set_attr(attr_name, value, i)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a per-env method: ``episode_info`` (the record of the env's current state),
        ``render`` (an RGB array of that env) or ``get_wrapper_attr(name)`` (as :meth:`get_attr`).
        """
        targets = list(self._get_indices(indices))
        if method_name == "episode_info":
            return [self._batch.episode_record(i) for i in targets]
        if method_name == "render":
            return [self._batch.render(i) for i in targets]
        if method_name == "get_wrapper_attr":
            return [self._batch.get_attr(method_args[0], i) for i in targets]
        raise AttributeError(
            f"SoftLandingVecEnv has no per-env method {method_name!r}; "
            "supported: episode_info, render, get_wrapper_attr"
        )

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """True only for SB3's ``Monitor`` (and its bases): each env behaves as if wrapped in it.

        Every episode's last info carries ``Monitor``'s ``"episode"`` entry, so
        ``evaluate_policy`` reads returns from it (and does not warn), and ``VecMonitor`` warns
        that it overrides those figures (with the same values). There are no other wrappers.
        """
        from stable_baselines3.common.monitor import Monitor

        wrapped = isinstance(wrapper_class, type) and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One RGB array per env (in ``"rgb_array"`` mode), for SB3's tiled ``render()``."""
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [self._batch.render(i) for i in range(self.num_envs)]


__all__ = ["SoftLandingVecEnv"]
