"""Filtered guidance: the constant-deceleration guidance made to work with a late, lagging engine
and noisy, late sensors (``SoftLandingHard-v0``); on ``SoftLanding-v0`` it is the guidance.

It knows only the design values of the stage and the NOMINAL values of the env's settings (the
ignition delay, the engine's time constant, the sensors' noise sigmas, the sensor delay, the
cycle): never the values an episode draws.

**The filter.** A Kalman filter on ``x = (h, V)`` (altitude, downward speed) with the measured
specific force as the control input, ``u = g - (f_prev + f) / 2`` (the trapezoid of two
accelerometer samples: the downward acceleration over the cycle), ``F = [[1, -dt], [0, 1]]``,
``B = [-dt^2 / 2, dt]``, ``Q = (sigma_a^2 + process_noise^2) B B'`` (each accelerometer sample
enters two cycles at half weight, so over many cycles the speed's random walk is one sample's per
cycle), and the altimeter and velocimeter as the measurement (``H = I``,
``R = diag(sigma_h^2, sigma_v^2)``), all from the nominal sigmas (floored at 1e-6).
``process_noise`` (> 0) stands for the model's error (the trapezoid); on v0 it keeps the filter on
the exact measurements. It runs in the sensors' time frame, ``sensor_delay_cycles`` behind; its
estimate is then predicted forward to now over those cycles, the specific force extrapolated from
the last measured one by the change of the current flow (``obs[3]`` is not delayed) times the
estimated thrust per unit flow. The first ``sensor_delay_cycles`` observations of an episode show
the initial state before its time frame starts; the filter starts on the next one. On Hard its
altitude error is 1.9 cm (1 sigma; the filter's own P says 1.84 cm), its speed error 2 cm/s.

It is written for the batch (2x2 algebra on columns of arrays), not with the maintained library
``filterpy``: a ``filterpy.kalman.KalmanFilter`` is one Python object per row, at about 24 us per
predict + update here, so 10^5 rows x 400 cycles would take 16 minutes for the filter alone; the
batched policy flies the whole 10^5-episode evaluation, env included, in about 26 s. A test checks
that on one row it gives filterpy's estimates and covariances.

**What is measured.** The drag area (least squares of the accelerometer on ``rho(h) V^2`` over the
free fall; the guidance takes single samples) and, once the engine runs, the exhaust velocity
``beta`` (least squares of ``(f - drag) m`` on the flow, with a forgetting factor of 0.9 per cycle:
``m`` is the design mass minus the fuel burned, whose ratio to the true mass drifts as fuel burns),
both against the filtered states at the sensors' instants.

**The anticipation.** Lighting the engine takes effect ``ignition_delay`` later, and the flow then
builds up with the lag (a step to full flow loses about ``engine_time_constant`` seconds of full
thrust), so the ignition test is made on the free fall predicted to
``T = (1 + onset_margin) (ignition_delay + engine_time_constant)`` from now: it lights when the
stopping deceleration there reaches ``ignition_margin`` times the net deceleration of full flow at
the design thrust. ``onset_margin`` covers the scatter of the delay and the lag (a late onset), as
``ignition_margin`` covers a heavy or weak stage.

**The aim.** The flow that holds the constant deceleration to the speed ``touchdown_speed`` at the
aim altitude ``h_aim = aim_sigmas * sigma_h`` (``sigma_h``: the filter's own standard deviation of
the altitude now), ``a_req = (V^2 - V_td^2) / 2 (h - h_aim)``, with the measured drag and thrust.
The cost of an altitude error is lopsided: an estimate ``dh`` too high lands at
``sqrt(V_td^2 + 2 a dh)`` (``a`` ~ 30 m/s^2 at the end, so 5 cm already gives 2 m/s), while one too
low only stops the stage above the ground, where the engine cuts out at V = 0 and it drops
(``sqrt(2 g h_stop)``: 1 m/s from 5 cm). So on Hard the guidance aims to stop a few sigma_h (about
5 cm) up and let it drop; on v0 (sigma_h ~ 0) it touches down at ``touchdown_speed``.

**The burn.** The wanted flow is led through the lag: the command is ``q + K (q_wanted - q)`` with
``K = 1 + lag_lead (1 / (1 - exp(-dt / tau)) - 1)`` (``lag_lead = 1``: the nominal lag brings the
flow to the wanted one by the end of the cycle; ``K = 1`` without a lag), within 195 ... 325 kg/s.
With ``switch_margin > 0`` (the ``two-phase-filtered-guidance`` baseline) the wanted flow is the
minimum until ``a_req`` reaches ``switch_margin`` times full flow's net deceleration at the
estimated thrust (:func:`baselines.common.two_phase_flow`), as in the guidance's two-phase burn.

The tuning parameters are set from the VALIDATION scenario set, never the test set
(``python -m baselines.tune_filtered_guidance``; the sweep is in docs/baselines.md).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.common import (
    BaselinePolicy,
    Measurements,
    air_density,
    check_tuning,
    flow_to_action,
    two_phase_flow,
)
from softland_env.params import EnvParams

#: Tuned on the validation set (see docs/baselines.md for the sweep).
DEFAULT_TUNING = {
    "ignition_margin": 0.93,
    "onset_margin": 0.15,
    "touchdown_speed": 0.5,
    "aim_sigmas": 3.0,
    "lag_lead": 0.5,
    "process_noise": 0.01,
    "switch_margin": 0.0,
}

#: What the ``two-phase-filtered-guidance`` baseline changes in :data:`DEFAULT_TUNING`, tuned on
#: the validation set (``python -m baselines.tune_filtered_guidance --grid --episodes 5000
#: --switch-margin 0.95 0.96 0.97 0.98``; docs/baselines.md).
TWO_PHASE_TUNING = {"switch_margin": 0.96}

#: Forgetting factor per burn cycle of the exhaust-velocity estimate (a window of ~10 cycles: the
#: ratio of the design mass to the true one drifts as fuel burns) and the weight of its design prior
#: (in cycles at full flow).
BETA_FORGETTING = 0.9
BETA_PRIOR_WEIGHT = 1e-3

#: Noise sigmas below this count as this (m, m/s): the filter then follows the measurements.
NOISE_FLOOR = 1e-6

# Memory columns (the delay-dependent histories follow).
_LIT = 0  # 1 once the engine was commanded lit
_COUNT = 1  # observations seen in this episode
_H, _V = 2, 3  # the filtered state at the sensors' instant
_P11, _P12, _P22 = 4, 5, 6  # its covariance
_F_PREV = 7  # the accelerometer sample of the previous sensor instant
_DRAG_XY, _DRAG_XX = 8, 9  # least-squares sums of the drag area
_BETA_XY, _BETA_XX = 10, 11  # least-squares sums of the exhaust velocity
_TRACKING = 12  # 1 once the two-phase burn's second phase began
_HISTORY = 13  # flow, then fuel burned, of the last sensor_delay_cycles observations, newest first


class FilteredGuidancePolicy(BaselinePolicy):
    """Kalman-filtered constant-deceleration guidance that anticipates the engine's nominal delay
    and lag (see the module docstring)."""

    name = "filtered-guidance"
    lit_memory_slot = _LIT  # the memory column set once the engine is commanded lit

    def __init__(self, stage: EnvParams | None = None, **tuning: float) -> None:
        super().__init__(stage)
        unknown = sorted(set(tuning) - set(DEFAULT_TUNING))
        if unknown:
            raise ValueError(
                f"unknown tuning parameter(s) {unknown}; known: {sorted(DEFAULT_TUNING)}"
            )
        t = {**DEFAULT_TUNING, **tuning}
        self.ignition_margin = check_tuning("ignition_margin", t["ignition_margin"], 0.0, 1.0, True)
        self.onset_margin = check_tuning("onset_margin", t["onset_margin"], 0.0)
        self.touchdown_speed = check_tuning("touchdown_speed", t["touchdown_speed"], 0.0, 10.0)
        self.aim_sigmas = check_tuning("aim_sigmas", t["aim_sigmas"], 0.0, 10.0)
        self.lag_lead = check_tuning("lag_lead", t["lag_lead"], 0.0, 2.0)
        self.process_noise = check_tuning("process_noise", t["process_noise"], 0.0, low_open=True)
        self.switch_margin = check_tuning("switch_margin", t["switch_margin"], 0.0, 1.0)
        s = self.stage
        self.delay_cycles = s.sensor_delay_cycles
        self.memory_size = _HISTORY + 2 * self.delay_cycles
        self.onset_time = (1.0 + self.onset_margin) * (s.ignition_delay + s.engine_time_constant)
        tau = s.engine_time_constant
        deadbeat = 1.0 / -math.expm1(-s.dt / tau) if tau > 0 else 1.0
        self.lead_gain = 1.0 + self.lag_lead * (deadbeat - 1.0)
        dt = s.dt
        b = np.array([-0.5 * dt * dt, dt])
        self.F = np.array([[1.0, -dt], [0.0, 1.0]])
        self.B = b.reshape(2, 1)
        self.Q = (s.accelerometer_noise**2 + self.process_noise**2) * np.outer(b, b)
        self.R = np.diag(
            [
                max(s.altimeter_noise, NOISE_FLOOR) ** 2,
                max(s.velocimeter_noise, NOISE_FLOOR) ** 2,
            ]
        )

    @property
    def tuning(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in DEFAULT_TUNING}

    def initial_memory(self, n: int) -> np.ndarray:
        return np.zeros((n, self.memory_size))

    def filter_estimate(self, memory: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Kalman filter's state in ``memory`` (the policy's recurrent state): the estimates
        ``(h, V)`` at the sensors' instant, shape (n, 2), and their covariances, (n, 2, 2)."""
        mem = np.atleast_2d(np.asarray(memory, dtype=np.float64))
        x = mem[:, [_H, _V]].copy()
        cov = mem[:, [_P11, _P12, _P12, _P22]].reshape(-1, 2, 2).copy()
        return x, cov

    # -- the filter ----------------------------------------------------------------------------

    def _filter(self, memory: np.ndarray, z_h: np.ndarray, z_v: np.ndarray, f: np.ndarray) -> None:
        """One predict (control: the trapezoid of the last two accelerometer samples) and one
        update on every row whose filter runs; (re)start the others on this measurement."""
        g = self.stage.gravity
        count = memory[:, _COUNT]
        run = count > self.delay_cycles
        h, v = memory[:, _H], memory[:, _V]
        p11, p12, p22 = memory[:, _P11], memory[:, _P12], memory[:, _P22]
        f12 = self.F[0, 1]
        b1, b2 = self.B[:, 0]
        q11, q12, q22 = self.Q[0, 0], self.Q[0, 1], self.Q[1, 1]
        r1, r2 = self.R[0, 0], self.R[1, 1]
        u = g - 0.5 * (memory[:, _F_PREV] + f)
        # predict: x = F x + B u, P = F P F' + Q
        h_p = h + f12 * v + b1 * u
        v_p = v + b2 * u
        a11 = p11 + 2.0 * f12 * p12 + f12 * f12 * p22 + q11
        a12 = p12 + f12 * p22 + q12
        a22 = p22 + q22
        # update with z = (h, v), H = I: K = P S^-1, x += K y, P = (I - K) P (I - K)' + K R K'
        s11, s22 = a11 + r1, a22 + r2
        det = s11 * s22 - a12 * a12
        k11 = (a11 * s22 - a12 * a12) / det
        k12 = (a12 * s11 - a11 * a12) / det
        k21 = (a12 * s22 - a22 * a12) / det
        k22 = (a22 * s11 - a12 * a12) / det
        y1, y2 = z_h - h_p, z_v - v_p
        h_new = h_p + k11 * y1 + k12 * y2
        v_new = v_p + k21 * y1 + k22 * y2
        # Joseph form, as filterpy: (I - K) A (I - K)' + K R K'
        i11, i12, i21, i22 = 1.0 - k11, -k12, -k21, 1.0 - k22
        m11, m12 = i11 * a11 + i12 * a12, i11 * a12 + i12 * a22
        m21, m22 = i21 * a11 + i22 * a12, i21 * a12 + i22 * a22
        n11 = m11 * i11 + m12 * i12 + k11 * k11 * r1 + k12 * k12 * r2
        n12 = m11 * i21 + m12 * i22 + k11 * k21 * r1 + k12 * k22 * r2
        n22 = m21 * i21 + m22 * i22 + k21 * k21 * r1 + k22 * k22 * r2
        memory[:, _H] = np.where(run, h_new, z_h)
        memory[:, _V] = np.where(run, v_new, z_v)
        memory[:, _P11] = np.where(run, n11, r1)
        memory[:, _P12] = np.where(run, n12, 0.0)
        memory[:, _P22] = np.where(run, n22, r2)
        memory[:, _F_PREV] = f

    # -- the controller ------------------------------------------------------------------------

    def act(self, m: Measurements, memory: np.ndarray) -> np.ndarray:
        s = self.stage
        d = self.delay_cycles
        g = s.gravity
        dt = s.dt
        flow_now = m.flow
        fuel_now = m.fuel_used
        if d:
            # newest first: q[k-1], ..., q[k-d]
            flows = memory[:, _HISTORY : _HISTORY + d]
            fuels = memory[:, _HISTORY + d : _HISTORY + 2 * d]
            flow_then, fuel_then = flows[:, -1].copy(), fuels[:, -1].copy()
        else:
            flow_then, fuel_then = flow_now, fuel_now
        f_then = m.specific_force
        self._filter(memory, m.altitude, m.speed, f_then)
        h_then = np.maximum(memory[:, _H], 1e-3)
        v_then = memory[:, _V]
        mass_then = s.initial_mass - fuel_then
        # drag area: least squares over the free fall (flow 0 at the sensors' instant)
        x = air_density(h_then) * v_then * np.abs(v_then)
        coast = (flow_then <= 0.0) & (x > 1.0)
        memory[:, _DRAG_XY] += np.where(coast, f_then * mass_then * x, 0.0)
        memory[:, _DRAG_XX] += np.where(coast, x * x, 0.0)
        have_drag = memory[:, _DRAG_XX] > 0.0
        drag_area = np.where(
            have_drag,
            memory[:, _DRAG_XY] / np.where(have_drag, memory[:, _DRAG_XX], 1.0),
            s.drag_area,
        )
        # exhaust velocity: least squares of (f - drag) m on the flow, forgetting old cycles
        burn = flow_then > 0.0
        thrust_then = f_then * mass_then - drag_area * x
        keep = np.where(burn, BETA_FORGETTING, 1.0)
        memory[:, _BETA_XY] = keep * memory[:, _BETA_XY] + np.where(
            burn, thrust_then * flow_then, 0.0
        )
        memory[:, _BETA_XX] = keep * memory[:, _BETA_XX] + np.where(
            burn, flow_then * flow_then, 0.0
        )
        prior = BETA_PRIOR_WEIGHT * s.max_flow * s.max_flow
        beta = (s.exhaust_velocity * prior + memory[:, _BETA_XY]) / (prior + memory[:, _BETA_XX])
        # predict from the sensors' instant to now; the flows of the cycles between are known
        h, v = memory[:, _H].copy(), memory[:, _V].copy()
        # the altitude's variance now: the filter's, carried over the d cycles (F P F' + Q)
        dt_d = d * dt
        var_h = (
            memory[:, _P11]
            - 2.0 * dt_d * memory[:, _P12]
            + dt_d * dt_d * memory[:, _P22]
            + d * self.Q[0, 0]
        )
        if d:
            seq = [flow_then] + [flows[:, j] for j in range(d - 2, -1, -1)] + [flow_now]
            f_prev = f_then
            for j in range(1, d + 1):
                f_next = f_then + beta * (seq[j] - flow_then) / mass_then
                u = g - 0.5 * (f_prev + f_next)
                h = h - v * dt - 0.5 * u * dt * dt
                v = v + u * dt
                f_prev = f_next
            memory[:, _HISTORY + 1 : _HISTORY + d] = flows[:, :-1]
            memory[:, _HISTORY] = flow_now
            memory[:, _HISTORY + d + 1 : _HISTORY + 2 * d] = fuels[:, :-1]
            memory[:, _HISTORY + d] = fuel_now
        memory[:, _COUNT] += 1.0
        # the last call's estimate of the state now, (altitude [m], speed [m/s]): for diagnostics
        self.last_estimate = (h, v)
        aim = self.aim_sigmas * np.sqrt(np.maximum(var_h, 0.0))
        h_to_go = np.maximum(h - aim, 1e-3)
        h = np.maximum(h, 1e-3)
        mass = s.initial_mass - fuel_now
        drag = drag_area * air_density(h) * v * np.abs(v) / mass
        theta = beta / mass
        vtd2 = self.touchdown_speed**2
        # ignition: on the free fall predicted to the effective thrust onset
        lit_before = memory[:, _LIT] > 0
        t_on = self.onset_time
        a_fall = g - drag
        h_on = h - v * t_on - 0.5 * a_fall * t_on * t_on
        v_on = v + a_fall * t_on
        a_req_on = (np.maximum(v_on, 0.0) ** 2 - vtd2) / (2.0 * np.maximum(h_on - aim, 1e-3))
        a_full = s.exhaust_velocity / mass * s.max_flow - g  # drag left out: it fades
        ignite = ~lit_before & ((a_req_on >= self.ignition_margin * a_full) | (h_on <= 1.0))
        lit = lit_before | ignite
        memory[:, _LIT] = lit
        # burn: hold the constant deceleration to the aim, led through the lag
        a_req = (np.maximum(v, 0.0) ** 2 - vtd2) / (2.0 * h_to_go)
        wanted = (a_req + g - drag) / theta
        if self.switch_margin > 0:
            wanted, tracking = two_phase_flow(
                wanted,
                a_req,
                theta * s.max_flow - g,
                lit_before,
                memory[:, _TRACKING] > 0,
                self.switch_margin,
                s,
            )
            memory[:, _TRACKING] = tracking
        command = flow_now + self.lead_gain * (wanted - flow_now)
        return flow_to_action(command, lit, s)


class TwoPhaseFilteredGuidancePolicy(FilteredGuidancePolicy):
    """The filtered guidance with its two-phase burn (``switch_margin`` of
    :data:`TWO_PHASE_TUNING`; the rest of :data:`DEFAULT_TUNING`)."""

    name = "two-phase-filtered-guidance"

    def __init__(self, stage: EnvParams | None = None, **tuning: float) -> None:
        super().__init__(stage, **{**TWO_PHASE_TUNING, **tuning})


__all__ = [
    "DEFAULT_TUNING",
    "TWO_PHASE_TUNING",
    "FilteredGuidancePolicy",
    "TwoPhaseFilteredGuidancePolicy",
]
