"""The settings of the planar family: :class:`PlanarParams`, frozen and validated once.

Built like :class:`softland_env.params.EnvParams`: every vertical setting with the same name and
default, then the planar ones (attitude, gimbal, cold-gas thrusters, aerodynamics off the axis,
wind and gusts, the touchdown criteria and their reward weights). Each field's metadata holds its
unit, its check and a doc line with the value's source (or "engineering guess"); a bad value raises
``ValueError`` naming the field. The compiled kernels read the numeric settings from
:meth:`PlanarParams.kernel_vector`, whose layout (:data:`KERNEL_LAYOUT`) is generated from the
fields; :func:`slot` gives a setting's index.

The stage near landing is a Falcon-9-like first stage: ~40 m long, 3.7 m across, 20 t at the
start of the leg (the vertical family's figures).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from softland_env.params import _CHECK_WORDS as _VERTICAL_CHECK_WORDS
from softland_env.params import _CHECKS as _VERTICAL_CHECKS
from softland_env.params import setting
from softland_env.planar.scenario import SCENARIO_KEYS, validate_dispersion

_CHECKS: dict[str, Callable[[Any], bool]] = {
    **_VERTICAL_CHECKS,
    "angle": lambda x: 0 < x < 90,
}
_CHECK_WORDS = {**_VERTICAL_CHECK_WORDS, "angle": "an angle in (0, 90) degrees"}

#: Length of the stage [m] (Falcon 9 first stage without interstage, ~41 m; rounded), used only to
#: justify the defaults below.
STAGE_LENGTH = 40.0


@dataclass(frozen=True)
class PlanarParams:
    """Every setting of a SoftLandingPlanar env. SI units except angles (degrees, as named).

    The first block is :class:`~softland_env.params.EnvParams` field for field (same names, same
    defaults); the rest is the planar family's own. Frozen and hashable; :meth:`replace` gives a
    validated copy.
    """

    # -- the stage, its engine and the simulation (as SoftLanding-v0) -------------------------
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
        2.0, "m/s", "vertical touchdown speed at or below which a touchdown is soft", kernel=False
    )
    # -- the reward (v0's terms) -------------------------------------------------------------
    fuel_penalty: float = setting(
        1.0 / 500.0, "1/kg", "reward per kg of fuel (subtracted)", "finite"
    )
    soft_landing_bonus: float = setting(10.0, "-", "reward of a zero-speed touchdown", "finite")
    bonus_speed_scale: float = setting(2.0, "m/s", "decay of the bonus with landing speed")
    impact_penalty: float = setting(
        0.1, "s/m", "reward per m/s of vertical landing speed (subtracted)", "finite"
    )
    shaping_weight: float = setting(
        0.1, "s/m", "weight of the potential-based shaping (0: none)", "finite"
    )
    # -- engine dynamics (0 as in the study) -------------------------------------------------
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
    # -- sensors (perfect by default) --------------------------------------------------------
    altimeter_noise: float = setting(
        0.0, "m", "sigma of the white noise on the measured altitude", "non_negative"
    )
    velocimeter_noise: float = setting(
        0.0, "m/s", "sigma of the white noise on each measured velocity component", "non_negative"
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
    # -- the planar stage ----------------------------------------------------------------------
    pitch_inertia: float = setting(
        2.7e6,
        "kg m^2",
        "moment of inertia about the pitch axis, held constant; m L^2 / 12 of a uniform 40 m, "
        "20 t rod (engineering guess: 2.67e6)",
    )
    engine_arm: float = setting(
        15.0,
        "m",
        "gimbal point behind the centre of mass, along the axis (engineering guess: the engines "
        "and the last propellant sit low, so the c.o.m. is ~15 m up a 40 m stage)",
    )
    cp_offset: float = setting(
        5.0,
        "m",
        "centre of pressure from the centre of mass, positive toward the nose; > 0 is statically "
        "stable falling engine-first (engineering guess: crossflow force of a uniform cylinder "
        "acts at mid-length, 20 m up, 5 m above the c.o.m.; grid fins, not modelled, add more)",
        "finite",
    )
    normal_force_slope: float = setting(
        2.0,
        "1/rad",
        "C_N_alpha, normal-force coefficient per rad of angle of attack on S, added to the "
        "drag's own component across the axis (slender-body theory: 2 per rad)",
        "non_negative",
    )
    gimbal_limit: float = setting(
        5.0,
        "deg",
        "largest gimbal deflection of the thrust from the axis (Merlin-class gimbal, as PyFlyt's "
        "Falcon-9 rocket: 5 deg)",
        "angle",
    )
    gimbal_rate_limit: float = setting(
        15.0,
        "deg/s",
        "fastest gimbal slew (engineering guess: 10-20 deg/s for a large hydraulic actuator; "
        "rocket-recycling uses 30 deg/s)",
    )
    rcs_torque: float = setting(
        2.5e4,
        "N m",
        "pitch torque of the cold-gas thrusters at full command (engineering guess: ~1 kN of "
        "nitrogen thrust at rcs_arm; at 5e4 the cascade guidance lands 99.8 % at x1, see "
        "docs/physics.md)",
        "non_negative",
    )
    rcs_arm: float = setting(
        25.0,
        "m",
        "distance of the cold-gas thrusters from the c.o.m.: their impulse is |torque| / arm "
        "integrated (engineering guess: at the top of a 40 m stage, c.o.m. at 15 m)",
    )
    # -- wind and gusts --------------------------------------------------------------------
    wind_speed: float = setting(
        0.0,
        "m/s",
        "mean steady horizontal wind over the leg, positive toward +x (each episode adds its "
        "drawn 'wind'); 0: the scenario's dispersion carries the wind",
        "finite",
    )
    gust_intensity: float = setting(
        0.77,
        "m/s",
        "Dryden low-altitude vertical gust intensity sigma_w = 0.1 W20 (MIL-F-8785C light "
        "turbulence, W20 = 15 kt); the horizontal sigma_u follows from it by altitude; 0: none",
        "non_negative",
    )
    # -- the touchdown criteria ------------------------------------------------------------
    pad_radius: float = setting(
        10.0, "m", "touchdown within this distance of the pad centre is on the pad", kernel=False
    )
    max_lateral_speed: float = setting(
        1.0, "m/s", "largest horizontal speed of a successful touchdown", kernel=False
    )
    max_tilt: float = setting(
        5.0, "deg", "largest tilt from vertical of a successful touchdown", "angle", kernel=False
    )
    max_pitch_rate: float = setting(
        5.0, "deg/s", "largest pitch rate of a successful touchdown", kernel=False
    )
    # -- the touchdown penalties (each 1 at its criterion's limit: a tenth of the bonus) --------
    miss_penalty: float = setting(
        0.1, "1/m", "reward per m of miss distance at touchdown (subtracted)", "finite"
    )
    lateral_speed_penalty: float = setting(
        1.0, "s/m", "reward per m/s of horizontal speed at touchdown (subtracted)", "finite"
    )
    tilt_penalty: float = setting(
        0.2, "1/deg", "reward per deg of tilt at touchdown (subtracted)", "finite"
    )
    pitch_rate_penalty: float = setting(
        0.2, "s/deg", "reward per deg/s of pitch rate at touchdown (subtracted)", "finite"
    )
    # -- planar sensors (perfect by default) --------------------------------------------------
    position_noise: float = setting(
        0.0, "m", "sigma of the white noise on the measured horizontal position", "non_negative"
    )
    attitude_noise: float = setting(
        0.0, "deg", "sigma of the white noise on the measured tilt", "non_negative"
    )
    pitch_rate_noise: float = setting(
        0.0, "deg/s", "sigma of the white noise on the measured pitch rate", "non_negative"
    )
    # -- the dispersion (read when an episode's scenario is drawn) ----------------------------
    dispersion: Any = setting(
        None,
        "-",
        "sigma of each scenario variable (default: PLANAR_DISPERSION)",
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
    def from_overrides(cls, overrides: Mapping[str, Any] | None = None) -> PlanarParams:
        """Defaults with some replaced; an unknown name raises ``ValueError`` naming it."""
        return cls().replace(**dict(overrides or {}))

    def replace(self, **changes: Any) -> PlanarParams:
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

    @staticmethod
    def slot(name: str) -> int:
        """Index of a setting (or derived value) in :meth:`kernel_vector` (:func:`slot`)."""
        return slot(name)

    # -- derived values --------------------------------------------------------------------------

    @property
    def drag_area(self) -> float:
        """cx * S / 2 [m^2] at the design values."""
        return 0.5 * self.drag_coefficient * self.reference_area

    @property
    def normal_area(self) -> float:
        """C_N_alpha * S / 2 [m^2/rad] at the design density."""
        return 0.5 * self.normal_force_slope * self.reference_area

    @property
    def sensor_delay_cycles(self) -> int:
        """``sensor_delay`` in cycles."""
        return int(round(self.sensor_delay / self.dt))

    @property
    def sensor_noisy(self) -> bool:
        """Whether any sensor has noise."""
        return (
            self.altimeter_noise
            + self.velocimeter_noise
            + self.accelerometer_noise
            + self.position_noise
            + self.attitude_noise
            + self.pitch_rate_noise
        ) > 0

    @property
    def gusty(self) -> bool:
        """Whether the air has Dryden gusts."""
        return self.gust_intensity > 0

    @property
    def noisy(self) -> bool:
        """Whether each episode draws a key (as the vertical family's noise key, after the
        scenario): for its sensor noise, its gusts, or both (the gusts use a key derived from
        it, so one key per episode serves both)."""
        return self.sensor_noisy or self.gusty

    @property
    def measured(self) -> bool:
        """Whether the observation differs from the truth (noisy or late sensors)."""
        return self.sensor_noisy or self.sensor_delay_cycles > 0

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
        """The effective sigma of each scenario variable: ``dispersion`` times the scale."""
        return validate_dispersion(dict(self.dispersion), self.dispersion_scale)

    def kernel_vector(self) -> np.ndarray:
        """The float64 settings vector the compiled kernels read (layout :data:`KERNEL_LAYOUT`)."""
        values = [float(getattr(self, name)) for name in KERNEL_FIELDS]
        values += [float(derive(self)) for derive in DERIVED.values()]
        return np.array(values, dtype=np.float64)


#: The settings the kernels read, in their slot order, then values derived from them.
KERNEL_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(PlanarParams) if f.metadata["kernel"])
_DEG = math.pi / 180.0
DERIVED: dict[str, Callable[[PlanarParams], float]] = {
    "inv_altitude_scale": lambda p: 1.0 / p.initial_altitude,
    "inv_max_flow": lambda p: 1.0 / p.max_flow,
    "inv_max_ignitions": lambda p: 1.0 / p.max_ignitions,
    "drag_area": lambda p: p.drag_area,
    "normal_area": lambda p: p.normal_area,
    "sensor_delay_cycles": lambda p: p.sensor_delay_cycles,
    "measured": lambda p: float(p.measured),
    "engine_dynamics": lambda p: float(p.engine_dynamics),
    "gimbal_limit_rad": lambda p: p.gimbal_limit * _DEG,
    "gimbal_rate_rad": lambda p: p.gimbal_rate_limit * _DEG,
    "attitude_noise_rad": lambda p: p.attitude_noise * _DEG,
    "pitch_rate_noise_rad": lambda p: p.pitch_rate_noise * _DEG,
}
KERNEL_LAYOUT: tuple[str, ...] = KERNEL_FIELDS + tuple(DERIVED)
N_CFG = len(KERNEL_LAYOUT)


def slot(name: str) -> int:
    """Index of a setting (or derived value) in :meth:`PlanarParams.kernel_vector`."""
    try:
        return KERNEL_LAYOUT.index(name)
    except ValueError:
        raise KeyError(f"{name!r} is not read by the kernels; layout: {KERNEL_LAYOUT}") from None


def make_params(
    params: PlanarParams | Mapping[str, Any] | None = None, **settings: Any
) -> PlanarParams:
    """A :class:`PlanarParams` from one, from a mapping or keyword settings, or both."""
    if params is not None and not isinstance(params, PlanarParams):
        if isinstance(params, Mapping):
            settings = {**dict(params), **settings}
            params = None
        else:
            raise ValueError(
                f"params must be a PlanarParams or a mapping, got {type(params).__name__}"
            )
    base = params or PlanarParams()
    return base.replace(**settings) if settings else base


__all__ = [
    "DERIVED",
    "KERNEL_FIELDS",
    "KERNEL_LAYOUT",
    "N_CFG",
    "PlanarParams",
    "STAGE_LENGTH",
    "make_params",
    "slot",
]
