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

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from softland_env.config import SCENARIO_KEYS, validate_dispersion
from softland_env.settings import Settings, kernel_fields, kernel_layout, setting, slot_in


@dataclass(frozen=True)
class StageSettings(Settings):
    """The study's stage, its engine, the episode, the reward, the engine's dynamics and the
    sensors: the settings every family of SoftLanding envs has, with the same names and defaults.
    SI units; each field's unit is in ``dataclasses.fields(cls)[i].metadata["unit"]``."""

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

    @property
    def sensor_noisy(self) -> bool:
        """Whether any sensor has noise."""
        return (self.altimeter_noise + self.velocimeter_noise + self.accelerometer_noise) > 0

    @property
    def noisy(self) -> bool:
        """Whether each episode draws a key for its counter-based noise (after its scenario)."""
        return self.sensor_noisy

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


@dataclass(frozen=True)
class EnvParams(StageSettings):
    """Every setting of a SoftLanding env: :class:`StageSettings` (the stage, the episode, the
    reward, the engine's dynamics, the sensors), then the dispersion.

    SI units; each field's unit is in ``dataclasses.fields(EnvParams)[i].metadata["unit"]`` and in
    the env's Arguments table. Frozen and hashable; :meth:`replace` gives a validated copy.
    """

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

    _scenario_keys = SCENARIO_KEYS
    _validate_dispersion = staticmethod(validate_dispersion)


#: The settings the kernels read, in their slot order, then values derived from them.
KERNEL_FIELDS: tuple[str, ...] = kernel_fields(EnvParams)
# Reciprocals: multiplications were cheaper than divisions in the observation (a third of a row).
#: Values derived from the stage's settings that every family's kernels read.
STAGE_DERIVED: dict[str, Callable[[Any], float]] = {
    "inv_altitude_scale": lambda p: 1.0 / p.initial_altitude,
    "inv_max_flow": lambda p: 1.0 / p.max_flow,
    "inv_max_ignitions": lambda p: 1.0 / p.max_ignitions,
    "drag_area": lambda p: p.drag_area,
    "sensor_delay_cycles": lambda p: p.sensor_delay_cycles,
    "measured": lambda p: float(p.measured),
    "engine_dynamics": lambda p: float(p.engine_dynamics),
}
DERIVED: dict[str, Callable[[Any], float]] = STAGE_DERIVED
KERNEL_LAYOUT: tuple[str, ...] = kernel_layout(EnvParams, DERIVED)
N_CFG = len(KERNEL_LAYOUT)


def slot(name: str) -> int:
    """Index of a setting (or derived value) in :meth:`EnvParams.kernel_vector`."""
    return slot_in(KERNEL_LAYOUT, name)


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
