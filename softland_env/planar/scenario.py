"""Scenarios of the planar landing: the vertical family's seven relative deviations plus the
initial lateral state, the initial attitude and the mean wind, as absolute values.

A scenario is a mapping of :data:`SCENARIO_KEYS` (missing keys mean 0). The first seven are
relative deviations from the settings, exactly as in :mod:`softland_env.config`; the last five are
absolute values in the units of :data:`SCENARIO_UNITS` (the mean wind is added to the
``wind_speed`` setting). :func:`softland_env.planar.transition.episode_values` turns a scenario
into the physical values of one episode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from softland_env.config import SCENARIO_KEYS as VERTICAL_KEYS
from softland_env.config import STUDY_DISPERSION

#: The planar variables, absolute values (not relative deviations).
PLANAR_KEYS: tuple[str, ...] = ("x0", "vx0", "tilt0", "pitch_rate0", "wind")
#: Every dispersed variable, in the order they are drawn: the vertical family's seven, then the
#: planar five.
SCENARIO_KEYS: tuple[str, ...] = VERTICAL_KEYS + PLANAR_KEYS
N_SCENARIO = len(SCENARIO_KEYS)
#: Unit of each scenario value ("-": a relative deviation).
SCENARIO_UNITS: dict[str, str] = {
    **dict.fromkeys(VERTICAL_KEYS, "-"),
    "x0": "m",
    "vx0": "m/s",
    "tilt0": "deg",
    "pitch_rate0": "deg/s",
    "wind": "m/s",
}

#: One standard deviation of each variable (draws are truncated at 4 sigma, as in the study).
#:
#: The first seven are the study's (the engine's two are 0, as in SoftLanding-v0). The planar ones
#: are chosen so that nearly every x1 scenario can still be landed on the pad. Measured with this
#: model (docs/physics.md, "Divert budget"): the burn can remove about 15 m of offset
#: with a +-5 deg thrust tilt (21 m at +-8 deg), and body lift in the coast about 10 m more (the
#: thrusters can hold only ~2 deg of tilt against the restoring aerodynamic moment). Uncorrected,
#: 1 sigma of each variable leaves at ignition (x + 2.6 s * vx, the offset the burn must remove):
#: x0 10 m -> 10 m, vx0 1 m/s -> 9 m, wind 2.5 m/s -> 6 m, tilt0 1 deg and pitch_rate0 0.5 deg/s
#: -> 1-2 m, light gusts -> 1.3 m: 15 m in all, as much as the burn can remove. A reference with
#: x0 sigma 30 m and wind sigma 5 m/s gave 35-40 m. The sigmas below give ~9 m at ignition (so
#: 2.5-3 sigma, ~25 m, is within the burn plus the coast):
#:
#: - ``x0`` 5 m: the stage has already been steered to the pad by the boostback and entry
#:   guidance above 2000 m; the hand-over error at 2 km (engineering guess).
#: - ``vx0`` 0.5 m/s: residual cross-range speed of a stage falling at 160 m/s (0.18 deg of
#:   flight-path angle; engineering guess). It counts double: 9 s of coast turn it into 4.5 m.
#: - ``tilt0`` 1 deg, ``pitch_rate0`` 0.5 deg/s: what the descent's attitude loop leaves at
#:   hand-over (engineering guess); each moves the stage by only 1-2 m.
#: - ``wind`` 2 m/s: the mean wind over the leg varies by about 4 kt (1 sigma) around the
#:   ``wind_speed`` setting; 4 sigma is 8 m/s, of the order of landing wind limits.
PLANAR_DISPERSION: dict[str, float] = {
    **STUDY_DISPERSION,
    "x0": 5.0,
    "vx0": 0.5,
    "tilt0": 1.0,
    "pitch_rate0": 0.5,
    "wind": 2.0,
}


def validate_dispersion(
    dispersion: Mapping[str, float] | None, dispersion_scale: float = 1.0
) -> dict[str, float]:
    """The effective sigma of each variable: ``dispersion`` (default :data:`PLANAR_DISPERSION`,
    partial mappings fill the rest from it) times ``dispersion_scale``."""
    if (
        isinstance(dispersion_scale, bool)
        or not isinstance(dispersion_scale, (int, float))
        or not math.isfinite(dispersion_scale)
    ):
        raise ValueError(f"dispersion_scale must be a finite number, got {dispersion_scale!r}")
    if dispersion_scale < 0:
        raise ValueError(f"dispersion_scale must be >= 0, got {dispersion_scale}")
    base = dict(PLANAR_DISPERSION)
    if dispersion is not None:
        if not isinstance(dispersion, Mapping):
            raise ValueError(f"dispersion must be a mapping of sigmas, got {dispersion!r}")
        unknown = sorted(set(dispersion) - set(SCENARIO_KEYS))
        if unknown:
            raise ValueError(
                f"dispersion: unknown variable(s) {unknown}; known: {list(SCENARIO_KEYS)}"
            )
        base.update(dispersion)
    sigma = {}
    for key in SCENARIO_KEYS:
        value = base[key]
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or value < 0
        ):
            raise ValueError(f"dispersion[{key!r}] must be a finite number >= 0, got {value!r}")
        sigma[key] = float(value) * float(dispersion_scale)
    return sigma


def validate_scenario(scenario: Mapping[str, float]) -> dict[str, float]:
    """A complete scenario dict from a partial one (missing keys 0); unknown keys, non-numbers,
    non-finite values and relative deviations <= -1 raise ``ValueError`` naming the key."""
    if not isinstance(scenario, Mapping):
        raise ValueError(f"scenario must be a mapping of {list(SCENARIO_KEYS)}, got {scenario!r}")
    unknown = sorted(set(scenario) - set(SCENARIO_KEYS))
    if unknown:
        raise ValueError(f"scenario: unknown key(s) {unknown}; known: {list(SCENARIO_KEYS)}")
    out = {}
    for key in SCENARIO_KEYS:
        value = scenario.get(key, 0.0)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"scenario[{key!r}] must be a number, got {value!r}") from None
        if not math.isfinite(value):
            raise ValueError(f"scenario[{key!r}] must be finite, got {value!r}")
        if key in VERTICAL_KEYS and value <= -1.0:
            raise ValueError(f"scenario[{key!r}] must be > -1 (a relative deviation), got {value}")
        out[key] = value
    return out


__all__ = [
    "N_SCENARIO",
    "PLANAR_DISPERSION",
    "PLANAR_KEYS",
    "SCENARIO_KEYS",
    "SCENARIO_UNITS",
    "validate_dispersion",
    "validate_scenario",
]
