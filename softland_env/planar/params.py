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
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from softland_env.params import STAGE_DERIVED, StageSettings
from softland_env.planar.scenario import SCENARIO_KEYS, validate_dispersion
from softland_env.settings import CHECK_WORDS as _VERTICAL_CHECK_WORDS
from softland_env.settings import CHECKS as _VERTICAL_CHECKS
from softland_env.settings import kernel_fields, kernel_layout, setting, slot_in

_CHECKS: dict[str, Callable[[Any], bool]] = {
    **_VERTICAL_CHECKS,
    "angle": lambda x: 0 < x < 90,
}
_CHECK_WORDS = {**_VERTICAL_CHECK_WORDS, "angle": "an angle in (0, 90) degrees"}

#: Length of the stage [m] (Falcon 9 first stage without interstage, ~41 m; rounded), used only to
#: justify the defaults below.
STAGE_LENGTH = 40.0


@dataclass(frozen=True)
class PlanarParams(StageSettings):
    """Every setting of a SoftLandingPlanar env. SI units except angles (degrees, as named).

    The first fields are :class:`~softland_env.params.StageSettings`' (the stage, the episode, the
    reward, the engine's dynamics, the sensors: the vertical family's, same names and defaults;
    here ``velocimeter_noise`` applies to both velocity components and ``accelerometer_noise`` to
    the axial accelerometer); the rest is the planar family's own. Frozen and hashable;
    :meth:`replace` gives a validated copy.
    """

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

    _scenario_keys = SCENARIO_KEYS
    _validate_dispersion = staticmethod(validate_dispersion)
    _checks = _CHECKS
    _check_words = _CHECK_WORDS

    @staticmethod
    def slot(name: str) -> int:
        """Index of a setting (or derived value) in :meth:`kernel_vector` (:func:`slot`)."""
        return slot(name)

    # -- derived values --------------------------------------------------------------------------

    @property
    def normal_area(self) -> float:
        """C_N_alpha * S / 2 [m^2/rad] at the design density."""
        return 0.5 * self.normal_force_slope * self.reference_area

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


#: The settings the kernels read, in their slot order, then values derived from them.
KERNEL_FIELDS: tuple[str, ...] = kernel_fields(PlanarParams)
_DEG = math.pi / 180.0
DERIVED: dict[str, Callable[[Any], float]] = {
    **STAGE_DERIVED,
    "normal_area": lambda p: p.normal_area,
    "gimbal_limit_rad": lambda p: p.gimbal_limit * _DEG,
    "gimbal_rate_rad": lambda p: p.gimbal_rate_limit * _DEG,
    "attitude_noise_rad": lambda p: p.attitude_noise * _DEG,
    "pitch_rate_noise_rad": lambda p: p.pitch_rate_noise * _DEG,
}
KERNEL_LAYOUT: tuple[str, ...] = kernel_layout(PlanarParams, DERIVED)
N_CFG = len(KERNEL_LAYOUT)


def slot(name: str) -> int:
    """Index of a setting (or derived value) in :meth:`PlanarParams.kernel_vector`."""
    return slot_in(KERNEL_LAYOUT, name)


__all__ = [
    "DERIVED",
    "KERNEL_FIELDS",
    "KERNEL_LAYOUT",
    "N_CFG",
    "PlanarParams",
    "STAGE_LENGTH",
    "slot",
]
