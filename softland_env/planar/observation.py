"""Quantities read from SoftLandingPlanar-v0's observation alone (what any policy sees)."""

from __future__ import annotations

from typing import Any

from softland_env.planar.transition import LATERAL_SPEED_SCALE, POSITION_SCALE

#: The horizon [s] of :func:`predicted_drift`: about the time from the start to the ground.
DRIFT_HORIZON = 12.0


def predicted_drift(obs: Any, horizon: float = DRIFT_HORIZON) -> Any:
    """``|x + vx * horizon|`` [m] from observations (rows in the env's observation order, numpy
    or JAX arrays): where the stage would cross the ground without a divert, a measure of the
    divert an episode asks for."""
    return abs(obs[..., 0] * POSITION_SCALE + obs[..., 2] * LATERAL_SPEED_SCALE * horizon)


__all__ = ["DRIFT_HORIZON", "predicted_drift"]
