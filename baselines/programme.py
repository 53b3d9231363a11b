"""The study's bang-bang programme: design by shooting, flights with an altitude trigger.

Everything here flies through :func:`softland_env.physics.advance` (and its altitude-triggered
variant), and shoots with the kernels of the fuel bound (:mod:`softland_env.bound`:
``fly_programme``, ``shoot_trigger``), so the design values, the reproduction of the study and the
fuel bound share the physics of the env.

- :func:`design_programme`: the nominal design (the study's ``h_on``, ``V_on``), both with the
  study's in-cycle trigger and on the env's 0.04 s grid.
- :func:`fly_programme_batch`: the programme with the study's in-cycle trigger on every scenario.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from softland_env.bound import MAX_CYCLES, fly_programme, physical_values, shoot_trigger
from softland_env.params import EnvParams
from softland_env.physics import EV_LEVEL, EV_STOP, advance, advance_triggered, njit

_MAX_CYCLES = MAX_CYCLES


@dataclass(frozen=True)
class DesignProgramme:
    """The nominal design of the study's programme, found by shooting (SI units).

    ``ignition_altitude``/``ignition_speed``/``ignition_time``: exact (in-cycle) ignition of the
    design flow ``flow`` for a zero-speed nominal touchdown. ``grid_*``: the same programme on the
    env's cycle grid: ignition at the cycle boundary ``grid_ignition_cycle`` nearest the exact one,
    triggered when the measured altitude falls to ``grid_trigger_altitude``, with the flow
    ``grid_flow`` re-shot so that the nominal touchdown is again at zero speed.
    """

    flow: float
    ignition_altitude: float
    ignition_speed: float
    ignition_time: float
    burn_time: float
    fuel_used: float
    grid_ignition_cycle: int
    grid_trigger_altitude: float
    grid_flow: float
    grid_landing_speed: float
    grid_fuel_used: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _nominal_freefall(stage: EnvParams, cycles: int) -> list[tuple[float, float, float]]:
    h, v, m = stage.initial_altitude, stage.initial_speed, stage.initial_mass
    out = [(h, v, m)]
    for _ in range(cycles):
        h, v, m, _f, _e, _ev, _s = advance(
            h,
            v,
            m,
            0.0,
            stage.dt,
            stage.exhaust_velocity,
            stage.drag_area,
            stage.gravity,
            stage.dry_mass,
            0.0,
            1,
        )
        out.append((h, v, m))
    return out


def _grid_landing(stage: EnvParams, start: tuple[float, float, float], flow: float):
    h, v, m = start
    m_start = m
    for _ in range(_MAX_CYCLES):
        h, v, m, f, _e, ev, _s = advance(
            h,
            v,
            m,
            flow,
            stage.dt,
            stage.exhaust_velocity,
            stage.drag_area,
            stage.gravity,
            stage.dry_mass,
            0.0,
            1,
        )
        if ev & EV_STOP and _s > 0.0:
            return -_s, m_start - m  # stopped above the ground
        if ev & EV_LEVEL:
            return v, m_start - m
    raise RuntimeError("grid programme did not land")


@lru_cache(maxsize=16)
def design_programme(stage: EnvParams = EnvParams(), flow: float | None = None) -> DesignProgramme:
    """Shoot the nominal programme (cached per stage and flow)."""
    flow = stage.design_flow if flow is None else float(flow)
    g, dry, dt = stage.gravity, stage.dry_mass, stage.dt
    args = (
        stage.initial_altitude,
        stage.initial_speed,
        stage.initial_mass,
        stage.exhaust_velocity,
        stage.drag_area,
        g,
        dry,
        dt,
    )
    trig = shoot_trigger(*args, flow, 1.0, stage.initial_altitude - 1e-6)
    vk, fuel, t_td, _stop, t_ign = fly_programme(*args, trig, flow)
    ff = _nominal_freefall(stage, int(t_ign / dt) + 2)
    # speed at the exact ignition: free fall to the trigger
    k = int(t_ign / dt)
    h, v, m = ff[k]
    _h, v_ign, _m, _f, _e, _ev, _s = advance(
        h, v, m, 0.0, dt, stage.exhaust_velocity, stage.drag_area, g, dry, trig, 1
    )
    # On the grid: ignite at the boundary nearest the exact ignition time, re-shoot the flow.
    k_grid = int(round(t_ign / dt))
    lo, hi = stage.min_flow, stage.max_flow
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        miss, _ = _grid_landing(stage, ff[k_grid], mid)
        if miss > 0:
            lo = mid
        else:
            hi = mid
    grid_flow = 0.5 * (lo + hi)
    grid_vk, grid_fuel = _grid_landing(stage, ff[k_grid], grid_flow)
    grid_trigger = 0.5 * (ff[k_grid - 1][0] + ff[k_grid][0])
    return DesignProgramme(
        flow=flow,
        ignition_altitude=float(trig),
        ignition_speed=float(v_ign),
        ignition_time=float(t_ign),
        burn_time=float(t_td - t_ign),
        fuel_used=float(fuel),
        grid_ignition_cycle=k_grid,
        grid_trigger_altitude=float(grid_trigger),
        grid_flow=float(grid_flow),
        grid_landing_speed=float(abs(grid_vk)),
        grid_fuel_used=float(grid_fuel),
    )


def design_trajectory(
    stage: EnvParams, programme: DesignProgramme, grid: bool, dt: float | None = None
):
    """The design trajectory after ignition: arrays ``tau`` [s since ignition], ``h*``, ``V*``,
    ``m*``.

    ``grid=True``: the env-grid programme sampled at the cycle boundaries; else the exact programme
    sampled every ``dt`` (default: a tenth of a cycle).
    """
    if grid:
        h, v, m = _nominal_freefall(stage, programme.grid_ignition_cycle)[-1]
        flow, step = programme.grid_flow, stage.dt
    else:
        step = stage.dt / 10 if dt is None else dt
        k = int(programme.ignition_time / stage.dt)
        h, v, m = _nominal_freefall(stage, k)[-1]
        h, v, m, _f, _e, _ev, _s = advance(
            h,
            v,
            m,
            0.0,
            stage.dt,
            stage.exhaust_velocity,
            stage.drag_area,
            stage.gravity,
            stage.dry_mass,
            programme.ignition_altitude,
            1,
        )
        flow = programme.flow
    taus, hs, vs, ms = [0.0], [h], [v], [m]
    t = 0.0
    for _ in range(100000):
        h, v, m, f, e, ev, _s = advance(
            h,
            v,
            m,
            flow,
            step,
            stage.exhaust_velocity,
            stage.drag_area,
            stage.gravity,
            stage.dry_mass,
            0.0,
            1,
        )
        t += e
        taus.append(t)
        hs.append(h)
        vs.append(v)
        ms.append(m)
        if ev & EV_LEVEL or f == 0.0:
            break
    return np.array(taus), np.array(hs), np.array(vs), np.array(ms)


def freefall_phase_curve(stage: EnvParams, cycles: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """The design free-fall speed as a function of altitude: arrays (h ascending, V*(h))."""
    ff = np.array(_nominal_freefall(stage, cycles))
    ff = ff[ff[:, 0] > 0]
    return ff[::-1, 0].copy(), ff[::-1, 1].copy()


@njit
def _programme_batch(
    h0,
    v0,
    m0,
    beta,
    drag_area,
    gravity,
    dry_mass,
    dt,
    trigger,
    flow_on,
    out_vk,
    out_fuel,
    out_t,
    out_stop,
    out_ign,
):
    for i in range(v0.shape[0]):
        vk, fuel, t, stop, t_ign = fly_programme(
            h0, v0[i], m0[i], beta[i], drag_area[i], gravity, dry_mass, dt, trigger, flow_on
        )
        out_vk[i] = vk
        out_fuel[i] = fuel
        out_t[i] = t
        out_stop[i] = stop
        out_ign[i] = t_ign


def fly_programme_batch(stage: EnvParams, scenarios: np.ndarray, trigger: float, flow: float):
    """The open-loop programme with the study's in-cycle altitude trigger, on every scenario.

    Returns per-scenario arrays: landing speed [m/s], fuel used [kg], touchdown time [s], altitude
    where the engine stopped above ground [m] (NaN if it did not) and ignition time [s].
    """
    p = physical_values(stage, scenarios)
    n = p.shape[0]
    outs = [np.empty(n) for _ in range(5)]
    _programme_batch(
        stage.initial_altitude,
        p[:, 1].copy(),
        p[:, 0].copy(),
        p[:, 2].copy(),
        p[:, 3].copy(),
        stage.gravity,
        stage.dry_mass,
        stage.dt,
        float(trigger),
        float(flow),
        *outs,
    )
    vk, fuel, t, stop, t_ign = outs
    return {
        "landing_speed": vk,
        "fuel_used": fuel,
        "touchdown_time": t,
        "stop_altitude": np.where(stop > 0, stop, np.nan),
        "ignition_time": t_ign,
    }


@njit
def advance_triggered_batch(
    h,
    v,
    m,
    flow,
    active,
    dt,
    beta,
    drag_area,
    gravity,
    dry_mass,
    trigger,
    flow_on,
    out_elapsed,
    out_events,
    out_stop,
    out_t_lit,
):
    """:func:`advance_triggered` over the ``active`` rows, state arrays updated in place."""
    for i in range(h.shape[0]):
        if not active[i]:
            continue
        hh, vv, mm, ff, el, ev, st, tl = advance_triggered(
            h[i],
            v[i],
            m[i],
            flow[i],
            dt,
            beta[i],
            drag_area[i],
            gravity,
            dry_mass,
            trigger[i],
            flow_on[i],
        )
        h[i] = hh
        v[i] = vv
        m[i] = mm
        flow[i] = ff
        out_elapsed[i] = el
        out_events[i] = ev
        out_stop[i] = st
        out_t_lit[i] = tl


#: The study's printed ignition point (h_on [m], V_on [m/s]).
STUDY_IGNITION_POINT = (488.0558, 183.82)


def _burn_from(stage: EnvParams, h: float, v: float, m: float, flow: float, drag_area: float):
    """Constant-flow burn from a state: (landing speed [m/s], stop altitude [m] or -1)."""
    for _ in range(_MAX_CYCLES):
        h, v, m, f, _e, ev, stop = advance(
            h,
            v,
            m,
            flow,
            stage.dt,
            stage.exhaust_velocity,
            drag_area,
            stage.gravity,
            stage.dry_mass,
            0.0,
            1,
        )
        if stop > 0.0:
            return -1.0, stop
        if ev & EV_LEVEL:
            return v, -1.0
    raise RuntimeError("burn did not land")


def _freefall_speed_at(stage: EnvParams, level: float, drag_area: float) -> float:
    h, v, m = stage.initial_altitude, stage.initial_speed, stage.initial_mass
    for _ in range(_MAX_CYCLES):
        h, v, m, _f, _e, ev, _s = advance(
            h,
            v,
            m,
            0.0,
            stage.dt,
            stage.exhaust_velocity,
            drag_area,
            stage.gravity,
            stage.dry_mass,
            level,
            1,
        )
        if ev & EV_LEVEL:
            return v
    raise RuntimeError("free fall did not reach the level")


def printed_point_check(stage: EnvParams = EnvParams()) -> dict[str, float]:
    """How the study's printed ignition point fits the equations (see docs/reproduction.md)."""
    h_on, v_on = STUDY_IGNITION_POINT
    lo, hi = 1.0, 30.0  # S [m^2] whose free fall reaches h_on at exactly v_on
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        v = _freefall_speed_at(stage, h_on, 0.5 * stage.drag_coefficient * mid)
        lo, hi = (mid, hi) if v > v_on else (lo, mid)
    _vk, stop = _burn_from(
        stage, h_on, v_on, stage.initial_mass, stage.design_flow, stage.drag_area
    )
    vk_nodrag, _s = _burn_from(stage, h_on, v_on, stage.initial_mass, stage.design_flow, 0.0)
    return {
        "freefall_speed_at_printed_h_on": _freefall_speed_at(stage, h_on, stage.drag_area),
        "area_matching_printed_v_on": 0.5 * (lo + hi),
        "stop_altitude_from_printed_point": stop,
        "landing_speed_from_printed_point_without_drag": vk_nodrag,
    }
