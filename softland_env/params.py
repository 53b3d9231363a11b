"""The one home of every SoftLanding setting: :class:`EnvParams`, frozen and validated once.

gymnax-style: the env, both vector envs, the harness, the fuel bound and the training code all take
an :class:`EnvParams` (or keyword arguments that build one: ``gym.make("SoftLanding-v0",
max_ignitions=2)``). The compiled kernels read the numeric settings from one float64 vector,
:meth:`EnvParams.kernel_vector`, whose layout (:data:`KERNEL_LAYOUT`) is generated from the
fields, so adding a setting means adding one field here and reading ``cfg[slot("name")]`` in the
kernel.

Each field's metadata holds its unit and its check; :meth:`EnvParams.__post_init__` applies them,
raising ``ValueError`` that names the field.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from softland_env.config import SCENARIO_KEYS, validate_dispersion

_CHECKS: dict[str, Callable[[Any], bool]] = {
    "positive": lambda x: x > 0,
    "non_negative": lambda x: x >= 0,
    "finite": lambda x: True,
}
_CHECK_WORDS = {
    "positive": "a positive finite number",
    "non_negative": "a non-negative finite number",
    "finite": "a finite number",
}


def setting(
    default: Any,
    unit: str,
    doc: str,
    check: str = "positive",
    kernel: bool = True,
    kind: str = "float",
) -> Any:
    """A dataclass field with its unit, its check and whether the kernels read it."""
    return field(
        default=default,
        metadata={"unit": unit, "doc": doc, "check": check, "kernel": kernel, "kind": kind},
    )


@dataclass(frozen=True)
class EnvParams:
    """Every setting of a SoftLanding env: the stage, the episode, the reward, the dispersion.

    SI units; each field's unit is in ``dataclasses.fields(EnvParams)[i].metadata["unit"]`` and in
    the env's Arguments table. Frozen and hashable; :meth:`replace` gives a validated copy.
    """

    # -- the stage, its engine and the simulation --------------------------------------------
    gravity: float = setting(9.81, "m/s^2", "g, Earth's, as the study means")
    exhaust_velocity: float = setting(2766.0, "m/s", "beta, thrust per unit fuel flow")
    drag_coefficient: float = setting(0.8, "-", "cx")
    reference_area: float = setting(
        10.75, "m^2", "S, mid-section area (Falcon 9 first stage; see docs/physics.md)"
    )
    initial_altitude: float = setting(2000.0, "m", "start of the leg; also the altitude scale")
    initial_speed: float = setting(160.0, "m/s", "downward speed at the start", "non_negative")
    initial_mass: float = setting(20000.0, "kg", "mass at the start")
    dry_mass: float = setting(15000.0, "kg", "mass at which the engine starves (burnout)")
    min_flow: float = setting(195.0, "kg/s", "fuel flow at 60 % throttle", "non_negative")
    max_flow: float = setting(325.0, "kg/s", "fuel flow at 100 % throttle")
    design_flow: float = setting(305.0, "kg/s", "flow of the study's design programme")
    dt: float = setting(0.04, "s", "control and measurement cycle")
    substeps: int = setting(
        1, "-", "RK4 steps per cycle (events are located regardless)", kind="int"
    )
    # -- the episode -------------------------------------------------------------------------
    max_ignitions: int = setting(1, "-", "how many times the engine can be lit", kind="int")
    max_time: float = setting(60.0, "s", "time limit (truncation)")
    soft_landing_speed: float = setting(
        2.0, "m/s", "landing speed at or below which a touchdown is a success", kernel=False
    )
    # -- the reward --------------------------------------------------------------------------
    fuel_penalty: float = setting(
        1.0 / 500.0, "1/kg", "reward per kg of fuel (subtracted)", "finite"
    )
    soft_landing_bonus: float = setting(10.0, "-", "reward of a zero-speed touchdown", "finite")
    bonus_speed_scale: float = setting(2.0, "m/s", "decay of the bonus with landing speed")
    impact_penalty: float = setting(
        0.1, "s/m", "reward per m/s of landing speed (subtracted)", "finite"
    )
    shaping_weight: float = setting(
        0.1, "s/m", "weight of the potential-based shaping (0: none)", "finite"
    )
    # -- engine dynamics (SoftLandingHard-v0; 0 in the study) --------------------------------
    ignition_delay: float = setting(
        0.0,
        "s",
        "thrust onset this long after the start of the cycle the engine is lit in",
        "non_negative",
    )
    engine_time_constant: float = setting(
        0.0,
        "s",
        "first-order lag of the flow after onset, dq/dt = (q_cmd - q) / tau",
        "non_negative",
    )
    # -- sensors (SoftLandingHard-v0; perfect in the study) -----------------------------------
    altimeter_noise: float = setting(
        0.0, "m", "sigma of the white noise on the measured altitude", "non_negative"
    )
    velocimeter_noise: float = setting(
        0.0, "m/s", "sigma of the white noise on the measured speed", "non_negative"
    )
    accelerometer_noise: float = setting(
        0.0, "m/s^2", "sigma of the white noise on the accelerometer", "non_negative"
    )
    sensor_delay: float = setting(
        0.0,
        "s",
        "age of the measurements in the observation (a multiple of dt)",
        "non_negative",
        kernel=False,
    )
    # -- the dispersion (read when an episode's scenario is drawn) ----------------------------
    dispersion: Any = setting(
        None,
        "-",
        "sigma of each relative deviation (default: the study's)",
        kernel=False,
        kind="dispersion",
    )
    dispersion_scale: float = setting(
        1.0,
        "-",
        "factor on every sigma: 0 for none, 2 for robustness",
        "non_negative",
        kernel=False,
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            kind = f.metadata["kind"]
            value = getattr(self, f.name)
            if kind == "dispersion":
                # Stored as a tuple of (variable, sigma) pairs in SCENARIO_KEYS order: hashable.
                if value is not None and not isinstance(value, (Mapping, tuple)):
                    raise ValueError(f"dispersion must be a mapping of sigmas, got {value!r}")
                given = dict(value) if value is not None else None
                sigma = validate_dispersion(given, 1.0)
                object.__setattr__(self, f.name, tuple((k, sigma[k]) for k in SCENARIO_KEYS))
                continue
            if kind == "int":
                if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
                    raise ValueError(f"{f.name} must be an integer >= 1, got {value!r}")
                object.__setattr__(self, f.name, int(value))
                continue
            check = f.metadata["check"]
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or not math.isfinite(value)
                or not _CHECKS[check](value)
            ):
                raise ValueError(f"{f.name} must be {_CHECK_WORDS[check]}, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.dry_mass >= self.initial_mass:
            raise ValueError(
                f"dry_mass ({self.dry_mass}) must be below initial_mass ({self.initial_mass})"
            )
        if self.min_flow > self.max_flow:
            raise ValueError(
                f"min_flow ({self.min_flow}) must not exceed max_flow ({self.max_flow})"
            )
        cycles = self.sensor_delay / self.dt
        if abs(cycles - round(cycles)) > 1e-9 * max(1.0, cycles):
            raise ValueError(
                f"sensor_delay must be a multiple of dt ({self.dt} s), got {self.sensor_delay!r}"
            )

    # -- construction ----------------------------------------------------------------------------

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, Any] | None = None) -> EnvParams:
        """Design values with some replaced; an unknown name raises ``ValueError`` naming it."""
        return cls().replace(**dict(overrides or {}))

    def replace(self, **changes: Any) -> EnvParams:
        """A validated copy with some settings changed; unknown names raise ``ValueError``."""
        known = self.field_names()
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ValueError(f"unknown setting(s) {unknown}; known: {sorted(known)}")
        dispersion = changes.get("dispersion")
        if isinstance(dispersion, Mapping):  # a partial dict changes only the sigmas it names
            changes["dispersion"] = {**dict(self.dispersion), **dict(dispersion)}
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["dispersion"] = dict(self.dispersion)
        return out

    # -- derived values --------------------------------------------------------------------------

    @property
    def drag_area(self) -> float:
        """cx * S / 2 [m^2] at the design values."""
        return 0.5 * self.drag_coefficient * self.reference_area

    @property
    def sensor_delay_cycles(self) -> int:
        """``sensor_delay`` in cycles."""
        return int(round(self.sensor_delay / self.dt))

    @property
    def noisy(self) -> bool:
        """Whether any sensor has noise (each episode then draws a noise key)."""
        return (self.altimeter_noise + self.velocimeter_noise + self.accelerometer_noise) > 0

    @property
    def measured(self) -> bool:
        """Whether the observation differs from the truth (noisy or late sensors)."""
        return self.noisy or self.sensor_delay_cycles > 0

    @property
    def engine_dynamics(self) -> bool:
        """Whether the engine can have an ignition delay or a lag in some episode."""
        sigma = self.sigma
        return (
            self.ignition_delay > 0
            or self.engine_time_constant > 0
            or sigma["ignition_delay"] > 0
            or sigma["engine_time_constant"] > 0
        )

    @property
    def sigma(self) -> dict[str, float]:
        """The effective sigma of each relative deviation: ``dispersion`` times the scale."""
        return validate_dispersion(dict(self.dispersion), self.dispersion_scale)

    def kernel_vector(self) -> np.ndarray:
        """The float64 settings vector the compiled kernels read (layout :data:`KERNEL_LAYOUT`)."""
        values = [float(getattr(self, name)) for name in KERNEL_FIELDS]
        values += [float(derive(self)) for derive in DERIVED.values()]
        return np.array(values, dtype=np.float64)


#: The settings the kernels read, in their slot order, then values derived from them.
KERNEL_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EnvParams) if f.metadata["kernel"])
# Reciprocals: multiplications were cheaper than divisions in the observation (a third of a row).
DERIVED: dict[str, Callable[[EnvParams], float]] = {
    "inv_altitude_scale": lambda p: 1.0 / p.initial_altitude,
    "inv_max_flow": lambda p: 1.0 / p.max_flow,
    "inv_max_ignitions": lambda p: 1.0 / p.max_ignitions,
    "drag_area": lambda p: p.drag_area,
    "sensor_delay_cycles": lambda p: p.sensor_delay_cycles,
    "measured": lambda p: float(p.measured),
    "engine_dynamics": lambda p: float(p.engine_dynamics),
}
KERNEL_LAYOUT: tuple[str, ...] = KERNEL_FIELDS + tuple(DERIVED)
N_CFG = len(KERNEL_LAYOUT)


def slot(name: str) -> int:
    """Index of a setting (or derived value) in :meth:`EnvParams.kernel_vector`."""
    try:
        return KERNEL_LAYOUT.index(name)
    except ValueError:
        raise KeyError(f"{name!r} is not read by the kernels; layout: {KERNEL_LAYOUT}") from None


#: SoftLandingHard-v0's settings: the study's stage with an engine that starts late and lags, and
#: imperfect sensors. Why each value: the env's docstring and docs/physics.md.
HARD_PARAMS = EnvParams(
    ignition_delay=0.3,
    engine_time_constant=0.15,
    altimeter_noise=0.1,
    velocimeter_noise=0.1,
    accelerometer_noise=0.1,
    sensor_delay=0.04,
    dispersion={"ignition_delay": 0.08, "engine_time_constant": 0.08},
)

__all__ = [
    "DERIVED",
    "EnvParams",
    "HARD_PARAMS",
    "KERNEL_FIELDS",
    "KERNEL_LAYOUT",
    "N_CFG",
    "slot",
]
