"""SoftLanding-v0: the last 2000 m of the vertical landing of a returning first stage."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softland_env import transition as tr
from softland_env.config import (
    SCENARIO_KEYS,
    StageParameters,
    sample_scenarios,
    validate_dispersion,
    validate_scenario,
)

#: Landing speed [m/s] at or below which a touchdown counts as soft (``info["is_success"]``).
SOFT_LANDING_SPEED = 2.0

OBS_LOW = np.array([0.0, -0.01, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
OBS_HIGH = np.array([1.0, 3.0, 5.0, 1.0, 5.0, 1.0, 10.0], dtype=np.float32)


def make_stage(stage: StageParameters | Mapping[str, float] | None) -> StageParameters:
    """A :class:`StageParameters` from one, a mapping of overrides, or ``None`` (design values)."""
    if isinstance(stage, StageParameters):
        return stage
    if stage is not None and not isinstance(stage, Mapping):
        raise ValueError(f"stage must be a StageParameters or a mapping, got {type(stage).__name__}")
    return StageParameters.from_overrides(stage)


def check_action_value(action: Any, num: int | None = None) -> np.ndarray:
    """Actions as a float64 array of shape ``(num,)`` (``()``-shaped for one env), finite.

    Raises ``ValueError`` for a wrong shape or a NaN/infinite value, before anything is changed.
    """
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numeric, got {action!r}") from None
    if num is None:
        if arr.size != 1 or arr.ndim > 1:
            raise ValueError(f"action must have shape (1,), got shape {arr.shape}")
        arr = arr.reshape(())
    else:
        if arr.shape not in ((num,), (num, 1)):
            raise ValueError(f"actions must have shape ({num}, 1), got shape {arr.shape}")
        arr = arr.reshape(num)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite, got {action!r}")
    return arr


class SoftLandingEnv(gym.Env):
    """
    ## Description

    The final, vertical leg of a returning first stage (similar to a Falcon 9 first stage), from
    2000 m down to touchdown, after T. Yu. Mozzhorina and V. V. Osipov, "Vertical landing control of
    returned modules and probability assessment of the quality of the proposed feedback algorithm"
    (BMSTU). The stage falls at about 160 m/s; its single engine can be throttled from 60 % to 100 %
    (195-325 kg/s of fuel) and at 60 % still pushes about 2.7 times the weight, so the stage cannot
    hover: it must reach zero speed exactly at the ground (a "hoverslam"). The engine shuts down by
    itself when the speed reaches zero; the stage then free-falls.

    Each episode draws the initial mass, the initial speed, the drag coefficient, the air density
    and the specific impulse at random around the design values, as the study does. The policy sees
    only what a real stage measures, never the drawn values.

    Dynamics: the study's equations, integrated with RK4 over the 0.04 s control cycle, with the
    touchdown and the engine's shutdown located inside the cycle (see ``softland_env.physics``).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: one engine command ``a``, clipped to [-1, 1].

    | a        | meaning                                                          |
    |----------|------------------------------------------------------------------|
    | a <= 0   | engine off (shuts it down if lit)                                 |
    | 0 < a <= 1 | engine lit, throttle 60 % + 40 % * a: flow 195 + 130 * a kg/s   |

    Lighting an engine that is off uses one of ``max_ignitions`` (default 1): once it has been
    shut down, by the policy or by the stage reaching zero speed, further commands keep it off.
    A NaN or infinite action raises ``ValueError`` and leaves the state untouched.

    ## Observation Space

    ``Box(low, high, (7,), float32)``: what the stage's own sensors measure, scaled to order one.

    | Num | Observation                                          | Scale       | Min   | Max |
    |-----|------------------------------------------------------|-------------|-------|-----|
    | 0   | altitude h                                           | / 2000 m    | 0     | 1   |
    | 1   | speed v, downward                                    | / 200 m/s   | -0.01 | 3   |
    | 2   | accelerometer: thrust + drag per mass, up            | / 50 m/s^2  | 0     | 5   |
    | 3   | throttle: flow / 325 kg/s (0 = engine off)           | -           | 0     | 1   |
    | 4   | fuel burned so far                                   | / 2000 kg   | 0     | 5   |
    | 5   | ignitions left / max_ignitions                       | -           | 0     | 1   |
    | 6   | stopping deceleration v^2 / (2 max(h, 1 m)), capped at 500 m/s^2 | / 50 m/s^2 | 0 | 10 |

    The altitude scale is the env's ``initial_altitude``. Observation 6 is computed from 0 and 1;
    it is given because it is what a guidance law compares with the engine's capability.

    ## Rewards

    Per step: ``-fuel_penalty * fuel burned in the cycle`` (default 1/500 per kg, about -3 for a
    typical landing). At touchdown, with landing speed ``Vk`` [m/s]:
    ``+ soft_landing_bonus * exp(-Vk / bonus_speed_scale) - impact_penalty * Vk``
    (defaults 10, 2 m/s and 0.1 per m/s): 10 for a perfect touchdown, 3.5 at 2 m/s, -20 at 200 m/s.

    Shaping (potential-based, so it changes when credit arrives, not which policy is best): each
    step adds ``shaping_weight * (L(s) - L(s'))`` (default 0.1 per m/s), where ``L`` is the lowest
    landing speed a constant-deceleration burn can still reach from the state (0 while a soft
    landing is possible; see ``transition.reachable_landing_speed``) and ``L = 0`` at touchdown.
    Over an episode it sums to ``shaping_weight * L(s_0)``, which is 0 from any start within the
    study's dispersion. It tells a learner at once that it lit too early or too late.
    The leaderboard ranks on landing speed and fuel, not on reward.

    ## Starting State

    Altitude 2000 m, speed 160 m/s, mass 20 000 kg, engine off, each of the five variables deviated
    by an independent normal draw (sigma 1.25 % for mass, speed, cx and density, 0.25 % for beta,
    truncated at 4 sigma), scaled by ``dispersion_scale``. ``reset(options={"scenario": {...}})``
    replays one explicit scenario instead, e.g. ``{"mass": -0.05, "speed": 0.05}`` (missing keys 0).

    ## Episode End

    - Termination: touchdown (the altitude reaches 0). The landing speed is the speed at that
      instant, located inside the cycle.
    - Truncation: ``max_time`` seconds of simulated time (default 60 s; a landing takes about 13 s).

    The last step's ``info`` holds ``landing_speed`` [m/s], ``fuel_used`` [kg], ``touchdown_time``
    [s], ``is_success`` (``landing_speed <= soft_landing_speed``, default 2 m/s),
    ``engine_stopped_above_ground``, ``stop_altitude`` [m], ``ignition_altitude`` [m],
    ``burn_time`` [s] and ``scenario``. ``reset`` returns ``{"scenario": ...}`` as its info; the
    steps in between return an empty ``info``, to keep ``step`` fast.

    ## Arguments

    | argument             | default          | meaning                                             |
    |----------------------|------------------|-----------------------------------------------------|
    | `stage`              | design values    | `StageParameters` or a dict overriding some of them |
    | `dispersion`         | the study's      | dict of sigma per variable (relative)               |
    | `dispersion_scale`   | 1.0              | factor on all sigmas: 0 for none, 2 for robustness  |
    | `max_ignitions`      | 1                | how many times the engine can be lit                |
    | `max_time`           | 60.0             | time limit [s] (truncation)                         |
    | `soft_landing_speed` | 2.0              | threshold of `is_success` [m/s]                     |
    | `fuel_penalty`       | 0.002            | reward per kg of fuel (subtracted)                  |
    | `soft_landing_bonus` | 10.0             | reward of a zero-speed touchdown                    |
    | `bonus_speed_scale`  | 2.0              | [m/s] decay of the bonus with landing speed         |
    | `impact_penalty`     | 0.1              | reward per m/s of landing speed (subtracted)        |
    | `shaping_weight`     | 0.1              | weight of the potential-based shaping (0: none)     |
    | `render_mode`        | None             | "rgb_array" or "human"                              |

    ```python
    import gymnasium as gym
    import softland_env  # registers SoftLanding-v0
    env = gym.make("SoftLanding-v0", dispersion_scale=2.0)
    ```

    ## Version History

    - v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
        stage: StageParameters | Mapping[str, float] | None = None,
        dispersion: Mapping[str, float] | None = None,
        dispersion_scale: float = 1.0,
        max_ignitions: int = 1,
        max_time: float = 60.0,
        soft_landing_speed: float = SOFT_LANDING_SPEED,
        fuel_penalty: float = 1.0 / 500.0,
        soft_landing_bonus: float = 10.0,
        bonus_speed_scale: float = 2.0,
        impact_penalty: float = 0.1,
        shaping_weight: float = 0.1,
        render_mode: str | None = None,
    ) -> None:
        self.stage = make_stage(stage)
        self.sigma = validate_dispersion(dispersion, dispersion_scale)
        if not (isinstance(max_ignitions, (int, np.integer)) and max_ignitions >= 1):
            raise ValueError(f"max_ignitions must be an integer >= 1, got {max_ignitions!r}")
        for name, value in (
            ("max_time", max_time),
            ("soft_landing_speed", soft_landing_speed),
            ("bonus_speed_scale", bonus_speed_scale),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name, value in (
            ("fuel_penalty", fuel_penalty),
            ("soft_landing_bonus", soft_landing_bonus),
            ("impact_penalty", impact_penalty),
            ("shaping_weight", shaping_weight),
        ):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.max_ignitions = int(max_ignitions)
        self.max_time = float(max_time)
        self.soft_landing_speed = float(soft_landing_speed)
        self.render_mode = render_mode
        self._cfg = tr.make_cfg(
            self.stage,
            max_time=self.max_time,
            max_ignitions=self.max_ignitions,
            fuel_penalty=fuel_penalty,
            soft_landing_bonus=soft_landing_bonus,
            bonus_speed_scale=bonus_speed_scale,
            impact_penalty=impact_penalty,
            shaping_weight=shaping_weight,
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self._state = np.zeros(tr.N_STATE, dtype=np.float64)
        self._params = np.zeros(tr.N_PARAMS, dtype=np.float64)
        self.scenario: dict[str, float] = {k: 0.0 for k in SCENARIO_KEYS}
        self._done = True
        self._renderer = None

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = sorted(set(options) - {"scenario"})
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {unknown}; known: ['scenario']")
        if options.get("scenario") is not None:
            scenario = validate_scenario(options["scenario"])
        else:
            scenario = sample_scenarios(self.np_random, self.sigma)
        self.scenario = scenario
        tr.initial_rows(self._cfg, scenario, self._state, self._params)
        self._done = False
        if self.render_mode == "human":
            self.render()
        return self._observation(), {"scenario": dict(scenario)}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        value = float(check_action_value(action))
        reward, terminated, truncated = tr.env_step(self._state, self._params, self._cfg, value)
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
        from softland_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.stage, human=self.render_mode == "human")
        return self._renderer.draw(self._state, self._cfg)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers -------------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        obs = np.empty(tr.N_OBS, dtype=np.float32)
        tr.observe(self._state, self._cfg, obs)
        return obs

    @property
    def state_vector(self) -> np.ndarray:
        """A copy of the raw state row (SI units, indexed by ``transition.S_*``)."""
        return self._state.copy()

    def episode_info(self) -> dict[str, Any]:
        """The end-of-episode record (also what the last ``step`` returns in ``info``)."""
        return episode_record(self._state, self.scenario, self.soft_landing_speed)


def episode_record(
    state: np.ndarray, scenario: Mapping[str, float], soft_landing_speed: float
) -> dict[str, Any]:
    """The ``info`` of an episode's last step, from its final state row."""
    landed = state[tr.S_LANDING_SPEED] >= 0.0
    landing_speed = float(state[tr.S_LANDING_SPEED]) if landed else float("nan")
    stop_altitude = float(state[tr.S_STOP_ALTITUDE])
    return {
        "landing_speed": landing_speed,
        "fuel_used": float(state[tr.S_FUEL_USED]),
        "touchdown_time": float(state[tr.S_TIME]) if landed else float("nan"),
        "is_success": bool(landed and landing_speed <= soft_landing_speed),
        "engine_stopped_above_ground": bool(stop_altitude > 0.0),
        "stop_altitude": stop_altitude if stop_altitude >= 0.0 else float("nan"),
        "ignition_altitude": (
            float(state[tr.S_IGNITION_ALTITUDE]) if state[tr.S_IGNITION_ALTITUDE] >= 0 else float("nan")
        ),
        "burn_time": float(state[tr.S_BURN_TIME]),
        "scenario": dict(scenario),
    }
