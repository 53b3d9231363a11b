"""The planar family's JAX twin: SoftLandingPlanar-v0 as pure functions.

A gymnax-style functional env (:class:`SoftLandingPlanar`, with :class:`EnvParams` and
:class:`EnvState` as frozen dataclass pytrees) whose transition mirrors the numba one function by
function: each function here is named after the one it mirrors in
:mod:`softland_env.planar.physics` (the rigid-body integration, its event location, the gimbal's
slew, the Dryden gusts) or :mod:`softland_env.planar.transition` (the engine, gimbal and thruster
commands, the reward, the sensors, the observation), and says so. The vertical twin's way
(:mod:`softland_env.jax.vertical`): Python ``if`` becomes ``jnp.where``, ``while`` and ``break``
become ``lax.while_loop`` with the same stopping rules. The mirrors of the vertical numba
functions the planar kernels call (the density, the engine's lag, the throttle, the shaping
potential) are imported from the vertical twin, as the numba planar kernels import the vertical
ones; what both twins share besides (the float type, the counter-based generator, the reset's
draws) is in :mod:`softland_env.jax._common`.
``tests/softland_env/test_jax_parity_planar.py`` is the contract between the two sides.

The gusts' and the sensors' counter-based normals are the shared uint32 generator: the
same integers as the numba env's, bit for bit. Floats are JAX's default float type (float64 under
``jax_enable_x64``, the parity contract; float32 otherwise). SI units, angles in radians inside.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from typing import Any, cast

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from softland_env.jax._common import (
    Box,
    Environment,
    _f,
    _float_dtype,
    _safe,
    _static_zero,
    noise_key_words,
    scenario_row,
    sensor_normal,
    truncated_scenario,
)
from softland_env.jax.vertical import (
    ENGINE_OFF,
    ENGINE_RUNNING,
    ENGINE_STARTING,
    _burnout_time,
    air_density,
    lagged_flow,
    lagged_mass,
    reachable_landing_speed,
    throttle_to_flow,
)
from softland_env.physics import EV_BURNOUT, EV_LEVEL, EV_STOP
from softland_env.planar import physics as ph
from softland_env.planar import transition as tr
from softland_env.planar.params import KERNEL_LAYOUT, PlanarParams
from softland_env.planar.scenario import SCENARIO_KEYS, validate_scenario

Array = jax.Array

_LOCATE_TOL = ph._LOCATE_TOL
_LOCATE_MAX_ITER = ph._LOCATE_MAX_ITER
_DEG = math.pi / 180.0
_INV_DEG = 180.0 / math.pi
#: The gust key's salt as the two uint32 words of the numba ``key ^ GUST_KEY_SALT``.
_SALT_WORDS = noise_key_words(ph.GUST_KEY_SALT)


# -- settings and state ---------------------------------------------------------------------------

#: The settings that pick code paths and shapes (static under jit).
_PARAMS_META = ("sensor_delay_cycles", "measured", "engine_dynamics", "noisy", "gusty")
#: The numeric settings the kernels read, by their kernel-vector names.
_KERNEL_NAMES = (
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
    "normal_area",
    "ignition_delay",
    "engine_time_constant",
    "altimeter_noise",
    "velocimeter_noise",
    "accelerometer_noise",
    "position_noise",
    "attitude_noise_rad",
    "pitch_rate_noise_rad",
    "pitch_inertia",
    "engine_arm",
    "cp_offset",
    "gimbal_limit_rad",
    "gimbal_rate_rad",
    "rcs_torque",
    "rcs_arm",
    "wind_speed",
    "gust_intensity",
    "miss_penalty",
    "lateral_speed_penalty",
    "tilt_penalty",
    "pitch_rate_penalty",
)


#: The touchdown criteria of ``is_success`` [m/s, m, deg, deg/s].
_CRITERIA = ("max_lateral_speed", "pad_radius", "max_tilt", "max_pitch_rate")


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=[*_KERNEL_NAMES, "soft_landing_speed", "sigma", *_CRITERIA, "substeps"],
    meta_fields=list(_PARAMS_META),
)
@dataclasses.dataclass(frozen=True)
class EnvParams:
    """The settings the planar transition reads (gymnax's ``EnvParams``), a pytree: the slots of
    :meth:`PlanarParams.kernel_vector` by name (angles in radians), ``sigma`` in the planar
    ``SCENARIO_KEYS`` order, ``substeps``; the meta fields pick code paths as the numba flags do
    (``gusty``: ``gust_intensity > 0``)."""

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
    normal_area: Any
    ignition_delay: Any
    engine_time_constant: Any
    altimeter_noise: Any
    velocimeter_noise: Any
    accelerometer_noise: Any
    position_noise: Any
    attitude_noise_rad: Any
    pitch_rate_noise_rad: Any
    pitch_inertia: Any
    engine_arm: Any
    cp_offset: Any
    gimbal_limit_rad: Any
    gimbal_rate_rad: Any
    rcs_torque: Any
    rcs_arm: Any
    wind_speed: Any
    gust_intensity: Any
    miss_penalty: Any
    lateral_speed_penalty: Any
    tilt_penalty: Any
    pitch_rate_penalty: Any
    soft_landing_speed: Any
    sigma: Any
    # the touchdown criteria (PlanarParams), read by info's is_success only
    max_lateral_speed: Any = 1.0
    pad_radius: Any = 10.0
    max_tilt: Any = 5.0
    max_pitch_rate: Any = 5.0
    substeps: Any = 1
    sensor_delay_cycles: int = 0
    measured: bool = False
    engine_dynamics: bool = False
    noisy: bool = False
    gusty: bool = False

    @classmethod
    def from_settings(cls, settings: PlanarParams) -> EnvParams:
        """The twin's settings from the numba env's (its kernel vector, slot by slot)."""
        vector = settings.kernel_vector()
        numeric = {name: float(vector[KERNEL_LAYOUT.index(name)]) for name in _KERNEL_NAMES}
        sigma = settings.sigma
        return cls(
            **numeric,
            soft_landing_speed=float(settings.soft_landing_speed),
            sigma=tuple(float(sigma[k]) for k in SCENARIO_KEYS),
            max_lateral_speed=float(settings.max_lateral_speed),
            pad_radius=float(settings.pad_radius),
            max_tilt=float(settings.max_tilt),
            max_pitch_rate=float(settings.max_pitch_rate),
            substeps=int(settings.substeps),
            sensor_delay_cycles=int(settings.sensor_delay_cycles),
            measured=bool(settings.measured),
            engine_dynamics=bool(settings.engine_dynamics),
            noisy=bool(settings.noisy),
            gusty=bool(settings.gusty),
        )

    @classmethod
    def kernel_names(cls) -> tuple[str, ...]:
        return _KERNEL_NAMES

    @property
    def history_slots(self) -> int:
        return self.sensor_delay_cycles + 1


#: The numba state row's scalar slots (``softland_env.planar.transition.S_*``), in its order;
#: the keys (slots 21 and 24) are uint32 word pairs here.
_ROW_FIELDS = (
    "x",
    "altitude",
    "lateral_speed",
    "speed",
    "pitch",
    "pitch_rate",
    "mass",
    "flow",
    "gimbal",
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
    "rcs_impulse",
    "gust_key",
    "gust_u",
    "gust_w",
    "gust_x",
    "gust_z",
    "landing_lateral_speed",
    "landing_miss",
    "landing_tilt",
    "landing_pitch_rate",
)
#: The numba physical row (``P_*``), in its order.
_PHYSICAL_FIELDS = (
    "exhaust_velocity",
    "drag_area",
    "initial_mass",
    "initial_speed",
    "ignition_delay",
    "engine_time_constant",
    "normal_area",
    "wind",
    "initial_x",
    "initial_lateral_speed",
    "initial_pitch",
    "initial_pitch_rate",
)
_STATE_FIELDS = (*_ROW_FIELDS, "history", *_PHYSICAL_FIELDS, "scenario")


@functools.partial(
    jax.tree_util.register_dataclass, data_fields=list(_STATE_FIELDS), meta_fields=[]
)
@dataclasses.dataclass(frozen=True)
class EnvState:
    """One planar episode's state (gymnax's ``EnvState``), a pytree: the numba state row's slots
    by name (``softland_env.planar.transition.S_*``, same units, angles in radians; the landing
    tilt and pitch rate in degrees as there), the episode's physical values (``P_*``) and its
    scenario. ``engine`` and ``step`` are int32; ``noise_key`` and ``gust_key`` are two uint32
    words (low, high); ``history`` is the sensors' ring buffer, (sensor_delay_cycles + 1, 7).
    :func:`state_row` gives the numba row."""

    x: Array
    altitude: Array
    lateral_speed: Array
    speed: Array
    pitch: Array
    pitch_rate: Array
    mass: Array
    flow: Array
    gimbal: Array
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
    rcs_impulse: Array
    gust_key: Array
    gust_u: Array
    gust_w: Array
    gust_x: Array
    gust_z: Array
    landing_lateral_speed: Array
    landing_miss: Array
    landing_tilt: Array
    landing_pitch_rate: Array
    history: Array
    exhaust_velocity: Array
    drag_area: Array
    initial_mass: Array
    initial_speed: Array
    ignition_delay: Array
    engine_time_constant: Array
    normal_area: Array
    wind: Array
    initial_x: Array
    initial_lateral_speed: Array
    initial_pitch: Array
    initial_pitch_rate: Array
    scenario: Array

    def replace(self, **changes: Any) -> EnvState:
        return dataclasses.replace(self, **changes)


def _key_float(words: Any) -> Any:
    words = words.astype(_float_dtype())
    return words[..., 0] + words[..., 1] * 4294967296.0


def state_row(state: EnvState) -> Array:
    """The numba env's planar state row of ``state`` (``S_*`` layout); batched states give
    batched rows. Float64 is exact only under ``jax_enable_x64`` (the keys)."""
    columns = []
    for name in _ROW_FIELDS:
        value = getattr(state, name)
        columns.append(_key_float(value) if name in ("noise_key", "gust_key") else _f(value))
    scalars = jnp.stack(columns, axis=-1)
    history = state.history.reshape(state.history.shape[:-2] + (-1,))
    return jnp.concatenate([scalars, _f(history)], axis=-1)


def physical_row(state: EnvState) -> Array:
    """The numba env's planar physical-values row of ``state`` (``P_*``)."""
    return jnp.stack([getattr(state, n) for n in _PHYSICAL_FIELDS], axis=-1)


# -- the physics core (mirrors softland_env.planar.physics) ---------------------------------------


def constants(
    beta: Any,
    drag_area: Any,
    normal_area: Any,
    gravity: Any,
    inertia: Any,
    engine_arm: Any,
    cp_offset: Any,
    wind_x: Any,
    wind_z: Any,
    rcs_moment: Any,
) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.physics.constants`: what stays constant in a cycle."""
    return (
        beta,
        drag_area,
        normal_area,
        gravity,
        inertia,
        engine_arm,
        cp_offset,
        wind_x,
        wind_z,
        rcs_moment,
    )


def _sin(a: Any) -> Any:
    """Mirrors :func:`softland_env.planar.physics._sin`: ``sin(a)``, ``a`` itself at 0."""
    return jnp.where(a == 0.0, a, jnp.sin(a))


def _derivatives_trig(
    h: Any, vx: Any, v: Any, theta: Any, m: Any, thrust: Any, delta: Any, sin_delta: Any, k: Any
) -> tuple[Any, Any, Any, Any]:
    """Mirrors :func:`softland_env.planar.physics._derivatives_trig`: ``(dvx/dt, dv/dt, dq/dt,
    axial)`` with ``sin(delta)`` given, the same operations in the same order."""
    rho = air_density(h)
    ux = vx - k[ph.K_WIND_X]
    uz = -v - k[ph.K_WIND_Z]
    speed = jnp.sqrt(ux * ux + uz * uz)
    s = jnp.sin(theta)
    c = jnp.cos(theta)
    un = ux * c - uz * s
    cd = k[ph.K_DRAG_AREA] * rho * speed
    cn = k[ph.K_NORMAL_AREA] * rho * speed * un
    fax = -cd * ux - cn * c
    faz = -cd * uz + cn * s
    straight = delta == 0.0
    phi = theta + delta
    sin_phi = jnp.where(straight, s + delta, jnp.sin(phi))
    cos_phi = jnp.where(straight, c, jnp.cos(phi))
    fx = thrust * sin_phi + fax
    fz = thrust * cos_phi + faz
    ax = fx / m
    a_down = k[ph.K_GRAVITY] - fz / m
    moment = (
        k[ph.K_CP_OFFSET] * (fax * c - faz * s)
        - k[ph.K_ENGINE_ARM] * thrust * sin_delta
        + k[ph.K_RCS_MOMENT]
    )
    alpha = moment / k[ph.K_INERTIA]
    axial = (fx * s + fz * c) / m
    return ax, a_down, alpha, axial


def derivatives(
    h: Any, vx: Any, v: Any, theta: Any, m: Any, thrust: Any, delta: Any, k: Any
) -> tuple[Any, Any, Any, Any]:
    """Mirrors :func:`softland_env.planar.physics.derivatives`."""
    return _derivatives_trig(h, vx, v, theta, m, thrust, delta, _sin(delta), k)


def specific_force(
    h: Any, vx: Any, v: Any, theta: Any, m: Any, flow: Any, delta: Any, k: Any
) -> Any:
    """Mirrors :func:`softland_env.planar.physics.specific_force`: the axial accelerometer."""
    return derivatives(h, vx, v, theta, m, k[ph.K_BETA] * flow, delta, k)[3]


def rk4(
    x: Any,
    h: Any,
    vx: Any,
    v: Any,
    theta: Any,
    q: Any,
    m: Any,
    flow: Any,
    tau: Any,
    k: Any,
    delta: Any,
    rate: Any,
    command: Any = 0.0,
    lag: Any = 0.0,
) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.physics.rk4`: one RK4 step with the gimbal moving as
    ``delta + rate t`` and the lag's exact flow and mass; its four stages unrolled."""
    half = 0.5 * tau
    beta = k[ph.K_BETA]
    thrust = beta * flow
    if _static_zero(lag):
        thrust_half = thrust
        thrust_end = thrust
        m_half = m - half * flow
        m_end = m - tau * flow
    else:
        lagging = lag > 0.0
        thrust_half = jnp.where(lagging, beta * lagged_flow(flow, command, lag, half), thrust)
        thrust_end = jnp.where(lagging, beta * lagged_flow(flow, command, lag, tau), thrust)
        m_half = lagged_mass(m, flow, command, lag, half)
        m_end = lagged_mass(m, flow, command, lag, tau)
    delta_half = delta + rate * half
    delta_end = delta + rate * tau
    sin_delta = _sin(delta)
    held = (rate == 0.0) & (delta != 0.0)
    sin_half = jnp.where(held, sin_delta, _sin(delta_half))
    sin_end = jnp.where(held, sin_delta, _sin(delta_end))
    stages = (
        (0.0, 1.0, m, thrust, delta, sin_delta),
        (half, 2.0, m_half, thrust_half, delta_half, sin_half),
        (half, 2.0, m_half, thrust_half, delta_half, sin_half),
        (tau, 1.0, m_end, thrust_end, delta_end, sin_end),
    )
    p_v, p_q, p_ax, p_a, p_al = v, q, 0.0, 0.0, 0.0
    s_vx = s_v = s_q = s_ax = s_a = s_al = 0.0
    for stage, (c, weight, t_m, t_thrust, t_delta, t_sin) in enumerate(stages):
        if stage == 0:
            st_h, st_vx, st_v, st_th, st_q = h, vx, v, theta, q
        else:
            st_h = h - c * p_v
            st_vx = vx + c * p_ax
            st_v = v + c * p_a
            st_th = theta + c * p_q
            st_q = q + c * p_al
        ax, a, al, _axial = _derivatives_trig(
            st_h, st_vx, st_v, st_th, t_m, t_thrust, t_delta, t_sin, k
        )
        if stage == 0:
            s_vx, s_v, s_q, s_ax, s_a, s_al = st_vx, st_v, st_q, ax, a, al
        else:
            s_vx = s_vx + weight * st_vx
            s_v = s_v + weight * st_v
            s_q = s_q + weight * st_q
            s_ax = s_ax + weight * ax
            s_a = s_a + weight * a
            s_al = s_al + weight * al
        p_v, p_q, p_ax, p_a, p_al = st_v, st_q, ax, a, al
    return (
        x + tau * s_vx / 6.0,
        h - tau * s_v / 6.0,
        vx + tau * s_ax / 6.0,
        v + tau * s_a / 6.0,
        theta + tau * s_q / 6.0,
        q + tau * s_al / 6.0,
        m_end,
    )


def _rk4_of(
    y: Any, flow: Any, tau: Any, k: Any, delta: Any, rate: Any, command: Any, lag: Any
) -> Any:
    """:func:`rk4` of the state tuple ``y = (x, h, vx, v, theta, q, m)``."""
    x, h, vx, v, theta, q, m = y
    return rk4(x, h, vx, v, theta, q, m, flow, tau, k, delta, rate, command, lag)


def locate(
    y: Any,
    flow: Any,
    t_max: Any,
    k: Any,
    delta: Any,
    rate: Any,
    on_speed: Any,
    level: Any,
    command: Any = 0.0,
    lag: Any = 0.0,
    *,
    active: Any = True,
) -> Any:
    """Mirrors :func:`softland_env.planar.physics.locate`: the instant in (0, t_max] where the
    RK4 solution from ``y = (x, h, vx, v, theta, q, m)`` crosses h = ``level`` (``on_speed``
    False) or v = 0 (True, traced), the same iterates (the numba ``for``, its first pass the
    secant's guess, is a ``lax.while_loop``). Returns the instant; the state there is ``rk4`` of
    it. ``active`` False: no iteration (``t_max`` comes back)."""
    dtype = _float_dtype()
    t_max = jnp.asarray(t_max, dtype)
    beta = k[ph.K_BETA]
    lagging = False if _static_zero(lag) else lag > 0.0

    def value(tau: Any) -> tuple[Any, tuple[Any, ...]]:
        out = _rk4_of(y, flow, tau, k, delta, rate, command, lag)
        return jnp.where(on_speed, out[3], out[1] - level), out

    g0 = jnp.where(on_speed, y[3], y[1] - level)
    g1, _out = value(t_max)
    differ = g0 != g1
    tau0 = jnp.where(differ, t_max * g0 / _safe(g0 - g1, differ), t_max)

    def body(carry: tuple[Any, ...]) -> tuple[Any, ...]:
        it, tau, lo, hi, _done = carry
        val, (_x, hh, vxx, vv, tt, _q, mm) = value(tau)
        thrust = beta * flow
        if lagging is not False:
            thrust = jnp.where(lagging, beta * lagged_flow(flow, command, lag, tau), thrust)
        slope_speed = derivatives(hh, vxx, vv, tt, mm, thrust, delta + rate * tau, k)[1]
        slope = jnp.where(on_speed, slope_speed, -vv)
        above = val > 0.0
        lo = jnp.where(above, tau, lo)
        hi = jnp.where(above, hi, tau)
        stop = (jnp.abs(val) < _LOCATE_TOL) | (hi - lo < 1e-14) | (it == _LOCATE_MAX_ITER)
        mid = 0.5 * (lo + hi)
        steep = slope != 0.0
        nxt = jnp.where(steep, tau - val / _safe(slope, steep), mid)
        nxt = jnp.where((lo < nxt) & (nxt < hi), nxt, mid)
        return it + 1, jnp.where(stop, tau, nxt), lo, hi, stop

    def searching(carry: tuple[Any, ...]) -> Any:
        return jnp.logical_not(carry[4])

    zero = jnp.zeros_like(t_max)
    init = (jnp.int32(1), tau0, zero, t_max, jnp.logical_not(active))
    tau = lax.while_loop(searching, body, init)[1]
    return jnp.where(active, tau, t_max)


def advance(
    x: Any,
    h: Any,
    vx: Any,
    v: Any,
    theta: Any,
    q: Any,
    m: Any,
    delta: Any,
    flow: Any,
    dt: Any,
    k: Any,
    dry_mass: Any,
    level: Any,
    substeps: Any,
    command: Any,
    lag: Any,
    delta_command: Any,
    gimbal_rate: Any,
) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.physics.advance`: ``dt`` with the engine's lag, the
    gimbal's slew (the cycle split where it arrives) and the touchdown, stop and burnout located.

    The numba ``for`` over the sub-steps and its ``while t_left > 0`` are one
    ``lax.while_loop`` whose body takes the numba branch by ``jnp.where``: a shutdown at zero
    speed or a burnout found at the top (``continue``), a quiet piece (``break``, or go on where
    the gimbal arrived), or an event (touchdown: ``return``). A ``dt`` of 0 is a no-op.
    Returns ``(x, h, vx, v, theta, q, m, delta, flow, elapsed, events, stop_altitude,
    lit_time)``."""
    dtype = _float_dtype()
    static_lag = _static_zero(lag)
    lagging = False if static_lag else lag > 0.0
    sub = jnp.asarray(dt, dtype) / substeps
    as_f = functools.partial(jnp.asarray, dtype=dtype)
    carry: tuple[Any, ...] = (
        tuple(as_f(a) for a in (x, h, vx, v, theta, q, m)),
        as_f(delta),
        as_f(flow),
        as_f(command),
        sub,  # t_left
        jnp.int32(0),  # events
        jnp.zeros((), dtype),  # elapsed
        jnp.zeros((), dtype),  # lit_time
        jnp.full((), -1.0, dtype),  # stop_altitude
        jnp.bool_(False),  # finished (touchdown: the numba return)
        jnp.int32(0),  # sub-steps done
    )

    def body(c: tuple[Any, ...]) -> tuple[Any, ...]:
        y, delta, flow, command, t_left, events, elapsed, lit_time, stop_alt, finished, done = c
        h, v, m = y[1], y[3], y[6]
        lit = flow > 0.0
        if not static_lag:
            lit = lit | (lagging & (command > 0.0))
        pre_stop = lit & (v <= 0.0)
        pre_burnout = lit & ~pre_stop & (m <= dry_mass)
        normal = ~(pre_stop | pre_burnout)
        # the gimbal: slewing until it reaches its command, then holding
        slewing = delta != delta_command
        gap = delta_command - delta
        rate = jnp.where(slewing, jnp.where(gap > 0.0, gimbal_rate, -gimbal_rate), 0.0)
        t_arrive = jnp.abs(gap) / gimbal_rate
        arrives = slewing & (t_arrive <= t_left)
        span = jnp.where(arrives, t_arrive, t_left)
        y1 = _rk4_of(y, flow, span, k, delta, rate, command, lag)
        h1, v1, m1 = y1[1], y1[3], y1[6]
        on_speed = lit & (v1 <= 0.0)
        to_stop = normal & on_speed
        t_stop = locate(y, flow, span, k, delta, rate, True, 0.0, command, lag, active=to_stop)
        h_stop = _rk4_of(y, flow, t_stop, k, delta, rate, command, lag)[1]
        level_after_stop = to_stop & (h_stop <= level)
        to_level = level_after_stop | (normal & ~on_speed & (h1 <= level))
        t_level = locate(
            y, flow, jnp.where(level_after_stop, t_stop, span), k, delta, rate, False, level,
            command, lag, active=to_level,
        )  # fmt: skip
        kind = jnp.where(to_level, EV_LEVEL, jnp.where(to_stop, EV_STOP, 0))
        tau = jnp.where(to_level, t_level, jnp.where(to_stop, t_stop, span))
        burning_out = normal & lit & (m1 < dry_mass)
        t_burnout = (m - dry_mass) / _safe(flow, flow > 0.0)
        if not static_lag:
            t_burnout = jnp.where(
                lagging,
                _burnout_time(m, flow, command, lag, dry_mass, span, active=burning_out & lagging),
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
        ye = _rk4_of(y, flow, tau, k, delta, rate, command, lag)
        # a touchdown located at the very instant of a stop can come out at -1e-11 m/s
        v_level = jnp.where(ye[3] < 0.0, 0.0, ye[3])
        new_y = []
        for i, (old, calm_value, event_value) in enumerate(zip(y, y1, ye, strict=True)):
            if i == 1:
                event_value = jnp.where(at_level, level, event_value)
            elif i == 3:
                event_value = jnp.where(at_level, v_level, jnp.where(at_stop, 0.0, event_value))
            elif i == 6:
                event_value = jnp.where(at_burnout, dry_mass, event_value)
            new_y.append(jnp.where(calm, calm_value, jnp.where(event, event_value, old)))
        if static_lag:
            flow_calm = flow
            flow_event = flow
        else:
            flow_calm = jnp.where(lagging, lagged_flow(flow, command, lag, span), flow)
            flow_event = jnp.where(lagging, lagged_flow(flow, command, lag, tau), flow)
        new_flow = jnp.where(calm, flow_calm, jnp.where(at_level, flow_event, 0.0))
        new_command = jnp.where(calm | at_level, command, 0.0)
        new_delta = jnp.where(
            calm,
            jnp.where(arrives, delta_command, delta + rate * span),
            jnp.where(event, delta + rate * tau, delta),
        )
        new_events = (
            events
            | jnp.where(event, kind, 0)
            | jnp.where(pre_stop, EV_STOP, 0)
            | jnp.where(pre_burnout, EV_BURNOUT, 0)
        )
        new_elapsed = jnp.where(calm, elapsed + span, jnp.where(event, elapsed + tau, elapsed))
        new_t_left = jnp.where(
            calm, jnp.where(arrives, t_left - span, 0.0), jnp.where(event, t_left - tau, t_left)
        )
        new_stop = jnp.where(pre_stop, h, jnp.where(at_stop, new_y[1], stop_alt))
        over = new_t_left <= 0.0  # the sub-step's while loop ends: a break, or no time left
        return (
            tuple(new_y),
            new_delta,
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
        finished, done = c[9], c[10]
        return (sub > 0.0) & ~finished & (done < substeps)

    carry = lax.while_loop(flying, body, carry)
    y, delta, flow, _command, _t, events, elapsed, lit_time, stop_altitude, _fin, _n = carry
    return (*y, delta, flow, elapsed, events, stop_altitude, lit_time)


# -- gusts: the Dryden low-altitude model (mirrors softland_env.planar.physics) -------------------


def dryden(h: Any, intensity: Any) -> tuple[Any, Any, Any, Any]:
    """Mirrors :func:`softland_env.planar.physics.dryden`: ``(sigma_u, sigma_w, L_u, L_w)``."""
    h_ft = h / ph._FT
    h_ft = jnp.where(h_ft < ph.DRYDEN_FLOOR_FT, ph.DRYDEN_FLOOR_FT, h_ft)
    h_ft = jnp.where(h_ft > ph.DRYDEN_CEILING_FT, ph.DRYDEN_CEILING_FT, h_ft)
    base = 0.177 + 0.000823 * h_ft
    sigma_u = intensity / base**0.4
    return sigma_u, intensity, h_ft / base**1.2 * ph._FT, h_ft * ph._FT


def gust_key_of(noise_key: Any) -> Array:
    """Mirrors :func:`softland_env.planar.physics.gust_key_of`: ``key ^ GUST_KEY_SALT`` on the
    two uint32 words."""
    return jnp.asarray(noise_key, jnp.uint32) ^ jnp.asarray(_SALT_WORDS, jnp.uint32)


def gust_initial(gust_key: Any) -> tuple[Any, Any]:
    """Mirrors :func:`softland_env.planar.physics.gust_initial`: draw 0 of the gust key."""
    return (
        sensor_normal(gust_key, 0, ph.GUST_CHANNEL_U),
        sensor_normal(gust_key, 0, ph.GUST_CHANNEL_W),
    )


def gust_velocity(eta_u: Any, eta_w: Any, h: Any, intensity: Any) -> tuple[Any, Any]:
    """Mirrors :func:`softland_env.planar.physics.gust_velocity`."""
    sigma_u, sigma_w, _lu, _lw = dryden(h, intensity)
    return sigma_u * eta_u, sigma_w * eta_w


def gust_update(
    eta_u: Any, eta_w: Any, gust_key: Any, step: Any, h: Any, airspeed: Any, dt: Any, intensity: Any
) -> tuple[Any, Any, Any, Any]:
    """Mirrors :func:`softland_env.planar.physics.gust_update`: one cycle of the normalised
    filters and the gust's air velocity, the held scales taken from the numba module."""
    h_ft = h / ph._FT
    floor = h_ft < ph.DRYDEN_FLOOR_FT
    ceiling = ~floor & (h_ft > ph.DRYDEN_CEILING_FT)
    base = 0.177 + 0.000823 * h_ft
    length_u = jnp.where(
        floor,
        ph._FLOOR_LENGTH_U,
        jnp.where(ceiling, ph._CEILING_LENGTH_U, h_ft / base**1.2 * ph._FT),
    )
    length_w = jnp.where(
        floor, ph._FLOOR_LENGTH_W, jnp.where(ceiling, ph._CEILING_LENGTH_W, h_ft * ph._FT)
    )
    root = jnp.where(floor, ph._FLOOR_ROOT, jnp.where(ceiling, ph._CEILING_ROOT, base**0.4))
    speed = jnp.where(airspeed > ph.GUST_MIN_AIRSPEED, airspeed, ph.GUST_MIN_AIRSPEED)
    a_u = jnp.exp(-speed * dt / length_u)
    a_w = jnp.exp(-speed * dt / length_w)
    n_u = sensor_normal(gust_key, step, ph.GUST_CHANNEL_U)
    n_w = sensor_normal(gust_key, step, ph.GUST_CHANNEL_W)
    eta_u = a_u * eta_u + jnp.sqrt(1.0 - a_u * a_u) * n_u
    eta_w = a_w * eta_w + jnp.sqrt(1.0 - a_w * a_w) * n_w
    sigma_u = intensity / root
    return eta_u, eta_w, sigma_u * eta_u, intensity * eta_w


# -- the transition (mirrors softland_env.planar.transition) --------------------------------------


def episode_values(params: EnvParams, scenario: Any) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.transition.episode_values`: a scenario (12 values,
    planar ``SCENARIO_KEYS`` order) to the episode's physical values, ``P_*`` order but the
    vertical six first as ``(mass, speed, beta, drag, delay, lag)``."""
    mass = params.initial_mass * (1.0 + scenario[0])
    speed = params.initial_speed * (1.0 + scenario[1])
    beta = params.exhaust_velocity * (1.0 + scenario[4])
    drag = params.drag_area * (1.0 + scenario[2]) * (1.0 + scenario[3])
    delay = params.ignition_delay * (1.0 + scenario[5])
    lag = params.engine_time_constant * (1.0 + scenario[6])
    normal = params.normal_area * (1.0 + scenario[3])
    wind = params.wind_speed + scenario[11]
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


def _advance_of(y: Any, *rest: Any) -> Any:
    """:func:`advance` of the state tuple ``y = (x, h, vx, v, theta, q, m)``."""
    x, h, vx, v, theta, q, m = y
    return advance(x, h, vx, v, theta, q, m, *rest)


def _constants(state: EnvState, params: EnvParams, moment: Any) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.transition._constants`."""
    return constants(
        state.exhaust_velocity,
        state.drag_area,
        state.normal_area,
        params.gravity,
        params.pitch_inertia,
        params.engine_arm,
        params.cp_offset,
        state.wind + state.gust_x,
        state.gust_z,
        moment,
    )


def _advance_cycle(
    state: EnvState, params: EnvParams, flow: Any, k: Any, delta_command: Any
) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.transition._advance_cycle`: one cycle at the constant
    flow, or (engine dynamics) no thrust up to the onset inside the cycle, then the lagged burn.
    Returns ``(y, delta, flow, elapsed, events, stop_altitude, state)`` with the engine's
    columns and the burn time updated."""
    y: Any = (
        state.x,
        state.altitude,
        state.lateral_speed,
        state.speed,
        state.pitch,
        state.pitch_rate,
        state.mass,
    )
    mass_before = state.mass
    delta = state.gimbal
    dry_mass, dt, rate = params.dry_mass, params.dt, params.gimbal_rate_rad
    if not params.engine_dynamics:
        flow_lit = flow
        out = _advance_of(
            y, delta, flow, dt, k, dry_mass, 0.0, params.substeps, 0.0, 0.0, delta_command, rate
        )
        y, (delta, flow, elapsed, events, stop_altitude, _lt) = cast(Any, out[:7]), out[7:]
        m = y[6]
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
        return tuple(y), delta, flow, elapsed, events, stop_altitude, state
    lag = state.engine_time_constant
    engine = state.engine
    starting = engine == ENGINE_STARTING
    to_onset = state.onset_time - state.time
    late = to_onset >= dt
    run_time = jnp.where(starting & late, 0.0, dt)
    to_onset = jnp.where(late, dt, to_onset)
    # phase 0, starting: no thrust up to the onset instant (a cycle of 0 otherwise: a no-op)
    out = _advance_of(
        y, delta, 0.0, jnp.where(starting, to_onset, 0.0), k, dry_mass, 0.0, 1, 0.0, 0.0,
        delta_command, rate,
    )  # fmt: skip
    y, (delta, _f0, elapsed, events, stop_altitude, _lt) = cast(Any, out[:7]), out[7:]
    stop_altitude = jnp.where(starting, stop_altitude, -1.0)
    onset = starting & (run_time > 0.0) & ((events & EV_LEVEL) == 0)
    run_time = jnp.where(starting, jnp.where(onset, dt - to_onset, 0.0), run_time)
    engine = jnp.where(onset, ENGINE_RUNNING, engine)
    onset_time = jnp.where(onset, -1.0, state.onset_time)
    flow = jnp.where(onset, jnp.where(lag <= 0.0, state.command, 0.0), flow)
    running = engine == ENGINE_RUNNING
    out = _advance_of(
        y, delta, jnp.where(running, flow, 0.0), run_time, k, dry_mass, 0.0, params.substeps,
        jnp.where(running, state.command, 0.0), lag, delta_command, rate,
    )  # fmt: skip
    y, (delta, flow_run, more, ev, stop, lit_time) = cast(Any, out[:7]), out[7:]
    ran = run_time > 0.0
    flow = jnp.where(ran, flow_run, flow)
    elapsed = elapsed + more
    events = events | ev
    stop_altitude = jnp.where(stop >= 0.0, stop, stop_altitude)
    engine = jnp.where(ran & running & ((ev & (EV_STOP | EV_BURNOUT)) != 0), ENGINE_OFF, engine)
    off = engine == ENGINE_OFF
    state = state.replace(
        burn_time=state.burn_time + jnp.where(ran, lit_time, 0.0),
        engine=engine.astype(jnp.int32),
        onset_time=_f(onset_time),
        command=_f(jnp.where(off, 0.0, state.command)),
    )
    flow = jnp.where(off, 0.0, flow)
    return tuple(y), delta, flow, elapsed, events, stop_altitude, state


def _clip_unit(a: Any) -> Any:
    """Mirrors :func:`softland_env.planar.transition._clip_unit`: [-1, 1], NaN -> 0."""
    return jnp.where(a > 1.0, 1.0, jnp.where(a < -1.0, -1.0, jnp.where(a == a, a, 0.0)))


def env_step(state: EnvState, params: EnvParams, action: Any) -> tuple[EnvState, Any, Any, Any]:
    """Mirrors :func:`softland_env.planar.transition.env_step`: one action ``[throttle, gimbal,
    thrusters]`` for one cycle. Returns ``(state, reward, terminated, truncated)``."""
    action = jnp.asarray(action)
    command = throttle_to_flow(action[0], params.min_flow, params.max_flow)
    # the engine command: the vertical family's semantics, line for line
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
    delta_command = _clip_unit(action[1]) * params.gimbal_limit_rad
    moment = _clip_unit(action[2]) * params.rcs_torque
    k = _constants(state, params, moment)
    mass_before = state.mass
    y, delta, flow, elapsed, events, stop_altitude, state = _advance_cycle(
        state, params, flow, k, delta_command
    )
    x, h, vx, v, th, q, m = y
    fuel = mass_before - m
    stop_now = ((events & EV_STOP) != 0) & (state.stop_altitude < 0.0)
    state = state.replace(
        stop_altitude=_f(jnp.where(stop_now, stop_altitude, state.stop_altitude)),
        x=_f(x),
        altitude=_f(h),
        lateral_speed=_f(vx),
        speed=_f(v),
        pitch=_f(th),
        pitch_rate=_f(q),
        mass=_f(m),
        flow=_f(flow),
        gimbal=_f(delta),
        time=state.time + elapsed,
        fuel_used=state.fuel_used + fuel,
        specific_force=_f(specific_force(h, vx, v, th, m, flow, delta, k)),
        rcs_impulse=state.rcs_impulse + jnp.abs(moment) * elapsed / params.rcs_arm,
        step=state.step + 1,
    )
    terminated = (events & EV_LEVEL) != 0
    if params.gusty:
        gusted = _advance_gusts(state, params)
        state = jax.tree_util.tree_map(
            lambda old, new: jnp.where(terminated, old, new), state, gusted
        )
    if params.measured:
        state = _record_measurement(state, params)
    reward = -params.fuel_penalty * fuel
    bound = reachable_landing_speed(
        h,
        v,
        m,
        jnp.where(state.engine != ENGINE_OFF, state.command, flow),
        state.ignitions_left,
        state.exhaust_velocity,
        params.gravity,
        params.min_flow,
        params.max_flow,
    )
    bound = jnp.where(terminated, 0.0, bound)
    reward = reward + params.shaping_weight * (state.landing_bound - bound)
    miss = jnp.abs(x)
    lateral = jnp.abs(vx)
    tilt = jnp.abs(th) * _INV_DEG
    pitch_rate = jnp.abs(q) * _INV_DEG
    landed = reward + params.soft_landing_bonus * jnp.exp(-v / params.bonus_speed_scale)
    landed = landed - params.impact_penalty * v
    landed = landed - (
        params.miss_penalty * miss
        + params.lateral_speed_penalty * lateral
        + params.tilt_penalty * tilt
        + params.pitch_rate_penalty * pitch_rate
    )
    reward = jnp.where(terminated, landed, reward)

    def at_touchdown(value: Any, before: Any) -> Any:
        return _f(jnp.where(terminated, value, before))

    state = state.replace(
        landing_bound=_f(bound),
        landing_speed=at_touchdown(v, state.landing_speed),
        landing_miss=at_touchdown(miss, state.landing_miss),
        landing_lateral_speed=at_touchdown(lateral, state.landing_lateral_speed),
        landing_tilt=at_touchdown(tilt, state.landing_tilt),
        landing_pitch_rate=at_touchdown(pitch_rate, state.landing_pitch_rate),
    )
    truncated = ~terminated & (state.time >= params.max_time - 1e-9)
    return state, _f(reward), terminated, truncated


def _advance_gusts(state: EnvState, params: EnvParams) -> EnvState:
    """Mirrors :func:`softland_env.planar.transition._advance_gusts`: the gusts of the next cycle
    at the stage's new altitude and airspeed."""
    ux = state.lateral_speed - state.wind - state.gust_x
    uz = -state.speed - state.gust_z
    airspeed = jnp.sqrt(ux * ux + uz * uz)
    eta_u, eta_w, gx, gz = gust_update(
        state.gust_u, state.gust_w, state.gust_key, state.step, state.altitude, airspeed,
        params.dt, params.gust_intensity,
    )  # fmt: skip
    return state.replace(gust_u=_f(eta_u), gust_w=_f(eta_w), gust_x=_f(gx), gust_z=_f(gz))


# -- sensors: noise and delay ----------------------------------------------------------------------


def _truth(state: EnvState) -> Array:
    return jnp.stack(
        [
            state.x,
            state.altitude,
            state.lateral_speed,
            state.speed,
            state.pitch,
            state.pitch_rate,
            state.specific_force,
        ]
    )


def _record_measurement(state: EnvState, params: EnvParams) -> EnvState:
    """Mirrors :func:`softland_env.planar.transition._record_measurement` (the cycle is already
    counted)."""
    entry = state.step % params.history_slots
    return state.replace(history=state.history.at[entry].set(_truth(state)))


def _noise(key: Any, step: Any, channel: int) -> Any:
    """Mirrors :func:`softland_env.planar.transition._noise`: two counters per cycle."""
    return sensor_normal(key, 2 * step + channel // 4, channel % 4)


def measurement(state: EnvState, params: EnvParams) -> tuple[Any, ...]:
    """Mirrors :func:`softland_env.planar.transition.measurement`: ``(x, h, vx, v, theta, q,
    accelerometer)`` as the sensors report them, the truth ``sensor_delay`` old plus noise."""
    if not params.measured:
        return tuple(_truth(state))
    slots = params.history_slots
    step = state.step
    x, h, vx, v, th, q, f = state.history[(step - slots + 1) % slots]
    key = state.noise_key

    def noisy(value: Any, sigma: Any, channel: int) -> Any:
        return jnp.where(sigma > 0.0, value + sigma * _noise(key, step, channel), value)

    x = noisy(x, params.position_noise, 0)
    h = noisy(h, params.altimeter_noise, 1)
    vx = noisy(vx, params.velocimeter_noise, 2)
    v = noisy(v, params.velocimeter_noise, 3)
    th = noisy(th, params.attitude_noise_rad, 4)
    q = noisy(q, params.pitch_rate_noise_rad, 5)
    f = noisy(f, params.accelerometer_noise, 6)
    return x, h, vx, v, th, q, f


def observe(state: EnvState, params: EnvParams) -> Array:
    """Mirrors :func:`softland_env.planar.transition.observe` and its ``_write_observation``:
    the observation (13,) in the float type (the numba env rounds the same values to float32)."""
    x, h, vx, v, th, q, f = measurement(state, params)
    stopping = v * v / (2.0 * jnp.maximum(h, 1.0))
    stopping = jnp.where(stopping > tr.STOPPING_DECEL_CAP, tr.STOPPING_DECEL_CAP, stopping)
    stopping = jnp.where(v > 0.0, stopping, 0.0)
    values = [
        x * tr._INV_POSITION_SCALE,
        h * params.inv_altitude_scale,
        vx * tr._INV_LATERAL_SPEED_SCALE,
        v * tr._INV_SPEED_SCALE,
        jnp.sin(th),
        jnp.cos(th),
        q * tr._INV_PITCH_RATE_SCALE,
        state.flow * params.inv_max_flow,
        state.gimbal / params.gimbal_limit_rad,
        state.fuel_used * tr._INV_FUEL_SCALE,
        state.ignitions_left * params.inv_max_ignitions,
        stopping * tr._INV_ACCEL_SCALE,
        f * tr._INV_ACCEL_SCALE,
    ]
    return jnp.stack([_f(value) for value in values])


def initial_state(scenario: Any, noise_key: Any, params: EnvParams) -> EnvState:
    """Mirrors one row of :func:`softland_env.planar.transition.reset_rows_batch` (a given
    scenario): ``scenario`` (12,) in planar ``SCENARIO_KEYS`` order; ``noise_key`` (2,) uint32
    words (0 without noise or gusts)."""
    dtype = _float_dtype()
    scenario = jnp.asarray(scenario, dtype)
    mass, speed, beta, drag, delay, lag, normal, wind, x0, vx0, th0, q0 = episode_values(
        params, scenario
    )
    h0 = _f(params.initial_altitude)
    max_ign = _f(params.max_ignitions)
    noise_key = jnp.asarray(noise_key, jnp.uint32).reshape(2)
    zero = jnp.zeros((), dtype)
    minus_one = jnp.full((), -1.0, dtype)
    no_key = jnp.zeros(2, jnp.uint32)
    gust_key, eta_u, eta_w, gx, gz = no_key, zero, zero, zero, zero
    if params.gusty:
        gust_key = gust_key_of(noise_key)
        eta_u, eta_w = gust_initial(gust_key)
        gx, gz = gust_velocity(eta_u, eta_w, h0, params.gust_intensity)
    bound = reachable_landing_speed(
        h0, speed, mass, 0.0, max_ign, beta, params.gravity, params.min_flow, params.max_flow
    )
    state = EnvState(
        x=_f(x0),
        altitude=h0,
        lateral_speed=_f(vx0),
        speed=_f(speed),
        pitch=_f(th0),
        pitch_rate=_f(q0),
        mass=_f(mass),
        flow=zero,
        gimbal=zero,
        time=zero,
        fuel_used=zero,
        ignitions_left=max_ign,
        specific_force=zero,
        ignition_altitude=minus_one,
        stop_altitude=minus_one,
        burn_time=zero,
        landing_speed=minus_one,
        landing_bound=_f(bound),
        engine=jnp.int32(ENGINE_OFF),
        command=zero,
        onset_time=minus_one,
        noise_key=noise_key,
        step=jnp.int32(0),
        rcs_impulse=zero,
        gust_key=gust_key,
        gust_u=_f(eta_u),
        gust_w=_f(eta_w),
        gust_x=_f(gx),
        gust_z=_f(gz),
        landing_lateral_speed=minus_one,
        landing_miss=minus_one,
        landing_tilt=minus_one,
        landing_pitch_rate=minus_one,
        history=jnp.zeros((params.history_slots, tr.N_MEASURED), dtype),
        exhaust_velocity=_f(beta),
        drag_area=_f(drag),
        initial_mass=_f(mass),
        initial_speed=_f(speed),
        ignition_delay=_f(delay),
        engine_time_constant=_f(lag),
        normal_area=_f(normal),
        wind=_f(wind),
        initial_x=_f(x0),
        initial_lateral_speed=_f(vx0),
        initial_pitch=_f(th0),
        initial_pitch_rate=_f(q0),
        scenario=scenario,
    )
    k = _constants(state, params, 0.0)
    force = specific_force(h0, vx0, speed, th0, mass, 0.0, 0.0, k)
    state = state.replace(specific_force=_f(force))
    if params.measured:  # the sensors' history starts full of the first reading
        state = state.replace(history=state.history + _truth(state))
    return state


def sample_scenario(key: Any, params: EnvParams) -> Array:
    """A planar scenario drawn as the numba env draws one (independent normals truncated at
    +-4 sigma times each sigma, 0 where sigma is 0): the twins' shared
    :func:`~softland_env.jax._common.truncated_scenario` over the 12 planar variables (the same
    distribution, not numpy's stream)."""
    return truncated_scenario(key, params.sigma)


def scenario_array(scenario: Mapping[str, Any] | Any) -> Any:
    """A (12,) planar scenario from a dict or an array: :func:`~softland_env.jax._common.
    scenario_row` with this family's keys and ``validate_scenario``."""
    return scenario_row(scenario, SCENARIO_KEYS, validate_scenario)


def landed_on_every_criterion(state: EnvState, params: EnvParams) -> Array:
    """The planar success (mirrors ``softland_env.planar.records.record_blocks``'s
    ``is_success``): landed, and every touchdown criterion met."""
    return (
        (state.landing_speed >= 0.0)
        & (state.landing_speed <= params.soft_landing_speed)
        & (state.landing_lateral_speed <= params.max_lateral_speed)
        & (state.landing_miss <= params.pad_radius)
        & (state.landing_tilt <= params.max_tilt)
        & (state.landing_pitch_rate <= params.max_pitch_rate)
    )


# -- gymnax's env ---------------------------------------------------------------------------------


class SoftLandingPlanar(Environment):
    """SoftLandingPlanar-v0 as a gymnax environment (``softland_env.jax.make``), with the
    vertical twin's API: ``reset``, ``step`` (gymnax's auto-reset), ``reset_env``, ``step_env``,
    ``reset_scenario``. The action is ``[throttle, gimbal, thrusters]`` (shape (3,)).

    ``info`` holds ``discount``, ``terminated``, ``truncated`` and the step's episode record
    before any reset: ``landing_speed`` [m/s] (-1 before a touchdown), ``lateral_speed`` [m/s],
    ``miss`` [m], ``tilt`` [deg], ``fuel_used`` [kg], ``time`` [s], ``is_success`` (landed within
    every touchdown criterion, :func:`landed_on_every_criterion`).
    """

    params_type = EnvParams
    transition = staticmethod(env_step)
    observe = staticmethod(observe)
    initial_state = staticmethod(initial_state)
    sample_scenario = staticmethod(sample_scenario)
    scenario_array = staticmethod(scenario_array)

    def __init__(self, settings: PlanarParams | None = None, env_id: str = "SoftLandingPlanar-v0"):
        super().__init__(settings if settings is not None else PlanarParams(), env_id)

    @property
    def num_actions(self) -> int:
        return tr.N_ACTIONS

    def action_space(self, params: EnvParams | None = None) -> Box:
        return Box(-1.0, 1.0, (tr.N_ACTIONS,), jnp.float32)

    def observation_space(self, params: EnvParams | None = None) -> Box:
        return Box(-np.inf, np.inf, (tr.N_OBS,), jnp.float32)

    def action_of(self, action: Any) -> Any:
        return jnp.reshape(jnp.asarray(action), (tr.N_ACTIONS,))

    def episode_info(self, state: EnvState, params: EnvParams, terminated: Any) -> dict[str, Any]:
        return {
            "landing_speed": state.landing_speed,
            "lateral_speed": state.landing_lateral_speed,
            "miss": state.landing_miss,
            "tilt": state.landing_tilt,
            "fuel_used": state.fuel_used,
            "time": state.time,
            "is_success": terminated & landed_on_every_criterion(state, params),
        }


__all__ = [
    "EnvParams",
    "EnvState",
    "SoftLandingPlanar",
    "advance",
    "constants",
    "derivatives",
    "dryden",
    "env_step",
    "episode_values",
    "gust_initial",
    "gust_key_of",
    "gust_update",
    "gust_velocity",
    "initial_state",
    "locate",
    "measurement",
    "observe",
    "physical_row",
    "rk4",
    "sample_scenario",
    "scenario_array",
    "specific_force",
    "state_row",
]
