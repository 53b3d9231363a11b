"""The vertical family's JAX twin: SoftLanding-v0 and SoftLandingHard-v0 as pure functions.

A gymnax-style functional env (:class:`SoftLanding`, with :class:`EnvParams` and
:class:`EnvState` as frozen dataclass pytrees) whose transition mirrors the numba one function by
function: each function here is named after the one it mirrors in :mod:`softland_env.physics`
(the integration and its event location) or :mod:`softland_env.transition` (the engine command,
the reward and its shaping, the sensors, the observation), and says so. Python ``if`` becomes
``jnp.where``, ``while`` and ``break`` become ``lax.while_loop`` with the same stopping rules, so
the two compute the same numbers to float rounding: ``tests/softland_env/test_jax_parity.py`` is
the contract between them. A physics change must reach both sides.

Floats are JAX's default float type (float64 under ``jax_enable_x64``, the parity contract;
float32 otherwise). The settings stay Python floats in :class:`EnvParams`, so they take that type
when traced. The sensor noise's counter-based generator is 32-bit integer arithmetic, done here in
``uint32``: the same noise as the numba env's, bit for bit in its integers, in either float type.

SI units throughout, as in the numba modules.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax

from softland_env import transition as tr
from softland_env.config import SCENARIO_KEYS, validate_scenario
from softland_env.jax._common import (
    Box,
    Environment,
    _f,
    _float_dtype,
    _safe,
    _static_zero,
    noise_key_words,
    sample_noise_key,
    scenario_row,
    sensor_normal,
    sensor_words,
    truncated_scenario,
)
from softland_env.params import KERNEL_LAYOUT
from softland_env.params import EnvParams as StageParams
from softland_env.physics import (
    _LOCATE_MAX_ITER,
    _LOCATE_TOL,
    EV_BURNOUT,
    EV_LEVEL,
    EV_STOP,
    RHO_COEFFS,
)
from softland_env.spaces import OBS_HIGH, OBS_HIGH_MEASURED, OBS_LOW, OBS_LOW_MEASURED

Array = jax.Array

_R0, _R1, _R2, _R3 = RHO_COEFFS
ENGINE_OFF = int(tr.ENGINE_OFF)
ENGINE_STARTING = int(tr.ENGINE_STARTING)
ENGINE_RUNNING = int(tr.ENGINE_RUNNING)


# -- settings and state ---------------------------------------------------------------------------

#: The settings that pick code paths and shapes (static under jit).
_PARAMS_META = ("sensor_delay_cycles", "measured", "engine_dynamics", "noisy")


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=[
        "gravity",
        "dt",
        "min_flow",
        "max_flow",
        "dry_mass",
        "max_time",
        "fuel_penalty",
        "soft_landing_bonus",
        "bonus_speed_scale",
        "impact_penalty",
        "initial_altitude",
        "max_ignitions",
        "inv_altitude_scale",
        "inv_max_flow",
        "inv_max_ignitions",
        "shaping_weight",
        "initial_speed",
        "initial_mass",
        "exhaust_velocity",
        "drag_area",
        "ignition_delay",
        "engine_time_constant",
        "altimeter_noise",
        "velocimeter_noise",
        "accelerometer_noise",
        "soft_landing_speed",
        "sigma",
        "substeps",
    ],
    meta_fields=list(_PARAMS_META),
)
@dataclasses.dataclass(frozen=True)
class EnvParams:
    """The settings the transition reads (gymnax's ``EnvParams``), a pytree.

    Built from the numba env's settings (:class:`softland_env.params.EnvParams`) by
    :meth:`from_settings`, from the same kernel vector the numba kernels read, so both sides use
    the same numbers (the reciprocals included). The numeric fields are leaves (Python floats,
    typed when traced; ``substeps``, the RK4 steps per cycle, a Python int); ``sigma`` holds the
    effective sigma of each scenario variable in ``SCENARIO_KEYS`` order. The meta fields pick
    code paths and shapes, as the numba kernels' flags do: ``sensor_delay_cycles`` (the ring
    buffer's length - 1), ``measured`` (the observation is the sensors', not the truth),
    ``engine_dynamics`` (ignition delay or lag possible), ``noisy`` (each episode draws a noise
    key).
    """

    gravity: Any
    dt: Any
    min_flow: Any
    max_flow: Any
    dry_mass: Any
    max_time: Any
    fuel_penalty: Any
    soft_landing_bonus: Any
    bonus_speed_scale: Any
    impact_penalty: Any
    initial_altitude: Any
    max_ignitions: Any
    inv_altitude_scale: Any
    inv_max_flow: Any
    inv_max_ignitions: Any
    shaping_weight: Any
    initial_speed: Any
    initial_mass: Any
    exhaust_velocity: Any
    drag_area: Any
    ignition_delay: Any
    engine_time_constant: Any
    altimeter_noise: Any
    velocimeter_noise: Any
    accelerometer_noise: Any
    soft_landing_speed: Any
    sigma: Any
    substeps: Any = 1
    sensor_delay_cycles: int = 0
    measured: bool = False
    engine_dynamics: bool = False
    noisy: bool = False

    @classmethod
    def from_settings(cls, settings: StageParams) -> EnvParams:
        """The twin's settings from the numba env's (its kernel vector, slot by slot)."""
        vector = settings.kernel_vector()
        numeric = {name: float(vector[KERNEL_LAYOUT.index(name)]) for name in cls.kernel_names()}
        sigma = settings.sigma
        return cls(
            **numeric,
            soft_landing_speed=float(settings.soft_landing_speed),
            sigma=tuple(float(sigma[k]) for k in SCENARIO_KEYS),
            substeps=int(settings.substeps),
            sensor_delay_cycles=int(settings.sensor_delay_cycles),
            measured=bool(settings.measured),
            engine_dynamics=bool(settings.engine_dynamics),
            noisy=bool(settings.noisy),
        )

    @classmethod
    def kernel_names(cls) -> tuple[str, ...]:
        """The numeric fields read from the numba kernel vector (every field but the meta
        fields, ``sigma`` and ``soft_landing_speed``)."""
        skip = set(_PARAMS_META) | {"sigma", "soft_landing_speed", "substeps"}
        return tuple(f.name for f in dataclasses.fields(cls) if f.name not in skip)

    @property
    def history_slots(self) -> int:
        return self.sensor_delay_cycles + 1


_STATE_FIELDS = (
    # the numba state row's slots (softland_env.transition.S_*), in its order
    "altitude",
    "speed",
    "mass",
    "flow",
    "time",
    "fuel_used",
    "ignitions_left",
    "specific_force",
    "ignition_altitude",
    "stop_altitude",
    "burn_time",
    "landing_speed",
    "landing_bound",
    "engine",
    "command",
    "onset_time",
    "noise_key",
    "step",
    "history",
    # the episode's physical values (the numba scenario row, P_*) and its scenario
    "exhaust_velocity",
    "drag_area",
    "initial_mass",
    "initial_speed",
    "ignition_delay",
    "engine_time_constant",
    "scenario",
)


@functools.partial(
    jax.tree_util.register_dataclass, data_fields=list(_STATE_FIELDS), meta_fields=[]
)
@dataclasses.dataclass(frozen=True)
class EnvState:
    """One episode's state (gymnax's ``EnvState``), a pytree: the numba state row's slots by name
    (``softland_env.transition.S_*``, same units) plus the episode's physical values (its
    ``P_*`` row) and scenario, which the numba env keeps beside the row.

    ``engine`` is an int32 (``ENGINE_OFF`` 0, ``ENGINE_STARTING`` 1, ``ENGINE_RUNNING`` 2);
    ``noise_key`` is the episode's noise key as two uint32 words (low, high); ``step`` is an
    int32; ``history`` is the sensors' ring buffer, (sensor_delay_cycles + 1, 3) of true
    (h, v, accelerometer). :func:`state_row` gives the numba row.
    """

    altitude: Array
    speed: Array
    mass: Array
    flow: Array
    time: Array
    fuel_used: Array
    ignitions_left: Array
    specific_force: Array
    ignition_altitude: Array
    stop_altitude: Array
    burn_time: Array
    landing_speed: Array
    landing_bound: Array
    engine: Array
    command: Array
    onset_time: Array
    noise_key: Array
    step: Array
    history: Array
    exhaust_velocity: Array
    drag_area: Array
    initial_mass: Array
    initial_speed: Array
    ignition_delay: Array
    engine_time_constant: Array
    scenario: Array

    def replace(self, **changes: Any) -> EnvState:
        return dataclasses.replace(self, **changes)


def state_row(state: EnvState) -> Array:
    """The numba env's state row of ``state`` (``softland_env.transition.S_*`` layout); batched
    states give batched rows. Float64 is exact only under ``jax_enable_x64`` (the noise key)."""
    words = state.noise_key.astype(_float_dtype())
    key = words[..., 0] + words[..., 1] * 4294967296.0
    columns = [getattr(state, name) for name in _STATE_FIELDS[: tr.S_NOISE_KEY]]
    columns += [key, state.step]
    scalars = jnp.stack([_f(c) for c in columns], axis=-1)
    history = state.history.reshape(state.history.shape[:-2] + (-1,))
    return jnp.concatenate([scalars, _f(history)], axis=-1)


def physical_row(state: EnvState) -> Array:
    """The numba env's physical-values row of ``state`` (``softland_env.transition.P_*``)."""
    names = (
        "exhaust_velocity",
        "drag_area",
        "initial_mass",
        "initial_speed",
        "ignition_delay",
        "engine_time_constant",
    )
    return jnp.stack([getattr(state, n) for n in names], axis=-1)


# -- the physics core (mirrors softland_env.physics) ----------------------------------------------


def air_density(h: Any) -> Any:
    """Mirrors :func:`softland_env.physics.air_density`: the study's polynomial, never < 0."""
    k = h * 1e-3
    rho = _R0 + k * (_R1 + k * (_R2 + k * _R3))
    return jnp.where(rho < 0.0, 0.0, rho)


def acceleration(h: Any, v: Any, m: Any, thrust: Any, drag_area: Any, gravity: Any) -> Any:
    """Mirrors :func:`softland_env.physics.acceleration`: dv/dt [m/s^2], downward."""
    return gravity - (thrust + drag_area * air_density(h) * v * jnp.abs(v)) / m


def specific_force(h: Any, v: Any, m: Any, flow: Any, beta: Any, drag_area: Any) -> Any:
    """Mirrors :func:`softland_env.physics.specific_force`: the accelerometer, up [m/s^2]."""
    return (beta * flow + drag_area * air_density(h) * v * jnp.abs(v)) / m


def lagged_flow(flow: Any, command: Any, lag: Any, t: Any) -> Any:
    """Mirrors :func:`softland_env.physics.lagged_flow`: the lag's exact flow ``t`` s on."""
    if _static_zero(lag):
        return flow
    lagging = lag > 0.0
    return jnp.where(lagging, command + (flow - command) * jnp.exp(-t / _safe(lag, lagging)), flow)


def lagged_mass(m: Any, flow: Any, command: Any, lag: Any, t: Any) -> Any:
    """Mirrors :func:`softland_env.physics.lagged_mass`: the mass ``t`` s on (exact)."""
    if _static_zero(lag):
        return m - t * flow
    lagging = lag > 0.0
    safe_lag = _safe(lag, lagging)
    return jnp.where(
        lagging,
        m - command * t + (flow - command) * lag * jnp.expm1(-t / safe_lag),
        m - t * flow,
    )


def rk4(
    h: Any,
    v: Any,
    m: Any,
    flow: Any,
    tau: Any,
    beta: Any,
    drag_area: Any,
    gravity: Any,
    command: Any = 0.0,
    lag: Any = 0.0,
) -> tuple[Any, Any, Any]:
    """Mirrors :func:`softland_env.physics.rk4`: one classical RK4 step, the mass exact.

    Without a lag the lagged flow and mass are the constant flow's (``lagged_flow`` and
    ``lagged_mass`` reduce to them), so one expression serves both of the numba branches."""
    half = 0.5 * tau
    thrust = beta * flow
    if _static_zero(lag):
        thrust_half = thrust
        thrust_end = thrust
        m_half = m - half * flow
        m_end = m - tau * flow
    else:
        thrust_half = beta * lagged_flow(flow, command, lag, half)
        thrust_end = beta * lagged_flow(flow, command, lag, tau)
        m_half = lagged_mass(m, flow, command, lag, half)
        m_end = lagged_mass(m, flow, command, lag, tau)
    a1 = acceleration(h, v, m, thrust, drag_area, gravity)
    v2 = v + half * a1
    a2 = acceleration(h - half * v, v2, m_half, thrust_half, drag_area, gravity)
    v3 = v + half * a2
    a3 = acceleration(h - half * v2, v3, m_half, thrust_half, drag_area, gravity)
    v4 = v + tau * a3
    a4 = acceleration(h - tau * v3, v4, m_end, thrust_end, drag_area, gravity)
    h_new = h - tau * (v + 2.0 * v2 + 2.0 * v3 + v4) / 6.0
    v_new = v + tau * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    return h_new, v_new, m_end


def locate(
    h: Any,
    v: Any,
    m: Any,
    flow: Any,
    t_max: Any,
    beta: Any,
    drag_area: Any,
    gravity: Any,
    on_speed: bool,
    level: Any,
    command: Any = 0.0,
    lag: Any = 0.0,
    *,
    g1: Any = None,
    active: Any = True,
) -> Any:
    """Mirrors :func:`softland_env.physics.locate`: the event time in (0, t_max], by the same
    bracketed Newton iteration (same start, same stopping rules, same fallbacks to bisection).

    ``on_speed`` is static. ``g1``: the event function at ``t_max`` when the caller has it (the
    numba function computes it from the same RK4 step, so the value is the same). ``active``:
    where False the loop does not iterate (its result is then unused); a batch iterates only as
    long as some row still searches.
    """
    dtype = _float_dtype()
    t_max = jnp.asarray(t_max, dtype)
    g0 = v if on_speed else h - level
    if g1 is None:
        h1, v1, _ = rk4(h, v, m, flow, t_max, beta, drag_area, gravity, command, lag)
        g1 = v1 if on_speed else h1 - level
    differ = g0 != g1
    tau0 = jnp.where(differ, t_max * g0 / _safe(g0 - g1, differ), t_max)

    def body(carry: tuple[Any, ...]) -> tuple[Any, ...]:
        i, tau, lo, hi, _done = carry
        hh, vv, mm = rk4(h, v, m, flow, tau, beta, drag_area, gravity, command, lag)
        if on_speed:
            val = vv
            thrust = beta * lagged_flow(flow, command, lag, tau)
            slope = acceleration(hh, vv, mm, thrust, drag_area, gravity)
        else:
            val = hh - level
            slope = -vv
        above = val > 0.0
        lo = jnp.where(above, tau, lo)
        hi = jnp.where(above, hi, tau)
        converged = (jnp.abs(val) < _LOCATE_TOL) | (hi - lo < 1e-14)
        mid = 0.5 * (lo + hi)
        steep = slope != 0.0
        nxt = jnp.where(steep, tau - val / _safe(slope, steep), mid)
        nxt = jnp.where((lo < nxt) & (nxt < hi), nxt, mid)
        return i + 1, jnp.where(converged, tau, nxt), lo, hi, converged

    def searching(carry: tuple[Any, ...]) -> Any:
        i, _tau, _lo, _hi, done = carry
        return jnp.logical_not(done) & (i < _LOCATE_MAX_ITER)

    zero = jnp.zeros_like(tau0)
    init = (jnp.int32(0), tau0, zero, zero + t_max, jnp.logical_not(active))
    return lax.while_loop(searching, body, init)[1]


def _burnout_time(
    m: Any, flow: Any, command: Any, lag: Any, dry_mass: Any, t_max: Any, *, active: Any = True
) -> Any:
    """Mirrors :func:`softland_env.physics._burnout_time`: when the lagged burn reaches the dry
    mass (Newton on the exact mass). ``active``: as for :func:`locate`."""
    dtype = _float_dtype()
    t_max = jnp.asarray(t_max, dtype)

    def body(carry: tuple[Any, ...]) -> tuple[Any, ...]:
        i, tau, lo, hi, _done = carry
        val = lagged_mass(m, flow, command, lag, tau) - dry_mass
        above = val > 0.0
        lo = jnp.where(above, tau, lo)
        hi = jnp.where(above, hi, tau)
        converged = (jnp.abs(val) < _LOCATE_TOL) | (hi - lo < 1e-14)
        mid = 0.5 * (lo + hi)
        rate = lagged_flow(flow, command, lag, tau)
        burning = rate > 0.0
        nxt = jnp.where(burning, tau + val / _safe(rate, burning), mid)
        nxt = jnp.where((lo < nxt) & (nxt < hi), nxt, mid)
        return i + 1, jnp.where(converged, tau, nxt), lo, hi, converged

    def searching(carry: tuple[Any, ...]) -> Any:
        i, _tau, _lo, _hi, done = carry
        return jnp.logical_not(done) & (i < _LOCATE_MAX_ITER)

    zero = jnp.zeros_like(t_max)
    init = (jnp.int32(0), 0.5 * t_max, zero, t_max, jnp.logical_not(active))
    return lax.while_loop(searching, body, init)[1]


def advance(
    h: Any,
    v: Any,
    m: Any,
    flow: Any,
    dt: Any,
    beta: Any,
    drag_area: Any,
    gravity: Any,
    dry_mass: Any,
    level: Any,
    substeps: Any,
) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.physics.advance`: one cycle at constant flow, events located.
    Returns ``(h, v, m, flow, elapsed, events, stop_altitude)``."""
    h, v, m, flow, elapsed, events, stop_altitude, _lit = advance_engine(
        h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, level, substeps, 0.0, 0.0
    )
    return h, v, m, flow, elapsed, events, stop_altitude


def advance_engine(
    h: Any,
    v: Any,
    m: Any,
    flow: Any,
    dt: Any,
    beta: Any,
    drag_area: Any,
    gravity: Any,
    dry_mass: Any,
    level: Any,
    substeps: Any,
    command: Any,
    lag: Any,
) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.physics.advance_engine`: one cycle with the engine's lag.

    The numba ``while t_left > 0`` loop over the events of a sub-step is a ``lax.while_loop``
    whose body takes the same branch (by ``jnp.where``): a shutdown at zero speed or a burnout
    found at the top (the numba ``continue``), a quiet sub-step (``break``), or an event located
    inside it (touchdown: ``return``; stop, burnout: go on with the time left). The numba
    ``for`` over the sub-steps is the same loop, counting them (``substeps`` may be traced): a
    sub-step ends where the numba ``while`` ends. A ``dt`` of 0 leaves everything as it is (no
    iteration), as not calling it does.
    Returns ``(h, v, m, flow, elapsed, events, stop_altitude, lit_time)``.
    """
    dtype = _float_dtype()
    static_lag = _static_zero(lag)
    lagging = False if static_lag else lag > 0.0
    sub = jnp.asarray(dt, dtype) / substeps
    carry: tuple[Any, ...] = (
        jnp.asarray(h, dtype),
        jnp.asarray(v, dtype),
        jnp.asarray(m, dtype),
        jnp.asarray(flow, dtype),
        jnp.asarray(command, dtype),
        sub,  # t_left
        jnp.int32(0),  # events
        jnp.zeros((), dtype),  # elapsed
        jnp.zeros((), dtype),  # lit_time
        jnp.full((), -1.0, dtype),  # stop_altitude
        jnp.bool_(False),  # finished (touchdown: the numba return)
        jnp.int32(0),  # sub-steps done
    )

    def body(c: tuple[Any, ...]) -> tuple[Any, ...]:
        h, v, m, flow, command, t_left, events, elapsed, lit_time, stop_alt, finished, done = c
        lit = flow > 0.0
        if not static_lag:
            lit = lit | (lagging & (command > 0.0))
        pre_stop = lit & (v <= 0.0)  # lit while not descending: shuts down at once
        pre_burnout = lit & ~pre_stop & (m <= dry_mass)
        normal = ~(pre_stop | pre_burnout)
        h1, v1, m1 = rk4(h, v, m, flow, t_left, beta, drag_area, gravity, command, lag)
        # with thrust the speed turns negative and the altitude rises again, so a touchdown
        # can hide inside the cycle even when h1 > level: look up to the stop
        stopping = lit & (v1 <= 0.0)
        to_stop = normal & stopping
        t_stop = locate(
            h, v, m, flow, t_left, beta, drag_area, gravity, True, 0.0, command, lag,
            g1=v1, active=to_stop,
        )  # fmt: skip
        h_stop, _v, _m = rk4(h, v, m, flow, t_stop, beta, drag_area, gravity, command, lag)
        level_after_stop = to_stop & (h_stop <= level)
        to_level = level_after_stop | (normal & ~stopping & (h1 <= level))
        t_level = locate(
            h, v, m, flow, jnp.where(level_after_stop, t_stop, t_left),
            beta, drag_area, gravity, False, level, command, lag,
            g1=jnp.where(level_after_stop, h_stop - level, h1 - level), active=to_level,
        )  # fmt: skip
        kind = jnp.where(to_level, EV_LEVEL, jnp.where(to_stop, EV_STOP, 0))
        tau = jnp.where(to_level, t_level, jnp.where(to_stop, t_stop, t_left))
        burning_out = normal & lit & (m1 < dry_mass)
        t_burnout = (m - dry_mass) / _safe(flow, flow > 0.0)
        if not static_lag:
            t_burnout = jnp.where(
                lagging,
                _burnout_time(
                    m, flow, command, lag, dry_mass, t_left, active=burning_out & lagging
                ),
                t_burnout,
            )
        burnout = burning_out & ((kind == 0) | (t_burnout < tau))
        tau = jnp.where(burnout, t_burnout, tau)
        kind = jnp.where(burnout, EV_BURNOUT, kind)
        lit_time = jnp.where(normal & lit, lit_time + tau, lit_time)
        calm = normal & (kind == 0)
        event = normal & (kind != 0)
        at_level = event & (kind == EV_LEVEL)
        at_stop = event & (kind == EV_STOP)
        at_burnout = event & (kind == EV_BURNOUT)
        he, ve, me = rk4(h, v, m, flow, tau, beta, drag_area, gravity, command, lag)
        flow_calm = lagged_flow(flow, command, lag, t_left)
        flow_event = lagged_flow(flow, command, lag, tau)
        # a touchdown located at the very instant of a stop can come out at -1e-11 m/s
        v_level = jnp.where(ve < 0.0, 0.0, ve)
        new_h = jnp.where(calm, h1, jnp.where(at_level, level, jnp.where(event, he, h)))
        new_v = jnp.where(
            calm,
            v1,
            jnp.where(at_level, v_level, jnp.where(at_stop, 0.0, jnp.where(event, ve, v))),
        )
        new_m = jnp.where(calm, m1, jnp.where(at_burnout, dry_mass, jnp.where(event, me, m)))
        new_flow = jnp.where(calm, flow_calm, jnp.where(at_level, flow_event, 0.0))
        new_command = jnp.where(calm | at_level, command, 0.0)
        new_events = (
            events
            | jnp.where(event, kind, 0)
            | jnp.where(pre_stop, EV_STOP, 0)
            | jnp.where(pre_burnout, EV_BURNOUT, 0)
        )
        new_elapsed = jnp.where(calm, elapsed + t_left, jnp.where(event, elapsed + tau, elapsed))
        new_t_left = jnp.where(event, t_left - tau, t_left)
        new_stop = jnp.where(pre_stop, h, jnp.where(at_stop, he, stop_alt))
        # the sub-step is over where the numba while loop ends: a break, or no time left
        over = calm | (new_t_left <= 0.0)
        return (
            new_h,
            new_v,
            new_m,
            new_flow,
            new_command,
            jnp.where(over, sub, new_t_left),
            new_events.astype(jnp.int32),
            new_elapsed,
            lit_time,
            new_stop,
            finished | at_level,
            jnp.where(over, done + 1, done).astype(jnp.int32),
        )

    def flying(c: tuple[Any, ...]) -> Any:
        finished, done = c[10], c[11]
        return (sub > 0.0) & ~finished & (done < substeps)

    carry = lax.while_loop(flying, body, carry)
    h, v, m, flow, _command, _t, events, elapsed, lit_time, stop_altitude, _fin, _n = carry
    return h, v, m, flow, elapsed, events, stop_altitude, lit_time


# -- the transition (mirrors softland_env.transition) ---------------------------------------------


def throttle_to_flow(action: Any, min_flow: Any, max_flow: Any) -> Any:
    """Mirrors :func:`softland_env.transition.throttle_to_flow`: the commanded flow [kg/s], 0 for
    ``action <= 0`` (and for NaN, which ``action > 0`` rejects)."""
    clipped = jnp.where(action > 1.0, 1.0, action)
    return jnp.where(action > 0.0, min_flow + (max_flow - min_flow) * clipped, 0.0)


def reachable_landing_speed(
    h: Any,
    v: Any,
    m: Any,
    flow: Any,
    ignitions_left: Any,
    beta: Any,
    gravity: Any,
    min_flow: Any,
    max_flow: Any,
) -> Any:
    """Mirrors :func:`softland_env.transition.reachable_landing_speed`: the shaping potential,
    the lowest landing speed [m/s] a constant-deceleration burn can still reach."""
    v = jnp.where(v < 0.0, 0.0, v)
    lit = flow > 0.0
    falling_for_good = ~lit & (ignitions_left < 1.0)
    free_fall = jnp.sqrt(v * v + 2.0 * gravity * jnp.where(h > 0.0, h, 0.0))
    on_ground = h <= 0.0
    a_required = v * v / (2.0 * _safe(h, ~on_ground))
    a_max = beta * max_flow / m - gravity
    too_low = a_required > a_max
    left_at_ground = jnp.sqrt(jnp.maximum(v * v - 2.0 * a_max * h, 0.0))
    a_min = beta * min_flow / m - gravity
    too_high = lit & (a_required < a_min)
    stop_distance = v * v / (2.0 * _safe(a_min, a_min != 0.0))
    after_stop = jnp.sqrt(2.0 * gravity * jnp.maximum(h - stop_distance, 0.0))
    out = jnp.where(too_high, after_stop, 0.0)
    out = jnp.where(too_low, left_at_ground, out)
    out = jnp.where(on_ground, v, out)
    return jnp.where(falling_for_good, free_fall, out)


def episode_values(params: EnvParams, scenario: Any) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.transition.episode_values`: a scenario (7 relative deviations,
    SCENARIO_KEYS order) to ``(initial_mass, initial_speed, exhaust_velocity, drag_area,
    ignition_delay, engine_time_constant)``."""
    mass = params.initial_mass * (1.0 + scenario[0])
    speed = params.initial_speed * (1.0 + scenario[1])
    beta = params.exhaust_velocity * (1.0 + scenario[4])
    drag = params.drag_area * (1.0 + scenario[2]) * (1.0 + scenario[3])
    delay = params.ignition_delay * (1.0 + scenario[5])
    lag = params.engine_time_constant * (1.0 + scenario[6])
    return mass, speed, beta, drag, delay, lag


def initial_state(scenario: Any, noise_key: Any, params: EnvParams) -> EnvState:
    """Mirrors one row of :func:`softland_env.transition.reset_rows_batch` (a given scenario):
    the start of an episode. ``scenario``: (7,) relative deviations; ``noise_key``: (2,) uint32
    words (0 without noise)."""
    dtype = _float_dtype()
    scenario = jnp.asarray(scenario, dtype)
    mass, speed, beta, drag, delay, lag = episode_values(params, scenario)
    h0 = _f(params.initial_altitude)
    max_ign = _f(params.max_ignitions)
    force = specific_force(h0, speed, mass, 0.0, beta, drag)
    bound = reachable_landing_speed(
        h0, speed, mass, 0.0, max_ign, beta, params.gravity, params.min_flow, params.max_flow
    )
    zero = jnp.zeros((), dtype)
    minus_one = jnp.full((), -1.0, dtype)
    history = jnp.zeros((params.history_slots, 3), dtype)
    if params.measured:  # the sensors' history starts full of the first reading
        history = history + jnp.stack([h0, speed, force])
    return EnvState(
        altitude=h0,
        speed=_f(speed),
        mass=_f(mass),
        flow=zero,
        time=zero,
        fuel_used=zero,
        ignitions_left=max_ign,
        specific_force=_f(force),
        ignition_altitude=minus_one,
        stop_altitude=minus_one,
        burn_time=zero,
        landing_speed=minus_one,
        landing_bound=_f(bound),
        engine=jnp.int32(ENGINE_OFF),
        command=zero,
        onset_time=minus_one,
        noise_key=jnp.asarray(noise_key, jnp.uint32).reshape(2),
        step=jnp.int32(0),
        history=history,
        exhaust_velocity=_f(beta),
        drag_area=_f(drag),
        initial_mass=_f(mass),
        initial_speed=_f(speed),
        ignition_delay=_f(delay),
        engine_time_constant=_f(lag),
        scenario=scenario,
    )


def sample_scenario(key: Any, params: EnvParams) -> Array:
    """A scenario drawn as :func:`softland_env.config.sample_scenarios` draws one
    (:func:`~softland_env.jax._common.truncated_scenario` of the settings' sigmas)."""
    return truncated_scenario(key, params.sigma)


def _advance_with_engine(state: EnvState, params: EnvParams, flow: Any) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.transition._advance_with_engine`: free fall up to the thrust
    onset (inside the cycle), then the lagged burn. Returns ``(h, v, m, flow, elapsed, events,
    stop_altitude, state)`` with the state's engine columns and burn time updated."""
    h, v, m = state.altitude, state.speed, state.mass
    beta, drag = state.exhaust_velocity, state.drag_area
    gravity, dry_mass, dt = params.gravity, params.dry_mass, params.dt
    lag = state.engine_time_constant
    engine = state.engine
    starting = engine == ENGINE_STARTING
    to_onset = state.onset_time - state.time
    late = to_onset >= dt
    run_time = jnp.where(starting & late, 0.0, dt)
    to_onset = jnp.where(late, dt, to_onset)
    # free fall up to the onset instant (a cycle of 0 where the engine is not starting: no-op)
    h, v, m, _f0, elapsed, events, stop_altitude = advance(
        h, v, m, 0.0, jnp.where(starting, to_onset, 0.0), beta, drag, gravity, dry_mass, 0.0, 1
    )
    onset = starting & (run_time > 0.0) & ((events & EV_LEVEL) == 0)
    run_time = jnp.where(starting, jnp.where(onset, dt - to_onset, 0.0), run_time)
    engine = jnp.where(onset, ENGINE_RUNNING, engine)
    onset_time = jnp.where(onset, -1.0, state.onset_time)
    flow = jnp.where(onset, jnp.where(lag <= 0.0, state.command, 0.0), flow)
    running = engine == ENGINE_RUNNING
    h, v, m, flow_run, more, ev, stop, lit_time = advance_engine(
        h,
        v,
        m,
        jnp.where(running, flow, 0.0),
        run_time,
        beta,
        drag,
        gravity,
        dry_mass,
        0.0,
        params.substeps,
        jnp.where(running, state.command, 0.0),
        lag,
    )
    flow = jnp.where(run_time > 0.0, flow_run, flow)
    elapsed = elapsed + more
    events = events | ev
    stop_altitude = jnp.where(stop >= 0.0, stop, stop_altitude)
    engine = jnp.where(running & ((ev & (EV_STOP | EV_BURNOUT)) != 0), ENGINE_OFF, engine)
    off = engine == ENGINE_OFF
    state = state.replace(
        burn_time=state.burn_time + lit_time,
        engine=engine.astype(jnp.int32),
        onset_time=_f(onset_time),
        command=_f(jnp.where(off, 0.0, state.command)),
    )
    flow = jnp.where(off, 0.0, flow)
    return h, v, m, flow, elapsed, events, stop_altitude, state


def env_step(state: EnvState, params: EnvParams, action: Any) -> tuple[EnvState, Any, Any, Any]:
    """Mirrors :func:`softland_env.transition.env_step`: one action for one cycle. Returns
    ``(state, reward, terminated, truncated)``."""
    command = throttle_to_flow(action, params.min_flow, params.max_flow)
    # The engine command for the cycle: lighting an engine that is off uses an ignition; with
    # an ignition delay it is then starting until the onset instant; a command of 0 aborts.
    engine = state.engine
    flow = state.flow
    lag = state.engine_time_constant
    commanded = command > 0.0
    light = commanded & (engine == ENGINE_OFF) & (state.ignitions_left >= 1.0)
    delayed = state.ignition_delay > 0.0
    ignitions_left = jnp.where(light, state.ignitions_left - 1.0, state.ignitions_left)
    ignition_altitude = jnp.where(
        light & (state.ignition_altitude < 0.0), state.altitude, state.ignition_altitude
    )
    onset_time = jnp.where(light & delayed, state.time + state.ignition_delay, state.onset_time)
    # with a lag the flow starts from 0 at onset
    flow = jnp.where(light & ~delayed, jnp.where(lag <= 0.0, command, 0.0), flow)
    flow = jnp.where(commanded & (engine == ENGINE_RUNNING) & (lag <= 0.0), command, flow)
    engine = jnp.where(light, jnp.where(delayed, ENGINE_STARTING, ENGINE_RUNNING), engine)
    state_command = jnp.where(commanded & (engine != ENGINE_OFF), command, state.command)
    abort = ~commanded & (engine != ENGINE_OFF)
    flow = jnp.where(abort, 0.0, flow)
    engine = jnp.where(abort, ENGINE_OFF, engine)
    state_command = jnp.where(abort, 0.0, state_command)
    onset_time = jnp.where(abort, -1.0, onset_time)
    state = state.replace(
        ignitions_left=_f(ignitions_left),
        ignition_altitude=_f(ignition_altitude),
        onset_time=_f(onset_time),
        engine=engine.astype(jnp.int32),
        command=_f(state_command),
    )
    mass_before = state.mass
    beta = state.exhaust_velocity
    drag = state.drag_area
    gravity = params.gravity
    if not params.engine_dynamics:
        flow_lit = flow
        h, v, m, flow, elapsed, events, stop_altitude = advance(
            state.altitude,
            state.speed,
            mass_before,
            flow,
            params.dt,
            beta,
            drag,
            gravity,
            params.dry_mass,
            0.0,
            params.substeps,
        )
        # the flow is constant while lit, so the burn lasted fuel / flow
        lit = flow_lit > 0.0
        burn_time = jnp.where(
            lit, state.burn_time + (mass_before - m) / _safe(flow_lit, lit), state.burn_time
        )
        shut = (flow <= 0.0) & (state.engine != ENGINE_OFF)
        state = state.replace(
            burn_time=_f(burn_time),
            engine=jnp.where(shut, ENGINE_OFF, state.engine).astype(jnp.int32),
            command=_f(jnp.where(shut, 0.0, state.command)),
        )
    else:
        h, v, m, flow, elapsed, events, stop_altitude, state = _advance_with_engine(
            state, params, flow
        )
    fuel = mass_before - m
    stop_now = ((events & EV_STOP) != 0) & (state.stop_altitude < 0.0)
    force = specific_force(h, v, m, flow, beta, drag)
    state = state.replace(
        stop_altitude=_f(jnp.where(stop_now, stop_altitude, state.stop_altitude)),
        altitude=_f(h),
        speed=_f(v),
        mass=_f(m),
        flow=_f(flow),
        time=state.time + elapsed,
        fuel_used=state.fuel_used + fuel,
        specific_force=_f(force),
    )
    if params.measured:
        state = _record_measurement(state, params)
    reward = -params.fuel_penalty * fuel
    terminated = (events & EV_LEVEL) != 0
    # Potential-based shaping with the potential 0 at the end: it sums to a constant over any
    # episode (0 from the design start), so it moves credit in time without changing what is best.
    bound = reachable_landing_speed(
        h,
        v,
        m,
        jnp.where(state.engine != ENGINE_OFF, state.command, flow),
        state.ignitions_left,
        beta,
        gravity,
        params.min_flow,
        params.max_flow,
    )
    bound = jnp.where(terminated, 0.0, bound)
    reward = reward + params.shaping_weight * (state.landing_bound - bound)
    landed = reward + params.soft_landing_bonus * jnp.exp(-v / params.bonus_speed_scale)
    reward = jnp.where(terminated, landed - params.impact_penalty * v, reward)
    state = state.replace(
        landing_bound=_f(bound), landing_speed=_f(jnp.where(terminated, v, state.landing_speed))
    )
    truncated = ~terminated & (state.time >= params.max_time - 1e-9)
    return state, _f(reward), terminated, truncated


# -- sensors: noise and delay ----------------------------------------------------------------------


def _record_measurement(state: EnvState, params: EnvParams) -> EnvState:
    """Mirrors :func:`softland_env.transition._record_measurement`: store this cycle's true
    (h, v, accelerometer) in the ring buffer and count the cycle."""
    step = state.step + 1
    entry = step % params.history_slots
    reading = jnp.stack([state.altitude, state.speed, state.specific_force])
    return state.replace(step=step, history=state.history.at[entry].set(reading))


def measurement(state: EnvState, params: EnvParams) -> tuple[Any, Any, Any]:
    """Mirrors :func:`softland_env.transition.measurement`: what the sensors report now, the
    truth ``sensor_delay`` old plus each sensor's white noise."""
    if not params.measured:
        return state.altitude, state.speed, state.specific_force
    slots = params.history_slots
    reading = state.history[(state.step - slots + 1) % slots]
    h, v, f = reading[0], reading[1], reading[2]
    key, step = state.noise_key, state.step
    h = jnp.where(
        params.altimeter_noise > 0.0, h + params.altimeter_noise * sensor_normal(key, step, 0), h
    )
    v = jnp.where(
        params.velocimeter_noise > 0.0,
        v + params.velocimeter_noise * sensor_normal(key, step, 1),
        v,
    )
    f = jnp.where(
        params.accelerometer_noise > 0.0,
        f + params.accelerometer_noise * sensor_normal(key, step, 2),
        f,
    )
    return h, v, f


_INV_SPEED_SCALE = 1.0 / tr.SPEED_SCALE
_INV_ACCEL_SCALE = 1.0 / tr.ACCEL_SCALE
_INV_FUEL_SCALE = 1.0 / tr.FUEL_SCALE


def observe(state: EnvState, params: EnvParams) -> Array:
    """Mirrors :func:`softland_env.transition.observe` and its ``_write_observation``: the
    observation (7,) in the float type (the numba env rounds the same values to float32)."""
    h, v, f = measurement(state, params)
    stopping = v * v / (2.0 * jnp.maximum(h, 1.0))
    stopping = jnp.where(stopping > tr.STOPPING_DECEL_CAP, tr.STOPPING_DECEL_CAP, stopping)
    stopping = jnp.where(v > 0.0, stopping, 0.0)
    return jnp.stack(
        [
            _f(h * params.inv_altitude_scale),
            _f(v * _INV_SPEED_SCALE),
            _f(f * _INV_ACCEL_SCALE),
            _f(state.flow * params.inv_max_flow),
            _f(state.fuel_used * _INV_FUEL_SCALE),
            _f(state.ignitions_left * params.inv_max_ignitions),
            _f(stopping * _INV_ACCEL_SCALE),
        ]
    )


# -- gymnax's env ---------------------------------------------------------------------------------


def scenario_array(scenario: Mapping[str, Any] | Any) -> Any:
    """A (7,) scenario, ``SCENARIO_KEYS`` order, from a dict or an array: :func:`~softland_env.jax.
    _common.scenario_row` with this family's keys and ``validate_scenario``."""
    return scenario_row(scenario, SCENARIO_KEYS, validate_scenario)


class SoftLanding(Environment):
    """SoftLanding-v0 or SoftLandingHard-v0 as a gymnax environment (``softland_env.jax.make``).

    ``reset(key, params)`` -> ``(obs, state)``; ``step(key, state, action, params)`` ->
    ``(obs, state, reward, done, info)`` with gymnax's auto-reset: when the episode ends
    (``done`` = terminated or truncated), the returned state and observation are a new
    episode's, drawn with ``key``; ``reward`` and ``info`` are the finished step's.
    ``step_env`` and ``reset_env`` are the same without the reset and the jit, gymnax's
    functions; ``reset_scenario`` replays an explicit scenario.

    ``info`` holds ``discount`` (0 at a touchdown, 1 otherwise), ``terminated`` and
    ``truncated``, and the step's episode record before any reset: ``landing_speed`` [m/s]
    (-1 before a touchdown), ``fuel_used`` [kg], ``time`` [s], ``is_success`` (landed at or
    below ``soft_landing_speed``).

    The action is one engine command ``a`` (shape (1,) or a scalar): ``a <= 0`` off, else
    throttle 60 % + 40 % min(a, 1). The numba env refuses a NaN action; here a NaN is "off".
    """

    params_type = EnvParams
    transition = staticmethod(env_step)
    observe = staticmethod(observe)
    initial_state = staticmethod(initial_state)
    sample_scenario = staticmethod(sample_scenario)
    scenario_array = staticmethod(scenario_array)

    def __init__(self, settings: StageParams | None = None, env_id: str = "SoftLanding-v0"):
        super().__init__(settings if settings is not None else StageParams(), env_id)

    @property
    def num_actions(self) -> int:
        return 1

    def action_space(self, params: EnvParams | None = None) -> Box:
        return Box(-1.0, 1.0, (1,), jnp.float32)

    def observation_space(self, params: EnvParams | None = None) -> Box:
        params = params if params is not None else self.default_params
        if params.measured:
            return Box(OBS_LOW_MEASURED, OBS_HIGH_MEASURED, (tr.N_OBS,), jnp.float32)
        return Box(OBS_LOW, OBS_HIGH, (tr.N_OBS,), jnp.float32)

    def action_of(self, action: Any) -> Any:
        return jnp.reshape(jnp.asarray(action), (-1,))[0]

    def episode_info(self, state: EnvState, params: EnvParams, terminated: Any) -> dict[str, Any]:
        return {
            "landing_speed": state.landing_speed,
            "fuel_used": state.fuel_used,
            "time": state.time,
            "is_success": terminated & (state.landing_speed <= params.soft_landing_speed),
        }


__all__ = [
    "ENGINE_OFF",
    "ENGINE_RUNNING",
    "ENGINE_STARTING",
    "Box",
    "EnvParams",
    "EnvState",
    "SoftLanding",
    "advance",
    "advance_engine",
    "env_step",
    "initial_state",
    "locate",
    "measurement",
    "noise_key_words",
    "observe",
    "physical_row",
    "reachable_landing_speed",
    "rk4",
    "sample_noise_key",
    "sample_scenario",
    "scenario_array",
    "sensor_normal",
    "sensor_words",
    "state_row",
]
