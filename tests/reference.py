"""An independent reference integrator: scipy's solve_ivp (rtol 1e-10) with event location."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

RHO = (1.22235514, -0.11422776, 0.00368329, -0.404e-3)


def _rho(h: float) -> float:
    k = h / 1000.0
    return max(RHO[0] + RHO[1] * k + RHO[2] * k**2 + RHO[3] * k**3, 0.0)


def reference_episode(flows, h0, v0, m0, beta, drag_area, g=9.81, dt=0.04):
    """Fly a sequence of per-cycle flows [kg/s]; returns (landing_speed, fuel_used, t, stopped).

    The engine shuts down for good when the speed reaches 0 with it lit (the env's one ignition).
    """

    def rhs(t, y, u):
        h, v, m = y
        return [-v, g - (beta * u + drag_area * _rho(h) * v * abs(v)) / m, -u]

    def ground(t, y, u):
        return y[0]

    ground.terminal = True
    ground.direction = -1

    def stop(t, y, u):
        return y[1]

    stop.terminal = True
    stop.direction = -1
    y = np.array([h0, v0, m0], dtype=float)
    t = 0.0
    engine_dead = False
    stopped_above = False
    k = 0
    while True:
        u = 0.0 if engine_dead or k >= len(flows) else float(flows[k])
        t_end = (k + 1) * dt
        while t < t_end - 1e-15:
            events = [ground, stop] if u > 0 else [ground]
            sol = solve_ivp(
                rhs,
                (t, t_end),
                y,
                args=(u,),
                events=events,
                rtol=1e-10,
                atol=1e-10,
                method="DOP853",
            )
            if sol.t_events[0].size:
                return (
                    sol.y_events[0][0][1],
                    m0 - sol.y_events[0][0][2],
                    sol.t_events[0][0],
                    stopped_above,
                )
            if u > 0 and sol.t_events[1].size:
                t = sol.t_events[1][0]
                y = sol.y_events[1][0].copy()
                y[1] = 0.0
                u = 0.0
                engine_dead = True
                stopped_above = True
                continue
            t = t_end
            y = sol.y[:, -1]
        if u > 0 and flows[k] > 0:
            pass
        k += 1
        if t > 200:
            raise RuntimeError("reference run did not land")


def reference_engine_episode(commands, h0, v0, m0, beta, drag_area, delay, lag, g=9.81, dt=0.04):
    """As :func:`reference_episode` with the engine's dynamics, integrated independently.

    ``commands``: per-cycle commanded flow [kg/s] (0 = off). The first cycle with a command > 0
    starts the engine: thrust begins ``delay`` [s] after that cycle's start, then the flow q is a
    state, dq/dt = (command - q) / lag from q = 0 (``lag`` 0: q = command at once). The engine
    shuts down for good when the speed reaches 0 with thrust on, or when commanded off.
    Returns (landing_speed, fuel_used, t, stopped_above_ground).
    """

    def rhs(t, y, u, running):
        h, v, m, q = y
        flow = (u if lag <= 0 else q) if running else 0.0
        dq = (u - q) / lag if (running and lag > 0) else 0.0
        return [-v, g - (beta * flow + drag_area * _rho(h) * v * abs(v)) / m, -flow, dq]

    def ground(t, y, u, running):
        return y[0]

    ground.terminal = True
    ground.direction = -1

    def stop(t, y, u, running):
        return y[1]

    stop.terminal = True
    stop.direction = -1
    y = np.array([h0, v0, m0, 0.0], dtype=float)
    t = 0.0
    onset = None  # instant of thrust onset
    dead = False
    stopped_above = False
    k = 0
    while True:
        u = 0.0 if dead or k >= len(commands) else float(commands[k])
        if u > 0 and onset is None:
            onset = k * dt + delay
        if u <= 0 and onset is not None:
            dead = True
        t_end = (k + 1) * dt
        while t < t_end - 1e-15:
            running = onset is not None and not dead and t >= onset - 1e-15
            seg_end = t_end
            if onset is not None and not dead and t < onset < t_end:
                seg_end = onset
            events = [ground, stop] if running else [ground]
            sol = solve_ivp(
                rhs,
                (t, seg_end),
                y,
                args=(u, running),
                events=events,
                rtol=1e-10,
                atol=1e-10,
                method="DOP853",
            )
            if sol.t_events[0].size:
                yy = sol.y_events[0][0]
                return yy[1], m0 - yy[2], sol.t_events[0][0], stopped_above
            if running and sol.t_events[1].size:
                t = sol.t_events[1][0]
                y = sol.y_events[1][0].copy()
                y[1] = 0.0
                y[3] = 0.0
                dead = True
                stopped_above = True
                continue
            t = seg_end
            y = sol.y[:, -1]
        k += 1
        if t > 200:
            raise RuntimeError("reference run did not land")
