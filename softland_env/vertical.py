"""The vertical family: SoftLanding-v0 and SoftLandingHard-v0, the study's one-dimensional landing.

Its settings are :class:`softland_env.params.EnvParams`, its scenarios and their draws
:mod:`softland_env.config`, its kernels :mod:`softland_env.transition` (over the physics of
:mod:`softland_env.physics`), its bound :mod:`softland_env.bound`. This module declares them as
one :class:`~softland_env.family.EnvFamily` and registers its ids.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softland_env import transition as tr
from softland_env.config import SCENARIO_KEYS, as_scenario_array, validate_scenario
from softland_env.env import LandingEnv
from softland_env.family import (
    EnvFamily,
    RecordColumn,
    SummaryStat,
    named_slots,
    register_family,
)
from softland_env.params import HARD_PARAMS, EnvParams
from softland_env.spaces import action_space, observation_space
from softland_env.vector import LandingVectorEnv

ENV_ID = "SoftLanding-v0"
HARD_ENV_ID = "SoftLandingHard-v0"

#: Named slots of a state row (the ``S_*`` constants of :mod:`softland_env.transition`).
STATE_SLOTS: dict[str, int] = named_slots(tr, "S_")

#: Named slots of an observation (the ``O_*`` constants of :mod:`softland_env.transition`).
OBSERVATION_SLOTS: dict[str, int] = named_slots(tr, "O_")

#: The end-of-episode records: floats (from state slots), then flags.
RECORD_COLUMNS = (
    RecordColumn("landing_speed", "float", "m/s", "speed at touchdown, NaN if not landed"),
    RecordColumn("fuel_used", "float", "kg", "fuel burned"),
    RecordColumn("touchdown_time", "float", "s", "time of the touchdown, NaN if not landed"),
    RecordColumn(
        "stop_altitude", "float", "m", "where the speed reached 0 with the engine on, NaN if never"
    ),
    RecordColumn("ignition_altitude", "float", "m", "altitude at the first ignition, NaN if never"),
    RecordColumn("burn_time", "float", "s", "time with the engine lit"),
    RecordColumn("is_success", "bool", "-", "landed at or below soft_landing_speed"),
    RecordColumn(
        "engine_stopped_above_ground", "bool", "-", "the speed reached 0 with the engine on"
    ),
)
_STATE_COLUMNS = np.array(
    [
        tr.S_LANDING_SPEED,
        tr.S_FUEL_USED,
        tr.S_TIME,
        tr.S_STOP_ALTITUDE,
        tr.S_IGNITION_ALTITUDE,
        tr.S_BURN_TIME,
    ]
)


def record_blocks(
    state: np.ndarray, params: Any, soft_landing_speed: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """End-of-episode records of state rows (m, width) as two blocks, in RECORD_COLUMNS order:
    ``floats`` (6, m) and ``flags`` (2, m)."""
    floats = state[:, _STATE_COLUMNS].T.copy()
    speed, stop, ignition = floats[0], floats[3], floats[4]
    landed = speed >= 0.0
    flags = np.empty((2, state.shape[0]), dtype=np.bool_)
    np.logical_and(landed, speed <= soft_landing_speed, out=flags[0])
    np.greater(stop, 0.0, out=flags[1])
    not_landed = ~landed
    floats[0, not_landed] = np.nan
    floats[2, not_landed] = np.nan
    floats[3, stop < 0.0] = np.nan
    floats[4, ignition < 0.0] = np.nan
    return floats, flags


def check_scenario_array(scenarios: np.ndarray) -> np.ndarray:
    """An (N, 7) array of relative deviations from an (N, 7) or (N, 5) one (the study's five),
    every value finite and > -1; ``ValueError`` naming the column otherwise."""
    arr = as_scenario_array(scenarios)
    if arr.ndim != 2 or arr.shape[1] != len(SCENARIO_KEYS) or arr.shape[0] < 1:
        raise ValueError(
            f"scenarios must be an (N, {len(SCENARIO_KEYS)}) array (or (N, 5): the study's five), "
            f"N >= 1, columns {list(SCENARIO_KEYS)}, or a non-empty list of scenario dicts; "
            f"got shape {arr.shape}"
        )
    for j, key in enumerate(SCENARIO_KEYS):
        column = arr[:, j]
        if not np.all(np.isfinite(column)) or np.any(column <= -1.0):
            raise ValueError(f"scenario[{key!r}] must be finite and > -1 in every row")
    return arr


def _fuel_bound(params: EnvParams, scenarios: np.ndarray, landing_speed: Any = None) -> Any:
    from softland_env.bound import fuel_bound

    return fuel_bound(params, scenarios, landing_speed=landing_speed)


def _renderer(params: EnvParams, human: bool) -> Any:
    from softland_env.render import Renderer

    return Renderer(params, human=human)


VERTICAL = register_family(
    EnvFamily(
        name="vertical",
        params_class=EnvParams,
        kernels=tr,
        scenario_keys=SCENARIO_KEYS,
        state_slots=STATE_SLOTS,
        observation_slots=OBSERVATION_SLOTS,
        n_physical=tr.N_PARAMS,
        n_obs=tr.N_OBS,
        action_dim=1,
        state_width=lambda p: tr.state_width(p.sensor_delay_cycles),
        observation_space=lambda p: observation_space(p.measured),
        action_space=lambda p: action_space(),
        validate_scenario=validate_scenario,
        check_scenario_array=check_scenario_array,
        record_columns=RECORD_COLUMNS,
        record_blocks=record_blocks,
        summary_stats=(
            SummaryStat("p_soft_2", "landing_speed<=2", "rate", "P(Vk <= 2 m/s), the study's"),
            SummaryStat("p_soft_6", "landing_speed<=6", "rate", "P(Vk <= 6 m/s), the study's"),
        ),
        ids={ENV_ID: EnvParams(), HARD_ENV_ID: HARD_PARAMS},
        fuel_bound=_fuel_bound,
        renderer=_renderer,
        leaderboard_columns=(
            "p_soft_2",
            "p_soft_6",
            "mean",
            "std",
            "p99",
            "fuel_mean",
            "fuel_bound_ratio",
            "fuel_same_speed_ratio",
        ),
        column_headers={
            "p_soft_2": "P(Vk<=2) %",
            "p_soft_6": "P(Vk<=6) %",
            "mean": "mean Vk",
            "std": "std Vk",
            "p99": "Vk 99%",
            "fuel_mean": "fuel kg",
            "fuel_bound_ratio": "fuel/bound",
            "fuel_same_speed_ratio": "fuel/same-speed bound",
        },
        entry_point="softland_env.vertical:SoftLandingEnv",
        vector_entry_point="softland_env.vertical:SoftLandingVectorEnv",
    )
)


class SoftLandingEnv(LandingEnv):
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
    max_ignitions=2)``.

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
    - Both envs (softland 0.5.0): episodes unchanged, bit for bit. The env is now the vertical
      family's declaration (``softland_env.vertical``) on the generic core shared with other
      families; ``SoftLandingEnv`` lost the ``stage`` keyword and attribute (use ``params``),
      and the end-of-episode records are the same keys.
    """

    family = VERTICAL


class SoftLandingVectorEnv(LandingVectorEnv):
    """``num_envs`` envs of the vertical family (SoftLanding-v0, SoftLandingHard-v0) stepped by one
    compiled call per cycle; see :class:`softland_env.vector.LandingVectorEnv`."""

    family = VERTICAL


__all__ = [
    "ENV_ID",
    "HARD_ENV_ID",
    "RECORD_COLUMNS",
    "STATE_SLOTS",
    "VERTICAL",
    "SoftLandingEnv",
    "SoftLandingVectorEnv",
    "record_blocks",
]
