"""One env transition (action -> flow -> physics -> reward, observation), shared by every env.

The single env (:class:`softland_env.env.SoftLandingEnv`) calls :func:`env_step` and
:func:`observe` on one state row; every batched front end (the vector env, the SB3 VecEnv and the
harness, all through :class:`softland_env.batch.EnvBatch`) calls :func:`step_rows` on N rows
(the same functions, inlined), with a mask of the rows still flying. All of them therefore run the
same code, compiled by numba when it is installed.

A state row is a float64 vector indexed by the ``S_*`` constants below, a scenario row holds the
episode's drawn physical values (``P_*``) and ``cfg`` holds the env's settings (``C_*``).
"""

from __future__ import annotations

import math

from softland_env.config import N_SCENARIO
from softland_env.params import slot
from softland_env.physics import (
    EV_BURNOUT,
    EV_LEVEL,
    EV_STOP,
    HAVE_NUMBA,
    advance,
    advance_engine,
    njit,
    njit_inline,
    njit_parallel,
    specific_force,
)

# State row.
S_ALTITUDE = 0  # h [m]
S_SPEED = 1  # v [m/s], downward
S_MASS = 2  # m [kg]
S_FLOW = 3  # fuel flow now [kg/s], 0 when the engine is off
S_TIME = 4  # time since the start of the leg [s]
S_FUEL_USED = 5  # fuel burned so far [kg]
S_IGNITIONS_LEFT = 6  # how many more times the engine can be lit
S_SPECIFIC_FORCE = 7  # accelerometer reading [m/s^2], up
S_IGNITION_ALTITUDE = 8  # altitude at the first ignition [m], -1 before
S_STOP_ALTITUDE = 9  # altitude where the speed reached 0 with the engine on [m], -1 if never
S_BURN_TIME = 10  # time with the engine lit [s]
S_LANDING_SPEED = 11  # speed at touchdown [m/s], -1 before
S_LANDING_BOUND = 12  # best landing speed still reachable [m/s] (reward shaping potential)
S_ENGINE = 13  # ENGINE_OFF, ENGINE_STARTING (commanded lit, thrust not yet on) or ENGINE_RUNNING
S_COMMAND = 14  # commanded flow [kg/s] while starting or running, 0 when off
S_ONSET_TIME = 15  # instant of thrust onset [s] while starting, -1 otherwise
S_NOISE_KEY = 16  # the episode's sensor-noise key (an integer below 2**52), 0 without noise
S_STEP = 17  # cycles since the start of the episode
S_HISTORY = 18  # ring buffer of the true (h, v, accelerometer), sensor_delay_cycles + 1 slots
#: Width of a state row without sensor delay; :func:`state_width` in general.
N_STATE = S_HISTORY + 3

ENGINE_OFF = 0.0
ENGINE_STARTING = 1.0
ENGINE_RUNNING = 2.0

# Scenario row.
P_EXHAUST_VELOCITY = 0  # beta [m/s]
P_DRAG_AREA = 1  # cx * S / 2 * density factor [m^2]
P_INITIAL_MASS = 2  # [kg]
P_INITIAL_SPEED = 3  # [m/s]
P_IGNITION_DELAY = 4  # [s] from the command to thrust onset
P_ENGINE_TIME_CONSTANT = 5  # [s] of the flow's first-order lag
N_PARAMS = 6

# Settings: slots of EnvParams.kernel_vector(), generated from the fields of EnvParams.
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
C_IGNITION_DELAY = slot("ignition_delay")
C_ENGINE_TIME_CONSTANT = slot("engine_time_constant")
C_ALTIMETER_NOISE = slot("altimeter_noise")
C_VELOCIMETER_NOISE = slot("velocimeter_noise")
C_ACCELEROMETER_NOISE = slot("accelerometer_noise")
C_SENSOR_DELAY_CYCLES = slot("sensor_delay_cycles")
C_MEASURED = slot("measured")  # 1 when the sensors are noisy or late, else 0 (v0's fast path)
C_ENGINE_DYNAMICS = slot("engine_dynamics")  # 1 with an ignition delay or a lag, else 0


def state_width(sensor_delay_cycles: int) -> int:
    """Width of a state row whose measurements are ``sensor_delay_cycles`` cycles late."""
    return S_HISTORY + 3 * (int(sensor_delay_cycles) + 1)


# Observation scales (the observation table in the env's docstring).
SPEED_SCALE = 200.0  # m/s
ACCEL_SCALE = 50.0  # m/s^2
FUEL_SCALE = 2000.0  # kg
STOPPING_DECEL_CAP = 500.0  # m/s^2

# Observation slots (the env docstring's Observation Space table).
O_ALTITUDE = 0  # h / initial_altitude
O_SPEED = 1  # v / SPEED_SCALE, downward
O_ACCELEROMETER = 2  # (thrust + drag) / m / ACCEL_SCALE, up
O_THROTTLE = 3  # flow / max_flow (0: engine off)
O_FUEL_USED = 4  # fuel burned / FUEL_SCALE
O_IGNITIONS_LEFT = 5  # ignitions left / max_ignitions
O_STOPPING_DECEL = 6  # v^2 / (2 max(h, 1 m)) / ACCEL_SCALE, capped
N_OBS = 7


@njit
def throttle_to_flow(action, min_flow, max_flow):
    """Commanded flow [kg/s]: 0 for ``action <= 0``, else 60 % + 40 % * action of full flow."""
    if action > 0.0:
        if action > 1.0:
            action = 1.0
        return min_flow + (max_flow - min_flow) * action
    return 0.0


@njit
def reachable_landing_speed(h, v, m, flow, ignitions_left, beta, gravity, min_flow, max_flow):
    """The lowest landing speed [m/s] a constant-deceleration burn can still reach from here.

    Drag is ignored (it only helps). 0 while a soft landing is still possible; for a stage that
    is too low for full thrust, the speed left at the ground; for a lit stage too high for the
    throttle floor, the speed of the fall after it stops; with the engine off for good, the speed
    of the free fall. It is the potential of the reward shaping.
    """
    if v < 0.0:
        v = 0.0
    lit = flow > 0.0
    if not lit and ignitions_left < 1.0:
        return math.sqrt(v * v + 2.0 * gravity * max(h, 0.0))
    if h <= 0.0:
        return v
    a_required = v * v / (2.0 * h)
    a_max = beta * max_flow / m - gravity
    if a_required > a_max:
        return math.sqrt(max(v * v - 2.0 * a_max * h, 0.0))
    if lit:
        a_min = beta * min_flow / m - gravity
        if a_required < a_min:
            return math.sqrt(2.0 * gravity * max(h - v * v / (2.0 * a_min), 0.0))
    return 0.0


@njit
def episode_values(cfg, scenario):
    """The one mapping from a scenario (relative deviations, SCENARIO_KEYS order: mass, speed, cx,
    density, beta, ignition_delay, engine_time_constant) to an episode's physical values:
    ``(initial_mass [kg], initial_speed [m/s], exhaust_velocity [m/s], drag_area [m^2],
    ignition_delay [s], engine_time_constant [s])``."""
    mass = cfg[C_INITIAL_MASS] * (1.0 + scenario[0])
    speed = cfg[C_INITIAL_SPEED] * (1.0 + scenario[1])
    beta = cfg[C_EXHAUST_VELOCITY] * (1.0 + scenario[4])
    drag = cfg[C_DRAG_AREA] * (1.0 + scenario[2]) * (1.0 + scenario[3])
    delay = cfg[C_IGNITION_DELAY] * (1.0 + scenario[5])
    lag = cfg[C_ENGINE_TIME_CONSTANT] * (1.0 + scenario[6])
    return mass, speed, beta, drag, delay, lag


@njit
def episode_values_batch(cfg, scenarios, out):
    """:func:`episode_values` of each row of ``scenarios`` (N, 7) into ``out`` (N, 6), columns
    initial_mass, initial_speed, exhaust_velocity, drag_area, ignition_delay,
    engine_time_constant."""
    for i in range(scenarios.shape[0]):
        mass, speed, beta, drag, delay, lag = episode_values(cfg, scenarios[i])
        out[i, 0] = mass
        out[i, 1] = speed
        out[i, 2] = beta
        out[i, 3] = drag
        out[i, 4] = delay
        out[i, 5] = lag


@njit
def _advance_with_engine(state, scenario, cfg, flow):
    """One cycle of :func:`env_step` with the engine's dynamics: free fall up to the thrust onset
    (located inside the cycle), then the lagged burn; updates the engine's state columns and the
    burn time. Kept out of ``env_step`` so the study's path stays small where it is inlined."""
    h = state[S_ALTITUDE]
    v = state[S_SPEED]
    m = state[S_MASS]
    beta = scenario[P_EXHAUST_VELOCITY]
    drag = scenario[P_DRAG_AREA]
    gravity = cfg[C_GRAVITY]
    dry_mass = cfg[C_DRY_MASS]
    dt = cfg[C_DT]
    substeps = int(cfg[C_SUBSTEPS])
    lag = scenario[P_ENGINE_TIME_CONSTANT]
    engine = state[S_ENGINE]
    elapsed = 0.0
    events = 0
    stop_altitude = -1.0
    lit_time = 0.0
    run_time = dt
    if engine == ENGINE_STARTING:
        to_onset = state[S_ONSET_TIME] - state[S_TIME]
        if to_onset >= dt:
            run_time = 0.0
            to_onset = dt
        # free fall up to the onset instant, located inside the cycle
        h, v, m, _f, elapsed, events, stop_altitude = advance(
            h, v, m, 0.0, to_onset, beta, drag, gravity, dry_mass, 0.0, 1
        )
        if run_time > 0.0 and (events & EV_LEVEL) == 0:
            run_time = dt - to_onset
            engine = ENGINE_RUNNING
            state[S_ONSET_TIME] = -1.0
            flow = state[S_COMMAND] if lag <= 0.0 else 0.0
        else:
            run_time = 0.0
    if run_time > 0.0:
        command_now = state[S_COMMAND] if engine == ENGINE_RUNNING else 0.0
        h, v, m, flow, more, ev, stop, lit_time = advance_engine(
            h,
            v,
            m,
            flow if engine == ENGINE_RUNNING else 0.0,
            run_time,
            beta,
            drag,
            gravity,
            dry_mass,
            0.0,
            substeps,
            command_now,
            lag,
        )
        elapsed += more
        events |= ev
        if stop >= 0.0:
            stop_altitude = stop
        if engine == ENGINE_RUNNING and (ev & (EV_STOP | EV_BURNOUT)) != 0:
            engine = ENGINE_OFF
    state[S_BURN_TIME] += lit_time
    state[S_ENGINE] = engine
    if engine == ENGINE_OFF:
        flow = 0.0
        state[S_COMMAND] = 0.0
    return h, v, m, flow, elapsed, events, stop_altitude


@njit
def env_step(state, scenario, cfg, action):
    """Apply one action for one cycle, in place. Returns ``(reward, terminated, truncated)``."""
    command = throttle_to_flow(action, cfg[C_MIN_FLOW], cfg[C_MAX_FLOW])
    # The engine command for the cycle (written out here, not in a helper: passing the rows to
    # a function costs ~17 ns a row even inlined). Lighting an engine that is off uses an
    # ignition; with an ignition delay it is then starting until the onset instant, and a
    # command of 0 aborts the start.
    engine = state[S_ENGINE]
    flow = state[S_FLOW]
    if command > 0.0:
        if engine == ENGINE_OFF:
            if state[S_IGNITIONS_LEFT] >= 1.0:
                state[S_IGNITIONS_LEFT] -= 1.0
                if state[S_IGNITION_ALTITUDE] < 0.0:
                    state[S_IGNITION_ALTITUDE] = state[S_ALTITUDE]
                if scenario[P_IGNITION_DELAY] > 0.0:
                    engine = ENGINE_STARTING
                    state[S_ONSET_TIME] = state[S_TIME] + scenario[P_IGNITION_DELAY]
                else:
                    engine = ENGINE_RUNNING
                    # with a lag the flow starts from 0 at onset
                    flow = command if scenario[P_ENGINE_TIME_CONSTANT] <= 0.0 else 0.0
                state[S_ENGINE] = engine
        elif engine == ENGINE_RUNNING and scenario[P_ENGINE_TIME_CONSTANT] <= 0.0:
            flow = command
        if engine != ENGINE_OFF:
            state[S_COMMAND] = command
    elif engine != ENGINE_OFF:
        flow = 0.0
        state[S_ENGINE] = ENGINE_OFF
        state[S_COMMAND] = 0.0
        state[S_ONSET_TIME] = -1.0
    mass_before = state[S_MASS]
    beta = scenario[P_EXHAUST_VELOCITY]
    drag = scenario[P_DRAG_AREA]
    gravity = cfg[C_GRAVITY]
    dry_mass = cfg[C_DRY_MASS]
    dt = cfg[C_DT]
    substeps = int(cfg[C_SUBSTEPS])
    h = state[S_ALTITUDE]
    v = state[S_SPEED]
    m = mass_before
    if cfg[C_ENGINE_DYNAMICS] == 0.0:
        flow_lit = flow
        h, v, m, flow, elapsed, events, stop_altitude = advance(
            h, v, m, flow, dt, beta, drag, gravity, dry_mass, 0.0, substeps
        )
        if flow_lit > 0.0:  # the flow is constant while lit, so the burn lasted fuel / flow
            state[S_BURN_TIME] += (mass_before - m) / flow_lit
        if flow <= 0.0 and state[S_ENGINE] != ENGINE_OFF:
            state[S_ENGINE] = ENGINE_OFF
            state[S_COMMAND] = 0.0
    else:
        h, v, m, flow, elapsed, events, stop_altitude = _advance_with_engine(
            state, scenario, cfg, flow
        )
    fuel = mass_before - m
    if (events & EV_STOP) != 0 and state[S_STOP_ALTITUDE] < 0.0:
        state[S_STOP_ALTITUDE] = stop_altitude
    state[S_ALTITUDE] = h
    state[S_SPEED] = v
    state[S_MASS] = m
    state[S_FLOW] = flow
    state[S_TIME] += elapsed
    state[S_FUEL_USED] += fuel
    state[S_SPECIFIC_FORCE] = specific_force(h, v, m, flow, beta, drag)
    if cfg[C_MEASURED] != 0.0:
        _record_measurement(state, cfg)
    reward = -cfg[C_FUEL_PENALTY] * fuel
    terminated = (events & EV_LEVEL) != 0
    # Potential-based shaping with the potential 0 at the end: it sums to a constant over any
    # episode (0 from the design start), so it moves credit in time without changing what is best.
    bound = 0.0
    if not terminated:
        bound = reachable_landing_speed(
            h,
            v,
            m,
            state[S_COMMAND] if state[S_ENGINE] != ENGINE_OFF else flow,
            state[S_IGNITIONS_LEFT],
            beta,
            gravity,
            cfg[C_MIN_FLOW],
            cfg[C_MAX_FLOW],
        )
    reward += cfg[C_SHAPING] * (state[S_LANDING_BOUND] - bound)
    state[S_LANDING_BOUND] = bound
    if terminated:
        state[S_LANDING_SPEED] = v
        reward += cfg[C_SOFT_BONUS] * math.exp(-v / cfg[C_BONUS_SPEED_SCALE])
        reward -= cfg[C_IMPACT_PENALTY] * v
    truncated = (not terminated) and state[S_TIME] >= cfg[C_MAX_TIME] - 1e-9
    return reward, terminated, truncated


# -- sensors: noise and delay ---------------------------------------------------------------------


@njit
def _mix32(x):
    """A 32-bit integer hash (Wellons' lowbias32): the counter-based generator's mixer."""
    x = x & 0xFFFFFFFF
    x ^= x >> 16
    x = (x * 0x7FEB352D) & 0xFFFFFFFF
    x ^= x >> 15
    x = (x * 0x846CA68B) & 0xFFFFFFFF
    x ^= x >> 16
    return x


@njit
def sensor_normal(key, step, channel):
    """The standard normal of sensor ``channel`` in cycle ``step`` of the episode with noise
    ``key``: a counter-based draw (two hashed 32-bit uniforms, Box-Muller), so every front end
    computes the same noise from the state row alone."""
    k = int(key)
    lo = k & 0xFFFFFFFF
    hi = k >> 32
    counter = int(step) * 8 + int(channel) * 2
    a = _mix32(lo ^ _mix32(hi ^ _mix32(counter + 0x9E3779B9)))
    b = _mix32(lo ^ _mix32(hi ^ _mix32(counter + 0x9E3779BA)))
    u1 = (a + 1.0) * 2.3283064365386963e-10  # (0, 1]
    u2 = b * 2.3283064365386963e-10  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit
def _record_measurement(state, cfg):
    """Store this cycle's true (h, v, accelerometer) in the ring buffer and count the cycle."""
    state[S_STEP] += 1.0
    slots = int(cfg[C_SENSOR_DELAY_CYCLES]) + 1
    base = S_HISTORY + 3 * (int(state[S_STEP]) % slots)
    state[base] = state[S_ALTITUDE]
    state[base + 1] = state[S_SPEED]
    state[base + 2] = state[S_SPECIFIC_FORCE]


@njit
def measurement(state, cfg):
    """What the sensors report now: ``(altitude [m], speed [m/s], accelerometer [m/s^2])``, the
    true values ``sensor_delay`` old plus each sensor's white noise."""
    if cfg[C_MEASURED] == 0.0:
        return state[S_ALTITUDE], state[S_SPEED], state[S_SPECIFIC_FORCE]
    slots = int(cfg[C_SENSOR_DELAY_CYCLES]) + 1
    step = int(state[S_STEP])
    base = S_HISTORY + 3 * ((step - slots + 1) % slots)
    h = state[base]
    v = state[base + 1]
    f = state[base + 2]
    key = state[S_NOISE_KEY]
    if cfg[C_ALTIMETER_NOISE] > 0.0:
        h += cfg[C_ALTIMETER_NOISE] * sensor_normal(key, step, 0)
    if cfg[C_VELOCIMETER_NOISE] > 0.0:
        v += cfg[C_VELOCIMETER_NOISE] * sensor_normal(key, step, 1)
    if cfg[C_ACCELEROMETER_NOISE] > 0.0:
        f += cfg[C_ACCELEROMETER_NOISE] * sensor_normal(key, step, 2)
    return h, v, f


_INV_SPEED_SCALE = 1.0 / SPEED_SCALE
_INV_ACCEL_SCALE = 1.0 / ACCEL_SCALE
_INV_FUEL_SCALE = 1.0 / FUEL_SCALE


@njit
def observe_truth(state, cfg, out):
    """Write the observation of a state row from its true values into ``out`` (float32, see the
    env's table): what :func:`observe` writes when the sensors are perfect (v0)."""
    _write_observation(state, cfg, out, state[S_ALTITUDE], state[S_SPEED], state[S_SPECIFIC_FORCE])


@njit
def observe(state, cfg, out):
    """Write the observation of a state row into ``out`` (float32, see the env's table), from the
    sensors' readings (:func:`measurement`)."""
    if cfg[C_MEASURED] == 0.0:
        _write_observation(
            state, cfg, out, state[S_ALTITUDE], state[S_SPEED], state[S_SPECIFIC_FORCE]
        )
    else:
        h, v, f = measurement(state, cfg)
        _write_observation(state, cfg, out, h, v, f)


@njit_inline
def _write_observation(state, cfg, out, h, v, f):
    # multiplications by reciprocals: divisions were a third of the per-env cost of a vector step
    out[O_ALTITUDE] = h * cfg[C_INV_ALTITUDE_SCALE]
    out[O_SPEED] = v * _INV_SPEED_SCALE
    out[O_ACCELEROMETER] = f * _INV_ACCEL_SCALE
    out[O_THROTTLE] = state[S_FLOW] * cfg[C_INV_MAX_FLOW]
    out[O_FUEL_USED] = state[S_FUEL_USED] * _INV_FUEL_SCALE
    out[O_IGNITIONS_LEFT] = state[S_IGNITIONS_LEFT] * cfg[C_INV_MAX_IGNITIONS]
    stopping = 0.0
    if v > 0.0:
        stopping = v * v / (2.0 * max(h, 1.0))
        if stopping > STOPPING_DECEL_CAP:
            stopping = STOPPING_DECEL_CAP
    out[O_STOPPING_DECEL] = stopping * _INV_ACCEL_SCALE


@njit
def observe_batch(state, cfg, obs):
    for i in range(state.shape[0]):
        observe(state[i], cfg, obs[i])


# -- batched front-end kernels (vector env, SB3 VecEnv) --------------------------------------------


@njit
def reset_rows_batch(indices, values, drawn, keys, sigma, cfg, state, params, scenarios):
    """:func:`initial_rows` for the rows ``indices``, in one call, with the same arithmetic.

    Row ``j`` of ``values`` is, for ``drawn[j]``, the standard normals drawn for env
    ``indices[j]``, in :data:`~softland_env.config.SCENARIO_KEYS` order over the variables whose
    ``sigma[indices[j]]`` is not 0 (already truncated, as ``sample_scenarios`` draws them: the
    scenario is ``z * sigma``, exactly 0 where sigma is 0); otherwise the scenario itself (5
    relative deviations). ``keys[j]`` is the episode's sensor-noise key (0 without noise). Writes
    ``state``, ``params`` and ``scenarios`` rows ``indices``.
    """
    h0 = cfg[C_ALTITUDE_SCALE]
    max_ign = cfg[C_MAX_IGNITIONS]
    for j in range(indices.shape[0]):
        i = indices[j]
        row = scenarios[i]
        if drawn[j]:
            p = 0
            for k in range(N_SCENARIO):
                s = sigma[i, k]
                if s == 0.0:
                    row[k] = 0.0
                else:
                    row[k] = values[j, p] * s
                    p += 1
        else:
            for k in range(N_SCENARIO):
                row[k] = values[j, k]
        mass, speed, beta, drag, delay, lag = episode_values(cfg, row)
        par = params[i]
        par[P_EXHAUST_VELOCITY] = beta
        par[P_DRAG_AREA] = drag
        par[P_INITIAL_MASS] = mass
        par[P_INITIAL_SPEED] = speed
        par[P_IGNITION_DELAY] = delay
        par[P_ENGINE_TIME_CONSTANT] = lag
        st = state[i]
        st[:] = 0.0
        st[S_ALTITUDE] = h0
        st[S_SPEED] = speed
        st[S_MASS] = mass
        st[S_IGNITIONS_LEFT] = max_ign
        st[S_IGNITION_ALTITUDE] = -1.0
        st[S_STOP_ALTITUDE] = -1.0
        st[S_LANDING_SPEED] = -1.0
        st[S_LANDING_BOUND] = reachable_landing_speed(
            h0,
            speed,
            mass,
            0.0,
            max_ign,
            beta,
            cfg[C_GRAVITY],
            cfg[C_MIN_FLOW],
            cfg[C_MAX_FLOW],
        )
        st[S_SPECIFIC_FORCE] = specific_force(h0, speed, mass, 0.0, beta, drag)
        st[S_ONSET_TIME] = -1.0
        st[S_NOISE_KEY] = keys[j]
        if cfg[C_MEASURED] != 0.0:  # the sensors' history starts full of the first reading
            for entry in range(int(cfg[C_SENSOR_DELAY_CYCLES]) + 1):
                st[S_HISTORY + 3 * entry] = h0
                st[S_HISTORY + 3 * entry + 1] = speed
                st[S_HISTORY + 3 * entry + 2] = st[S_SPECIFIC_FORCE]


if HAVE_NUMBA:
    from numba import njit as _numba_njit
    from numba import prange

    def _inline_copy(func):
        """``func`` compiled again from the same source, for numba to inline into its callers.

        Same code and options (error model included), so the same results bit for bit; inlining
        saves the call with exploded array arguments, ~20 ns of the ~90 ns of a vector env row.
        Never cached by itself: it only exists inside its (cached) callers.
        """
        return _numba_njit(inline="always", nogil=True, cache=False)(func.py_func)

    _env_step_inline = _inline_copy(env_step)
    _observe_inline = _inline_copy(observe)
    _observe_truth_inline = _inline_copy(observe_truth)
else:  # pragma: no cover - plain Python
    prange = range  # type: ignore[misc]  # numba's prange is range outside numba
    _env_step_inline = env_step
    _observe_inline = observe
    _observe_truth_inline = observe_truth


@njit
def step_rows(state, scenario, cfg, actions, active, obs, rewards, terminated, truncated):
    """:func:`env_step` and :func:`observe` on the rows where ``active`` is True (an empty
    ``active`` means every row), inlined; the other rows and their outputs are left untouched.

    What every batched front end steps with (the vector env, the SB3 VecEnv, the harness). Inlining
    is ~30 % faster than calling; the observations are written in a second pass, whose short,
    branch-light loop pipelines across rows (~7 % of the time of a fused loop). Its branches on
    the mask and on the sensors are taken once, outside the loop, for the same reason.
    """
    n = state.shape[0]
    every = active.shape[0] == 0
    for i in range(n):
        if every or active[i]:
            r, te, tr_ = _env_step_inline(state[i], scenario[i], cfg, actions[i])
            rewards[i] = r
            terminated[i] = te
            truncated[i] = tr_
    if cfg[C_MEASURED] == 0.0:
        if every:
            for i in range(n):
                _observe_truth_inline(state[i], cfg, obs[i])
        else:
            for i in range(n):
                if active[i]:
                    _observe_truth_inline(state[i], cfg, obs[i])
    else:
        for i in range(n):
            if every or active[i]:
                _observe_inline(state[i], cfg, obs[i])


def _step_rows_parallel(state, scenario, cfg, actions, active, obs, rewards, terminated, truncated):
    every = active.shape[0] == 0
    for i in prange(state.shape[0]):
        if every or active[i]:
            r, te, tr_ = _env_step_inline(state[i], scenario[i], cfg, actions[i])
            rewards[i] = r
            terminated[i] = te
            truncated[i] = tr_
            _observe_inline(state[i], cfg, obs[i])


#: :func:`step_rows` with the rows shared out over numba's threads (``prange``): rows are
#: independent, so the results are the serial kernel's, bit for bit. Compiled on first use. In
#: plain Python (no numba), no threads to share out over: the serial kernel itself.
step_rows_parallel = njit_parallel(_step_rows_parallel) if HAVE_NUMBA else step_rows


@njit
def observe_rows(state, cfg, indices, obs):
    """:func:`observe` of the rows ``indices`` into the same rows of ``obs``."""
    for j in range(indices.shape[0]):
        i = indices[j]
        _observe_inline(state[i], cfg, obs[i])
