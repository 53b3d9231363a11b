"""SoftLanding-v0: the last 2000 m of the vertical landing of a returning first stage."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from softland_env import transition as tr
from softland_env.batch import check_action_value, draw_noise_key, episode_record, initial_rows
from softland_env.config import SCENARIO_KEYS, sample_scenarios, validate_scenario
from softland_env.params import EnvParams, make_params
from softland_env.spaces import METADATA, action_space, check_render_mode, observation_space

#: Landing speed [m/s] at or below which a touchdown counts as soft by default
#: (``info["is_success"]``; the ``soft_landing_speed`` setting).
SOFT_LANDING_SPEED = EnvParams().soft_landing_speed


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

    With imperfect sensors (``SoftLandingHard-v0``, or any of ``altimeter_noise``,
    ``velocimeter_noise``, ``accelerometer_noise``, ``sensor_delay`` set), observations 0, 1, 2
    (and 6, computed from 0 and 1) are the measured values: the truth ``sensor_delay`` old plus
    white Gaussian noise; observation 3 is the actual flow (0 during the ignition delay, rising
    with the engine's lag), 4 and 5 are exact. The lows of 0, 1, 2 become -0.01, -0.05, -0.05 and
    the high of 0 becomes 1.01, room for the noise. The truth is ``env.unwrapped.state_vector``
    and the end-of-episode ``info``.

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

    Every setting is a field of :class:`softland_env.params.EnvParams` (frozen, validated once;
    a bad value raises ``ValueError`` naming the field). Pass one as ``params``, or its fields as
    keyword arguments, or both (the keywords override): ``gym.make("SoftLanding-v0",
    max_ignitions=2)``. ``stage`` (an ``EnvParams`` or a dict of overrides) is the older spelling.

    | argument               | default       | meaning                                             |
    |------------------------|---------------|-----------------------------------------------------|
    | `params`               | `EnvParams()` | all the settings at once                            |
    | `gravity`              | 9.81          | g [m/s^2]                                           |
    | `exhaust_velocity`     | 2766.0        | beta [m/s], thrust per unit fuel flow               |
    | `drag_coefficient`     | 0.8           | cx [-]                                              |
    | `reference_area`       | 10.75         | S [m^2] (Falcon 9 first stage)                      |
    | `initial_altitude`     | 2000.0        | start of the leg [m]; also the altitude scale       |
    | `initial_speed`        | 160.0         | downward speed at the start [m/s]                   |
    | `initial_mass`         | 20000.0       | mass at the start [kg]                              |
    | `dry_mass`             | 15000.0       | mass at which the engine starves [kg]               |
    | `min_flow`             | 195.0         | fuel flow at 60 % throttle [kg/s]                   |
    | `max_flow`             | 325.0         | fuel flow at 100 % throttle [kg/s]                  |
    | `design_flow`          | 305.0         | flow of the study's design programme [kg/s]         |
    | `dt`                   | 0.04          | control and measurement cycle [s]                   |
    | `substeps`             | 1             | RK4 steps per cycle (events located regardless)     |
    | `ignition_delay`       | 0.0           | [s] from the start of the lit cycle to thrust onset |
    | `engine_time_constant` | 0.0           | first-order lag [s] of the flow after onset         |
    | `altimeter_noise`      | 0.0           | white-noise sigma [m] of the measured altitude      |
    | `velocimeter_noise`    | 0.0           | white-noise sigma [m/s] of the measured speed       |
    | `accelerometer_noise`  | 0.0           | white-noise sigma [m/s^2] of the accelerometer      |
    | `sensor_delay`         | 0.0           | age [s] of the measurements (a multiple of `dt`)    |
    | `dispersion`           | the study's   | dict of relative sigmas (delay and lag: 0)          |
    | `dispersion_scale`     | 1.0           | factor on all sigmas: 0 for none, 2 for robustness  |
    | `max_ignitions`        | 1             | how many times the engine can be lit                |
    | `max_time`             | 60.0          | time limit [s] (truncation)                         |
    | `soft_landing_speed`   | 2.0           | threshold of `is_success` [m/s]                     |
    | `fuel_penalty`         | 0.002         | reward per kg of fuel (subtracted)                  |
    | `soft_landing_bonus`   | 10.0          | reward of a zero-speed touchdown                    |
    | `bonus_speed_scale`    | 2.0           | [m/s] decay of the bonus with landing speed         |
    | `impact_penalty`       | 0.1           | reward per m/s of landing speed (subtracted)        |
    | `shaping_weight`       | 0.1           | weight of the potential-based shaping (0: none)     |
    | `render_mode`          | None          | "rgb_array" or "human"                              |

    ```python
    import gymnasium as gym
    import softland_env  # registers SoftLanding-v0
    env = gym.make("SoftLanding-v0", dispersion_scale=2.0)
    ```

    ## Version History

    - v0 (softland 0.1.0): initial version. During 0.1.0's development, before any release, the
      reward gained the potential-based shaping term (``shaping_weight`` 0.1); nothing else of an
      episode changed.
    - v0 (softland 0.2.0): the same episodes, bit for bit (observations, rewards, end-of-episode
      records); the settings became one ``EnvParams`` object and every field a keyword argument
      of ``gym.make``. The engine and sensor settings (``ignition_delay``,
      ``engine_time_constant``, the three sensor noises, ``sensor_delay``) are new and 0 in v0;
      scenario dicts gained the keys ``ignition_delay`` and ``engine_time_constant`` (sigma 0 in
      v0; missing keys mean 0), so ``info["scenario"]`` has seven keys instead of five.
    - SoftLandingHard-v0 (softland 0.2.0): added beside v0, the same stage with
      ``params=softland_env.HARD_PARAMS``: thrust begins 0.3 s after the start of the cycle the
      engine is lit in and the flow follows the command with a 0.15 s lag, both dispersed per
      episode (relative sigma 8 %); the altimeter, velocimeter and accelerometer have white noise
      of sigma 0.1 m, 0.1 m/s and 0.1 m/s^2 and report values one cycle (0.04 s) old.
      Observations 0-2, and 6 computed from them, are the measured values; their bounds are
      wider (lows -0.01, -0.05, -0.05; altitude high 1.01).
    - Both envs (softland 0.3.0, 0.4.0): episodes unchanged, bit for bit; what changed is the
      scoring, the baselines and the agents around them (CHANGELOG.md).
    """

    metadata = METADATA

    def __init__(
        self,
        params: EnvParams | None = None,
        *,
        render_mode: str | None = None,
        stage: EnvParams | Mapping[str, Any] | None = None,
        **settings: Any,
    ) -> None:
        #: Every setting, validated (:class:`softland_env.params.EnvParams`).
        self.params = make_params(params, stage=stage, **settings)
        self.render_mode = check_render_mode(render_mode)
        self._cfg = self.params.kernel_vector()
        self.action_space = action_space()
        self.observation_space = observation_space(self.params.measured)
        self._state = np.zeros(tr.state_width(self.params.sensor_delay_cycles), dtype=np.float64)
        self._physical = np.zeros(tr.N_PARAMS, dtype=np.float64)
        self.scenario: dict[str, float] = {k: 0.0 for k in SCENARIO_KEYS}
        self._done = True
        self._renderer: Any = None
        #: Per-env values a vector wrapper's ``set_attr`` may change: the effective sigma of each
        #: relative deviation (read at the next reset) and the success threshold [m/s] (read at the
        #: next episode end).
        self.sigma: dict[str, float] = self.params.sigma
        self.soft_landing_speed: float = self.params.soft_landing_speed

    # Read-only views of the settings, under the names older code used.
    @property
    def stage(self) -> EnvParams:
        return self.params

    @property
    def max_ignitions(self) -> int:
        return self.params.max_ignitions

    @property
    def max_time(self) -> float:
        return self.params.max_time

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
        key = draw_noise_key(self.np_random) if self.params.noisy else 0
        initial_rows(self._cfg, scenario, self._state, self._physical, key)
        self._done = False
        if self.render_mode == "human":
            self.render()
        return self._observation(), {"scenario": dict(scenario)}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        value = float(check_action_value(action))
        reward, terminated, truncated = tr.env_step(self._state, self._physical, self._cfg, value)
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


__all__ = ["SOFT_LANDING_SPEED", "SoftLandingEnv", "episode_record"]
