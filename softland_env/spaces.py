"""The spaces and metadata every SoftLanding front end shares (single env, vector envs, batch)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

#: Bounds of the observation (the table in the env's docstring).
OBS_LOW = np.array([0.0, -0.01, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
OBS_HIGH = np.array([1.0, 3.0, 5.0, 1.0, 5.0, 1.0, 10.0], dtype=np.float32)

METADATA: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 25}


#: With noisy sensors a measured altitude, speed or accelerometer reading can dip below 0.
OBS_LOW_MEASURED = np.array([-0.01, -0.05, -0.05, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
OBS_HIGH_MEASURED = np.array([1.01, 3.0, 5.0, 1.0, 5.0, 1.0, 10.0], dtype=np.float32)


def observation_space(measured: bool = False) -> spaces.Box:
    """The observation's Box; ``measured``: the sensors are noisy or late (wider lows)."""
    if measured:
        return spaces.Box(OBS_LOW_MEASURED, OBS_HIGH_MEASURED, dtype=np.float32)
    return spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in METADATA["render_modes"]:
        raise ValueError(
            f"render_mode must be one of {METADATA['render_modes']} or None, got {render_mode!r}"
        )
    return render_mode


__all__ = [
    "METADATA",
    "OBS_HIGH",
    "OBS_LOW",
    "action_space",
    "check_render_mode",
    "observation_space",
]
