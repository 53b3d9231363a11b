"""One env transition (action -> flow -> physics -> reward, observation), shared by every env.

The single env (:class:`softland_env.env.SoftLandingEnv`) calls :func:`env_step` and
:func:`observe` on one state row; the vector env calls :func:`step_rows` on N rows (the same
functions, inlined) and the harness :func:`step_active`. All of them therefore
run the same code, compiled by numba when it is installed.

A state row is a float64 vector indexed by the ``S_*`` constants below, a scenario row holds the
episode's drawn physical values (``P_*``) and ``cfg`` holds the env's settings (``C_*``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from softland_env.config import StageParameters
from softland_env.physics import EV_LEVEL, EV_STOP, HAVE_NUMBA, advance, njit, specific_force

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
N_STATE = 13

# Scenario row.
P_EXHAUST_VELOCITY = 0  # beta [m/s]
P_DRAG_AREA = 1  # cx * S / 2 * density factor [m^2]
P_INITIAL_MASS = 2  # [kg]
P_INITIAL_SPEED = 3  # [m/s]
N_PARAMS = 4

# Settings.
C_GRAVITY = 0
C_DT = 1
C_MIN_FLOW = 2
C_MAX_FLOW = 3
C_DRY_MASS = 4
C_SUBSTEPS = 5
C_MAX_TIME = 6
C_FUEL_PENALTY = 7  # reward per kg of fuel burned (subtracted)
C_SOFT_BONUS = 8  # reward at a zero-speed touchdown
C_BONUS_SPEED_SCALE = 9  # [m/s], the bonus decays as exp(-v / scale)
C_IMPACT_PENALTY = 10  # reward per m/s of landing speed (subtracted)
C_ALTITUDE_SCALE = 11  # [m], observation scale of the altitude
C_MAX_IGNITIONS = 12
C_INV_ALTITUDE_SCALE = 13
C_INV_MAX_FLOW = 14
C_INV_MAX_IGNITIONS = 15
C_SHAPING = 16  # reward per m/s of reachable landing speed lost (potential-based shaping)
C_INITIAL_SPEED = 17  # design values an episode starts from (the altitude is C_ALTITUDE_SCALE)
C_INITIAL_MASS = 18
C_EXHAUST_VELOCITY = 19
C_DRAG_AREA = 20  # cx * S / 2
N_CFG = 21

# Observation scales (the observation table in the env's docstring).
SPEED_SCALE = 200.0  # m/s
ACCEL_SCALE = 50.0  # m/s^2
FUEL_SCALE = 2000.0  # kg
STOPPING_DECEL_CAP = 500.0  # m/s^2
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
def env_step(state, scenario, cfg, action):
    """Apply one action for one cycle, in place. Returns ``(reward, terminated, truncated)``."""
    command = throttle_to_flow(action, cfg[C_MIN_FLOW], cfg[C_MAX_FLOW])
    flow = state[S_FLOW]
    if command > 0.0:
        if flow > 0.0:
            flow = command
        elif state[S_IGNITIONS_LEFT] >= 1.0:
            state[S_IGNITIONS_LEFT] -= 1.0
            if state[S_IGNITION_ALTITUDE] < 0.0:
                state[S_IGNITION_ALTITUDE] = state[S_ALTITUDE]
            flow = command
    else:
        flow = 0.0
    mass_before = state[S_MASS]
    flow_lit = flow
    h, v, m, flow, elapsed, events, stop_altitude = advance(
        state[S_ALTITUDE],
        state[S_SPEED],
        mass_before,
        flow,
        cfg[C_DT],
        scenario[P_EXHAUST_VELOCITY],
        scenario[P_DRAG_AREA],
        cfg[C_GRAVITY],
        cfg[C_DRY_MASS],
        0.0,
        int(cfg[C_SUBSTEPS]),
    )
    fuel = mass_before - m
    if (events & EV_STOP) != 0 and state[S_STOP_ALTITUDE] < 0.0:
        state[S_STOP_ALTITUDE] = stop_altitude
    if flow_lit > 0.0:  # the flow is constant while lit, so the burn lasted fuel / flow
        state[S_BURN_TIME] += fuel / flow_lit
    state[S_ALTITUDE] = h
    state[S_SPEED] = v
    state[S_MASS] = m
    state[S_FLOW] = flow
    state[S_TIME] += elapsed
    state[S_FUEL_USED] += fuel
    state[S_SPECIFIC_FORCE] = specific_force(
        h, v, m, flow, scenario[P_EXHAUST_VELOCITY], scenario[P_DRAG_AREA]
    )
    reward = -cfg[C_FUEL_PENALTY] * fuel
    terminated = (events & EV_LEVEL) != 0
    # Potential-based shaping with the potential 0 at the end: it sums to a constant over any
    # episode (0 from the design start), so it moves credit in time without changing what is best.
    bound = 0.0
    if not terminated:
        bound = reachable_landing_speed(
            h, v, m, flow, state[S_IGNITIONS_LEFT], scenario[P_EXHAUST_VELOCITY],
            cfg[C_GRAVITY], cfg[C_MIN_FLOW], cfg[C_MAX_FLOW],
        )
    reward += cfg[C_SHAPING] * (state[S_LANDING_BOUND] - bound)
    state[S_LANDING_BOUND] = bound
    if terminated:
        state[S_LANDING_SPEED] = v
        reward += cfg[C_SOFT_BONUS] * math.exp(-v / cfg[C_BONUS_SPEED_SCALE])
        reward -= cfg[C_IMPACT_PENALTY] * v
    truncated = (not terminated) and state[S_TIME] >= cfg[C_MAX_TIME] - 1e-9
    return reward, terminated, truncated


_INV_SPEED_SCALE = 1.0 / SPEED_SCALE
_INV_ACCEL_SCALE = 1.0 / ACCEL_SCALE
_INV_FUEL_SCALE = 1.0 / FUEL_SCALE


@njit
def observe(state, cfg, out):
    """Write the observation of a state row into ``out`` (float32, see the env's table)."""
    # multiplications by reciprocals: divisions were a third of the per-env cost of a vector step
    h = state[S_ALTITUDE]
    v = state[S_SPEED]
    out[0] = h * cfg[C_INV_ALTITUDE_SCALE]
    out[1] = v * _INV_SPEED_SCALE
    out[2] = state[S_SPECIFIC_FORCE] * _INV_ACCEL_SCALE
    out[3] = state[S_FLOW] * cfg[C_INV_MAX_FLOW]
    out[4] = state[S_FUEL_USED] * _INV_FUEL_SCALE
    out[5] = state[S_IGNITIONS_LEFT] * cfg[C_INV_MAX_IGNITIONS]
    stopping = 0.0
    if v > 0.0:
        stopping = v * v / (2.0 * max(h, 1.0))
        if stopping > STOPPING_DECEL_CAP:
            stopping = STOPPING_DECEL_CAP
    out[6] = stopping * _INV_ACCEL_SCALE


@njit
def observe_batch(state, cfg, obs):
    for i in range(state.shape[0]):
        observe(state[i], cfg, obs[i])


def make_cfg(
    stage: StageParameters,
    *,
    max_time: float,
    max_ignitions: int,
    fuel_penalty: float,
    soft_landing_bonus: float,
    bonus_speed_scale: float,
    impact_penalty: float,
    shaping_weight: float = 0.0,
) -> np.ndarray:
    """The settings vector of an env."""
    cfg = np.zeros(N_CFG, dtype=np.float64)
    cfg[C_GRAVITY] = stage.gravity
    cfg[C_DT] = stage.dt
    cfg[C_MIN_FLOW] = stage.min_flow
    cfg[C_MAX_FLOW] = stage.max_flow
    cfg[C_DRY_MASS] = stage.dry_mass
    cfg[C_SUBSTEPS] = stage.substeps
    cfg[C_MAX_TIME] = max_time
    cfg[C_FUEL_PENALTY] = fuel_penalty
    cfg[C_SOFT_BONUS] = soft_landing_bonus
    cfg[C_BONUS_SPEED_SCALE] = bonus_speed_scale
    cfg[C_IMPACT_PENALTY] = impact_penalty
    cfg[C_ALTITUDE_SCALE] = stage.initial_altitude
    cfg[C_MAX_IGNITIONS] = max_ignitions
    cfg[C_INV_ALTITUDE_SCALE] = 1.0 / stage.initial_altitude
    cfg[C_INV_MAX_FLOW] = 1.0 / stage.max_flow
    cfg[C_INV_MAX_IGNITIONS] = 1.0 / max_ignitions
    cfg[C_SHAPING] = shaping_weight
    cfg[C_INITIAL_SPEED] = stage.initial_speed
    cfg[C_INITIAL_MASS] = stage.initial_mass
    cfg[C_EXHAUST_VELOCITY] = stage.exhaust_velocity
    cfg[C_DRAG_AREA] = stage.drag_area
    return cfg


def initial_rows(cfg: np.ndarray, scenario: Mapping[str, float], state, params) -> None:
    """Fill a state row and a scenario row for the start of an episode, in place.

    One row through :func:`reset_rows_batch`, so the single env, the harness and the vector env
    start their episodes with the same code; ``cfg`` is the env's settings (:func:`make_cfg`).
    """
    from softland_env.config import SCENARIO_KEYS, validate_scenario

    s = validate_scenario(scenario)
    values = np.array([[s[k] for k in SCENARIO_KEYS]], dtype=np.float64)
    reset_rows_batch(
        np.zeros(1, dtype=np.int64), values, np.zeros(1, dtype=np.bool_), np.zeros((1, 5)), cfg,
        state.reshape(1, -1), params.reshape(1, -1), np.empty((1, 5)),
    )


@njit
def step_active(state, scenario, cfg, actions, active, obs, rewards, terminated, truncated):
    """:func:`env_step` and :func:`observe` on the rows where ``active`` is True (others untouched),
    outputs written in place."""
    for i in range(state.shape[0]):
        if active[i]:
            r, te, tr = env_step(state[i], scenario[i], cfg, actions[i])
            rewards[i] = r
            terminated[i] = te
            truncated[i] = tr
            observe(state[i], cfg, obs[i])


# -- batched front-end kernels (vector env, SB3 VecEnv) --------------------------------------------



@njit
def reset_rows_batch(indices, values, drawn, sigma, cfg, state, params, scenarios):
    """:func:`initial_rows` for the rows ``indices``, in one call, with the same arithmetic.

    Row ``j`` of ``values`` is, for ``drawn[j]``, the standard normals drawn for env
    ``indices[j]``, in :data:`~softland_env.config.SCENARIO_KEYS` order over the variables whose
    ``sigma[indices[j]]`` is not 0 (already truncated, as ``sample_scenarios`` draws them: the
    scenario is ``z * sigma``, exactly 0 where sigma is 0); otherwise the scenario itself (5
    relative deviations). Writes ``state``, ``params`` and ``scenarios`` rows ``indices``.
    """
    h0 = cfg[C_ALTITUDE_SCALE]
    max_ign = cfg[C_MAX_IGNITIONS]
    for j in range(indices.shape[0]):
        i = indices[j]
        row = scenarios[i]
        if drawn[j]:
            p = 0
            for k in range(5):
                s = sigma[i, k]
                if s == 0.0:
                    row[k] = 0.0
                else:
                    row[k] = values[j, p] * s
                    p += 1
        else:
            for k in range(5):
                row[k] = values[j, k]
        # StageParameters.episode_values, SCENARIO_KEYS = mass, speed, cx, density, beta
        mass = cfg[C_INITIAL_MASS] * (1.0 + row[0])
        speed = cfg[C_INITIAL_SPEED] * (1.0 + row[1])
        beta = cfg[C_EXHAUST_VELOCITY] * (1.0 + row[4])
        drag = cfg[C_DRAG_AREA] * (1.0 + row[2]) * (1.0 + row[3])
        par = params[i]
        par[P_EXHAUST_VELOCITY] = beta
        par[P_DRAG_AREA] = drag
        par[P_INITIAL_MASS] = mass
        par[P_INITIAL_SPEED] = speed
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
            h0, speed, mass, 0.0, max_ign, beta, cfg[C_GRAVITY], cfg[C_MIN_FLOW],
            cfg[C_MAX_FLOW],
        )
        st[S_SPECIFIC_FORCE] = specific_force(h0, speed, mass, 0.0, beta, drag)


if HAVE_NUMBA:
    from numba import njit as _numba_njit
    from numba import prange

    def _inline_copy(func):
        """``func`` compiled again from the same source, for numba to inline into its callers.

        Same code and options (error model included), so the same results bit for bit; inlining
        saves the call with exploded array arguments, ~20 ns of the ~90 ns of a vector env row.
        """
        return _numba_njit(inline="always", nogil=True, cache=False)(func.py_func)

    _env_step_inline = _inline_copy(env_step)
    _observe_inline = _inline_copy(observe)
else:  # pragma: no cover - plain Python
    prange = range
    _env_step_inline = env_step
    _observe_inline = observe


@njit
def step_rows(state, scenario, cfg, actions, obs, rewards, terminated, truncated):
    """:func:`env_step` and :func:`observe` over all N rows, inlined: :func:`step_active`'s results.

    What the vector env and the SB3 VecEnv step with (~30 % faster than the same loop without inlining).
    The observations are written in a second pass: that short, branch-light loop pipelines
    across rows (~7 % of the time of a fused loop).
    """
    for i in range(state.shape[0]):
        r, te, tr_ = _env_step_inline(state[i], scenario[i], cfg, actions[i])
        rewards[i] = r
        terminated[i] = te
        truncated[i] = tr_
    for i in range(state.shape[0]):
        _observe_inline(state[i], cfg, obs[i])


def _step_rows_parallel(state, scenario, cfg, actions, obs, rewards, terminated, truncated):
    for i in prange(state.shape[0]):
        r, te, tr_ = _env_step_inline(state[i], scenario[i], cfg, actions[i])
        rewards[i] = r
        terminated[i] = te
        truncated[i] = tr_
        _observe_inline(state[i], cfg, obs[i])


if HAVE_NUMBA:
    #: :func:`step_rows` with the rows shared out over numba's threads (``prange``): rows are
    #: independent, so the results are the serial kernel's, bit for bit. Compiled on first use.
    step_rows_parallel = _numba_njit(parallel=True, nogil=True, cache=False)(_step_rows_parallel)
else:  # pragma: no cover - plain Python: no threads to share out over
    step_rows_parallel = step_rows


@njit
def observe_rows(state, cfg, indices, obs):
    """:func:`observe` of the rows ``indices`` into the same rows of ``obs``."""
    for j in range(indices.shape[0]):
        i = indices[j]
        _observe_inline(state[i], cfg, obs[i])
