"""The physics core: the study's equations of motion and their event-accurate integration.

This module is the only place where the equations of motion live. The single env, the vector env,
the baselines and the Monte Carlo harness all advance the stage through :func:`advance`.

State (SI units throughout):

- ``h``: altitude above the pad [m]
- ``v``: speed, positive downward [m/s]
- ``m``: mass [kg]

Control: ``flow``, the fuel mass flow of the main engine [kg/s] (0 when the engine is off).

Equations (the study's, with drag opposing the motion)::

    dh/dt = -v
    dv/dt = g - (beta * flow + drag_area * rho(h) * v * |v|) / m
    dm/dt = -flow

where ``drag_area = cx * S / 2`` times the scenario's density factor, and ``rho(h)`` is the study's
cubic air-density polynomial (clipped at zero, valid up to 20 km).

Integration is classical RK4 over the control cycle (optionally in sub-steps). Three events are
located inside a step, not at its end, because a switch misplaced by one 0.04 s cycle changes the
landing speed by up to ~15 m/s:

- the altitude reaching ``level`` (0 for touchdown; a positive level is used for altitude-triggered
  ignition by the study's programme),
- the speed reaching 0 with the engine on (the engine shuts down, the stage then free-falls),
- the mass reaching ``dry_mass`` with the engine on (burnout; exact, since the flow is constant).

Each event time is found by a bracketed Newton iteration on the RK4 map itself (to 1e-10 m or
1e-10 m/s), so the state at the event is the RK4 state at that instant.

The functions are compiled with numba when it is installed (``pip install softland[fast]``) and run
as plain Python otherwise: the same source serves both, so the results agree to float rounding.
"""

from __future__ import annotations

import math

from softland_env._jit import HAVE_NUMBA, njit, njit_inline, njit_parallel

# The study's air-density polynomial, rho(h) = R0 + R1 k + R2 k^2 + R3 k^3 [kg/m^3], k = h / 1000 m.
RHO_COEFFS = (1.22235514, -0.11422776, 0.00368329, -0.404e-3)
_R0, _R1, _R2, _R3 = RHO_COEFFS

# Event bits returned by :func:`advance`.
EV_LEVEL = 1  # altitude reached ``level`` (touchdown when level == 0)
EV_STOP = 2  # speed reached 0 with the engine on: engine shut down
EV_BURNOUT = 4  # mass reached the dry mass: engine shut down

_LOCATE_TOL = 1e-10
_LOCATE_MAX_ITER = 60


@njit
def air_density(h):
    """Air density [kg/m^3] at altitude ``h`` [m] from the study's polynomial, never negative."""
    k = h * 1e-3
    rho = _R0 + k * (_R1 + k * (_R2 + k * _R3))
    if rho < 0.0:
        rho = 0.0
    return rho


@njit
def acceleration(h, v, m, thrust, drag_area, gravity):
    """Downward acceleration dv/dt [m/s^2] for thrust [N], ``drag_area`` = cx*S/2*factor [m^2]."""
    return gravity - (thrust + drag_area * air_density(h) * v * abs(v)) / m


@njit
def specific_force(h, v, m, flow, beta, drag_area):
    """What an accelerometer on the stage reads: the non-gravitational acceleration, up [m/s^2]."""
    return (beta * flow + drag_area * air_density(h) * v * abs(v)) / m


@njit
def lagged_flow(flow, command, lag, t):
    """Flow [kg/s] ``t`` [s] after a point where it was ``flow``, following a first-order lag of
    time constant ``lag`` [s] towards ``command`` (dq/dt = (command - q) / lag); constant if
    ``lag == 0``. The lag's exact solution."""
    if lag > 0.0:
        return command + (flow - command) * math.exp(-t / lag)
    return flow


@njit
def lagged_mass(m, flow, command, lag, t):
    """Mass [kg] ``t`` [s] on, burning :func:`lagged_flow` (its exact integral)."""
    if lag > 0.0:
        return m - command * t + (flow - command) * lag * math.expm1(-t / lag)
    return m - t * flow


@njit
def rk4(h, v, m, flow, tau, beta, drag_area, gravity, command=0.0, lag=0.0):
    """One classical RK4 step of length ``tau`` [s]. Mass is exact.

    At constant ``flow`` [kg/s] when ``lag == 0``; otherwise the flow follows the engine's lag
    from ``flow`` towards ``command`` and the thrust at each RK4 stage is ``beta`` times the lag's
    exact flow at that instant, with the exact mass (:func:`lagged_flow`, :func:`lagged_mass`).
    """
    half = 0.5 * tau
    if lag > 0.0:
        thrust = beta * flow
        thrust_half = beta * lagged_flow(flow, command, lag, half)
        thrust_end = beta * lagged_flow(flow, command, lag, tau)
        m_half = lagged_mass(m, flow, command, lag, half)
        m_end = lagged_mass(m, flow, command, lag, tau)
    else:
        thrust = beta * flow
        thrust_half = thrust
        thrust_end = thrust
        m_half = m - half * flow
        m_end = m - tau * flow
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


@njit
def locate(h, v, m, flow, t_max, beta, drag_area, gravity, on_speed, level, command=0.0, lag=0.0):
    """Time in (0, t_max] at which the RK4 solution from (h, v, m) crosses an event surface.

    ``on_speed`` False: the altitude reaches ``level``; True: the speed reaches 0. The caller
    guarantees a sign change over [0, t_max]. Bracketed Newton: quadratic where the crossing is
    transversal, bisection where it is tangent (a perfect hoverslam has h and v vanish together).
    ``command``, ``lag``: the engine's lag, as for :func:`rk4`.
    """
    lo = 0.0
    hi = t_max
    g0 = v if on_speed else h - level
    h1, v1, _ = rk4(h, v, m, flow, t_max, beta, drag_area, gravity, command, lag)
    g1 = v1 if on_speed else h1 - level
    tau = t_max * g0 / (g0 - g1) if g0 != g1 else t_max
    thrust = beta * flow
    for _ in range(_LOCATE_MAX_ITER):
        hh, vv, mm = rk4(h, v, m, flow, tau, beta, drag_area, gravity, command, lag)
        if on_speed:
            val = vv
            if lag > 0.0:
                thrust = beta * lagged_flow(flow, command, lag, tau)
            slope = acceleration(hh, vv, mm, thrust, drag_area, gravity)
        else:
            val = hh - level
            slope = -vv
        if val > 0.0:
            lo = tau
        else:
            hi = tau
        if abs(val) < _LOCATE_TOL or hi - lo < 1e-14:
            break
        nxt = tau - val / slope if slope != 0.0 else 0.5 * (lo + hi)
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        tau = nxt
    return tau


@njit
def _burnout_time(m, flow, command, lag, dry_mass, t_max):
    """Time in (0, t_max] at which the lagged burn reaches ``dry_mass`` (Newton on the exact mass,
    which falls monotonically)."""
    lo = 0.0
    hi = t_max
    tau = 0.5 * t_max
    for _ in range(_LOCATE_MAX_ITER):
        val = lagged_mass(m, flow, command, lag, tau) - dry_mass
        if val > 0.0:
            lo = tau
        else:
            hi = tau
        if abs(val) < _LOCATE_TOL or hi - lo < 1e-14:
            break
        rate = lagged_flow(flow, command, lag, tau)
        nxt = tau + val / rate if rate > 0.0 else 0.5 * (lo + hi)
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        tau = nxt
    return tau


@njit
def advance(h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, level, substeps):
    """Advance the stage by one control cycle ``dt`` [s] at constant ``flow`` [kg/s].

    Events inside the cycle are located (see the module docstring). On the altitude event the
    function returns at once, with ``h == level`` exactly, so the caller can act (touchdown ends the
    episode; a trigger level ignites the engine and continues with the time left).

    Returns ``(h, v, m, flow, elapsed, events, stop_altitude)``: the new state, the flow after the
    cycle (0 if the engine shut down), the time actually advanced [s] (``dt`` unless the altitude
    event stopped it), the bitwise OR of the ``EV_*`` events that happened, and the altitude [m] at
    the instant the speed reached 0 with the engine on (-1 if it did not). :func:`advance_engine`
    with no lag.
    """
    h, v, m, flow, elapsed, events, stop_altitude, _lit = advance_engine(
        h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, level, substeps, 0.0, 0.0
    )
    return h, v, m, flow, elapsed, events, stop_altitude


@njit
def advance_engine(
    h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, level, substeps, command, lag
):
    """:func:`advance` with the engine's lag: the flow follows ``command`` [kg/s] with time
    constant ``lag`` [s] (``lag == 0``: constant ``flow``, ``command`` unused).

    With a lag the engine counts as lit while ``command > 0``, even at zero flow (the instant of
    thrust onset); shutdown (at zero speed, at burnout) is instantaneous. Returns :func:`advance`'s
    tuple plus the time [s] the engine was lit during the call.
    """
    events = 0
    elapsed = 0.0
    lit_time = 0.0
    stop_altitude = -1.0
    sub = dt / substeps
    lagging = lag > 0.0
    for _ in range(substeps):
        t_left = sub
        while t_left > 0.0:
            lit = flow > 0.0 or (lagging and command > 0.0)
            if lit and v <= 0.0:  # engine lit while not descending: shuts down at once
                flow = 0.0
                command = 0.0
                events |= EV_STOP
                stop_altitude = h
                continue
            if lit and m <= dry_mass:
                flow = 0.0
                command = 0.0
                events |= EV_BURNOUT
                continue
            h1, v1, m1 = rk4(h, v, m, flow, t_left, beta, drag_area, gravity, command, lag)
            tau = t_left
            kind = 0
            if lit and v1 <= 0.0:
                # With thrust the speed turns negative and the altitude rises again, so a
                # touchdown can hide inside the cycle even when h1 > level: look up to the stop.
                t_stop = locate(
                    h, v, m, flow, t_left, beta, drag_area, gravity, True, 0.0, command, lag
                )
                h_stop, _v, _m = rk4(h, v, m, flow, t_stop, beta, drag_area, gravity, command, lag)
                if h_stop <= level:
                    tau = locate(
                        h, v, m, flow, t_stop, beta, drag_area, gravity, False, level, command, lag
                    )
                    kind = EV_LEVEL
                else:
                    tau = t_stop
                    kind = EV_STOP
            elif h1 <= level:
                tau = locate(
                    h, v, m, flow, t_left, beta, drag_area, gravity, False, level, command, lag
                )
                kind = EV_LEVEL
            if lit and m1 < dry_mass:
                if lagging:
                    t_burnout = _burnout_time(m, flow, command, lag, dry_mass, t_left)
                else:
                    t_burnout = (m - dry_mass) / flow
                if kind == 0 or t_burnout < tau:
                    tau = t_burnout
                    kind = EV_BURNOUT
            if lit:
                lit_time += tau
            if kind == 0:
                h, v, m = h1, v1, m1
                if lagging:
                    flow = lagged_flow(flow, command, lag, t_left)
                elapsed += t_left
                break
            h, v, m = rk4(h, v, m, flow, tau, beta, drag_area, gravity, command, lag)
            if lagging:
                flow = lagged_flow(flow, command, lag, tau)
            elapsed += tau
            t_left -= tau
            events |= kind
            if kind == EV_LEVEL:
                # a touchdown located at the very instant of a stop can come out at -1e-11 m/s
                if v < 0.0:
                    v = 0.0
                return level, v, m, flow, elapsed, events, stop_altitude, lit_time
            flow = 0.0
            command = 0.0
            if kind == EV_STOP:
                v = 0.0
                stop_altitude = h
            else:
                m = dry_mass
    return h, v, m, flow, elapsed, events, stop_altitude, lit_time


@njit
def advance_triggered(h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, trigger, flow_on):
    """One cycle in which an unlit engine ignites the instant the altitude crosses ``trigger``.

    The study's programme ignites on an altitude trigger, not on the control clock. With
    ``flow > 0`` (already lit) or ``trigger <= 0`` this is :func:`advance` with level 0. Otherwise
    the stage free-falls to ``trigger``; if it gets there within the cycle the engine lights at
    ``flow_on`` for the rest of the cycle. Returns :func:`advance`'s tuple, plus
    ``t_lit``: the instant of ignition within the cycle [s], -1 if the engine was not lit in it.
    """
    if flow > 0.0 or trigger <= 0.0 or h <= trigger:
        if flow <= 0.0 and trigger > 0.0 and h <= trigger:  # already below: light now
            flow = flow_on
            h, v, m, flow, elapsed, events, stop = advance(
                h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, 0.0, 1
            )
            return h, v, m, flow, elapsed, events, stop, 0.0
        h, v, m, flow, elapsed, events, stop = advance(
            h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, 0.0, 1
        )
        return h, v, m, flow, elapsed, events, stop, -1.0
    h, v, m, _, t1, ev1, _s = advance(
        h, v, m, 0.0, dt, beta, drag_area, gravity, dry_mass, trigger, 1
    )
    if (ev1 & EV_LEVEL) == 0:
        return h, v, m, 0.0, t1, ev1, -1.0, -1.0
    rest = dt - t1
    if rest <= 0.0:
        return h, v, m, flow_on, t1, 0, -1.0, t1
    h, v, m, flow, t2, ev2, stop = advance(
        h, v, m, flow_on, rest, beta, drag_area, gravity, dry_mass, 0.0, 1
    )
    return h, v, m, flow, t1 + t2, ev2, stop, t1


__all__ = [
    "EV_BURNOUT",
    "EV_LEVEL",
    "EV_STOP",
    "HAVE_NUMBA",
    "njit",
    "njit_inline",
    "njit_parallel",
    "RHO_COEFFS",
    "acceleration",
    "advance",
    "advance_engine",
    "lagged_flow",
    "lagged_mass",
    "advance_triggered",
    "air_density",
    "locate",
    "rk4",
    "specific_force",
]
