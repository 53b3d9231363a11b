"""Convex guidance for SoftLandingPlanar-v0: the convex reference's SOCP, solved in closed loop.

A classical baseline of the planar family. It flies the burn by re-solving, from the MEASURED
state, the same second-order cone program as the perfect-knowledge reference
(:func:`softland_env.planar.reference.solve_burn`: lossless convexification of the 60-100 % band
with z = ln m, the thrust within a cone of the vertical, gravity and drag a known acceleration
along the previous plan), tracked by the loops of ``cascade-guidance``
(:class:`baselines.cascade.CascadeGuidancePolicy`, whose estimates, lateral loop and attitude
loop it inherits unchanged). It reads only the observation and the settings' design values,
never the drawn parameters or the wind.

**What it knows.** The mass from the measured thrust once lit (the axial accelerometer less the
measured drag, over the flow, is beta / m: ``m = beta_design / theta_T``; before, the design mass
less the fuel burned), the drag area per mass from the coast's accelerometer, the wind from the
cascade's least squares, the exhaust velocity at its design value.

**The plan.** The engine is lit by the cascade's rule (the two-phase guidance's ignition margin:
the stage's mass is not known before it burns). At ignition the burn's duration is searched
(golden section on the SOCP's penalised objective: fuel, with the terminal violations weighted
far above it, so the shortest burn that lands), the drag then iterated once along the plan; the
flow is capped at ``thrust_margin`` times ``max_flow`` in the plan, so that the closed loop keeps
that much thrust in reserve. Every ``replan_period`` seconds (and on the first cycle the
engine's thrust is measured) the plan is solved again from the measured state over the time left
(also ``REPLAN_STEP`` shorter and longer where that no longer lands; at full flow where no capped
burn lands: the reserve is spent). Between solves the plan is held: its thrust acceleration,
position and velocity are interpolated in time.

**Tracking.** Vertical: the flow ``a_z / (theta_T cos(theta + delta))`` of the plan's vertical
thrust acceleration plus a feedback on its altitude and vertical-speed errors
(``altitude_feedback``, ``vertical_speed_feedback``); no solve within the last
``terminal_time`` seconds, where the vertical channel holds the stopping deceleration
``v^2 / (2 h)``. Lateral: the tilt is ``plan_weight`` times the plan's (its thrust acceleration
fed forward, the cascade's zero-effort-miss loop on the errors from the plan, through the
cascade's tilt mapping and bound) plus the rest times the cascade's own loop to the pad over the
plan's time left. At ``plan_weight`` 0 (shipped: the plan's thrust direction, which ignores the
turn rate and the gimbal's side force, tracked worse, docs/baselines.md) the plan is solved for
the vertical channel alone (on the pad's line, at rest sideways). The cascade's attitude loop
turns the tilt into gimbal and thruster commands. Before ignition the policy is the cascade's.

**The deadline.** Each SOCP call has a budget of ``iteration_budget`` interior-point iterations
(Clarabel's ``max_iter``): a call that reaches it without a solution, or a failed one, is
discarded and the last plan is held (the cascade's law where there is none yet); one that ends at
the budget "almost solved" (within Clarabel's reduced tolerances, cvxpy's
``optimal_inaccurate``) is flown, as a flight computer would fly the iterate it has. The budget
stands for the flight computer's wall-clock ``deadline`` in a unit every machine counts alike, so
that a flight is the same on a loaded machine as on an idle one (a wall-clock rule made the
figures depend on the load). The wall time of every call is still measured and compared with
``deadline``: calls past it are counted as overruns, and flown. With ``real_time=True`` the
wall-clock deadline is enforced as well (Clarabel's ``time_limit``, the call's own time
checked), as on a flight computer; the figures then depend on the machine and its load. The
calls' times and iterations, the misses, the overruns and the failures are counted on the policy
(:attr:`ConvexGuidancePolicy.solve_times`, :attr:`ConvexGuidancePolicy.solve_iterations`,
:attr:`ConvexGuidancePolicy.deadline_misses`, :attr:`ConvexGuidancePolicy.wall_overruns`,
:attr:`ConvexGuidancePolicy.failures`).

Measured figures and commands: docs/baselines.md, "convex-guidance".
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from baselines.cascade import M_KAPPA, M_KAPPA_MASS, M_LIT, M_WIND, CascadeGuidancePolicy
from baselines.common import air_density, check_tuning, flow_to_action
from softland_env.planar.params import PlanarParams

#: The shipped settings of the closed loop (chosen on the validation set: docs/baselines.md).
DEFAULT_SETTINGS: dict[str, float] = {
    "nodes": 20,  # SOCP nodes over the burn left
    "replan_period": 0.48,  # s between solves (12 control cycles)
    "iteration_budget": 50,  # Clarabel iterations per SOCP call: the deterministic deadline
    "deadline": 0.24,  # s of wall clock per SOCP call: half the replanning period
    "thrust_margin": 0.97,  # planned flow cap / max_flow
    "cone": 5.0,  # deg, the planned thrust's largest angle from the vertical
    "terminal_time": 0.8,  # s to go without solves; the stopping deceleration holds
    "altitude_feedback": 0.25,  # 1/s^2 on the plan's altitude error
    "vertical_speed_feedback": 1.0,  # 1/s on the plan's vertical speed error
    "plan_weight": 0.0,  # the burn's tilt: this share the plan's, the rest the cascade's
}
SETTING_RANGES: dict[str, tuple[float, float, bool]] = {
    "nodes": (5.0, 200.0, False),
    "replan_period": (0.0, math.inf, True),
    "iteration_budget": (1.0, 10000.0, False),
    "deadline": (0.0, math.inf, True),
    "thrust_margin": (0.6, 1.0, True),
    "cone": (0.0, 90.0, True),
    "terminal_time": (0.0, math.inf, False),
    "altitude_feedback": (0.0, math.inf, False),
    "vertical_speed_feedback": (0.0, math.inf, False),
    "plan_weight": (0.0, 1.0, False),
}
#: A plan lands when its terminal slacks (m, m/s) are below this.
LANDS_TOL = 1e-2
#: The first plan's search of the burn duration stops at this bracket [s].
FIRST_SEARCH_TOL = 0.02
#: A replan that no longer lands also tries the time left this much shorter and longer [s].
REPLAN_STEP = 0.15
#: The node counts whose problem this process has compiled.
_WARM: set[int] = set()


def golden(f, lo: float, hi: float, tol: float) -> None:
    """Golden-section search of ``f`` over ``[lo, hi]`` down to a bracket of ``tol`` (``f``
    records its best point itself)."""
    inv = (math.sqrt(5.0) - 1.0) / 2.0
    a, d = lo, hi
    b = d - inv * (d - a)
    c = a + inv * (d - a)
    fb, fc = f(b), f(c)
    while d - a > tol:
        if fb <= fc:
            d, c, fc = c, b, fb
            b = d - inv * (d - a)
            fb = f(b)
        else:
            a, b, fb = b, c, fc
            c = a + inv * (d - a)
            fc = f(c)


class ConvexGuidancePolicy(CascadeGuidancePolicy):
    """The convex guidance (see the module docstring), batched: each row's plan travels in the
    per-episode memory (after the cascade's columns), the SOCPs are solved row by row."""

    name = "convex-guidance"

    def __init__(
        self, stage: PlanarParams | None = None, *, real_time: bool = False, **settings: float
    ) -> None:
        """``settings``: any of :data:`DEFAULT_SETTINGS` or of the cascade's gains
        (:data:`baselines.cascade.DEFAULT_GAINS`) in place of the shipped value. ``real_time``:
        enforce the wall-clock ``deadline`` too (the figures then depend on the machine's load;
        default: the iteration budget alone decides, the wall time is reported)."""
        import importlib.util

        if (
            importlib.util.find_spec("cvxpy") is None
            or importlib.util.find_spec("clarabel") is None
        ):
            raise ImportError(
                "convex-guidance needs cvxpy and Clarabel: pip install softland[convex]"
            )
        own = {k: settings.pop(k) for k in list(settings) if k in DEFAULT_SETTINGS}
        super().__init__(stage, **settings)
        merged = {**DEFAULT_SETTINGS, **own}
        self.settings = {k: check_tuning(k, merged[k], *SETTING_RANGES[k]) for k in merged}
        for key, value in self.settings.items():
            setattr(self, key, value)
        self.nodes = int(self.nodes)
        self.iteration_budget = int(self.iteration_budget)
        self.real_time = bool(real_time)
        n = self.nodes
        base = CascadeGuidancePolicy.memory_size
        # memory columns of the plan: the cycle counter, the plan's cycle, duration, whether it
        # used the measured thrust, then its thrust acceleration, position and velocity nodes
        self.c_cycle, self.c_plan_cycle, self.c_tf, self.c_measured = range(base, base + 4)
        self.c_u = base + 4
        self.c_r = self.c_u + 2 * n
        self.c_w = self.c_r + 2 * n
        self.memory_size = self.c_w + 2 * n
        self.solve_times: list[float] = []
        self.solve_iterations: list[int] = []
        self.deadline_misses = 0
        self.wall_overruns = 0
        self.failures = 0
        self._frame: tuple[Any, np.ndarray] | None = None
        self._plan_rows: np.ndarray | None = None
        self._thrust_z: np.ndarray | None = None

    # -- the per-call SOCP ---------------------------------------------------------------------

    def _solve(self, state, mass, tf, ext, margin=None) -> dict[str, Any] | None:
        """One SOCP call under the deadline: the plan, or None (failed or over the budget:
        counted)."""
        from softland_env.planar.reference import last_solve, solve_burn

        s = self.stage
        cap = (self.thrust_margin if margin is None else margin) * s.max_flow

        options: dict[str, float] = {"max_iter": self.iteration_budget}
        if self.real_time:
            options["time_limit"] = self.deadline

        def call() -> dict[str, Any] | None:
            try:
                return solve_burn(
                    s,
                    state,
                    mass,
                    s.exhaust_velocity,
                    tf,
                    ext,
                    cos_cone=math.cos(math.radians(self.cone)),
                    # the plan may end anywhere within aim_radius of the centre, as the
                    # cascade's loop aims (no effect on a vertical-only plan: x = 0)
                    radius=self.aim_radius,
                    max_flow=cap,
                    **options,
                )
            except (ValueError, ArithmeticError):
                return None

        if self.nodes not in _WARM:
            # a process's first solve compiles the problem (DPP, ~0.5 s): once, untimed
            _WARM.add(self.nodes)
            call()
        start = time.perf_counter()
        plan = call()
        elapsed = time.perf_counter() - start
        status, iterations = last_solve(self.nodes)
        self.solve_times.append(elapsed)
        self.solve_iterations.append(iterations)
        late = elapsed > self.deadline
        self.wall_overruns += late
        if status == "user_limit" or (self.real_time and late):
            self.deadline_misses += 1
            return None
        if plan is None:
            self.failures += 1
        return plan

    def external(self, r, w, kappa, wind) -> np.ndarray:
        """Gravity + drag [m/s^2] at the nodes: positions ``r`` and velocities ``w`` (2, N),
        drag area per mass ``kappa`` [m^2/kg] (N), horizontal air velocity ``wind`` [m/s]."""
        ux = w[0] - wind
        uz = w[1]
        c = kappa * air_density(np.maximum(r[1], 0.0)) * np.sqrt(ux * ux + uz * uz)
        return np.stack([-c * ux, -self.stage.gravity - c * uz])

    def _kappa_along(self, kappa, mass, t) -> np.ndarray:
        """The drag area per mass at the times ``t`` [s] of the burn: ``kappa`` now, at ``mass``,
        over the mass left after ``t`` at 90 % flow."""
        m_t = np.maximum(mass - 0.9 * self.stage.max_flow * t, self.stage.dry_mass)
        return kappa * mass / m_t

    def _guess(self, state, tf, mass, kappa, wind) -> np.ndarray:
        """Gravity + drag along a guess of the burn: the velocity falling linearly to 0, the
        altitude as the square of the time left (the reference's guess)."""
        n = self.nodes
        tau = np.linspace(0.0, 1.0, n)
        w = np.outer(state[2:4], 1.0 - tau)
        r = np.stack([state[0] * (1.0 - tau), state[1] * (1.0 - tau) ** 2])
        return self.external(r, w, self._kappa_along(kappa, mass, tf * tau), wind)

    def _first_plan(self, state, mass, kappa, wind) -> dict[str, Any] | None:
        """The burn at ignition: a golden-section search of its duration on the SOCP's
        penalised objective (fuel, plus the terminal violations far above it: the shortest
        burn that lands), to ``FIRST_SEARCH_TOL``; then the drag once more along the best plan."""
        est = 2.0 * state[1] / max(-state[3], 1.0)  # the constant-deceleration stop
        best: dict[str, Any] = {}

        def objective(tf: float) -> float:
            plan = self._solve(state, mass, tf, self._guess(state, tf, mass, kappa, wind))
            if plan is None:
                return math.inf
            if not best or plan["objective"] < best["objective"]:
                best.update(plan)
            return plan["objective"]

        golden(objective, 0.5 * est, 1.2 * est, FIRST_SEARCH_TOL)
        if not best:
            return None
        again = self._solve(state, mass, best["tf"], self._along(best, 0.0, mass, kappa, wind))
        return (
            again if again is not None and again["objective"] <= best["objective"] + 1.0 else best
        )

    def _along(self, plan, elapsed, mass, kappa, wind, tf=None) -> np.ndarray:
        """Gravity + drag at the nodes of a burn of ``tf`` (default what is left of ``plan``)
        starting ``elapsed`` s into ``plan``, along ``plan``'s trajectory."""
        n = self.nodes
        tf = plan["tf"] - elapsed if tf is None else tf
        t_old = np.linspace(0.0, plan["tf"], n)
        t_new = np.clip(elapsed + np.linspace(0.0, tf, n), 0.0, plan["tf"])
        r = np.stack([np.interp(t_new, t_old, plan["r"][j]) for j in range(2)])
        w = np.stack([np.interp(t_new, t_old, plan["w"][j]) for j in range(2)])
        return self.external(r, w, self._kappa_along(kappa, mass, t_new - elapsed), wind)

    def _replan(self, row, state, mass, kappa, wind, memory) -> dict[str, Any] | None:
        """The plan from ``state`` over what is left of the current one, with its drag along
        the old one; where that no longer lands, also ``REPLAN_STEP`` shorter and longer, the
        best of the three on the penalised objective."""
        old = self._stored(memory, row)
        elapsed = (memory[row, self.c_cycle] - memory[row, self.c_plan_cycle]) * self.stage.dt
        left = max(old["tf"] - elapsed, self.terminal_time)

        def solve(tf: float) -> dict[str, Any] | None:
            return self._solve(state, mass, tf, self._along(old, elapsed, mass, kappa, wind, tf))

        plan = solve(left)
        if plan is not None and plan["violation"] < LANDS_TOL:
            return plan
        tries = [plan] + [solve(left + d) for d in (-REPLAN_STEP, REPLAN_STEP) if left + d > 0.1]
        tries = [p for p in tries if p is not None]
        best = min(tries, key=lambda p: p["objective"]) if tries else None
        if best is None or best["violation"] >= LANDS_TOL:
            # no landing within the planned cap: the margin is spent, full flow planned
            ext = self._along(old, elapsed, mass, kappa, wind, left)
            full = self._solve(state, mass, left, ext, margin=1.0)
            if full is not None and (best is None or full["objective"] < best["objective"]):
                best = full
        return best

    # -- the plan in the memory --------------------------------------------------------------------

    def _store(self, memory, row, plan, measured) -> None:
        n = self.nodes
        memory[row, self.c_plan_cycle] = memory[row, self.c_cycle]
        memory[row, self.c_tf] = plan["tf"]
        memory[row, self.c_measured] = float(measured)
        memory[row, self.c_u : self.c_u + 2 * n] = np.asarray(plan["u"]).reshape(-1)
        memory[row, self.c_r : self.c_r + 2 * n] = plan["r"].reshape(-1)
        memory[row, self.c_w : self.c_w + 2 * n] = plan["w"].reshape(-1)

    def _stored(self, memory, row) -> dict[str, Any]:
        n = self.nodes
        return {
            "tf": memory[row, self.c_tf],
            "u": memory[row, self.c_u : self.c_u + 2 * n].reshape(2, n),
            "r": memory[row, self.c_r : self.c_r + 2 * n].reshape(2, n),
            "w": memory[row, self.c_w : self.c_w + 2 * n].reshape(2, n),
        }

    def planned(self, memory: np.ndarray, row: int) -> dict[str, Any] | None:
        """Row ``row``'s current plan (``tf`` [s], nodes of ``u`` thrust acceleration [m/s^2],
        ``r`` position [m], ``w`` velocity [m/s], each (2, nodes), x then up), or None."""
        return self._stored(memory, row) if memory[row, self.c_tf] > 0 else None

    # -- the law ---------------------------------------------------------------------------------

    def act(self, m: Any, memory: np.ndarray) -> np.ndarray:
        # the cascade runs its estimates, vertical channel and loops; its lateral loop (called
        # after the estimates of this cycle) is where the plan is solved and read: see
        # lateral_command
        self._frame = (m, memory)
        self._plan_rows = None
        try:
            actions = super().act(m, memory)
        finally:
            self._frame = None
        memory[:, self.c_cycle] += 1.0
        rows = self._plan_rows
        if rows is not None and rows.any():
            s = self.stage
            theta_t = self._theta_t
            cos_thrust = np.maximum(np.cos(m.tilt + m.gimbal), 0.5)
            flow = self._thrust_z / (theta_t * cos_thrust)
            throttle = flow_to_action(np.clip(flow, s.min_flow, s.max_flow), rows, s)
            actions[rows, 0] = throttle[rows]
        return actions

    def lateral_command(
        self,
        x: np.ndarray,
        vx: np.ndarray,
        time_to_go: np.ndarray,
        thrust_accel: np.ndarray,
        lift_slope: np.ndarray,
        air_push: np.ndarray,
        burning: np.ndarray,
        max_tilt: np.ndarray | float | None = None,
    ) -> np.ndarray:
        """The cascade's lateral loop where no plan is flown; the plan's tilt where one is."""
        tilt = super().lateral_command(
            x, vx, time_to_go, thrust_accel, lift_slope, air_push, burning, max_tilt
        )
        if self._frame is None:
            return tilt
        m, memory = self._frame
        # ``x`` is the cascade's aim error (the distance beyond aim_radius); the plan works on
        # the measured position
        x_aim, x = x, m.x
        s = self.stage
        dt = s.dt
        lit = memory[:, M_LIT] > 0
        if not lit.any():
            return tilt
        engine_on = m.flow > 0
        mass_burned = s.initial_mass - m.fuel_used
        theta_design = s.exhaust_velocity / mass_burned
        theta_t = np.where(engine_on, thrust_accel / np.maximum(m.flow, 1e-9), theta_design)
        theta_t = np.where(theta_t > 0, theta_t, theta_design)
        mass = s.exhaust_velocity / theta_t  # the measured thrust says the mass
        kappa = memory[:, M_KAPPA] * memory[:, M_KAPPA_MASS] / mass_burned
        wind = memory[:, M_WIND] * self.wind_feedforward
        h = np.maximum(m.altitude, 0.0)
        vz = -m.speed
        have = memory[:, self.c_tf] > 0
        elapsed = (memory[:, self.c_cycle] - memory[:, self.c_plan_cycle]) * dt
        left = memory[:, self.c_tf] - elapsed
        due = lit & (
            ~have
            | (
                (
                    (elapsed >= self.replan_period - 1e-9)
                    | (engine_on & (memory[:, self.c_measured] == 0))
                )
                & (left > self.terminal_time)
            )
        )
        for i in np.flatnonzero(due):
            # with no weight on the plan's tilt the lateral channel is the cascade's alone: the
            # plan is then solved for the vertical channel (on the pad's line, at rest sideways),
            # so that no divert of its own shapes its throttle
            lateral = self.plan_weight > 0
            state = np.array([x[i] * lateral, h[i], vx[i] * lateral, vz[i]])
            if have[i]:
                plan = self._replan(i, state, mass[i], kappa[i], wind[i], memory)
            else:
                plan = self._first_plan(state, mass[i], kappa[i], wind[i])
            if plan is not None:
                self._store(memory, i, plan, engine_on[i])
        have = lit & (memory[:, self.c_tf] > 0)
        if not have.any():
            return tilt
        # the plan at this cycle, interpolated, and the feedback on its errors
        n = self.nodes
        tf = memory[:, self.c_tf]
        elapsed = (memory[:, self.c_cycle] - memory[:, self.c_plan_cycle]) * dt
        u_x = np.zeros_like(x)
        err_x = np.zeros_like(x)
        err_vx = np.zeros_like(x)
        a_z = np.zeros_like(x)
        for i in np.flatnonzero(have):
            p = self._stored(memory, i)
            t_nodes = np.linspace(0.0, tf[i], n)
            t = min(elapsed[i], tf[i])
            u, r, w = ([np.interp(t, t_nodes, p[k][j]) for j in range(2)] for k in "urw")
            u_x[i] = u[0]
            err_x[i] = x[i] - r[0]
            err_vx[i] = vx[i] - w[0]
            a_z[i] = (
                u[1]
                + self.altitude_feedback * (r[1] - h[i])
                + self.vertical_speed_feedback * (w[1] - vz[i])
            )
        # the last seconds: the stopping deceleration from h and v (the cascade's vertical law)
        time_left = np.maximum(tf - elapsed, 0.0)
        terminal = have & (time_left <= self.terminal_time)
        rho = air_density(np.maximum(h, 1e-3))
        ux = vx - wind
        airspeed = np.sqrt(ux * ux + m.speed * m.speed)
        drag_up = kappa * rho * airspeed * m.speed
        a_req = np.maximum(m.speed, 0.0) ** 2 / (2.0 * np.maximum(h, 1e-3))
        a_z = np.where(terminal, a_req + s.gravity - drag_up, a_z)
        # lateral: the plan's thrust acceleration and drag fed forward, the cascade's lateral
        # loop (its zero-effort-miss gains, its tilt mapping and bound) on the errors from the
        # plan, over the plan's time left
        planned_push = u_x - kappa * rho * airspeed * ux
        plan_tilt = super().lateral_command(
            err_x, err_vx, time_left, thrust_accel, lift_slope, air_push - planned_push,
            burning, max_tilt,
        )  # fmt: skip
        self._plan_rows = have
        self._thrust_z = a_z
        self._theta_t = theta_t
        # this cycle's estimates, for a subclass's lateral law (the mass is beta / theta_t)
        self._kappa = kappa
        self._wind = wind
        # the last seconds, past the last solve: the cascade's own loop to the pad (the plan's
        # last thrust direction is free, so not fed forward)
        # the cascade's loop to the pad over the plan's time left
        to_pad = super().lateral_command(
            x_aim, vx, time_left, thrust_accel, lift_slope, air_push, burning, max_tilt
        )
        plan_tilt = self.plan_weight * plan_tilt + (1.0 - self.plan_weight) * to_pad
        return np.where(have & ~terminal, plan_tilt, tilt)


__all__ = ["DEFAULT_SETTINGS", "SETTING_RANGES", "ConvexGuidancePolicy"]
