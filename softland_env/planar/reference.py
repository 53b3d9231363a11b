"""Convex powered-descent guidance: a perfect-knowledge fuel reference for SoftLandingPlanar-v0.

Per scenario, with the drawn parameters known (mass, speed, drag and density factors, exhaust
velocity, the mean wind, the initial lateral state), the least fuel of a landing of a *point mass*:

1. a ballistic coast from the scenario's start (gravity, drag on the air-relative velocity with
   the mean wind; classical RK4 at ``dt / 4``), then
2. one burn, from the state at ignition, solved as a second-order cone program (SOCP) by lossless
   convexification of the 60-100 % thrust band (Acikmese & Ploen 2007), the thrust direction held
   within a cone of the vertical, the drag a known acceleration along the previous solution's
   trajectory, iterated to convergence.

The ignition time and the burn's duration are searched (the time of flight is not convex: G-FOLD
searches it too). The landing error is minimised first (Blackmore, Acikmese & Scharf 2010,
problem 3, as an exact penalty): a scenario is *reachable* when the smallest miss distance any
burn reaches is within ``pad_radius``, and its fuel reference is the least fuel of a landing at
that miss (problem 4; on the pad centre when it can be reached).

**What the figure is.** A *reference*, not a bound. The point mass turns its thrust freely within
the cone (no attitude dynamics, gimbal or rate limits, no normal force: the body is taken aligned
with the air flow, so the scenario's tilt0 and pitch_rate0 are ignored), which makes the burn
easier than the rigid body's; but the cone (``max_tilt`` of the vertical by default) may be
narrower than what a tilted body can point, the gusts are left out (only the mean wind), and the
drag is iterated to a fixed point rather than optimised over. On the vertical case (planar keys 0,
no wind) it agrees with :func:`softland_env.bound.fuel_bound`, a true floor, to the discretisation
error (docs/baselines.md, "The convex fuel reference").

``cvxpy`` (with the Clarabel solver) is imported inside the functions: ``pip install
softland[convex]``. The problem is built once per process (DPP, parameters re-set per solve).

Formulation and measured figures: docs/baselines.md, "The convex fuel reference".
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from softland_env.physics import RHO_COEFFS
from softland_env.planar.params import PlanarParams
from softland_env.planar.scenario import SCENARIO_KEYS
from softland_env.planar.transition import episode_values

#: Nodes of the burn's discretisation (first-order hold on the acceleration, trapezoidal mass).
NODES = 40
#: RK4 steps of the coast per control cycle ``dt``.
COAST_SUBSTEPS = 4
#: Exact-penalty weights of the soft terminal conditions: kg of objective per m of miss beyond
#: the target radius, and per m (m/s) of altitude (speed) left at touchdown. Far above the
#: multipliers (a few kg per m or m/s), so wherever the hard problem is feasible the penalised
#: one returns its solution.
MISS_WEIGHT = 1.0e4
TERMINAL_WEIGHT = 1.0e5
#: A terminal violation [m or m/s] below which a burn counts as landing (solver tolerance).
TERMINAL_TOL = 1e-3
#: Drag iteration: stop when the fuel changes by less than this [kg] between iterations.
DRAG_TOL = 0.05
DRAG_MAX_ITER = 8

RESULT_KEYS = ("fuel_reference", "min_miss", "reachable", "ignition_altitude")
#: None, or a list to which each SOCP solve appends ``(seconds in cvxpy's solve, seconds in
#: Clarabel)``: the per-solve timing of the ``softland reference`` command.
SOLVE_TIMES: list[tuple[float, float]] | None = None


def air_density(h: np.ndarray | float) -> np.ndarray:
    """The study's density polynomial (:func:`softland_env.physics.air_density`), vectorised."""
    r0, r1, r2, r3 = RHO_COEFFS
    k = np.asarray(h, dtype=np.float64) * 1e-3
    return np.maximum(r0 + k * (r1 + k * (r2 + k * r3)), 0.0)


# -- the scenario's physical values and its coast ------------------------------------------------


def _physical(params: PlanarParams, scenarios: np.ndarray) -> list[dict[str, float]]:
    """Per scenario, the values the reference needs, by the env's own mapping
    (:func:`softland_env.planar.transition.episode_values`)."""
    cfg = params.kernel_vector()
    out = []
    for row in scenarios:
        mass, speed, beta, drag, _delay, _lag, _normal, wind, x0, vx0, _t0, _q0 = episode_values(
            cfg, np.ascontiguousarray(row, dtype=np.float64)
        )
        out.append(
            {
                "mass": float(mass),
                "speed": float(speed),
                "beta": float(beta),
                "drag_area": float(drag),
                "wind": float(wind),
                "x0": float(x0),
                "vx0": float(vx0),
            }
        )
    return out


def _rho(h: float) -> float:
    r0, r1, r2, r3 = RHO_COEFFS
    k = h * 1e-3
    rho = r0 + k * (r1 + k * (r2 + k * r3))
    return rho if rho > 0.0 else 0.0


def _coast_rates(h, vx, vz, drag_over_m, wind, gravity):
    """Accelerations of the coasting point mass: gravity and drag along the air-relative
    velocity (wind along x)."""
    ux = vx - wind
    speed = math.sqrt(ux * ux + vz * vz)
    c = drag_over_m * _rho(h) * speed
    return -c * ux, -gravity - c * vz


def _rk4(state, tau, drag_over_m, wind, gravity):
    """One RK4 step of length ``tau`` of the coast; ``state`` = (x, h, vx, vz) arrays."""
    x, h, vx, vz = state

    def f(s):
        ax, az = _coast_rates(s[1], s[2], s[3], drag_over_m, wind, gravity)
        return (s[2], s[3], ax, az)

    k1 = f((x, h, vx, vz))
    k2 = f(tuple(a + 0.5 * tau * b for a, b in zip((x, h, vx, vz), k1, strict=True)))
    k3 = f(tuple(a + 0.5 * tau * b for a, b in zip((x, h, vx, vz), k2, strict=True)))
    k4 = f(tuple(a + tau * b for a, b in zip((x, h, vx, vz), k3, strict=True)))
    return tuple(
        a + tau / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip((x, h, vx, vz), k1, k2, k3, k4, strict=True)
    )


class _Coast:
    """The ballistic coast of one scenario from its start: RK4 at ``step`` [s], stored at every
    step down to the ground; :meth:`at` gives the exact RK4 state at any instant."""

    def __init__(self, p: dict[str, float], h0: float, gravity: float, step: float):
        self.step = step
        self.args = (p["drag_area"] / p["mass"], p["wind"], gravity)
        s = (p["x0"], h0, p["vx0"], -p["speed"])
        rows = [s]
        while s[1] > 0.0 and len(rows) < 200000:
            s = _rk4(s, step, *self.args)
            rows.append(s)
        self.states = np.array(rows, dtype=np.float64)
        # the instant the coast reaches the ground (linear in the last step: a bracket only)
        h_prev, h_last = self.states[-2, 1], self.states[-1, 1]
        frac = h_prev / (h_prev - h_last) if h_prev != h_last else 1.0
        self.t_ground = (len(rows) - 2 + frac) * step

    def at(self, t: float) -> np.ndarray:
        """(x, h, vx, vz) at time ``t`` [s] after the start."""
        i = min(int(t / self.step), len(self.states) - 1)
        tau = t - i * self.step
        s = tuple(self.states[i])
        if tau > 0.0:
            s = _rk4(s, tau, *self.args)
        return np.array(s, dtype=np.float64)


# -- the burn: one SOCP, built once, re-solved ----------------------------------------------------


class _BurnProblem:
    """The powered phase as a DPP-compliant cvxpy problem over ``nodes`` nodes.

    Variables (columns are nodes k = 0..N-1, t_k = k dt): position r = (x, h) [m], velocity
    w = (vx, vz) [m/s] (vz up), thrust acceleration u = T / m [m/s^2], its slack sigma >= |u|,
    z = ln m. Parameters: the ignition state, dt, the known acceleration (gravity + drag) at each
    node, the lossless-convexification coefficients about z0(t) = ln(m_ign - q_max t), the cone,
    the glide slope, the dry mass and the target radius.
    """

    def __init__(self, nodes: int):
        import cvxpy as cp

        n = nodes
        self.nodes = n
        P = cp.Parameter
        # the ignition state, linear in the shift tau [s] of the ignition along the coast:
        # r(t_bar + tau) ~ r0 + dr0 tau, w(t_bar + tau) ~ w0 + dw0 tau
        self.r0 = P(2)
        self.w0 = P(2)
        self.dr0 = P(2)
        self.dw0 = P(2)
        self.tau_lo = P()
        self.tau_hi = P()
        self.z_init = P()
        self.dt = P(nonneg=True)
        self.dt2 = P(nonneg=True)  # dt^2 / 6
        self.dtb = P(nonneg=True)  # dt / (2 beta)
        # gravity + drag e_k [m/s^2] at the nodes, integrated over each interval (first-order hold)
        self.ext_w = P((2, n - 1))
        self.ext_r = P((2, n - 1))
        self.mu1 = P(n, nonneg=True)  # rho1 e^-z0
        self.mu1h = P(n, nonneg=True)  # rho1 e^-z0 / 2
        self.c1 = P(n)  # rho1 e^-z0 (1 + z0)
        self.mu2 = P(n, nonneg=True)  # rho2 e^-z0
        self.c2 = P(n)  # rho2 e^-z0 (1 + z0)
        self.z0 = P(n)
        self.z_hi = P(n)  # ln(m_ign - q_min t)
        self.z_dry = P()
        self.cos_cone = P(nonneg=True)
        self.tan_glide = P(nonneg=True)
        self.radius = P(nonneg=True)
        self.mass_scale = P(nonneg=True)
        self.miss_weight = P(nonneg=True)
        self.terminal_weight = P(nonneg=True)

        r = cp.Variable((2, n))
        w = cp.Variable((2, n))
        u = cp.Variable((2, n))
        sig = cp.Variable(n)
        z = cp.Variable(n)
        dz = cp.Variable(n)  # z - z0
        miss = cp.Variable(nonneg=True)
        slack = cp.Variable(3, nonneg=True)
        tau = cp.Variable()
        self.tau = tau
        self.r, self.w, self.u, self.sig, self.z = r, w, u, sig, z
        self.miss, self.slack = miss, slack

        cons = [
            r[:, 0] == self.r0 + self.dr0 * tau,
            w[:, 0] == self.w0 + self.dw0 * tau,
            tau >= self.tau_lo,
            tau <= self.tau_hi,
            z[0] == self.z_init,
            w[:, 1:] == w[:, :-1] + (self.dt / 2) * (u[:, :-1] + u[:, 1:]) + self.ext_w,
            r[:, 1:]
            == r[:, :-1] + self.dt * w[:, :-1] + self.dt2 * (2 * u[:, :-1] + u[:, 1:]) + self.ext_r,
            z[1:] == z[:-1] - self.dtb * (sig[:-1] + sig[1:]),
            cp.norm(u, 2, axis=0) <= sig,
            u[1, :] >= self.cos_cone * sig,
            # the lossless-convexified band rho1 e^-z <= sigma <= rho2 e^-z about z0
            dz == z - self.z0,
            self.c1 - cp.multiply(self.mu1, z) + cp.multiply(self.mu1h, cp.square(dz)) <= sig,
            sig <= self.c2 - cp.multiply(self.mu2, z),
            z >= self.z0,
            z <= self.z_hi,
            z[n - 1] >= self.z_dry,
            self.tan_glide * cp.abs(r[0, :]) <= r[1, :],
            cp.abs(r[0, n - 1]) <= self.radius + miss,
            cp.abs(r[1, n - 1]) <= slack[0],
            cp.abs(w[:, n - 1]) <= slack[1:],
        ]
        objective = (
            -self.mass_scale * z[n - 1]
            + self.miss_weight * miss
            + self.terminal_weight * cp.sum(slack)
        )
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        if not self.problem.is_dpp():
            bad = [i for i, c in enumerate(cons) if not c.is_dcp(dpp=True)]
            raise RuntimeError(f"the burn problem is not DPP (constraints {bad})")

    def solve(self, **solver_options: Any) -> bool:
        """Re-solve with the parameters as set; ``solver_options`` go to Clarabel (e.g.
        ``time_limit`` [s], ``max_iter``)."""
        import cvxpy as cp

        start = time.perf_counter()
        try:
            # a new Clarabel solver every call: one updated in place keeps the equilibration of
            # the first data it was built for (and the settings of its last call), so its
            # results depended on the process's history of solves, by up to ~1 kg of fuel
            self.problem.solve(solver=cp.CLARABEL, warm_start=False, **solver_options)
        except cp.SolverError:
            return False
        finally:
            if SOLVE_TIMES is not None:  # opted in: the softland reference command's timing
                stats = self.problem.solver_stats
                inner = getattr(stats, "solve_time", None) if stats is not None else None
                SOLVE_TIMES.append((time.perf_counter() - start, inner or math.nan))
        return self.problem.status in ("optimal", "optimal_inaccurate")


_PROBLEMS: dict[int, _BurnProblem] = {}


def last_solve(nodes: int) -> tuple[str, int]:
    """The status (cvxpy's: ``"optimal"``, ``"infeasible"``, ``"user_limit"`` where Clarabel
    stopped at its ``max_iter`` or ``time_limit``, ...) and the interior-point iterations of the
    process's last solve of the problem of ``nodes`` nodes, as cvxpy's problem holds them:
    what convex-guidance's deadline reads."""
    problem = _burn_problem(nodes).problem
    stats = problem.solver_stats
    iterations = getattr(stats, "num_iters", None) if stats is not None else None
    return str(problem.status), int(iterations or 0)


def _burn_problem(nodes: int) -> _BurnProblem:
    """The process's problem of ``nodes`` nodes (built on first use: 0.3-1 s)."""
    if nodes not in _PROBLEMS:
        _PROBLEMS[nodes] = _BurnProblem(nodes)
    return _PROBLEMS[nodes]


def solve_burn(
    params: PlanarParams,
    state: np.ndarray,
    mass: float,
    exhaust_velocity: float,
    tf: float,
    external: np.ndarray,
    *,
    rates: np.ndarray | None = None,
    tau_window: tuple[float, float] = (0.0, 0.0),
    cos_cone: float,
    radius: float = 0.0,
    miss_weight: float = MISS_WEIGHT,
    max_flow: float | None = None,
    **solver_options: Any,
) -> dict[str, Any] | None:
    """One burn of ``tf`` [s] by the process's problem of ``external.shape[1]`` nodes, from the
    ignition ``state`` (x, h, vx, vz [m, m/s], vz up) at ``mass`` [kg], with the exhaust velocity
    [m/s], the known acceleration (gravity + drag, (2, nodes) [m/s^2]) and the thrust direction
    within ``acos(cos_cone)`` of the vertical. ``rates`` (the state's time derivative) and
    ``tau_window`` = (before, after) [s] let the ignition shift along the coast (default: lit at
    ``state``); ``max_flow`` [kg/s] caps the flow below ``params.max_flow`` (a planning margin).
    What the reference solves per scenario and convex-guidance from its measured state; None
    when the solver fails."""
    prm = params
    external = np.asarray(external, dtype=np.float64)
    n = external.shape[1]
    pb: Any = _burn_problem(n)  # cvxpy values are arrays once solved
    q_max = prm.max_flow if max_flow is None else float(max_flow)
    m = float(mass)
    beta = float(exhaust_velocity)
    dt = tf / (n - 1)
    t = np.arange(n) * dt
    rho1 = prm.min_flow * beta
    rho2 = q_max * beta
    z0 = np.log(np.maximum(m - q_max * t, prm.dry_mass))
    e0 = np.exp(-z0)
    s = np.asarray(state, dtype=np.float64)
    d = np.zeros(4) if rates is None else np.asarray(rates, dtype=np.float64)
    pb.r0.value = s[:2]
    pb.w0.value = s[2:]
    pb.dr0.value = d[:2]
    pb.dw0.value = d[2:]
    pb.tau_lo.value = -float(tau_window[0])
    pb.tau_hi.value = float(tau_window[1])
    pb.z_init.value = math.log(m)
    pb.dt.value = dt
    pb.dt2.value = dt * dt / 6.0
    pb.dtb.value = dt / (2.0 * beta)
    pb.ext_w.value = 0.5 * dt * (external[:, :-1] + external[:, 1:])
    pb.ext_r.value = dt * dt / 6.0 * (2.0 * external[:, :-1] + external[:, 1:])
    pb.mu1.value = rho1 * e0
    pb.mu1h.value = 0.5 * rho1 * e0
    pb.c1.value = rho1 * e0 * (1.0 + z0)
    pb.mu2.value = rho2 * e0
    pb.c2.value = rho2 * e0 * (1.0 + z0)
    pb.z0.value = z0
    pb.z_hi.value = np.log(np.maximum(m - prm.min_flow * t, prm.dry_mass))
    pb.z_dry.value = math.log(prm.dry_mass)
    pb.cos_cone.value = cos_cone
    pb.tan_glide.value = 0.0
    pb.radius.value = radius
    pb.mass_scale.value = m
    pb.miss_weight.value = miss_weight
    pb.terminal_weight.value = TERMINAL_WEIGHT
    if not pb.solve(**solver_options):
        return None
    r, w, z = (np.asarray(v, dtype=np.float64) for v in (pb.r.value, pb.w.value, pb.z.value))
    mass_end = math.exp(z[-1])
    return {
        "tau": float(pb.tau.value),
        "tf": tf,
        "state": np.concatenate([r[:, 0], w[:, 0]]),
        "fuel": m - mass_end,
        "miss": abs(r[0, -1]),
        "violation": float(np.max(pb.slack.value)),
        "objective": m
        - mass_end
        + miss_weight * float(pb.miss.value)
        + TERMINAL_WEIGHT * float(np.sum(pb.slack.value)),
        "r": r,
        "w": w,
        "z": z,
        "sigma": pb.sig.value.copy(),
        "u": pb.u.value.copy(),
    }


class _Scenario:
    """One scenario's reference problem: its coast and its burns."""

    def __init__(self, params: PlanarParams, p: dict[str, float], nodes: int, cone_deg: float):
        self.params = params
        self.p = p
        self.nodes = nodes
        self.cos_cone = math.cos(math.radians(cone_deg))
        self.coast = _Coast(p, params.initial_altitude, params.gravity, params.dt / COAST_SUBSTEPS)
        self.solves = 0

    def drag_guess(self, s: np.ndarray, tf: float) -> np.ndarray:
        """Gravity + drag at the nodes along a guess: the velocity falling linearly to 0, the
        altitude to 0 as the square of the time left, the mass at full flow."""
        n = self.nodes
        tau = np.linspace(0.0, 1.0, n)
        w = np.outer(s[2:4], 1.0 - tau)
        h = s[1] * (1.0 - tau) ** 2
        m = np.maximum(self.p["mass"] - self.params.max_flow * tf * tau, self.params.dry_mass)
        return self.external(h, w, m)

    def external(self, h: np.ndarray, w: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Gravity + drag [m/s^2] at the nodes for altitudes ``h``, velocities ``w`` (2, N) and
        masses ``m``."""
        ux = w[0] - self.p["wind"]
        uz = w[1]
        c = self.p["drag_area"] * air_density(h) * np.sqrt(ux * ux + uz * uz) / m
        return np.stack([-c * ux, -self.params.gravity - c * uz])

    def burn(
        self,
        t_c: float,
        tf: float,
        ext: np.ndarray | None = None,
        window: float = 0.0,
        radius: float = 0.0,
        miss_weight: float = MISS_WEIGHT,
    ) -> dict[str, Any] | None:
        """The burn lit ``t_c + tau`` [s] after the start, ``tau`` within ``window`` [s] either
        side (the ignition state linear in tau), lasting ``tf`` [s], with the known acceleration
        ``ext`` (None: :meth:`drag_guess`). None when the solver fails."""
        s = self.coast.at(t_c)
        ax, az = _coast_rates(s[1], s[2], s[3], *self.coast.args)
        ext = self.drag_guess(s, tf) if ext is None else ext
        b = solve_burn(
            self.params,
            s,
            self.p["mass"],
            self.p["beta"],
            tf,
            ext,
            rates=np.array([s[2], s[3], ax, az]),
            tau_window=(min(window, t_c), max(min(window, self.coast.t_ground - t_c - 0.05), 0.0)),
            cos_cone=self.cos_cone,
            radius=radius,
            miss_weight=miss_weight,
        )
        self.solves += 1
        if b is None:
            return None
        b["t_c"] = t_c + b["tau"]
        b["ext"] = self.external(b["r"][1], b["w"], np.exp(b["z"]))
        b["ext_used"] = ext
        return b

    def full_thrust_stop(self, t_c: float, step: float = 0.05) -> tuple[float, float]:
        """Light at ``t_c`` at full flow, thrust vertical: ``(residual, burn time)``; residual is
        the altitude [m] where the descent stops, or minus the speed [m/s] at the ground."""
        x, h, vx, vz = self.coast.at(t_c)
        m0 = self.p["mass"]
        q = self.params.max_flow
        thrust = q * self.p["beta"]
        cd, wind, g = self.p["drag_area"], self.p["wind"], self.params.gravity

        def acc(t, h, vx, vz):
            m = m0 - q * t
            ux = vx - wind
            c = cd * _rho(h) * math.sqrt(ux * ux + vz * vz) / m
            return -c * ux, thrust / m - g - c * vz

        t = 0.0
        for _ in range(100000):
            k1 = acc(t, h, vx, vz)
            k2 = acc(t + step / 2, h + step / 2 * vz, vx + step / 2 * k1[0], vz + step / 2 * k1[1])
            k3 = acc(t + step / 2, h + step / 2 * (vz + step / 2 * k1[1]),
                     vx + step / 2 * k2[0], vz + step / 2 * k2[1])  # fmt: skip
            k4 = acc(t + step, h + step * (vz + step / 2 * k2[1]),
                     vx + step * k3[0], vz + step * k3[1])  # fmt: skip
            h_new = h + step * (vz + step / 6 * (k1[1] + k2[1] + k3[1]))
            vz_new = vz + step / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            vx = vx + step / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            if vz_new >= 0.0 or h_new <= 0.0:
                # the event inside the step, by linear interpolation of the crossing variable
                if vz_new >= 0.0 and (h_new > 0.0 or -vz / (vz_new - vz) <= h / (h - h_new)):
                    f = -vz / (vz_new - vz)
                    return h + f * (h_new - h), t + f * step
                f = h / (h - h_new)
                return vz + f * (vz_new - vz), t + f * step
            h, vz, t = h_new, vz_new, t + step
        return h, t

    def vertical_ignition(self) -> tuple[float, float]:
        """The latest full-thrust ignition of the vertical channel: ``(t_c, burn time)``."""
        lo, hi = 0.0, self.coast.t_ground
        if self.full_thrust_stop(lo)[0] <= 0.0:
            return lo, self.full_thrust_stop(lo)[1]
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if self.full_thrust_stop(mid)[0] > 0.0:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-6:
                break
        return lo, self.full_thrust_stop(lo)[1]

    # -- the search -------------------------------------------------------------------------

    def _eval(self, t_bar: float, tf: float, ext: np.ndarray | None, window: float):
        """:meth:`burn`, re-centred (twice at most) while the ignition shift sits on the window."""
        b = None
        for _ in range(3):
            b = self.burn(t_bar, tf, ext, window, self.radius)
            if b is None or abs(b["tau"]) < window - 1e-6:
                return b
            t_bar = b["t_c"]
        return b

    def _golden(self, lo: float, hi: float, tol: float, state: dict[str, Any]) -> None:
        """Golden-section search of the burn's duration on the penalised objective; the ignition
        is the SOCP's own (linearised about the last solution), the drag the best solution's."""
        inv = (math.sqrt(5.0) - 1.0) / 2.0

        def f(tf: float) -> float:
            b = self._eval(state["t_bar"], tf, state["ext"], self.window)
            if b is None:
                return math.inf
            state["t_bar"] = b["t_c"]
            if b["objective"] < state["best_value"]:
                state["best_value"] = b["objective"]
                state["best"] = b
                state["ext"] = b["ext"]
            return b["objective"]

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

    def _converge(self, state: dict[str, Any]) -> list[float]:
        """Drag (and the ignition's linearisation) iterated to a fixed point at the best burn's
        duration; returns the fuel at each iteration."""
        best = state["best"]
        history = [best["fuel"]]
        for _ in range(DRAG_MAX_ITER):
            b = self._eval(best["t_c"], best["tf"], best["ext"], self.window)
            if b is None:
                break
            change = abs(b["fuel"] - history[-1])
            history.append(b["fuel"])
            best = b
            if change < DRAG_TOL and abs(b["tau"]) < 1e-3:
                break
        state["best"] = best
        state["best_value"] = best["objective"]
        state["ext"] = best["ext"]
        state["t_bar"] = best["t_c"]
        return history

    def _lengthen(self, state: dict[str, Any], step: float = 0.004, tries: int = 6) -> list[float]:
        """Lengthen the burn until it lands, where the drag's fixed point left the polished one a
        few mm/s short: the least-fuel duration sits on the edge of what stops the stage, and the
        last drag update can move that edge past it (1 in 50 x1 validation scenarios without
        this). Steps of ``step``, doubling; returns the fuel at each drag iteration."""
        history: list[float] = []
        for k in range(tries):
            best = state["best"]
            if best["violation"] <= TERMINAL_TOL:
                break
            b = self._eval(best["t_c"], best["tf"] + step * 2**k, best["ext"], self.window)
            if b is None:
                break
            state.update(best=b, best_value=b["objective"], ext=b["ext"], t_bar=b["t_c"])
            history += self._converge(state)
        return history

    def reference(self, radius: float = 0.0, window: float = 1.5) -> dict[str, Any]:
        """The minimum-miss, then minimum-fuel, burn of this scenario and its diagnostics."""
        self.radius = radius
        self.window = window
        t_v, tf_v = self.vertical_ignition()
        prm = self.params
        tf_max = (self.p["mass"] - prm.dry_mass) / prm.min_flow
        state: dict[str, Any] = {"t_bar": t_v, "ext": None, "best": None, "best_value": math.inf}
        probe = self._eval(t_v, tf_v + 0.05, None, window)
        if probe is not None and probe["violation"] < TERMINAL_TOL and probe["miss"] < 1e-3:
            lo, hi = tf_v - 0.25, tf_v + 0.45  # the vertical channel decides: a narrow bracket
            state.update(best=probe, best_value=probe["objective"], ext=probe["ext"])
        else:
            lo, hi = tf_v - 0.25, min(tf_v + 6.0, tf_max)
            if probe is not None:
                state.update(best=probe, best_value=probe["objective"], ext=probe["ext"])
        self._golden(lo, hi, 0.01, state)
        if state["best"] is None:
            return {"ok": False, "solves": self.solves}
        history = self._converge(state)
        tf = state["best"]["tf"]
        self._golden(tf - 0.04, tf + 0.04, 0.004, state)
        history += self._converge(state)[1:]
        history += self._lengthen(state)
        best = state["best"]
        mass = np.exp(best["z"])
        throttle = np.linalg.norm(best["u"], axis=0) * mass / (prm.max_flow * self.p["beta"])
        return {
            "ok": True,
            "fuel": float(best["fuel"]),
            "miss": float(best["miss"]),
            "violation": float(best["violation"]),
            "t_ignition": float(best["t_c"]),
            "ignition_altitude": float(self.coast.at(best["t_c"])[1]),
            "burn_time": float(best["tf"]),
            "throttle": throttle,
            "slack_gap": float(np.max(best["sigma"] - np.linalg.norm(best["u"], axis=0))),
            "drag_history": history,
            "vertical_ignition": (t_v, tf_v),
            "solves": self.solves,
            "best": best,
        }


# -- the API --------------------------------------------------------------------------------------


def _as_params(params: Any) -> PlanarParams:
    if params is None:
        return PlanarParams()
    if isinstance(params, Mapping):
        return PlanarParams(**params)
    if not isinstance(params, PlanarParams):
        raise TypeError(f"params must be a PlanarParams, got {type(params).__name__}")
    return params


def _as_scenarios(scenarios: Any) -> np.ndarray:
    arr = np.ascontiguousarray(np.atleast_2d(np.asarray(scenarios, dtype=np.float64)))
    if arr.ndim != 2 or arr.shape[1] != len(SCENARIO_KEYS) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"scenarios must be a finite (N, {len(SCENARIO_KEYS)}) array, columns "
            f"{list(SCENARIO_KEYS)}; got shape {arr.shape}"
        )
    return arr


def solve_scenario(
    params: PlanarParams,
    scenario: np.ndarray,
    *,
    nodes: int = NODES,
    cone_deg: float | None = None,
    landing_radius: float = 0.0,
) -> dict[str, Any]:
    """The reference of one scenario with its diagnostics (trajectory, throttle at each node, the
    fuel at each drag iteration, SOCP solves). ``cone_deg``: the thrust's largest angle from the
    vertical (default ``params.max_tilt``)."""
    params = _as_params(params)
    row = _as_scenarios(scenario)[0]
    cone = params.max_tilt if cone_deg is None else float(cone_deg)
    sc = _Scenario(params, _physical(params, row[None, :])[0], nodes, cone)
    return sc.reference(radius=landing_radius)


def fuel_reference(
    params: PlanarParams,
    scenarios: np.ndarray,
    *,
    nodes: int = NODES,
    cone_deg: float | None = None,
    landing_radius: float = 0.0,
) -> dict[str, np.ndarray]:
    """The convex fuel reference of each scenario (an (N, 12) array, columns
    :data:`~softland_env.planar.scenario.SCENARIO_KEYS`) under ``params``.

    Returns arrays of length N: ``fuel_reference`` [kg] (NaN where the scenario is out of reach or
    no burn lands), ``min_miss`` [m] (the smallest miss distance of any landing burn; NaN where
    none lands), ``reachable`` (``min_miss <= pad_radius``), ``ignition_altitude`` [m] (of the
    reference burn), plus ``burn_time`` [s] and ``solves`` (SOCP solves). Needs cvxpy and
    Clarabel (``pip install softland[convex]``); one built problem serves every scenario.
    """
    params = _as_params(params)
    arr = _as_scenarios(scenarios)
    n = arr.shape[0]
    out = {
        "fuel_reference": np.full(n, np.nan),
        "min_miss": np.full(n, np.nan),
        "reachable": np.zeros(n, dtype=bool),
        "ignition_altitude": np.full(n, np.nan),
        "burn_time": np.full(n, np.nan),
        "solves": np.zeros(n, dtype=np.int64),
    }
    for i in range(n):
        res = solve_scenario(
            params, arr[i], nodes=nodes, cone_deg=cone_deg, landing_radius=landing_radius
        )
        out["solves"][i] = res["solves"]
        if not res["ok"] or res["violation"] > TERMINAL_TOL:
            continue
        miss = max(res["miss"] + landing_radius, 0.0) if res["miss"] > 1e-3 else 0.0
        out["min_miss"][i] = miss
        out["ignition_altitude"][i] = res["ignition_altitude"]
        out["burn_time"][i] = res["burn_time"]
        if miss <= params.pad_radius:
            out["reachable"][i] = True
            out["fuel_reference"][i] = res["fuel"]
    return out


__all__ = [
    "NODES",
    "RESULT_KEYS",
    "SOLVE_TIMES",
    "fuel_reference",
    "last_solve",
    "solve_burn",
    "solve_scenario",
]
