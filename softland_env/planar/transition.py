"""One planar env transition: action -> engine, gimbal, thrusters -> physics -> reward, observation.

The planar family's kernels, with the vertical family's signatures
(:mod:`softland_env.transition`), so that the generic batch/env/vector/harness core can drive
either: :func:`env_step`, :func:`observe`, :func:`reset_rows_batch`, :func:`step_rows`,
:func:`step_rows_parallel`, :func:`observe_rows`, :func:`observe_batch`, :func:`state_width`,
:data:`N_OBS`, :data:`N_PARAMS`, :func:`episode_values`.

A state row is a float64 vector indexed by the ``S_*`` constants below, a physical row holds the
episode's drawn values (``P_*``) and ``cfg`` the settings (``C_*``, slots of
:meth:`PlanarParams.kernel_vector`).

Action: a float64 array of 3, ``[throttle, gimbal, thrusters]``:

- ``throttle``: the vertical family's engine command (<= 0 off, else 60 % + 40 % x of full flow;
  one ignition; the engine shuts down when the vertical speed reaches 0 and at burnout);
- ``gimbal`` in [-1, 1]: the gimbal command, times ``gimbal_limit``; the gimbal slews toward it at
  ``gimbal_rate_limit`` at most;
- ``thrusters`` in [-1, 1]: the cold-gas pitch moment, times ``rcs_torque`` (positive increases
  the tilt, see :mod:`softland_env.planar.physics`).

Values beyond [-1, 1] are clipped (a NaN gimbal or thruster command counts as 0).
"""

from __future__ import annotations

import math

import numpy as np

from softland_env.planar.params import PlanarParams, slot
from softland_env.planar.physics import (
    EV_BURNOUT,
    EV_LEVEL,
    EV_STOP,
    HAVE_NUMBA,
    advance,
    constants,
    gust_initial,
    gust_key_of,
    gust_update,
    gust_velocity,
    njit,
    njit_inline,
    njit_parallel,
    specific_force,
)
from softland_env.planar.scenario import N_SCENARIO, SCENARIO_KEYS, validate_scenario
from softland_env.transition import (
    ENGINE_OFF,
    ENGINE_RUNNING,
    ENGINE_STARTING,
    reachable_landing_speed,
    sensor_normal,
    throttle_to_flow,
)

# State row. Angles in radians.
S_X = 0  # horizontal position from the pad [m]
S_ALTITUDE = 1  # h [m]
S_LATERAL_SPEED = 2  # vx [m/s], positive toward +x
S_SPEED = 3  # v [m/s], the vertical speed, positive DOWN (as the vertical family's)
S_PITCH = 4  # theta [rad], body axis from vertical, positive with the nose toward +x
S_PITCH_RATE = 5  # q = d theta / dt [rad/s]
S_MASS = 6  # m [kg]
S_FLOW = 7  # fuel flow now [kg/s], 0 when the engine is off
S_GIMBAL = 8  # gimbal angle [rad], thrust deflection from the axis (same sense as theta)
S_TIME = 9  # time since the start of the leg [s]
S_FUEL_USED = 10  # fuel burned so far [kg]
S_IGNITIONS_LEFT = 11  # how many more times the engine can be lit
S_SPECIFIC_FORCE = 12  # accelerometer along the axis, toward the nose [m/s^2]
S_IGNITION_ALTITUDE = 13  # altitude at the first ignition [m], -1 before
S_STOP_ALTITUDE = 14  # altitude where v reached 0 with the engine on [m], -1 if never
S_BURN_TIME = 15  # time with the engine lit [s]
S_LANDING_SPEED = 16  # vertical speed at touchdown [m/s], -1 before
S_LANDING_BOUND = 17  # best vertical landing speed still reachable [m/s] (shaping potential)
S_ENGINE = 18  # ENGINE_OFF, ENGINE_STARTING or ENGINE_RUNNING (the vertical family's values)
S_COMMAND = 19  # commanded flow [kg/s] while starting or running, 0 when off
S_ONSET_TIME = 20  # instant of thrust onset [s] while starting, -1 otherwise
S_NOISE_KEY = 21  # the episode's key (an integer below 2**52), 0 without noise or gusts
S_STEP = 22  # cycles since the start of the episode
S_RCS_IMPULSE = 23  # cold-gas impulse so far [N s]: integral of |moment| / rcs_arm
S_GUST_KEY = 24  # the episode's gust key (derived from the key), 0 without gusts
S_GUST_U = 25  # normalised horizontal gust state (unit variance)
S_GUST_W = 26  # normalised vertical gust state
S_GUST_X = 27  # horizontal gust velocity of the air in the coming cycle [m/s]
S_GUST_Z = 28  # vertical (up) gust velocity of the air in the coming cycle [m/s]
S_LANDING_LATERAL_SPEED = 29  # |vx| at touchdown [m/s], -1 before
S_LANDING_MISS = 30  # |x| at touchdown [m], -1 before
S_LANDING_TILT = 31  # |theta| at touchdown [deg], -1 before
S_LANDING_PITCH_RATE = 32  # |q| at touchdown [deg/s], -1 before
S_HISTORY = 33  # ring buffer of the true (x, h, vx, v, theta, q, accelerometer) readings
#: Values per entry of the sensors' ring buffer.
N_MEASURED = 7
#: Width of a state row without sensor delay; :func:`state_width` in general.
N_STATE = S_HISTORY + N_MEASURED

# Physical row: the vertical family's six, then the planar values.
P_EXHAUST_VELOCITY = 0  # beta [m/s]
P_DRAG_AREA = 1  # cx * S / 2 * density factor [m^2]
P_INITIAL_MASS = 2  # [kg]
P_INITIAL_SPEED = 3  # [m/s], downward
P_IGNITION_DELAY = 4  # [s]
P_ENGINE_TIME_CONSTANT = 5  # [s]
P_NORMAL_AREA = 6  # C_N_alpha * S / 2 * density factor [m^2]
P_WIND = 7  # the episode's mean wind [m/s], positive toward +x
P_INITIAL_X = 8  # [m]
P_INITIAL_LATERAL_SPEED = 9  # [m/s]
P_INITIAL_PITCH = 10  # [rad]
P_INITIAL_PITCH_RATE = 11  # [rad/s]
N_PARAMS = 12

# Settings.
C_GRAVITY = slot("gravity")
C_DT = slot("dt")
C_MIN_FLOW = slot("min_flow")
C_MAX_FLOW = slot("max_flow")
C_DRY_MASS = slot("dry_mass")
C_SUBSTEPS = slot("substeps")
C_MAX_TIME = slot("max_time")
C_FUEL_PENALTY = slot("fuel_penalty")
C_SOFT_BONUS = slot("soft_landing_bonus")
C_BONUS_SPEED_SCALE = slot("bonus_speed_scale")
C_IMPACT_PENALTY = slot("impact_penalty")
C_ALTITUDE_SCALE = slot("initial_altitude")
C_MAX_IGNITIONS = slot("max_ignitions")
C_INV_ALTITUDE_SCALE = slot("inv_altitude_scale")
C_INV_MAX_FLOW = slot("inv_max_flow")
C_INV_MAX_IGNITIONS = slot("inv_max_ignitions")
C_SHAPING = slot("shaping_weight")
C_INITIAL_SPEED = slot("initial_speed")
C_INITIAL_MASS = slot("initial_mass")
C_EXHAUST_VELOCITY = slot("exhaust_velocity")
C_DRAG_AREA = slot("drag_area")
C_NORMAL_AREA = slot("normal_area")
C_IGNITION_DELAY = slot("ignition_delay")
C_ENGINE_TIME_CONSTANT = slot("engine_time_constant")
C_ALTIMETER_NOISE = slot("altimeter_noise")
C_VELOCIMETER_NOISE = slot("velocimeter_noise")
C_ACCELEROMETER_NOISE = slot("accelerometer_noise")
C_POSITION_NOISE = slot("position_noise")
C_ATTITUDE_NOISE = slot("attitude_noise_rad")
C_PITCH_RATE_NOISE = slot("pitch_rate_noise_rad")
C_SENSOR_DELAY_CYCLES = slot("sensor_delay_cycles")
C_MEASURED = slot("measured")
C_ENGINE_DYNAMICS = slot("engine_dynamics")
C_PITCH_INERTIA = slot("pitch_inertia")
C_ENGINE_ARM = slot("engine_arm")
C_CP_OFFSET = slot("cp_offset")
C_GIMBAL_LIMIT = slot("gimbal_limit_rad")
C_GIMBAL_RATE = slot("gimbal_rate_rad")
C_RCS_TORQUE = slot("rcs_torque")
C_RCS_ARM = slot("rcs_arm")
C_WIND_SPEED = slot("wind_speed")
C_GUST_INTENSITY = slot("gust_intensity")
C_MISS_PENALTY = slot("miss_penalty")
C_LATERAL_SPEED_PENALTY = slot("lateral_speed_penalty")
C_TILT_PENALTY = slot("tilt_penalty")
C_PITCH_RATE_PENALTY = slot("pitch_rate_penalty")

_DEG = math.pi / 180.0
_INV_DEG = 180.0 / math.pi


def state_width(params: PlanarParams | int = 0) -> int:
    """Width of a state row for ``params`` (or for a sensor delay of that many cycles)."""
    cycles = params.sensor_delay_cycles if isinstance(params, PlanarParams) else int(params)
    return S_HISTORY + N_MEASURED * (cycles + 1)


# Observation scales.
POSITION_SCALE = 100.0  # m
LATERAL_SPEED_SCALE = 20.0  # m/s
SPEED_SCALE = 200.0  # m/s (v0's)
PITCH_RATE_SCALE = 10.0 * _DEG  # rad/s
ACCEL_SCALE = 50.0  # m/s^2 (v0's)
FUEL_SCALE = 2000.0  # kg (v0's)
STOPPING_DECEL_CAP = 500.0  # m/s^2 (v0's)
#: The observation (float32), what the stage's own sensors give, never the drawn values or the
#: wind: one name per entry.
OBS_NAMES: tuple[str, ...] = (
    "x / 100 m",
    "h / initial_altitude",
    "vx / 20 m/s",
    "v (down) / 200 m/s",
    "sin(theta)",
    "cos(theta)",
    "q / (10 deg/s)",
    "flow / max_flow",
    "gimbal / gimbal_limit",
    "fuel burned / 2000 kg",
    "ignitions left / max_ignitions",
    "stopping deceleration v^2 / (2 max(h, 1 m)), capped 500 m/s^2, / 50 m/s^2",
    "axial accelerometer / 50 m/s^2",
)
N_OBS = len(OBS_NAMES)
N_ACTIONS = 3


@njit
def episode_values(cfg, scenario):
    """The one mapping from a scenario (:data:`SCENARIO_KEYS` order) to an episode's physical
    values: the vertical family's ``(initial_mass [kg], initial_speed [m/s], exhaust_velocity
    [m/s], drag_area [m^2], ignition_delay [s], engine_time_constant [s])``, then
    ``(normal_area [m^2], wind [m/s], x0 [m], vx0 [m/s], tilt0 [rad], pitch_rate0 [rad/s])``."""
    mass = cfg[C_INITIAL_MASS] * (1.0 + scenario[0])
    speed = cfg[C_INITIAL_SPEED] * (1.0 + scenario[1])
    beta = cfg[C_EXHAUST_VELOCITY] * (1.0 + scenario[4])
    drag = cfg[C_DRAG_AREA] * (1.0 + scenario[2]) * (1.0 + scenario[3])
    delay = cfg[C_IGNITION_DELAY] * (1.0 + scenario[5])
    lag = cfg[C_ENGINE_TIME_CONSTANT] * (1.0 + scenario[6])
    normal = cfg[C_NORMAL_AREA] * (1.0 + scenario[3])
    wind = cfg[C_WIND_SPEED] + scenario[11]
    return (
        mass,
        speed,
        beta,
        drag,
        delay,
        lag,
        normal,
        wind,
        scenario[7],
        scenario[8],
        scenario[9] * _DEG,
        scenario[10] * _DEG,
    )


@njit_inline
def _constants(physical, cfg, state, moment):
    return constants(
        physical[P_EXHAUST_VELOCITY],
        physical[P_DRAG_AREA],
        physical[P_NORMAL_AREA],
        cfg[C_GRAVITY],
        cfg[C_PITCH_INERTIA],
        cfg[C_ENGINE_ARM],
        cfg[C_CP_OFFSET],
        physical[P_WIND] + state[S_GUST_X],
        state[S_GUST_Z],
        moment,
    )


@njit_inline
def _advance_cycle(state, physical, cfg, flow, k, delta_command):
    """One cycle of the physics, in the vertical family's two ways: without engine dynamics at
    the constant ``flow``; with them (its ``_advance_with_engine``), no thrust up to the onset
    (located inside the cycle), then the lagged burn. Updates the engine's state columns and the
    burn time; returns the new state and what :func:`advance` reports. One call site of
    :func:`advance`, in a loop over the two phases (compiling stays fast)."""
    x = state[S_X]
    h = state[S_ALTITUDE]
    vx = state[S_LATERAL_SPEED]
    v = state[S_SPEED]
    th = state[S_PITCH]
    q = state[S_PITCH_RATE]
    m = state[S_MASS]
    mass_before = m
    delta = state[S_GIMBAL]
    dry_mass = cfg[C_DRY_MASS]
    dt = cfg[C_DT]
    substeps = int(cfg[C_SUBSTEPS])
    rate = cfg[C_GIMBAL_RATE]
    dynamics = cfg[C_ENGINE_DYNAMICS] != 0.0
    lag = physical[P_ENGINE_TIME_CONSTANT] if dynamics else 0.0
    engine = state[S_ENGINE]
    elapsed = 0.0
    events = 0
    stop_altitude = -1.0
    lit_time = 0.0
    flow_lit = flow
    run_time = dt
    to_onset = 0.0
    first = 0 if (dynamics and engine == ENGINE_STARTING) else 1
    for phase in range(first, 2):
        if phase == 0:  # starting: no thrust up to the onset instant
            to_onset = state[S_ONSET_TIME] - state[S_TIME]
            if to_onset >= dt:
                run_time = 0.0
                to_onset = dt
            seg_flow = 0.0
            seg_time = to_onset
            seg_sub = 1
            seg_command = 0.0
            seg_lag = 0.0
        else:
            if run_time <= 0.0:
                break
            seg_time = run_time
            seg_sub = substeps
            if dynamics:
                seg_flow = flow if engine == ENGINE_RUNNING else 0.0
                seg_command = state[S_COMMAND] if engine == ENGINE_RUNNING else 0.0
                seg_lag = lag
            else:
                seg_flow = flow
                seg_command = 0.0
                seg_lag = 0.0
        x, h, vx, v, th, q, m, delta, out_flow, more, ev, stop, lt = advance(
            x, h, vx, v, th, q, m, delta, seg_flow, seg_time, k, dry_mass, 0.0, seg_sub,
            seg_command, seg_lag, delta_command, rate,
        )  # fmt: skip
        elapsed += more
        events |= ev
        if stop >= 0.0:
            stop_altitude = stop
        if phase == 0:
            if run_time > 0.0 and (ev & EV_LEVEL) == 0:
                run_time = dt - to_onset
                engine = ENGINE_RUNNING
                state[S_ONSET_TIME] = -1.0
                flow = state[S_COMMAND] if lag <= 0.0 else 0.0
            else:
                run_time = 0.0
        else:
            flow = out_flow
            lit_time = lt
            if engine == ENGINE_RUNNING and (ev & (EV_STOP | EV_BURNOUT)) != 0:
                engine = ENGINE_OFF
    if dynamics:
        state[S_BURN_TIME] += lit_time
        state[S_ENGINE] = engine
        if engine == ENGINE_OFF:
            flow = 0.0
            state[S_COMMAND] = 0.0
    else:
        if flow_lit > 0.0:  # the flow is constant while lit, so the burn lasted fuel / flow
            state[S_BURN_TIME] += (mass_before - m) / flow_lit
        if flow <= 0.0 and state[S_ENGINE] != ENGINE_OFF:
            state[S_ENGINE] = ENGINE_OFF
            state[S_COMMAND] = 0.0
    return x, h, vx, v, th, q, m, delta, flow, elapsed, events, stop_altitude


@njit
def _clip_unit(a):
    """``a`` clipped to [-1, 1]; NaN -> 0."""
    if a > 1.0:
        return 1.0
    if a < -1.0:
        return -1.0
    if a == a:
        return a
    return 0.0


@njit
def env_step(state, physical, cfg, action):
    """Apply one action (float64 array of 3) for one cycle, in place.
    Returns ``(reward, terminated, truncated)``."""
    command = throttle_to_flow(action[0], cfg[C_MIN_FLOW], cfg[C_MAX_FLOW])
    # The engine command for the cycle: the vertical family's semantics, line for line.
    engine = state[S_ENGINE]
    flow = state[S_FLOW]
    if command > 0.0:
        if engine == ENGINE_OFF:
            if state[S_IGNITIONS_LEFT] >= 1.0:
                state[S_IGNITIONS_LEFT] -= 1.0
                if state[S_IGNITION_ALTITUDE] < 0.0:
                    state[S_IGNITION_ALTITUDE] = state[S_ALTITUDE]
                if physical[P_IGNITION_DELAY] > 0.0:
                    engine = ENGINE_STARTING
                    state[S_ONSET_TIME] = state[S_TIME] + physical[P_IGNITION_DELAY]
                else:
                    engine = ENGINE_RUNNING
                    flow = command if physical[P_ENGINE_TIME_CONSTANT] <= 0.0 else 0.0
                state[S_ENGINE] = engine
        elif engine == ENGINE_RUNNING and physical[P_ENGINE_TIME_CONSTANT] <= 0.0:
            flow = command
        if engine != ENGINE_OFF:
            state[S_COMMAND] = command
    elif engine != ENGINE_OFF:
        flow = 0.0
        state[S_ENGINE] = ENGINE_OFF
        state[S_COMMAND] = 0.0
        state[S_ONSET_TIME] = -1.0
    delta_command = _clip_unit(action[1]) * cfg[C_GIMBAL_LIMIT]
    moment = _clip_unit(action[2]) * cfg[C_RCS_TORQUE]
    k = _constants(physical, cfg, state, moment)
    mass_before = state[S_MASS]
    x, h, vx, v, th, q, m, delta, flow, elapsed, events, stop_altitude = _advance_cycle(
        state, physical, cfg, flow, k, delta_command
    )
    fuel = mass_before - m
    if (events & EV_STOP) != 0 and state[S_STOP_ALTITUDE] < 0.0:
        state[S_STOP_ALTITUDE] = stop_altitude
    state[S_X] = x
    state[S_ALTITUDE] = h
    state[S_LATERAL_SPEED] = vx
    state[S_SPEED] = v
    state[S_PITCH] = th
    state[S_PITCH_RATE] = q
    state[S_MASS] = m
    state[S_FLOW] = flow
    state[S_GIMBAL] = delta
    state[S_TIME] += elapsed
    state[S_FUEL_USED] += fuel
    state[S_SPECIFIC_FORCE] = specific_force(h, vx, v, th, m, flow, delta, k)
    state[S_RCS_IMPULSE] += abs(moment) * elapsed / cfg[C_RCS_ARM]
    state[S_STEP] += 1.0
    terminated = (events & EV_LEVEL) != 0
    if cfg[C_GUST_INTENSITY] > 0.0 and not terminated:
        _advance_gusts(state, physical, cfg)
    if cfg[C_MEASURED] != 0.0:
        _record_measurement(state, cfg)
    reward = -cfg[C_FUEL_PENALTY] * fuel
    bound = 0.0
    if not terminated:
        bound = reachable_landing_speed(
            h,
            v,
            m,
            state[S_COMMAND] if state[S_ENGINE] != ENGINE_OFF else flow,
            state[S_IGNITIONS_LEFT],
            physical[P_EXHAUST_VELOCITY],
            cfg[C_GRAVITY],
            cfg[C_MIN_FLOW],
            cfg[C_MAX_FLOW],
        )
    reward += cfg[C_SHAPING] * (state[S_LANDING_BOUND] - bound)
    state[S_LANDING_BOUND] = bound
    if terminated:
        state[S_LANDING_SPEED] = v
        miss = abs(x)
        lateral = abs(vx)
        tilt = abs(th) * _INV_DEG
        rate = abs(q) * _INV_DEG
        state[S_LANDING_MISS] = miss
        state[S_LANDING_LATERAL_SPEED] = lateral
        state[S_LANDING_TILT] = tilt
        state[S_LANDING_PITCH_RATE] = rate
        reward += cfg[C_SOFT_BONUS] * math.exp(-v / cfg[C_BONUS_SPEED_SCALE])
        reward -= cfg[C_IMPACT_PENALTY] * v
        reward -= (
            cfg[C_MISS_PENALTY] * miss
            + cfg[C_LATERAL_SPEED_PENALTY] * lateral
            + cfg[C_TILT_PENALTY] * tilt
            + cfg[C_PITCH_RATE_PENALTY] * rate
        )
    truncated = (not terminated) and state[S_TIME] >= cfg[C_MAX_TIME] - 1e-9
    return reward, terminated, truncated


@njit_inline
def _advance_gusts(state, physical, cfg):
    """The gusts of the next cycle: one step of the Dryden filters at the stage's new altitude
    and airspeed (frozen turbulence: the stage flies through it at its airspeed); the
    :func:`gust_step` and :func:`gust_velocity` of :func:`gust_update`, inlined."""
    ux = state[S_LATERAL_SPEED] - physical[P_WIND] - state[S_GUST_X]
    uz = -state[S_SPEED] - state[S_GUST_Z]
    airspeed = math.sqrt(ux * ux + uz * uz)
    h = state[S_ALTITUDE]
    eta_u, eta_w, gx, gz = gust_update(
        state[S_GUST_U], state[S_GUST_W], state[S_GUST_KEY], state[S_STEP], h, airspeed, cfg[C_DT],
        cfg[C_GUST_INTENSITY],
    )  # fmt: skip
    state[S_GUST_U] = eta_u
    state[S_GUST_W] = eta_w
    state[S_GUST_X] = gx
    state[S_GUST_Z] = gz


# -- sensors: noise and delay ---------------------------------------------------------------------


@njit
def _record_measurement(state, cfg):
    """Store this cycle's true readings in the ring buffer (the cycle is already counted)."""
    slots = int(cfg[C_SENSOR_DELAY_CYCLES]) + 1
    base = S_HISTORY + N_MEASURED * (int(state[S_STEP]) % slots)
    state[base] = state[S_X]
    state[base + 1] = state[S_ALTITUDE]
    state[base + 2] = state[S_LATERAL_SPEED]
    state[base + 3] = state[S_SPEED]
    state[base + 4] = state[S_PITCH]
    state[base + 5] = state[S_PITCH_RATE]
    state[base + 6] = state[S_SPECIFIC_FORCE]


@njit
def _noise(key, step, channel):
    """The standard normal of sensor ``channel`` (0-6) in cycle ``step``: the vertical family's
    counter-based draw, two counters per cycle (it holds four channels per counter)."""
    return sensor_normal(key, 2 * step + channel // 4, channel % 4)


@njit
def measurement(state, cfg):
    """What the sensors report now: ``(x, h, vx, v, theta, q, accelerometer)``, the true values
    ``sensor_delay`` old plus each sensor's white noise."""
    if cfg[C_MEASURED] == 0.0:
        return (
            state[S_X],
            state[S_ALTITUDE],
            state[S_LATERAL_SPEED],
            state[S_SPEED],
            state[S_PITCH],
            state[S_PITCH_RATE],
            state[S_SPECIFIC_FORCE],
        )
    slots = int(cfg[C_SENSOR_DELAY_CYCLES]) + 1
    step = int(state[S_STEP])
    base = S_HISTORY + N_MEASURED * ((step - slots + 1) % slots)
    x = state[base]
    h = state[base + 1]
    vx = state[base + 2]
    v = state[base + 3]
    th = state[base + 4]
    q = state[base + 5]
    f = state[base + 6]
    key = state[S_NOISE_KEY]
    if cfg[C_POSITION_NOISE] > 0.0:
        x += cfg[C_POSITION_NOISE] * _noise(key, step, 0)
    if cfg[C_ALTIMETER_NOISE] > 0.0:
        h += cfg[C_ALTIMETER_NOISE] * _noise(key, step, 1)
    if cfg[C_VELOCIMETER_NOISE] > 0.0:
        vx += cfg[C_VELOCIMETER_NOISE] * _noise(key, step, 2)
        v += cfg[C_VELOCIMETER_NOISE] * _noise(key, step, 3)
    if cfg[C_ATTITUDE_NOISE] > 0.0:
        th += cfg[C_ATTITUDE_NOISE] * _noise(key, step, 4)
    if cfg[C_PITCH_RATE_NOISE] > 0.0:
        q += cfg[C_PITCH_RATE_NOISE] * _noise(key, step, 5)
    if cfg[C_ACCELEROMETER_NOISE] > 0.0:
        f += cfg[C_ACCELEROMETER_NOISE] * _noise(key, step, 6)
    return x, h, vx, v, th, q, f


_INV_POSITION_SCALE = 1.0 / POSITION_SCALE
_INV_LATERAL_SPEED_SCALE = 1.0 / LATERAL_SPEED_SCALE
_INV_SPEED_SCALE = 1.0 / SPEED_SCALE
_INV_PITCH_RATE_SCALE = 1.0 / PITCH_RATE_SCALE
_INV_ACCEL_SCALE = 1.0 / ACCEL_SCALE
_INV_FUEL_SCALE = 1.0 / FUEL_SCALE


@njit_inline
def _write_observation(state, cfg, out, x, h, vx, v, th, q, f):
    out[0] = x * _INV_POSITION_SCALE
    out[1] = h * cfg[C_INV_ALTITUDE_SCALE]
    out[2] = vx * _INV_LATERAL_SPEED_SCALE
    out[3] = v * _INV_SPEED_SCALE
    out[4] = math.sin(th)
    out[5] = math.cos(th)
    out[6] = q * _INV_PITCH_RATE_SCALE
    out[7] = state[S_FLOW] * cfg[C_INV_MAX_FLOW]
    out[8] = state[S_GIMBAL] / cfg[C_GIMBAL_LIMIT]
    out[9] = state[S_FUEL_USED] * _INV_FUEL_SCALE
    out[10] = state[S_IGNITIONS_LEFT] * cfg[C_INV_MAX_IGNITIONS]
    stopping = 0.0
    if v > 0.0:
        stopping = v * v / (2.0 * max(h, 1.0))
        if stopping > STOPPING_DECEL_CAP:
            stopping = STOPPING_DECEL_CAP
    out[11] = stopping * _INV_ACCEL_SCALE
    out[12] = f * _INV_ACCEL_SCALE


@njit_inline
def observe_truth(state, cfg, out):
    """The observation of a state row from its true values (perfect sensors)."""
    _write_observation(
        state, cfg, out, state[S_X], state[S_ALTITUDE], state[S_LATERAL_SPEED], state[S_SPEED],
        state[S_PITCH], state[S_PITCH_RATE], state[S_SPECIFIC_FORCE],
    )  # fmt: skip


@njit
def observe(state, cfg, out):
    """Write the observation of a state row into ``out`` (float32, :data:`OBS_NAMES`), from the
    sensors' readings (:func:`measurement`)."""
    if cfg[C_MEASURED] == 0.0:
        observe_truth(state, cfg, out)
    else:
        x, h, vx, v, th, q, f = measurement(state, cfg)
        _write_observation(state, cfg, out, x, h, vx, v, th, q, f)


@njit
def observe_batch(state, cfg, obs):
    for i in range(state.shape[0]):
        observe(state[i], cfg, obs[i])


# -- batched front-end kernels ---------------------------------------------------------------------


@njit
def reset_rows_batch(indices, values, drawn, keys, sigma, cfg, state, physical, scenarios):
    """Start episodes in the rows ``indices``; the vertical family's ``reset_rows_batch``.

    Row ``j`` of ``values`` is, for ``drawn[j]``, the standard normals drawn for env
    ``indices[j]``, in :data:`SCENARIO_KEYS` order over the variables whose ``sigma[indices[j]]``
    is not 0 (the scenario is ``z * sigma``, exactly 0 where sigma is 0); otherwise the scenario
    itself (12 values). ``keys[j]`` is the episode's key (sensor noise; the gust key is derived
    from it), 0 without noise or gusts. Writes ``state``, ``physical`` and ``scenarios`` rows
    ``indices``.
    """
    h0 = cfg[C_ALTITUDE_SCALE]
    max_ign = cfg[C_MAX_IGNITIONS]
    intensity = cfg[C_GUST_INTENSITY]
    for j in range(indices.shape[0]):
        i = indices[j]
        row = scenarios[i]
        if drawn[j]:
            p = 0
            for kk in range(N_SCENARIO):
                s = sigma[i, kk]
                if s == 0.0:
                    row[kk] = 0.0
                else:
                    row[kk] = values[j, p] * s
                    p += 1
        else:
            for kk in range(N_SCENARIO):
                row[kk] = values[j, kk]
        (mass, speed, beta, drag, delay, lag, normal, wind, x0, vx0, th0, q0) = episode_values(
            cfg, row
        )
        par = physical[i]
        par[P_EXHAUST_VELOCITY] = beta
        par[P_DRAG_AREA] = drag
        par[P_INITIAL_MASS] = mass
        par[P_INITIAL_SPEED] = speed
        par[P_IGNITION_DELAY] = delay
        par[P_ENGINE_TIME_CONSTANT] = lag
        par[P_NORMAL_AREA] = normal
        par[P_WIND] = wind
        par[P_INITIAL_X] = x0
        par[P_INITIAL_LATERAL_SPEED] = vx0
        par[P_INITIAL_PITCH] = th0
        par[P_INITIAL_PITCH_RATE] = q0
        st = state[i]
        st[:] = 0.0
        st[S_X] = x0
        st[S_ALTITUDE] = h0
        st[S_LATERAL_SPEED] = vx0
        st[S_SPEED] = speed
        st[S_PITCH] = th0
        st[S_PITCH_RATE] = q0
        st[S_MASS] = mass
        st[S_IGNITIONS_LEFT] = max_ign
        st[S_IGNITION_ALTITUDE] = -1.0
        st[S_STOP_ALTITUDE] = -1.0
        st[S_LANDING_SPEED] = -1.0
        st[S_LANDING_LATERAL_SPEED] = -1.0
        st[S_LANDING_MISS] = -1.0
        st[S_LANDING_TILT] = -1.0
        st[S_LANDING_PITCH_RATE] = -1.0
        st[S_LANDING_BOUND] = reachable_landing_speed(
            h0, speed, mass, 0.0, max_ign, beta, cfg[C_GRAVITY], cfg[C_MIN_FLOW], cfg[C_MAX_FLOW]
        )
        st[S_ONSET_TIME] = -1.0
        st[S_NOISE_KEY] = keys[j]
        if intensity > 0.0:
            gust_key = gust_key_of(keys[j])
            st[S_GUST_KEY] = gust_key
            eta_u, eta_w = gust_initial(gust_key)
            st[S_GUST_U] = eta_u
            st[S_GUST_W] = eta_w
            gx, gz = gust_velocity(eta_u, eta_w, h0, intensity)
            st[S_GUST_X] = gx
            st[S_GUST_Z] = gz
        k = _constants(par, cfg, st, 0.0)
        st[S_SPECIFIC_FORCE] = specific_force(h0, vx0, speed, th0, mass, 0.0, 0.0, k)
        if cfg[C_MEASURED] != 0.0:  # the sensors' history starts full of the first reading
            for entry in range(int(cfg[C_SENSOR_DELAY_CYCLES]) + 1):
                base = S_HISTORY + N_MEASURED * entry
                st[base] = x0
                st[base + 1] = h0
                st[base + 2] = vx0
                st[base + 3] = speed
                st[base + 4] = th0
                st[base + 5] = q0
                st[base + 6] = st[S_SPECIFIC_FORCE]


if HAVE_NUMBA:
    from numba import njit as _numba_njit
    from numba import prange

    def _inline_copy(func):
        """``func`` compiled again from the same source, for numba to inline into its callers
        (the vertical family's ``_inline_copy``)."""
        return _numba_njit(inline="always", nogil=True, cache=False)(func.py_func)

    _env_step_inline = _inline_copy(env_step)
    _observe_inline = _inline_copy(observe)
else:  # pragma: no cover - plain Python
    prange = range  # type: ignore[misc]
    _env_step_inline = env_step
    _observe_inline = observe


@njit
def step_rows(state, physical, cfg, actions, active, obs, rewards, terminated, truncated):
    """:func:`env_step` and :func:`observe` on the rows where ``active`` is True (an empty
    ``active`` means every row); ``actions`` has shape (N, 3). The other rows and their outputs
    are left untouched."""
    n = state.shape[0]
    every = active.shape[0] == 0
    for i in range(n):
        if every or active[i]:
            r, te, tr_ = _env_step_inline(state[i], physical[i], cfg, actions[i])
            rewards[i] = r
            terminated[i] = te
            truncated[i] = tr_
    for i in range(n):
        if every or active[i]:
            _observe_inline(state[i], cfg, obs[i])


def _step_rows_parallel(state, physical, cfg, actions, active, obs, rewards, terminated, truncated):
    every = active.shape[0] == 0
    for i in prange(state.shape[0]):
        if every or active[i]:
            r, te, tr_ = _env_step_inline(state[i], physical[i], cfg, actions[i])
            rewards[i] = r
            terminated[i] = te
            truncated[i] = tr_
            _observe_inline(state[i], cfg, obs[i])


#: :func:`step_rows` with the rows shared out over numba's threads (same results bit for bit).
step_rows_parallel = njit_parallel(_step_rows_parallel) if HAVE_NUMBA else step_rows


@njit
def observe_rows(state, cfg, indices, obs):
    """:func:`observe` of the rows ``indices`` into the same rows of ``obs``."""
    for j in range(indices.shape[0]):
        i = indices[j]
        _observe_inline(state[i], cfg, obs[i])


# -- one episode from Python ----------------------------------------------------------------------


def start_episode(
    params: PlanarParams | None = None,
    scenario: dict[str, float] | None = None,
    key: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(cfg, state, physical)`` of one episode on a (partial) scenario dict, through
    :func:`reset_rows_batch` as every batch starts its episodes; ``key``: the episode's key."""
    params = params or PlanarParams()
    cfg = params.kernel_vector()
    s = validate_scenario(scenario or {})
    values = np.array([[s[name] for name in SCENARIO_KEYS]], dtype=np.float64)
    state = np.zeros((1, state_width(params)), dtype=np.float64)
    physical = np.zeros((1, N_PARAMS), dtype=np.float64)
    reset_rows_batch(
        np.zeros(1, dtype=np.int64),
        values,
        np.zeros(1, dtype=np.bool_),
        np.array([float(key)]),
        np.zeros((1, N_SCENARIO)),
        cfg,
        state,
        physical,
        np.empty((1, N_SCENARIO)),
    )
    return cfg, state[0], physical[0]


__all__ = [
    "N_ACTIONS",
    "N_OBS",
    "N_PARAMS",
    "N_STATE",
    "OBS_NAMES",
    "env_step",
    "episode_values",
    "measurement",
    "observe",
    "observe_batch",
    "observe_rows",
    "observe_truth",
    "reset_rows_batch",
    "start_episode",
    "state_width",
    "step_rows",
    "step_rows_parallel",
]
