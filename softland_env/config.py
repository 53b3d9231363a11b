"""Physical parameters, dispersions and scenarios of the SoftLanding problem (SI units).

A *scenario* is one draw of the study's five random deviations, each a relative deviation from the
design value: ``{"mass": -0.05, "speed": -0.05, "cx": 0.05, "density": 0.05, "beta": 0.01}``
(missing keys mean 0). :class:`StageParameters` turns a scenario into the physical values of one
episode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np

#: The five dispersed variables, in the order they are drawn.
SCENARIO_KEYS: tuple[str, ...] = ("mass", "speed", "cx", "density", "beta")

#: The study's dispersion: one standard deviation of each relative deviation (+-5 % and +-1 % are
#: +-4 sigma).
STUDY_DISPERSION: dict[str, float] = {
    "mass": 0.0125,
    "speed": 0.0125,
    "cx": 0.0125,
    "density": 0.0125,
    "beta": 0.0025,
}

#: Draws are truncated at this many standard deviations, as in the study.
TRUNCATION_SIGMAS = 4.0


@dataclass(frozen=True)
class StageParameters:
    """Design values of the stage, its engine and the simulation.

    Parameters
    ----------
    gravity:
        g [m/s^2]. Earth's, as the study means.
    exhaust_velocity:
        beta [m/s], thrust per unit fuel flow: thrust = beta * flow.
    drag_coefficient:
        cx [-].
    reference_area:
        S [m^2], the mid-section area. The study does not print it; 10.75 m^2 is a Falcon 9 first
        stage (3.7 m across) and reproduces the study's printed free-fall speed at its printed
        ignition height (183.67 vs 183.82 m/s; see docs/physics.md).
    initial_altitude, initial_speed, initial_mass:
        start of the leg [m], [m/s, downward], [kg].
    dry_mass:
        mass [kg] at which the engine starves (the study never reaches it; it bounds fuel use when
        several ignitions are allowed).
    min_flow, max_flow:
        fuel flow [kg/s] at 60 % and 100 % throttle.
    design_flow:
        flow [kg/s] of the study's design programme (leaves room for corrections).
    dt:
        control and measurement cycle [s].
    substeps:
        RK4 steps per cycle (events are located inside each one regardless).
    """

    gravity: float = 9.81
    exhaust_velocity: float = 2766.0
    drag_coefficient: float = 0.8
    reference_area: float = 10.75
    initial_altitude: float = 2000.0
    initial_speed: float = 160.0
    initial_mass: float = 20000.0
    dry_mass: float = 15000.0
    min_flow: float = 195.0
    max_flow: float = 325.0
    design_flow: float = 305.0
    dt: float = 0.04
    substeps: int = 1

    def __post_init__(self) -> None:
        positive = (
            "gravity",
            "exhaust_velocity",
            "drag_coefficient",
            "reference_area",
            "initial_altitude",
            "initial_mass",
            "dry_mass",
            "max_flow",
            "design_flow",
            "dt",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("initial_speed", "min_flow"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        if self.dry_mass >= self.initial_mass:
            raise ValueError(
                f"dry_mass ({self.dry_mass}) must be below initial_mass ({self.initial_mass})"
            )
        if self.min_flow > self.max_flow:
            raise ValueError(f"min_flow ({self.min_flow}) must not exceed max_flow ({self.max_flow})")

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, float] | None) -> StageParameters:
        """Design values with some replaced; an unknown name raises ``ValueError`` naming it."""
        overrides = dict(overrides or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(
                f"unknown stage parameter(s) {unknown}; known: {sorted(known)}"
            )
        return cls(**overrides)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @property
    def drag_area(self) -> float:
        """cx * S / 2 [m^2] at the design values."""
        return 0.5 * self.drag_coefficient * self.reference_area

    def episode_values(self, scenario: Mapping[str, float]) -> dict[str, float]:
        """Physical values of one episode from a (validated) scenario."""
        s = validate_scenario(scenario)
        return {
            "initial_mass": self.initial_mass * (1.0 + s["mass"]),
            "initial_speed": self.initial_speed * (1.0 + s["speed"]),
            "exhaust_velocity": self.exhaust_velocity * (1.0 + s["beta"]),
            "drag_area": self.drag_area * (1.0 + s["cx"]) * (1.0 + s["density"]),
        }


def validate_dispersion(
    dispersion: Mapping[str, float] | None, dispersion_scale: float = 1.0
) -> dict[str, float]:
    """The effective sigma of each variable: ``dispersion`` (default: the study's) times the scale."""
    if not (isinstance(dispersion_scale, (int, float)) and math.isfinite(dispersion_scale)):
        raise ValueError(f"dispersion_scale must be a finite number, got {dispersion_scale!r}")
    if dispersion_scale < 0:
        raise ValueError(f"dispersion_scale must be >= 0, got {dispersion_scale}")
    base = dict(STUDY_DISPERSION)
    if dispersion is not None:
        unknown = sorted(set(dispersion) - set(SCENARIO_KEYS))
        if unknown:
            raise ValueError(
                f"dispersion: unknown variable(s) {unknown}; known: {list(SCENARIO_KEYS)}"
            )
        base.update(dispersion)
    sigma = {}
    for key in SCENARIO_KEYS:
        value = base[key]
        if not (isinstance(value, (int, float)) and math.isfinite(value)) or value < 0:
            raise ValueError(f"dispersion[{key!r}] must be a finite number >= 0, got {value!r}")
        sigma[key] = float(value) * float(dispersion_scale)
    return sigma


def validate_scenario(scenario: Mapping[str, float]) -> dict[str, float]:
    """A complete scenario dict from a partial one; unknown keys or bad values raise ``ValueError``."""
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
        if not math.isfinite(value) or value <= -1.0:
            raise ValueError(f"scenario[{key!r}] must be finite and > -1, got {value!r}")
        out[key] = value
    return out


def sample_scenarios(
    rng: np.random.Generator, sigma: Mapping[str, float], n: int | None = None
) -> dict[str, float] | list[dict[str, float]]:
    """Draw scenarios: independent normals, truncated at +-4 sigma by redrawing.

    With ``n=None`` one scenario dict is returned, else a list of ``n``. The draws for one scenario
    are made variable by variable in :data:`SCENARIO_KEYS` order, so a list of ``n`` equals ``n``
    single draws from the same generator.
    """
    count = 1 if n is None else int(n)
    out = []
    for _ in range(count):
        scenario = {}
        for key in SCENARIO_KEYS:
            s = sigma[key]
            if s == 0.0:
                scenario[key] = 0.0
                continue
            while True:
                z = rng.standard_normal()
                if abs(z) <= TRUNCATION_SIGMAS:
                    break
            scenario[key] = float(z * s)
        out.append(scenario)
    return out[0] if n is None else out
