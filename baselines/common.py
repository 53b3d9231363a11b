"""What the baselines share: SB3's ``predict`` over batches, and decoding of the observation."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from softland_env import transition as tr
from softland_env.params import EnvParams


@dataclass
class Measurements:
    """The observation in SI units (arrays over the batch)."""

    altitude: np.ndarray  # [m]
    speed: np.ndarray  # [m/s], downward
    specific_force: np.ndarray  # accelerometer [m/s^2], up
    flow: np.ndarray  # fuel flow now [kg/s], 0 when off
    fuel_used: np.ndarray  # [kg]
    ignitions_left: np.ndarray  # fraction of max_ignitions


def decode(obs: np.ndarray, stage: EnvParams) -> Measurements:
    o = np.asarray(obs, dtype=np.float64)
    return Measurements(
        altitude=o[:, tr.O_ALTITUDE] * stage.initial_altitude,
        speed=o[:, tr.O_SPEED] * tr.SPEED_SCALE,
        specific_force=o[:, tr.O_ACCELEROMETER] * tr.ACCEL_SCALE,
        flow=o[:, tr.O_THROTTLE] * stage.max_flow,
        fuel_used=o[:, tr.O_FUEL_USED] * tr.FUEL_SCALE,
        ignitions_left=o[:, tr.O_IGNITIONS_LEFT],
    )


def flow_to_action(flow: np.ndarray, lit: np.ndarray, stage: EnvParams) -> np.ndarray:
    """Env action for a wanted flow [kg/s] where ``lit``, engine off elsewhere.

    The throttle floor maps to a tiny positive action, never 0: 0 would shut the engine down.
    """
    span = stage.max_flow - stage.min_flow
    a = np.clip((np.asarray(flow, dtype=np.float64) - stage.min_flow) / span, 1e-6, 1.0)
    return np.where(lit, a, -1.0)


def check_tuning(
    name: str, value: float, low: float, high: float = math.inf, low_open: bool = False
) -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` unless it is a finite real number
    in ``[low, high]`` (``(low, high]`` with ``low_open``): the controllers' tuning check."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > low if low_open else value >= low) and value <= high
    if not ok:
        where = f"{'(' if low_open else '['}{low:g}, {high:g}{']' if math.isfinite(high) else ')'}"
        raise ValueError(f"{name} must be a finite number in {where}, got {value!r}")
    return float(value)


def two_phase_flow(
    wanted: np.ndarray,
    a_req: np.ndarray,
    a_full: np.ndarray,
    lit: np.ndarray,
    tracking: np.ndarray,
    switch_margin: float,
    stage: EnvParams,
) -> tuple[np.ndarray, np.ndarray]:
    """The burn's flow [kg/s] in two phases: the minimum flow until the stopping deceleration
    ``a_req`` [m/s^2] reaches ``switch_margin`` times ``a_full`` (the net deceleration of full flow
    at the MEASURED thrust), then ``wanted`` (the flow that holds ``a_req``) to the ground.

    Why: the ignition margin keeps room for a heavy or weak stage, but a constant-deceleration
    burn then spends that room for the whole burn (a gentler burn is a longer one: more gravity
    loss). Once the engine runs, the thrust is measured, so the room can be spent last instead.
    ``tracking`` (bool per row, from the policy's memory): the rows already in the second phase,
    which they keep to the ground. Returns the flow and the new ``tracking``.
    ``switch_margin = 0``: the second phase from ignition on, the one-phase burn."""
    tracking = tracking | (lit & (a_req >= switch_margin * a_full))
    return np.where(tracking, wanted, stage.min_flow), tracking


def air_density(h: np.ndarray) -> np.ndarray:
    """The study's density polynomial (numpy, for the controllers' own models)."""
    from softland_env.physics import RHO_COEFFS

    k = np.asarray(h, dtype=np.float64) * 1e-3
    r0, r1, r2, r3 = RHO_COEFFS
    return np.maximum(r0 + k * (r1 + k * (r2 + k * r3)), 0.0)


class BaselinePolicy:
    """A controller with SB3's ``predict`` interface, acting on a batch of observations.

    Subclasses implement :meth:`act` on decoded measurements with a per-episode memory array
    (one row per env, ``memory_size`` columns), reset where ``episode_start`` is True. The memory
    travels as SB3's recurrent ``state``, so SB3's ``evaluate_policy`` drives these controllers
    on any VecEnv.
    """

    name = "baseline"
    memory_size = 1

    def __init__(self, stage: EnvParams | None = None) -> None:
        self.stage = stage or EnvParams()

    def initial_memory(self, n: int) -> np.ndarray:
        return np.zeros((n, self.memory_size))

    def act(self, m: Any, memory: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def measurements(self, obs: np.ndarray) -> Any:
        """The observation rows decoded into what :meth:`act` reads (the vertical family's
        :class:`Measurements`; another family's baseline decodes its own observation)."""
        return decode(obs, self.stage)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None, :]
        n = obs.shape[0]
        memory = state
        if memory is None or np.shape(memory)[0] != n:
            memory = self.initial_memory(n)
        elif episode_start is not None and np.any(episode_start):
            memory = np.array(memory, dtype=np.float64, copy=True)
            memory[np.asarray(episode_start, dtype=bool)] = self.initial_memory(1)[0]
        actions = self.act(self.measurements(obs), memory).astype(np.float32).reshape(n, -1)
        return (actions[0] if single else actions), memory

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """One observation to one action (for stateless use, e.g. gymnasium loops: see predict)."""
        return self.predict(observation)[0]
