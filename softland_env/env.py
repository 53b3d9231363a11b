"""The single Gymnasium env of any env family: one state row stepped by the family's kernel.

:class:`LandingEnv` is generic: its family (:mod:`softland_env.family`) gives the settings class,
the spaces, the scenario keys, the kernels and the end-of-episode record. Each family documents
its envs in a subclass that names the family (``softland_env.vertical.SoftLandingEnv``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from softland_env.batch import check_action_value, draw_noise_key, episode_record, initial_rows
from softland_env.config import sample_scenarios
from softland_env.family import EnvFamily, family_of_params, resolve
from softland_env.spaces import METADATA, check_render_mode

_FLOAT32 = np.dtype(np.float32)


class LandingEnv(gym.Env):
    """One episode of an env family (see the family's subclass for its documentation).

    Takes ``params`` (an instance of the family's settings class, or a mapping of overrides) and/or
    the settings' fields as keyword arguments (they override); ``render_mode``.
    """

    metadata = METADATA
    #: The family; None: taken from the type of ``params`` (default: the vertical family).
    family: ClassVar[EnvFamily | None] = None

    def __init__(
        self,
        params: Any = None,
        *,
        render_mode: str | None = None,
        **settings: Any,
    ) -> None:
        family = type(self).family
        if family is None:
            if params is None or isinstance(params, Mapping):
                family = resolve(params=None)[0]
            else:
                family = family_of_params(params)
        self._family: EnvFamily = family
        #: Every setting, validated (an instance of the family's settings class).
        self.params = family.make_params(params, **settings)
        self.render_mode = check_render_mode(render_mode)
        self._env_step: Any = family.kernels.env_step
        self._observe: Any = family.kernels.observe
        self._cfg = self.params.kernel_vector()
        self._action_dim = family.action_dim
        self.action_space = family.action_space(self.params)
        self.observation_space = family.observation_space(self.params)
        self._state = np.zeros(family.state_width(self.params), dtype=np.float64)
        self._physical = np.zeros(family.n_physical, dtype=np.float64)
        self._obs = np.empty(family.n_obs, dtype=np.float32)
        self.scenario: dict[str, float] = dict.fromkeys(family.scenario_keys, 0.0)
        self._done = True
        self._renderer: Any = None
        #: Per-env values a vector wrapper's ``set_attr`` may change: the effective sigma of each
        #: scenario variable (read at the next reset) and the success threshold [m/s] of the
        #: vertical landing speed (read at the next episode end).
        self.sigma: dict[str, float] = self.params.sigma
        self.soft_landing_speed: float = self.params.soft_landing_speed

    @property
    def max_ignitions(self) -> int:
        return int(self.params.max_ignitions)

    @property
    def max_time(self) -> float:
        return float(self.params.max_time)

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = sorted(set(options) - {"scenario"})
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {unknown}; known: ['scenario']")
        family = self._family
        if options.get("scenario") is not None:
            scenario = family.validate_scenario(options["scenario"])
        else:
            scenario = self._draw_scenario()
        self.scenario = scenario
        key = draw_noise_key(self.np_random) if self.params.noisy else 0
        initial_rows(family, self._cfg, scenario, self._state, self._physical, key)
        self._done = False
        if self.render_mode == "human":
            self.render()
        return self._observation(), {"scenario": dict(scenario)}

    def _draw_scenario(self) -> dict[str, float]:
        """One scenario from the env's generator: independent normals, truncated at 4 sigma by
        redrawing, variable by variable in scenario_keys order (sigma 0 draws nothing)."""
        return sample_scenarios(self.np_random, self.sigma, keys=self._family.scenario_keys)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        value: Any
        if (
            self._action_dim == 1
            and type(action) is np.ndarray
            and action.dtype == _FLOAT32
            and action.shape == (1,)
        ):
            # the usual call (a sample of the Box, a policy's output): checked without copies
            value = float(action[0])
            if not math.isfinite(value):
                raise ValueError(f"action must be finite, got {action!r}")
        elif self._action_dim == 1:
            value = float(check_action_value(action))
        else:
            value = check_action_value(action, dim=self._action_dim)
        reward, terminated, truncated = self._env_step(
            self._state, self._physical, self._cfg, value
        )
        obs = self._observation()
        info: dict[str, Any] = {}
        if terminated or truncated:
            self._done = True
            info = self.episode_info()
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            if self._family.renderer is None:
                raise NotImplementedError(f"the {self._family.name} family has no renderer")
            self._renderer = self._family.renderer(self.params, self.render_mode == "human")
        return self._renderer.draw(self._state, self._cfg, self._physical)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers -------------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        obs = self._obs.copy()
        self._observe(self._state, self._cfg, obs)
        return obs

    @property
    def state_vector(self) -> np.ndarray:
        """A copy of the raw state row (SI units, slots ``family.state_slots``)."""
        return self._state.copy()

    def episode_info(self) -> dict[str, Any]:
        """The end-of-episode record (also what the last ``step`` returns in ``info``)."""
        return episode_record(
            self._family, self.params, self._state, self.scenario, self.soft_landing_speed
        )


__all__ = ["LandingEnv"]
