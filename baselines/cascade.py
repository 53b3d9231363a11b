"""Cascade guidance for SoftLandingPlanar-v0: the two-phase burn, a lateral loop, an attitude loop.

A classical baseline of the planar family. It reads only the observation (position and speeds,
never the wind or the drawn values) and the settings' DESIGN values (mass, exhaust velocity, drag
and normal areas, inertia, arms, thruster torque, gimbal limit). Gains: :data:`DEFAULT_GAINS`.

**Vertical channel.** The two-phase burn of ``two-phase-guidance`` (:mod:`baselines.guidance`)
on the planar observation: the stopping deceleration ``a_req = v^2 / (2 h)`` (computed from h and
v: the observation's floors h at 1 m), ignition when it reaches ``ignition_margin`` times the net
deceleration of full flow at the design thrust, the minimum flow until it reaches
``switch_margin`` times that of the MEASURED thrust (:func:`baselines.common.two_phase_flow`),
then the flow that holds ``a_req``. Only the thrust's vertical component, ``cos(theta + delta)``
of it, brakes: the flow is divided by it. The drag area per mass is measured in the coast (the
axial accelerometer reads the drag alone), the thrust per unit flow once lit (the accelerometer
less the drag, over ``flow cos(delta)``), as in the vertical guidance.

**Wind.** The horizontal air velocity ``w`` is estimated by least squares with forgetting
(``wind_forgetting`` per cycle) on the model ``dvx/dt = a0 + k_w w``: ``a0`` the thrust's and the
still air's horizontal push (measured thrust and drag, design normal area), ``k_w`` its change
per m/s of wind (``(kappa + normal_area / m cos^2 theta) rho V``), ``dvx/dt`` the change of the
measured vx over a cycle (trapezoid of the model over the two cycles). ``k_w`` weighs the samples:
the estimate is made while the stage is fast (coast and early burn) and then held.

**Lateral loop.** The zero-effort-miss form toward rest on the pad: the wanted horizontal
acceleration ``a_x = -(position_gain e / t^2 + speed_gain vx / t)``, ``e`` the distance beyond
``aim_radius`` from the pad's centre (``sign(x) max(|x| - aim_radius, 0)``: a touchdown anywhere
on the pad succeeds, so the loop does not spend its tilt, late in the burn, on metres that cost
lateral speed at touchdown; new in 0.8.0), ``t`` the predicted time to
touchdown (``2 h / v`` once lit; before, the coast to the predicted ignition altitude
``v^2 / (2 ignition_margin a_full)`` plus that burn) floored at ``min_time_to_go``; in the coast
times ``coast_gain``. Less the air's push on the upright stage, ``-(kappa + normal_area / m) rho V
(vx - w)``, it is asked of the tilt through the phase's lateral force per unit tilt:

- burn: the thrust tilted by theta pushes ``A theta`` (``A`` the measured thrust per mass) and
  the crossflow's normal force pushes back toward the base, ``k_N theta`` with
  ``k_N = normal_area rho V v / m``: ``theta = a_x / (A - k_N)`` (``A - k_N`` floored at A / 4),
  within ``+-max_tilt``, tapered linearly to ``+-final_tilt`` over the last ``taper_time``
  seconds to go;
- coast: falling engine-first, a tilt theta > 0 (nose toward +x) makes the crossflow
  ``u_n = v sin(theta) > 0`` and the normal force, along ``-e = (-cos theta, sin theta)``,
  pushes the stage toward -x, toward its BASE: the opposite sign to the burn,
  ``theta = -a_x / k_N``, within ``+-coast_max_tilt`` (the thrusters hold only 1-2 deg against
  the weathercock moment at 170 m/s). ``lead_time`` seconds before the predicted ignition the
  burn's mapping takes over, so that the stage turns before it lights.

**Attitude loop.** Two nested proportional loops (a PD for small errors): the wanted pitch rate
``q_d = omega / (2 zeta) (theta_d - theta)`` within ``+-max_turn_rate``, the wanted angular
acceleration ``2 zeta omega (q_d - q)`` (``omega = attitude_frequency``,
``zeta = attitude_damping``); the bound on the rate keeps the loop out of the limit cycle that
the gimbal's rate limit drives a plain PD into after a large step. The moment is
``M = I alpha - M_aero`` with the aerodynamic moment fed forward, ``M_aero = -cp_offset (kappa m +
normal_area) rho V u_n`` (``u_n = (vx - w) cos theta + v sin theta``). The thrusters give what
they can throughout (``a[2] = M / rcs_torque``, clipped); while the engine burns the gimbal gives
the rest, ``sin(delta) = -(M - M_rcs) / (engine_arm T)`` (a positive gimbal pitches the nose
toward -x), within the gimbal limit.

The gains are tuned on the VALIDATION scenario set, never the test set
(``python -m baselines.tune_cascade``; docs/baselines.md, "cascade-guidance").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.common import (
    BaselinePolicy,
    air_density,
    check_tuning,
    flow_to_action,
    two_phase_flow,
)
from baselines.guidance import DEFAULT_IGNITION_MARGIN, TWO_PHASE_SWITCH_MARGIN
from softland_env.planar.params import PlanarParams
from softland_env.planar.transition import (
    ACCEL_SCALE,
    FUEL_SCALE,
    LATERAL_SPEED_SCALE,
    PITCH_RATE_SCALE,
    POSITION_SCALE,
    SPEED_SCALE,
)

_DEG = math.pi / 180.0

#: The shipped gains (tuned on the validation set: ``python -m baselines.tune_cascade``).
DEFAULT_GAINS: dict[str, float] = {
    "ignition_margin": DEFAULT_IGNITION_MARGIN,
    "switch_margin": TWO_PHASE_SWITCH_MARGIN,
    "position_gain": 8.8,
    "speed_gain": 4.48,
    "min_time_to_go": 4.1,
    "max_tilt": 6.41,
    "final_tilt": 2.83,
    "taper_time": 1.09,
    "coast_gain": 0.984,
    "coast_max_tilt": 5.42,
    "lead_time": 0.9,
    "attitude_frequency": 3.06,
    "attitude_damping": 0.9,
    "max_turn_rate": 8.8,
    "wind_forgetting": 0.99,
    "wind_feedforward": 1.0,
    "aim_radius": 9.0,
}
#: Each gain's admissible range ``(low, high, low_open)`` for :func:`check_tuning`.
GAIN_RANGES: dict[str, tuple[float, float, bool]] = {
    "ignition_margin": (0.0, 1.0, True),
    "switch_margin": (0.0, 1.0, False),
    "position_gain": (0.0, math.inf, False),
    "speed_gain": (0.0, math.inf, False),
    "min_time_to_go": (0.0, math.inf, True),
    "max_tilt": (0.0, 90.0, True),
    "final_tilt": (0.0, 90.0, False),
    "taper_time": (0.0, math.inf, False),
    "coast_gain": (0.0, math.inf, False),
    "coast_max_tilt": (0.0, 90.0, False),
    "lead_time": (0.0, math.inf, False),
    "attitude_frequency": (0.0, math.inf, True),
    "attitude_damping": (0.0, math.inf, True),
    "max_turn_rate": (0.0, math.inf, True),
    "wind_forgetting": (0.0, 1.0, False),
    "wind_feedforward": (0.0, 1.0, False),
    "aim_radius": (0.0, math.inf, False),
}


@dataclass
class PlanarMeasurements:
    """The planar observation in SI units (arrays over the batch; angles in rad)."""

    x: np.ndarray  # [m], pad at 0
    altitude: np.ndarray  # [m]
    lateral_speed: np.ndarray  # vx [m/s]
    speed: np.ndarray  # v [m/s], downward
    tilt: np.ndarray  # theta [rad], nose toward +x positive
    pitch_rate: np.ndarray  # q [rad/s]
    flow: np.ndarray  # [kg/s], 0 when off
    gimbal: np.ndarray  # delta [rad]
    fuel_used: np.ndarray  # [kg]
    ignitions_left: np.ndarray  # fraction of max_ignitions
    stopping_decel: np.ndarray  # v^2 / (2 max(h, 1 m)) [m/s^2]
    specific_force: np.ndarray  # axial accelerometer, toward the nose [m/s^2]


def decode_planar(obs: np.ndarray, stage: PlanarParams) -> PlanarMeasurements:
    """The observation (N, 13) of SoftLandingPlanar-v0 in SI units (``OBS_NAMES``' scales)."""
    o = np.asarray(obs, dtype=np.float64)
    return PlanarMeasurements(
        x=o[:, 0] * POSITION_SCALE,
        altitude=o[:, 1] * stage.initial_altitude,
        lateral_speed=o[:, 2] * LATERAL_SPEED_SCALE,
        speed=o[:, 3] * SPEED_SCALE,
        tilt=np.arctan2(o[:, 4], o[:, 5]),
        pitch_rate=o[:, 6] * PITCH_RATE_SCALE,
        flow=o[:, 7] * stage.max_flow,
        gimbal=o[:, 8] * stage.gimbal_limit * _DEG,
        fuel_used=o[:, 9] * FUEL_SCALE,
        ignitions_left=o[:, 10],
        stopping_decel=o[:, 11] * ACCEL_SCALE,
        specific_force=o[:, 12] * ACCEL_SCALE,
    )


# Memory columns.
M_LIT = 0  # the engine has been commanded lit
M_KAPPA = 1  # measured drag area per mass [m^2/kg]
M_KAPPA_MASS = 2  # the mass at which kappa was measured [kg]
M_TRACKING = 3  # the two-phase burn's second phase
M_STARTED = 4  # set after the first cycle
M_VX = 5  # the previous cycle's vx [m/s]
M_A0 = 6  # the previous cycle's modelled lateral acceleration in still air [m/s^2]
M_KW = 7  # the previous cycle's lateral acceleration per m/s of air velocity [1/s]
M_S1 = 8  # the wind's least squares: sum of k_w * (measured - modelled)
M_S2 = 9  # and of k_w^2
M_WIND = 10  # estimated horizontal air velocity [m/s]


class CascadeGuidancePolicy(BaselinePolicy):
    """The cascade guidance (see the module docstring), with SB3's ``predict`` over batches:
    the per-episode memory travels as the recurrent ``state``."""

    name = "cascade-guidance"
    memory_size = 11
    lit_memory_slot = M_LIT  # the memory column set once the engine is commanded lit

    def __init__(self, stage: PlanarParams | None = None, **gains: float) -> None:
        """``stage``: the env's settings (only the design values and the action scales are
        read); ``gains``: any of :data:`DEFAULT_GAINS` in place of the shipped value (a bad one
        raises ``ValueError`` naming it)."""
        if stage is not None and not isinstance(stage, PlanarParams):
            raise ValueError(f"stage must be a PlanarParams, got {type(stage).__name__}")
        self.stage = stage or PlanarParams()
        unknown = sorted(set(gains) - set(DEFAULT_GAINS))
        if unknown:
            raise ValueError(f"unknown gain(s) {unknown}; known: {sorted(DEFAULT_GAINS)}")
        merged = {**DEFAULT_GAINS, **gains}
        self.gains = {
            name: check_tuning(name, merged[name], *GAIN_RANGES[name]) for name in DEFAULT_GAINS
        }
        if self.gains["final_tilt"] > self.gains["max_tilt"]:
            raise ValueError(
                f"final_tilt ({self.gains['final_tilt']}) must not exceed max_tilt "
                f"({self.gains['max_tilt']})"
            )
        for name, value in self.gains.items():
            setattr(self, name, value)

    # -- SB3's interface -------------------------------------------------------------------------

    def initial_memory(self, n: int) -> np.ndarray:
        mem = np.zeros((n, self.memory_size))
        s = self.stage
        mem[:, M_KAPPA] = s.drag_area / s.initial_mass
        mem[:, M_KAPPA_MASS] = s.initial_mass
        return mem

    def measurements(self, obs: np.ndarray) -> PlanarMeasurements:
        return decode_planar(obs, self.stage)

    # -- the law ---------------------------------------------------------------------------------

    def aim_error(self, x: np.ndarray) -> np.ndarray:
        """The lateral loop's position error [m]: the distance of ``x`` beyond ``aim_radius``
        from the pad's centre, signed as ``x`` (0 inside)."""
        return np.sign(x) * np.maximum(np.abs(x) - self.aim_radius, 0.0)

    def lateral_command(
        self,
        x: np.ndarray,
        vx: np.ndarray,
        time_to_go: np.ndarray,
        thrust_accel: np.ndarray,
        lift_slope: np.ndarray,
        air_push: np.ndarray,
        burning: np.ndarray,
        max_tilt: np.ndarray | float | None = None,
    ) -> np.ndarray:
        """The lateral loop: the desired tilt [rad] from the position and speed errors.

        The wanted horizontal acceleration ``a_x = -(position_gain x / t^2 + speed_gain vx / t)``
        (``t = max(time_to_go, min_time_to_go)``; times ``coast_gain`` in the coast) less
        ``air_push`` (the air's horizontal push on the upright stage [m/s^2]) is asked of the tilt:
        the thrust per mass ``thrust_accel`` A tilted by theta pushes ``A theta``, the normal force
        pushes back ``lift_slope theta`` (k_N, toward the base). Burning (A > k_N):
        ``theta = (a_x - air_push) / (A - k_N)`` within ``max_tilt`` [rad] (default the gain
        ``max_tilt``); in the coast (A = 0), ``theta = -(a_x - air_push) / k_N`` within
        ``coast_max_tilt``: body lift pushes toward the base, the opposite sign."""
        t = np.maximum(time_to_go, self.min_time_to_go)
        a_x = -(self.position_gain * x / t**2 + self.speed_gain * vx / t)
        a_x = np.where(burning, a_x, self.coast_gain * a_x) - air_push
        burn_limit = self.max_tilt * _DEG if max_tilt is None else max_tilt
        authority = np.maximum(thrust_accel - lift_slope, 0.25 * thrust_accel)
        burn = np.clip(a_x / np.maximum(authority, 1e-6), -burn_limit, burn_limit)
        coast_limit = self.coast_max_tilt * _DEG
        coast = np.clip(-a_x / np.maximum(lift_slope, 1e-6), -coast_limit, coast_limit)
        return np.where(burning, burn, coast)

    def act(self, m: PlanarMeasurements, memory: np.ndarray) -> np.ndarray:
        s = self.stage
        g = s.gravity
        dt = s.dt
        h = np.maximum(m.altitude, 1e-3)
        v = m.speed
        vx = m.lateral_speed
        th = m.tilt
        sin_th, cos_th = np.sin(th), np.cos(th)
        mass = s.initial_mass - m.fuel_used  # design mass minus what was burned
        rho = air_density(h)
        engine_on = m.flow > 0
        lit_before = memory[:, M_LIT] > 0
        first = memory[:, M_STARTED] == 0
        wind = memory[:, M_WIND]
        ux = vx - wind  # the stage's horizontal speed through the air (estimated wind)
        airspeed = np.sqrt(ux * ux + v * v)
        rho_v2 = rho * airspeed * airspeed
        # -- measured drag (coast) and thrust (burn) ---------------------------------------
        measure = ~engine_on & (rho_v2 > 1.0)
        memory[measure, M_KAPPA] = m.specific_force[measure] / rho_v2[measure]
        memory[measure, M_KAPPA_MASS] = mass[measure]
        kappa = memory[:, M_KAPPA] * memory[:, M_KAPPA_MASS] / mass  # drag area per mass
        drag = kappa * rho_v2  # [m/s^2] along -u
        theta_design = s.exhaust_velocity / mass
        theta_thrust = np.where(
            engine_on,
            (m.specific_force - drag) / np.maximum(m.flow * np.cos(m.gimbal), 1e-9),
            theta_design,
        )
        theta_thrust = np.maximum(theta_thrust, 0.5 * theta_design)
        thrust_accel = np.where(engine_on, theta_thrust * m.flow, 0.0)
        # -- the air's horizontal velocity: least squares of the lateral acceleration ---------
        # model: dvx/dt = a0 + k_w w (thrust, drag and normal force of the air at rest, and
        # their change per m/s of horizontal air velocity w), from the trapezoid of two cycles
        normal = s.normal_area / mass
        a0 = (
            thrust_accel * np.sin(th + m.gimbal)
            - kappa * rho * airspeed * vx
            - normal * rho * airspeed * (vx * cos_th + v * sin_th) * cos_th
        )
        k_w = (kappa + normal * cos_th * cos_th) * rho * airspeed
        measured = (vx - memory[:, M_VX]) / dt - 0.5 * (a0 + memory[:, M_A0])
        weight = 0.5 * (k_w + memory[:, M_KW])
        forget = np.where(first, 0.0, self.wind_forgetting)
        upd = ~first
        memory[upd, M_S1] = forget[upd] * memory[upd, M_S1] + (weight * measured)[upd]
        memory[upd, M_S2] = forget[upd] * memory[upd, M_S2] + (weight * weight)[upd]
        memory[:, M_WIND] = np.where(
            memory[:, M_S2] > 0, memory[:, M_S1] / np.maximum(memory[:, M_S2], 1e-12), 0.0
        )
        memory[:, M_VX] = vx
        memory[:, M_A0] = a0
        memory[:, M_KW] = k_w
        memory[:, M_STARTED] = 1.0
        wind = memory[:, M_WIND] * self.wind_feedforward
        ux = vx - wind
        # -- vertical channel: the two-phase burn ------------------------------------------
        # v^2 / (2 h) from h and v: the observation's stopping deceleration floors h at 1 m,
        # too late for the last cycle
        a_req = np.maximum(v, 0.0) ** 2 / (2.0 * h)
        a_full = theta_design * s.max_flow - g
        ignite = ~lit_before & (m.ignitions_left > 0) & (a_req >= self.ignition_margin * a_full)
        lit = lit_before | ignite
        memory[:, M_LIT] = lit
        cos_thrust = np.maximum(np.cos(th + m.gimbal), 0.5)
        drag_down = drag * v / np.maximum(airspeed, 1e-6)
        flow = (a_req + g - drag_down) / (theta_thrust * cos_thrust)
        if self.switch_margin > 0:
            flow, tracking = two_phase_flow(
                flow,
                a_req,
                theta_thrust * s.max_flow * cos_thrust - g,
                engine_on,
                memory[:, M_TRACKING] > 0,
                self.switch_margin,
                s,
            )
            memory[:, M_TRACKING] = tracking
        throttle = flow_to_action(np.clip(flow, s.min_flow, s.max_flow), lit, s)
        # -- time to go --------------------------------------------------------------------
        v_pos = np.maximum(v, 1.0)
        h_ignition = v_pos**2 / (2.0 * self.ignition_margin * a_full)
        t_coast = np.maximum(h - h_ignition, 0.0) / v_pos
        t_burn = 2.0 * np.minimum(h, h_ignition) / v_pos
        t_go = np.where(lit, 2.0 * h / v_pos, t_coast + t_burn)
        # -- lateral loop --------------------------------------------------------------------
        lift_slope = normal * rho * airspeed * v
        air_push = -(kappa + normal) * rho * airspeed * ux  # the air's push, upright
        burning = lit | (t_coast <= self.lead_time)
        expected = np.where(engine_on, thrust_accel, theta_design * s.min_flow)
        taper = np.clip(t_go / max(self.taper_time, 1e-9), 0.0, 1.0)
        limit = (self.final_tilt + (self.max_tilt - self.final_tilt) * taper) * _DEG
        th_des = self.lateral_command(
            self.aim_error(m.x),
            vx,
            t_go,
            np.where(burning, expected, 0.0),
            lift_slope,
            air_push,
            burning,
            limit,
        )
        # -- attitude loop -----------------------------------------------------------------
        w = self.attitude_frequency
        # PD as two loops: tilt error -> wanted pitch rate (bounded), rate error -> acceleration
        zeta = max(self.attitude_damping, 1e-6)
        q_max = self.max_turn_rate * _DEG
        q_des = np.clip(w / (2.0 * zeta) * (th_des - th), -q_max, q_max)
        alpha = 2.0 * zeta * w * (q_des - m.pitch_rate)
        u_n = ux * cos_th + v * sin_th
        m_aero = -s.cp_offset * (kappa + normal) * mass * rho * airspeed * u_n
        moment = s.pitch_inertia * alpha - m_aero
        if s.rcs_torque > 0:
            m_rcs = np.clip(moment, -s.rcs_torque, s.rcs_torque)
            rcs = m_rcs / s.rcs_torque
        else:
            m_rcs = np.zeros_like(moment)
            rcs = m_rcs
        thrust = thrust_accel * mass
        sin_delta = -(moment - m_rcs) / np.maximum(s.engine_arm * thrust, 1e-9)
        delta = np.arcsin(np.clip(sin_delta, -1.0, 1.0))
        gimbal = np.where(engine_on, np.clip(delta / (s.gimbal_limit * _DEG), -1.0, 1.0), 0.0)
        return np.stack([throttle, gimbal, rcs], axis=1)


__all__ = [
    "DEFAULT_GAINS",
    "GAIN_RANGES",
    "CascadeGuidancePolicy",
    "PlanarMeasurements",
    "decode_planar",
]
