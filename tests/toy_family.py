"""A toy second env family, declared the way a real one is, to show the generic core runs it.

ToyDescent-v0: a point mass falling on a line under gravity, with a 2-D action (``a[0]``: thrust,
``a[1]``: a "trim" that only costs fuel), a state row of 7 slots (the vertical family has 21), and
one record column the vertical family lacks (``peak_thrust``). Plain-Python kernels with the
family signatures: the generic code does not care whether they are compiled.

Importing this module registers the family; nothing in ``softland_env``, ``softland`` or
``agents`` names it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from softland_env.family import EnvFamily, RecordColumn, register_family

TOY_ID = "ToyDescent-v0"
SCENARIO_KEYS = ("height", "speed")
S_H, S_V, S_FUEL, S_TIME, S_LANDING, S_PEAK, S_NOISE_KEY = range(7)


@dataclass(frozen=True)
class ToyParams:
    """The toy's settings: SI units."""

    gravity: float = 9.81
    initial_altitude: float = 100.0  # m
    initial_speed: float = 10.0  # m/s, downward
    max_accel: float = 25.0  # m/s^2 at a[0] = 1
    dt: float = 0.1  # s
    max_time: float = 30.0  # s
    soft_landing_speed: float = 2.0  # m/s
    max_ignitions: int = 1
    noisy: bool = False
    dispersion: tuple[tuple[str, float], ...] = (("height", 0.05), ("speed", 0.1))
    dispersion_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("gravity", "initial_altitude", "max_accel", "dt", "max_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if isinstance(self.dispersion, dict):
            object.__setattr__(self, "dispersion", tuple(sorted(self.dispersion.items())))
        unknown = sorted(set(dict(self.dispersion)) - set(SCENARIO_KEYS))
        if unknown:
            raise ValueError(f"dispersion: unknown variable(s) {unknown}")

    def replace(self, **changes: Any) -> ToyParams:
        known = set(asdict(self))
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown setting(s) {unknown}; known: {sorted(known)}")
        if isinstance(changes.get("dispersion"), dict):
            changes["dispersion"] = {**dict(self.dispersion), **changes["dispersion"]}
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["dispersion"] = dict(self.dispersion)
        return out

    @property
    def sigma(self) -> dict[str, float]:
        given = dict(self.dispersion)
        return {k: float(given.get(k, 0.0)) * self.dispersion_scale for k in SCENARIO_KEYS}

    def kernel_vector(self) -> np.ndarray:
        return np.array(
            [
                self.gravity,
                self.initial_altitude,
                self.initial_speed,
                self.max_accel,
                self.dt,
                self.max_time,
            ]
        )


class Kernels:
    """The family's kernels: (state, physical, cfg) rows, as the family protocol asks."""

    @staticmethod
    def env_step(state, physical, cfg, action):
        g, _h0, _v0, amax, dt, tmax = cfg
        thrust = min(max(float(action[0]), 0.0), 1.0) * amax
        trim = abs(float(action[1]))
        h, v = state[S_H], state[S_V]
        a = g - thrust  # downward acceleration
        h_new = h - v * dt - 0.5 * a * dt * dt
        v_new = v + a * dt
        fuel = (thrust + trim) * dt
        state[S_FUEL] += fuel
        state[S_PEAK] = max(state[S_PEAK], thrust)
        reward = -0.01 * fuel
        terminated = False
        if h_new <= 0.0:
            # touchdown inside the step: solve h - v t - a t^2 / 2 = 0
            t = dt if abs(a) < 1e-12 else (-v + math.sqrt(max(v * v + 2 * a * h, 0.0))) / a
            t = min(max(t, 0.0), dt)
            state[S_LANDING] = v + a * t
            state[S_TIME] += t
            h_new, v_new, terminated = 0.0, v + a * t, True
            reward += 10.0 * math.exp(-state[S_LANDING] / 2.0)
        else:
            state[S_TIME] += dt
        state[S_H], state[S_V] = h_new, v_new
        truncated = (not terminated) and state[S_TIME] >= tmax - 1e-9
        return reward, terminated, truncated

    @staticmethod
    def observe(state, cfg, out):
        out[0] = state[S_H] / cfg[1]
        out[1] = state[S_V] / 50.0
        out[2] = state[S_FUEL] / 100.0

    @staticmethod
    def reset_rows_batch(indices, values, drawn, keys, sigma, cfg, state, physical, scenarios):
        for j, i in enumerate(indices):
            if drawn[j]:
                p = 0
                for k in range(len(SCENARIO_KEYS)):
                    if sigma[i, k] == 0.0:
                        scenarios[i, k] = 0.0
                    else:
                        scenarios[i, k] = values[j, p] * sigma[i, k]
                        p += 1
            else:
                scenarios[i] = values[j]
            state[i] = 0.0
            state[i, S_H] = cfg[1] * (1.0 + scenarios[i, 0])
            state[i, S_V] = cfg[2] * (1.0 + scenarios[i, 1])
            state[i, S_LANDING] = -1.0
            state[i, S_NOISE_KEY] = keys[j]
            physical[i, 0] = state[i, S_H]

    @staticmethod
    def step_rows(state, physical, cfg, actions, active, obs, rewards, terminated, truncated):
        for i in range(state.shape[0]):
            if active.shape[0] == 0 or active[i]:
                r, te, tr = Kernels.env_step(state[i], physical[i], cfg, actions[i])
                rewards[i], terminated[i], truncated[i] = r, te, tr
                Kernels.observe(state[i], cfg, obs[i])

    step_rows_parallel = step_rows

    @staticmethod
    def observe_batch(state, cfg, obs):
        for i in range(state.shape[0]):
            Kernels.observe(state[i], cfg, obs[i])

    @staticmethod
    def observe_rows(state, cfg, indices, obs):
        for i in indices:
            Kernels.observe(state[i], cfg, obs[i])


RECORDS = (
    RecordColumn("landing_speed", "float", "m/s", "speed at touchdown, NaN if not landed"),
    RecordColumn("fuel_used", "float", "m/s", "delta-v spent"),
    RecordColumn("touchdown_time", "float", "s", "time of the touchdown"),
    RecordColumn("peak_thrust", "float", "m/s^2", "the largest thrust commanded"),
    RecordColumn("is_success", "bool", "-", "landed at or below soft_landing_speed"),
)


def record_blocks(state, params, soft_landing_speed):
    landed = state[:, S_LANDING] >= 0.0
    floats = np.stack(
        [
            np.where(landed, state[:, S_LANDING], np.nan),
            state[:, S_FUEL],
            np.where(landed, state[:, S_TIME], np.nan),
            state[:, S_PEAK],
        ]
    )
    flags = np.stack([landed & (state[:, S_LANDING] <= soft_landing_speed)])
    return floats, flags


def check_scenario_array(scenarios):
    arr = np.asarray(scenarios, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != len(SCENARIO_KEYS) or not np.all(np.isfinite(arr)):
        raise ValueError(f"toy scenarios must be a finite (N, 2) array, got shape {arr.shape}")
    return arr


def validate_scenario(scenario):
    unknown = sorted(set(scenario) - set(SCENARIO_KEYS))
    if unknown:
        raise ValueError(f"scenario: unknown key(s) {unknown}")
    return {k: float(scenario.get(k, 0.0)) for k in SCENARIO_KEYS}


TOY = register_family(
    EnvFamily(
        name="toy",
        params_class=ToyParams,
        kernels=Kernels,
        scenario_keys=SCENARIO_KEYS,
        state_slots={"altitude": S_H, "speed": S_V, "fuel_used": S_FUEL, "time": S_TIME},
        observation_slots={"altitude": 0, "speed": 1, "fuel_used": 2},
        n_physical=1,
        n_obs=3,
        action_dim=2,
        state_width=lambda p: 7,
        observation_space=lambda p: spaces.Box(-10.0, 10.0, (3,), np.float32),
        action_space=lambda p: spaces.Box(-1.0, 1.0, (2,), np.float32),
        validate_scenario=validate_scenario,
        check_scenario_array=check_scenario_array,
        record_columns=RECORDS,
        record_blocks=record_blocks,
        summary_stats=(),
        ids={TOY_ID: ToyParams()},
    )
)


class HoverslamPolicy:
    """Full thrust once the stopping distance reaches the altitude (obs rows of the toy)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float64)
        h, v = obs[:, 0] * 100.0, obs[:, 1] * 50.0
        stopping = v * v / (2.0 * (25.0 - 9.81))
        thrust = np.where(stopping >= 0.95 * h, 1.0, 0.0)
        return np.stack([thrust, np.full_like(thrust, 0.1)], axis=1), state


def make_policy(params: Any = None) -> HoverslamPolicy:
    return HoverslamPolicy()
