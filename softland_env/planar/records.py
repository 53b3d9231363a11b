"""End-of-episode records of the planar family: the vertical family's, plus the touchdown's
lateral state and one flag per success criterion."""

from __future__ import annotations

import numpy as np

from softland_env.planar import transition as tr
from softland_env.planar.params import PlanarParams

#: The float record keys, in the order of :func:`record_blocks`'s rows. Units: m/s, kg, s, m, m,
#: s, then lateral_speed [m/s], miss_distance [m], tilt [deg], pitch_rate [deg/s] (magnitudes at
#: touchdown, NaN if not landed) and rcs_impulse [N s].
RECORD_FLOAT_KEYS = (
    "landing_speed",
    "fuel_used",
    "touchdown_time",
    "stop_altitude",
    "ignition_altitude",
    "burn_time",
    "lateral_speed",
    "miss_distance",
    "tilt",
    "pitch_rate",
    "rcs_impulse",
)
#: The flags: success (every criterion), the vertical family's ``engine_stopped_above_ground``,
#: then one per criterion (each False if not landed).
RECORD_BOOL_KEYS = (
    "is_success",
    "engine_stopped_above_ground",
    "soft_vertical",
    "soft_lateral",
    "on_pad",
    "upright",
    "steady",
)
#: What each criterion flag means (the setting it compares with).
CRITERIA = {
    "soft_vertical": "vertical speed <= soft_landing_speed",
    "soft_lateral": "|vx| <= max_lateral_speed",
    "on_pad": "|x| <= pad_radius",
    "upright": "|tilt| <= max_tilt",
    "steady": "|pitch rate| <= max_pitch_rate",
}
_RECORD_STATE_COLUMNS = np.array(
    [
        tr.S_LANDING_SPEED,
        tr.S_FUEL_USED,
        tr.S_TIME,
        tr.S_STOP_ALTITUDE,
        tr.S_IGNITION_ALTITUDE,
        tr.S_BURN_TIME,
        tr.S_LANDING_LATERAL_SPEED,
        tr.S_LANDING_MISS,
        tr.S_LANDING_TILT,
        tr.S_LANDING_PITCH_RATE,
        tr.S_RCS_IMPULSE,
    ]
)


def record_blocks(
    state: np.ndarray,
    params: PlanarParams,
    soft_landing_speed: np.ndarray | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """End-of-episode records of state rows (m, width) as ``(floats, flags)``.

    ``floats`` (11, m) in :data:`RECORD_FLOAT_KEYS` order; ``flags`` (7, m) in
    :data:`RECORD_BOOL_KEYS` order. The criteria are ``params``'s; ``soft_landing_speed`` (one per
    row, or one for all) overrides ``params.soft_landing_speed`` (a front end's per-env setting).
    """
    state = np.atleast_2d(state)
    floats = state[:, _RECORD_STATE_COLUMNS].T.copy()
    speed, stop, ignition = floats[0], floats[3], floats[4]
    landed = speed >= 0.0
    soft = params.soft_landing_speed if soft_landing_speed is None else soft_landing_speed
    flags = np.zeros((len(RECORD_BOOL_KEYS), state.shape[0]), dtype=np.bool_)
    np.logical_and(landed, speed <= soft, out=flags[2])
    np.logical_and(landed, floats[6] <= params.max_lateral_speed, out=flags[3])
    np.logical_and(landed, floats[7] <= params.pad_radius, out=flags[4])
    np.logical_and(landed, floats[8] <= params.max_tilt, out=flags[5])
    np.logical_and(landed, floats[9] <= params.max_pitch_rate, out=flags[6])
    np.logical_and.reduce(flags[2:], axis=0, out=flags[0])
    np.greater(stop, 0.0, out=flags[1])
    not_landed = ~landed
    for row in (0, 2, 6, 7, 8, 9):
        floats[row, not_landed] = np.nan
    floats[3, stop < 0.0] = np.nan
    floats[4, ignition < 0.0] = np.nan
    return floats, flags


def episode_records(state: np.ndarray, params: PlanarParams) -> dict[str, np.ndarray]:
    """:func:`record_blocks` as a dict of arrays, one entry per row."""
    floats, flags = record_blocks(state, params)
    out = dict(zip(RECORD_FLOAT_KEYS, floats, strict=True))
    out.update(zip(RECORD_BOOL_KEYS, flags, strict=True))
    return out


def episode_record(state: np.ndarray, params: PlanarParams) -> dict[str, float | bool]:
    """The records of one state row as plain Python values."""
    floats, flags = record_blocks(state.reshape(1, -1), params)
    out: dict[str, float | bool] = {
        k: float(v[0]) for k, v in zip(RECORD_FLOAT_KEYS, floats, strict=True)
    }
    out.update({k: bool(v[0]) for k, v in zip(RECORD_BOOL_KEYS, flags, strict=True)})
    return out


__all__ = [
    "CRITERIA",
    "RECORD_BOOL_KEYS",
    "RECORD_FLOAT_KEYS",
    "episode_record",
    "episode_records",
    "record_blocks",
]
