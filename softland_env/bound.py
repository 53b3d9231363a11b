"""The perfect-knowledge fuel bound: a metric of the env, and the shooting kernels it rests on.

Per scenario, the minimum fuel of a zero-speed landing with the drawn parameters known: free fall,
then full flow from an ignition timed exactly (inside the cycle) by shooting. Bang-bang at full flow
is fuel-optimal (the study's Pontryagin argument), so no policy that touches down at zero speed
uses less fuel on the same scenario; the harness reports every policy's fuel as a ratio to it.

Everything flies through :func:`softland_env.physics.advance_triggered`, the physics of the env,
and every scenario is mapped to its physical values by
:func:`softland_env.transition.episode_values`, the env's own mapping.

- :func:`fly_programme`: free fall, ignition the instant the altitude crosses a trigger (located
  inside the cycle), constant flow until touchdown or zero speed.
- :func:`shoot_trigger`: the trigger altitude for which that flight touches down at zero speed
  (bisection on a signed miss: + landing speed, - altitude where the stage stopped).
- :func:`fuel_bound`: the bound of each scenario, for the settings in use.

``baselines.programme`` designs the study's programme with the same kernels.
"""

from __future__ import annotations

import numpy as np

from softland_env.config import SCENARIO_KEYS, as_scenario_array
from softland_env.params import EnvParams
from softland_env.physics import (
    EV_BURNOUT,
    EV_LEVEL,
    EV_STOP,
    advance,
    advance_engine,
    advance_triggered,
    njit,
    njit_parallel,
)
from softland_env.transition import episode_values_batch, prange

MAX_CYCLES = 5000

#: Columns of :func:`physical_values`.
PHYSICAL_COLUMNS = (
    "initial_mass",
    "initial_speed",
    "exhaust_velocity",
    "drag_area",
    "ignition_delay",
    "engine_time_constant",
)


@njit
def _fly_engine_programme(
    h0, v0, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay, lag
):
    """:func:`fly_programme` with the engine's ignition delay [s] and lag [s]: the command is
    given the instant the altitude crosses ``trigger``, thrust starts ``delay`` later (located
    inside the cycle) and the flow follows ``flow_on`` with the lag."""
    return _engine_programme_from(
        h0, v0, m0, 0.0, 0, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay,
        lag, False,
    )  # fmt: skip


@njit
def _engine_programme_from(
    h, v, m, t, start, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay, lag,
    until_stop,
):  # fmt: skip
    """:func:`_fly_engine_programme` from cycle ``start`` of its free fall, at state (h, v, m)
    and time t (the state that flight reaches there, from ``m0``). ``until_stop``: return as soon
    as the engine stops above the ground (the stop altitude then fixes the shooting's miss)."""
    stop_altitude = -1.0
    if h > trigger:
        for _ in range(MAX_CYCLES - start):
            h, v, m, _f, elapsed, events, _s = advance(
                h, v, m, 0.0, dt, beta, drag_area, gravity, dry_mass, trigger, 1
            )
            t += elapsed
            if (events & EV_LEVEL) != 0:
                break
    t_ign = t
    remaining = delay
    while remaining > 0.0:
        step = min(dt, remaining)
        h, v, m, _f, elapsed, events, _s = advance(
            h, v, m, 0.0, step, beta, drag_area, gravity, dry_mass, 0.0, 1
        )
        t += elapsed
        remaining -= step
        if (events & EV_LEVEL) != 0:
            return v, m0 - m, t, stop_altitude, t_ign
    flow = 0.0 if lag > 0.0 else flow_on
    command = flow_on
    for _ in range(MAX_CYCLES):
        h, v, m, flow, elapsed, events, stop, _lit = advance_engine(
            h, v, m, flow, dt, beta, drag_area, gravity, dry_mass, 0.0, 1, command, lag
        )
        t += elapsed
        if (events & EV_STOP) != 0 and stop_altitude < 0:
            stop_altitude = stop
            if until_stop and stop_altitude > 0.0:
                return -1.0, m0 - m, t, stop_altitude, t_ign
        if (events & EV_LEVEL) != 0:
            return v, m0 - m, t, stop_altitude, t_ign
        if (events & (EV_STOP | EV_BURNOUT)) != 0:
            command = 0.0
            flow = 0.0
    return -1.0, m0 - m, t, stop_altitude, t_ign


@njit
def fly_programme(
    h0, v0, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay=0.0, lag=0.0
):
    """Fly the programme; returns ``(landing_speed, fuel_used, touchdown_time, stop_altitude,
    ignition_time)`` (``stop_altitude`` -1 when the engine did not stop above the ground).

    ``delay`` [s], ``lag`` [s]: the engine's ignition delay and time constant (0: the study's
    engine, thrust the instant of the trigger)."""
    if delay > 0.0 or lag > 0.0:
        return _fly_engine_programme(
            h0, v0, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay, lag
        )
    return _programme_from(
        h0, v0, m0, 0.0, 0, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, False
    )


@njit
def _programme_from(
    h, v, m, t, start, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, until_stop
):
    """The loop of :func:`fly_programme` (no delay, no lag) from cycle ``start`` of its free fall,
    at state (h, v, m) and time t, the engine not yet lit. ``until_stop``: return as soon as the
    engine stops above the ground (the stop altitude then fixes the shooting's miss)."""
    flow = 0.0
    t_ign = -1.0
    stop_altitude = -1.0
    for _ in range(MAX_CYCLES - start):
        t_before = t
        h, v, m, flow, elapsed, events, stop, t_lit = advance_triggered(
            h,
            v,
            m,
            flow,
            dt,
            beta,
            drag_area,
            gravity,
            dry_mass,
            trigger if t_ign < 0 else 0.0,
            flow_on,
        )
        t += elapsed
        if t_lit >= 0.0 and t_ign < 0:
            t_ign = t_before + t_lit
        if (events & EV_STOP) != 0 and stop_altitude < 0:
            stop_altitude = stop
            if until_stop and stop_altitude > 0.0:
                return -1.0, m0 - m, t, stop_altitude, t_ign
        if (events & EV_LEVEL) != 0:
            return v, m0 - m, t, stop_altitude, t_ign
    return -1.0, m0 - m, t, stop_altitude, t_ign


@njit
def programme_miss(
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
    delay=0.0,
    lag=0.0,
    target_speed=0.0,
):
    """Signed miss of the programme against a touchdown at ``target_speed`` [m/s]: + the excess
    landing speed [m/s], or - (the altitude [m] where it stopped + the target)."""
    vk, _fuel, _t, stop_altitude, _ti = fly_programme(
        h0, v0, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay, lag
    )
    if stop_altitude > 0.0:
        return -stop_altitude - target_speed
    return vk - target_speed


@njit
def shoot_trigger(
    h0,
    v0,
    m0,
    beta,
    drag_area,
    gravity,
    dry_mass,
    dt,
    flow_on,
    lo,
    hi,
    delay=0.0,
    lag=0.0,
    target_speed=0.0,
):
    """Trigger altitude in [lo, hi] [m] giving a touchdown at ``target_speed`` (default 0)
    (bisection to 1e-9 m).

    The miss decreases as the trigger rises (earlier ignition), from a hard landing at ``lo`` to a
    stop above ground at ``hi``.
    """
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        miss = programme_miss(
            h0,
            v0,
            m0,
            beta,
            drag_area,
            gravity,
            dry_mass,
            dt,
            mid,
            flow_on,
            delay,
            lag,
            target_speed,
        )
        if miss > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-9:
            break
    return 0.5 * (lo + hi)


@njit
def free_fall_speed(h0, v0, m0, beta, drag_area, gravity, dry_mass, dt):
    """Touchdown speed [m/s] with the engine never lit."""
    h, v, m = h0, v0, m0
    for _ in range(MAX_CYCLES):
        h, v, m, _f, _e, events, _s = advance(
            h, v, m, 0.0, dt, beta, drag_area, gravity, dry_mass, 0.0, 1
        )
        if (events & EV_LEVEL) != 0:
            return v
    return v


@njit
def free_fall_table(h0, v0, m0, beta, drag_area, gravity, dry_mass, dt):
    """The free fall with the engine never lit, cycle by cycle: ``(h, v, m, t, k)``, arrays of the
    state and time at the start of each cycle ``j <= k``, where cycle ``k`` is the first whose
    RK4 step ends at or below the ground (``h[k + 1]`` is that step's end); ``k = -1`` if the
    stage is still above the ground after :data:`MAX_CYCLES` cycles.

    Every free-fall cycle that does not reach the altitude level it watches (0, or an ignition
    trigger) ends in the same state whatever that level is: the flights of :func:`fly_programme`
    for any trigger, and :func:`free_fall_speed`, share these states up to the cycle that crosses
    their level (:func:`trigger_cycle`), so the shooting flies each trial trigger from there.
    """
    size = 512
    hs = np.empty(size)
    vs = np.empty(size)
    ms = np.empty(size)
    ts = np.empty(size)
    h, v, m, t = h0, v0, m0, 0.0
    for j in range(MAX_CYCLES):
        if j + 1 >= size:
            size *= 2
            hs2 = np.empty(size)
            vs2 = np.empty(size)
            ms2 = np.empty(size)
            ts2 = np.empty(size)
            hs2[: j + 1] = hs[: j + 1]
            vs2[: j + 1] = vs[: j + 1]
            ms2[: j + 1] = ms[: j + 1]
            ts2[: j + 1] = ts[: j + 1]
            hs, vs, ms, ts = hs2, vs2, ms2, ts2
        hs[j] = h
        vs[j] = v
        ms[j] = m
        ts[j] = t
        # the level only decides whether the step is an event: -inf never is
        h, v, m, _f, elapsed, _e, _s = advance(
            h, v, m, 0.0, dt, beta, drag_area, gravity, dry_mass, -np.inf, 1
        )
        t += elapsed
        hs[j + 1] = h
        if h <= 0.0:
            return hs, vs, ms, ts, j
    return hs, vs, ms, ts, -1


@njit
def trigger_cycle(hs, k, level):
    """The first free-fall cycle of :func:`free_fall_table` whose step ends at or below ``level``
    (> 0), or 0 when the stage starts at or below it."""
    if hs[0] <= level:
        return 0
    for j in range(k + 1):
        if hs[j + 1] <= level:
            return j
    return k


@njit
def _fly_from_table(
    hs, vs, ms, ts, k, m0, beta, drag_area, gravity, dry_mass, dt, trigger, flow_on, delay, lag,
    until_stop,
):  # fmt: skip
    """:func:`fly_programme`'s flight (the same numbers), resumed from the free-fall cycle that
    crosses ``trigger``."""
    j = trigger_cycle(hs, k, trigger)
    if delay > 0.0 or lag > 0.0:
        return _engine_programme_from(
            hs[j], vs[j], ms[j], ts[j], j, m0, beta, drag_area, gravity, dry_mass, dt, trigger,
            flow_on, delay, lag, until_stop,
        )  # fmt: skip
    return _programme_from(
        hs[j], vs[j], ms[j], ts[j], j, m0, beta, drag_area, gravity, dry_mass, dt, trigger,
        flow_on, until_stop,
    )  # fmt: skip


@njit
def _shoot_from_table(
    hs, vs, ms, ts, k, m0, beta, drag_area, gravity, dry_mass, dt, flow_on, lo, hi, delay, lag,
    target_speed,
):  # fmt: skip
    """:func:`shoot_trigger` (the same bisection, the same trigger bit for bit), each trial flown
    from the free-fall table and only until its miss is known."""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        vk, _fuel, _t, stop_altitude, _ti = _fly_from_table(
            hs, vs, ms, ts, k, m0, beta, drag_area, gravity, dry_mass, dt, mid, flow_on, delay,
            lag, True,
        )  # fmt: skip
        # programme_miss
        miss = -stop_altitude - target_speed if stop_altitude > 0.0 else vk - target_speed
        if miss > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-9:
            break
    return 0.5 * (lo + hi)


def _bound_rows(
    h0,
    v0,
    m0,
    beta,
    drag_area,
    delay,
    lag,
    target,
    gravity,
    dry_mass,
    dt,
    flow,
    out_trigger,
    out_fuel,
):
    # rows are independent: shared out over numba's threads, the same numbers either way
    for i in prange(v0.shape[0]):
        hs, vs, ms, ts, k = free_fall_table(
            h0, v0[i], m0[i], beta[i], drag_area[i], gravity, dry_mass, dt
        )
        if k < 0:  # still falling after MAX_CYCLES cycles: the plain flights
            _bound_row_plain(
                i, h0, v0, m0, beta, drag_area, delay, lag, target, gravity, dry_mass, dt, flow,
                out_trigger, out_fuel,
            )  # fmt: skip
            continue
        if target[i] > 0.0:
            # free_fall_speed: its last cycle is the table's cycle k, watching the ground
            _h, v_ff, _m, _f, _e, _ev, _s = advance(
                hs[k], vs[k], ms[k], 0.0, dt, beta[i], drag_area[i], gravity, dry_mass, 0.0, 1
            )
            if target[i] >= v_ff:
                out_trigger[i] = 0.0  # as fast as a fall with the engine never lit: no fuel
                out_fuel[i] = 0.0
                continue
        trig = _shoot_from_table(
            hs, vs, ms, ts, k, m0[i], beta[i], drag_area[i], gravity, dry_mass, dt, flow, 1.0,
            h0 - 1e-6, delay[i], lag[i], target[i],
        )  # fmt: skip
        out_trigger[i] = trig
        _vk, fuel, _t, _s, _ti = _fly_from_table(
            hs, vs, ms, ts, k, m0[i], beta[i], drag_area[i], gravity, dry_mass, dt, trig, flow,
            delay[i], lag[i], False,
        )  # fmt: skip
        out_fuel[i] = fuel


@njit
def _bound_row_plain(
    i, h0, v0, m0, beta, drag_area, delay, lag, target, gravity, dry_mass, dt, flow, out_trigger,
    out_fuel,
):  # fmt: skip
    """Row ``i`` of :func:`_bound_rows` by the plain flights (:func:`shoot_trigger`,
    :func:`fly_programme`): what the table-resumed flights reproduce bit for bit."""
    if target[i] > 0.0 and target[i] >= free_fall_speed(
        h0, v0[i], m0[i], beta[i], drag_area[i], gravity, dry_mass, dt
    ):
        out_trigger[i] = 0.0  # as fast as a fall with the engine never lit: no fuel at all
        out_fuel[i] = 0.0
        return
    trig = shoot_trigger(
        h0, v0[i], m0[i], beta[i], drag_area[i], gravity, dry_mass, dt, flow, 1.0, h0 - 1e-6,
        delay[i], lag[i], target[i],
    )  # fmt: skip
    out_trigger[i] = trig
    _vk, fuel, _t, _s, _ti = fly_programme(
        h0, v0[i], m0[i], beta[i], drag_area[i], gravity, dry_mass, dt, trig, flow, delay[i],
        lag[i],
    )  # fmt: skip
    out_fuel[i] = fuel


@njit
def _bound_rows_plain(
    h0, v0, m0, beta, drag_area, delay, lag, target, gravity, dry_mass, dt, flow, out_trigger,
    out_fuel,
):  # fmt: skip
    """:func:`_bound_rows` by the plain flights, serially: the reference the tests compare with."""
    for i in range(v0.shape[0]):
        _bound_row_plain(
            i, h0, v0, m0, beta, drag_area, delay, lag, target, gravity, dry_mass, dt, flow,
            out_trigger, out_fuel,
        )  # fmt: skip


_bound_batch = njit_parallel(_bound_rows)


def physical_values(params: EnvParams, scenarios: np.ndarray) -> np.ndarray:
    """The physical values of each scenario (an (N, 7) or (N, 5) array of deviations in
    SCENARIO_KEYS order) under ``params``: an (N, 6) array, columns :data:`PHYSICAL_COLUMNS`,
    computed by the env's own mapping (:func:`softland_env.transition.episode_values_batch`)."""
    s = np.ascontiguousarray(
        as_scenario_array(np.atleast_2d(np.asarray(scenarios, dtype=np.float64)))
    )
    if s.ndim != 2 or s.shape[1] != len(SCENARIO_KEYS):
        raise ValueError(f"scenarios must have {len(SCENARIO_KEYS)} (or 5) columns, got {s.shape}")
    out = np.empty((s.shape[0], len(PHYSICAL_COLUMNS)))
    episode_values_batch(params.kernel_vector(), s, out)
    return out


def fuel_bound(
    params: EnvParams,
    scenarios: np.ndarray,
    landing_speed: np.ndarray | None = None,
    *,
    _plain: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Perfect-knowledge fuel floor [kg] per scenario and the exact full-flow ignition altitude [m].

    ``params``: the settings in use (the stage, its engine, the cycle); the bound depends on them.
    Not a policy the env can run: the ignition is timed inside the cycle with the drawn parameters
    known (the drawn ignition delay and engine lag included; sensors do not enter). With
    ``landing_speed`` [m/s] (per scenario; NaN or negative counts as 0), the floor of a touchdown
    at that speed instead of at zero: the same-speed bound, which no policy landing at that speed
    beats (it keeps the momentum a zero-speed landing pays fuel to remove).
    """
    if not isinstance(params, EnvParams):
        raise TypeError(f"params must be an EnvParams, got {type(params).__name__}")
    p = physical_values(params, scenarios)
    n = p.shape[0]
    if landing_speed is None:
        target = np.zeros(n)
    else:
        target = np.asarray(landing_speed, dtype=np.float64).reshape(-1)
        if target.shape != (n,):
            raise ValueError(f"landing_speed must have {n} entries, got {target.shape}")
        target = np.where(np.isfinite(target) & (target > 0.0), target, 0.0)
    trig = np.empty(n)
    fuel = np.empty(n)
    (_bound_rows_plain if _plain else _bound_batch)(
        params.initial_altitude,
        p[:, 1].copy(),
        p[:, 0].copy(),
        p[:, 2].copy(),
        p[:, 3].copy(),
        p[:, 4].copy(),
        p[:, 5].copy(),
        target,
        params.gravity,
        params.dry_mass,
        params.dt,
        params.max_flow,
        trig,
        fuel,
    )
    return fuel, trig


__all__ = [
    "PHYSICAL_COLUMNS",
    "fly_programme",
    "fuel_bound",
    "physical_values",
    "programme_miss",
    "shoot_trigger",
]
