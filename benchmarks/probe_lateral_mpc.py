"""A probe, not a baseline: convex-guidance with a lateral MPC over the attitude loop's model.

    python benchmarks/probe_lateral_mpc.py [--split validation] [--episodes 100] [--scale 3]
        [--set name=value ...] [--no-convex]

convex-guidance (baselines/convex.py) flies its vertical plan and the cascade's lateral loop: the
plan's own thrust direction tracked badly (docs/baselines.md). This probe replaces the lateral
loop in the burn by a convex model-predictive controller whose model is the stage's lateral
motion along the vertical plan, flown through the cascade's attitude loop:

- states x, vx, theta, q; input the tilt command theta_d of the cascade's attitude loop, held
  over ``blocks`` equal blocks of the plan's time left;
- the attitude loop in closed loop, theta'' = omega^2 (theta_d - theta) - 2 zeta omega q (the
  loop's gains), its rate clip kept out of action by the constraint
  |omega / (2 zeta) (theta_d - theta)| <= max_turn_rate;
- the lateral acceleration (A - k_N) theta + A delta - c_a (vx - w) along the plan (A its thrust
  per mass, k_N the normal force's slope, c_a the air's drag and normal force per m/s, w the
  estimated wind), with the gimbal's side force A delta = -(I theta'' + M_aero) / (arm m): the
  gimbal that turns the stage pushes it the other way;
- tilt bound min(``mpc_tilt``, acos(A / A_full)) (the thrust left for the tilt's cosine), and
  where ``taper_slope`` > 0 also ``taper_final + taper_slope`` times the time to the plan's end;
  the angular acceleration within ``alpha_share`` of what the gimbal and thrusters give;
- cost: ``weights`` (per m beyond ``aim`` of the pad's centre, per m/s, per 5 deg, per 5 deg/s)
  on the state at the plan's end, ``late_weight`` times the last three at 0.16 and 0.32 s before,
  ``effort`` on the commands and their changes; every bound soft (1e3 per unit over);
- condensed (the prediction linear in the blocks, computed per solve by the cycle's Euler
  steps), built once as a DPP problem and re-solved by Clarabel every ``mpc_period`` s, held for
  the last ``freeze`` s.

Measured figures (validation only): docs/baselines.md, "convex-guidance", Choices.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from baselines.cascade import CascadeGuidancePolicy
from baselines.common import air_density
from baselines.convex import ConvexGuidancePolicy
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.records import CRITERIA

_DEG = math.pi / 180.0

#: The probe's settings (the best of the variants tried on 100 x3 validation scenarios).
MPC_DEFAULTS: dict[str, float] = {
    "mpc_period": 0.2,  # s between solves
    "blocks": 12,  # tilt commands over the time left
    "samples": 24,  # where the bounds are checked
    "mpc_tilt": 20.0,  # deg
    "aim": 9.0,  # m from the pad's centre without cost (the cascade's aim_radius)
    "alpha_share": 3.0,  # of the gimbal's and thrusters' angular acceleration
    "miss_weight": 20.0,  # per m beyond aim
    "speed_weight": 10.0,  # per m/s
    "tilt_weight": 40.0,  # per 5 deg
    "rate_weight": 40.0,  # per 5 deg/s
    "late_weight": 0.5,
    "effort": 1.0,
    "freeze": 0.4,  # s
    "mpc_end": 0.04,  # s
    "handover": 0.0,  # s before the plan's end where the cascade's loop takes over
    "taper_slope": 0.0,  # deg/s: tilt bound final + slope * time to the plan's end (0: none)
    "taper_final": 2.83,  # deg: that bound at the end (the cascade's final_tilt)
}
LATE_TIMES = (0.32, 0.16)  # s before the plan's end
SOFT = 1e3  # per unit beyond a bound


class _LateralProblem:
    """The condensed lateral MPC as one DPP problem (built once, re-solved with new values)."""

    def __init__(self, blocks: int, samples: int, s: dict[str, float]) -> None:
        import cvxpy as cp

        u = cp.Variable(blocks)
        self.p: dict[str, cp.Parameter] = {}
        rows = {"tilt": samples, "rate_cmd": samples, "alpha": samples, "end": 4, "late": 6}
        aff = {}
        for name, n in rows.items():
            self.p["G" + name] = cp.Parameter((n, blocks))
            self.p["c" + name] = cp.Parameter(n)
            aff[name] = self.p["G" + name] @ u + self.p["c" + name]
        for name in ("tilt_max", "alpha_max"):
            self.p[name] = cp.Parameter(samples, nonneg=True)
        self.p["rate_max"] = cp.Parameter(nonneg=True)
        self.p["aim"] = cp.Parameter(nonneg=True)
        w = (s["speed_weight"], s["tilt_weight"] / (5 * _DEG), s["rate_weight"] / (5 * _DEG))
        end, late = aff["end"], aff["late"]
        effort = s["effort"] * 1e-2 / _DEG**2
        cost = (
            s["miss_weight"] * cp.pos(cp.abs(end[0]) - self.p["aim"])
            + w[0] * cp.abs(end[1])
            + w[1] * cp.abs(end[2])
            + w[2] * cp.abs(end[3])
            + s["late_weight"]
            * (
                w[0] * cp.sum(cp.abs(late[0:2]))
                + w[1] * cp.sum(cp.abs(late[2:4]))
                + w[2] * cp.sum(cp.abs(late[4:6]))
            )
            + SOFT * cp.sum(cp.pos(cp.abs(aff["tilt"]) - self.p["tilt_max"]))
            + SOFT * cp.sum(cp.pos(cp.abs(aff["rate_cmd"]) - self.p["rate_max"]))
            + SOFT * cp.sum(cp.pos(cp.abs(aff["alpha"]) - self.p["alpha_max"]))
            + effort * (cp.sum_squares(u) + 10.0 * cp.sum_squares(cp.diff(u)))
        )
        self.problem = cp.Problem(cp.Minimize(cost))
        assert self.problem.is_dpp()
        self.u = u

    def solve(self, values: dict[str, object]) -> np.ndarray | None:
        for key, value in values.items():
            self.p[key].value = value
        try:
            self.problem.solve(solver="CLARABEL")
        except Exception:  # a solver error: the last solution is held
            return None
        return None if self.u.value is None else np.asarray(self.u.value)


class LateralMPCGuidance(ConvexGuidancePolicy):
    """convex-guidance with the lateral MPC (module docstring) in the burn."""

    name = "convex-guidance+lateral-mpc"

    def __init__(self, stage=None, **settings: float) -> None:
        mine = {k: settings.pop(k) for k in list(settings) if k in MPC_DEFAULTS}
        super().__init__(stage, **settings)
        self.mpc = {**MPC_DEFAULTS, **mine}
        self.blocks = int(self.mpc["blocks"])
        self.samples = int(self.mpc["samples"])
        base = self.memory_size
        # memory: the solve's cycle, the block length in cycles, the commands
        self.c_mpc_cycle, self.c_block, self.c_cmd = base, base + 1, base + 2
        self.memory_size = self.c_cmd + self.blocks
        self._problem = _LateralProblem(self.blocks, self.samples, self.mpc)
        self.mpc_solve_times: list[float] = []

    def _prediction(self, plan, elapsed, mass, kappa, wind, state0) -> dict[str, np.ndarray]:
        """The prediction matrices: each row's constant and its change per block command."""
        st = self.stage
        dt = st.dt
        nb = self.blocks
        n = max(int(round((plan["tf"] - elapsed - self.mpc["handover"]) / dt)), nb)
        block = int(math.ceil(n / nb))
        n = block * nb
        t_nodes = np.linspace(0.0, plan["tf"], self.nodes)
        t = np.clip(elapsed + dt * np.arange(n), 0.0, plan["tf"])
        u_x, u_z = (np.interp(t, t_nodes, plan["u"][j]) for j in range(2))
        accel = np.hypot(u_x, u_z)
        h = np.maximum(np.interp(t, t_nodes, plan["r"][1]), 0.0)
        v = np.maximum(-np.interp(t, t_nodes, plan["w"][1]), 0.0)
        beta = st.exhaust_velocity
        m = mass * np.exp(-np.concatenate([[0.0], np.cumsum(accel[:-1]) * dt]) / beta)
        rho_v = air_density(h) * np.maximum(v, 1e-3)
        drag_area = kappa * mass
        k_n = st.normal_area * rho_v * v / m
        c_a = (drag_area + st.normal_area) * rho_v / m
        aero_moment = st.cp_offset * (drag_area + st.normal_area) * rho_v
        omega, zeta = self.attitude_frequency, max(self.attitude_damping, 1e-6)
        k1, k2 = omega / (2 * zeta), 2 * zeta * omega
        inertia, arm = st.pitch_inertia, st.engine_arm
        traj = np.zeros((n + 1, 4, 1 + nb))
        traj[0, :, 0] = state0
        tilt, rate_cmd, alpha = (np.zeros((n, 1 + nb)) for _ in range(3))
        wind_col = np.zeros(1 + nb)
        wind_col[0] = wind
        for j in range(n):
            x, vx, th, q = traj[j]
            cmd = np.zeros(1 + nb)
            cmd[1 + j // block] = 1.0
            rate_cmd[j] = k1 * (cmd - th)
            alpha[j] = k2 * (rate_cmd[j] - q)
            tilt[j] = th
            u_n = vx - wind_col + v[j] * th
            gimbal_push = -(inertia * alpha[j] + aero_moment[j] * u_n) / (arm * m[j])
            ax = (accel[j] - k_n[j]) * th + gimbal_push - c_a[j] * (vx - wind_col)
            vx_next = vx + ax * dt
            q_next = q + alpha[j] * dt
            traj[j + 1] = np.stack([x + vx_next * dt, vx_next, th + q_next * dt, q_next])
        at = np.linspace(0, n - 1, self.samples).round().astype(int)
        a_full = st.max_flow * beta / m
        tilt_max = np.minimum(
            self.mpc["mpc_tilt"] * _DEG, np.arccos(np.clip(accel / (0.995 * a_full), 0.0, 1.0))
        )
        alpha_max = (
            self.mpc["alpha_share"]
            * (arm * accel * m * math.sin(st.gimbal_limit * _DEG) + st.rcs_torque)
            / inertia
        )
        if self.mpc["taper_slope"] > 0:
            # the cascade's tapered bound, in the MPC: the divert done before the last seconds
            to_end = (n - np.arange(n)) * dt
            taper = self.mpc["taper_final"] + self.mpc["taper_slope"] * to_end
            tilt_max = np.minimum(tilt_max, taper * _DEG)
        late_rows = [max(n - int(round(lt / dt)), 0) for lt in LATE_TIMES]
        late = np.concatenate([traj[late_rows, c] for c in (1, 2, 3)])
        return {
            "tilt": tilt[at],
            "rate_cmd": rate_cmd[at],
            "alpha": alpha[at],
            "end": traj[n],
            "late": late,
            "tilt_max": np.maximum(tilt_max[at], _DEG),
            "alpha_max": alpha_max[at],
            "block": np.array(block),
        }

    def lateral_command(self, x, vx, time_to_go, thrust_accel, lift_slope, air_push, burning,
                        max_tilt=None):  # fmt: skip
        tilt = super().lateral_command(
            x, vx, time_to_go, thrust_accel, lift_slope, air_push, burning, max_tilt
        )
        if self._frame is None or self._plan_rows is None:
            return tilt
        m, memory = self._frame
        st = self.stage
        dt = st.dt
        have = self._plan_rows
        elapsed = (memory[:, self.c_cycle] - memory[:, self.c_plan_cycle]) * dt
        left = memory[:, self.c_tf] - elapsed
        # the estimates convex-guidance made this cycle (its lateral_command above)
        mass = st.exhaust_velocity / self._theta_t
        kappa, wind = self._kappa, self._wind
        since = (memory[:, self.c_cycle] - memory[:, self.c_mpc_cycle]) * dt
        active = have & (left > self.mpc["mpc_end"] + self.mpc["handover"])
        due = (
            active
            & (left > self.mpc["freeze"] + self.mpc["handover"])
            & ((memory[:, self.c_block] == 0) | (since >= self.mpc["mpc_period"] - 1e-9))
        )
        for i in np.flatnonzero(due):
            state0 = np.array([m.x[i], m.lateral_speed[i], m.tilt[i], m.pitch_rate[i]])
            pred = self._prediction(
                self._stored(memory, i), elapsed[i], mass[i], kappa[i], wind[i], state0
            )
            values: dict[str, object] = {
                "tilt_max": pred["tilt_max"],
                "alpha_max": pred["alpha_max"],
                "rate_max": self.max_turn_rate * _DEG,
                "aim": self.mpc["aim"],
            }
            for key in ("tilt", "rate_cmd", "alpha", "end", "late"):
                values["G" + key] = pred[key][..., 1:]
                values["c" + key] = pred[key][..., 0]
            start = time.perf_counter()
            cmd = self._problem.solve(values)
            self.mpc_solve_times.append(time.perf_counter() - start)
            if cmd is not None:
                memory[i, self.c_mpc_cycle] = memory[i, self.c_cycle]
                memory[i, self.c_block] = pred["block"]
                memory[i, self.c_cmd : self.c_cmd + self.blocks] = cmd
        out = tilt.copy()
        for i in np.flatnonzero(active & (memory[:, self.c_block] > 0)):
            cycles = int(round(memory[i, self.c_cycle] - memory[i, self.c_mpc_cycle]))
            block = min(cycles // int(memory[i, self.c_block]), self.blocks - 1)
            out[i] = memory[i, self.c_cmd + block]
        return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="validation", choices=["validation", "test"])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--scale", type=float, default=3.0)
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE")
    parser.add_argument("--no-convex", action="store_true", help="skip convex-guidance's run")
    args = parser.parse_args(argv)
    settings = {k: float(v) for k, v in (item.split("=", 1) for item in args.set)}
    ss = ScenarioSet(PLANAR_ENV_ID, args.episodes, args.split, dispersion_scale=args.scale)
    policies = {
        "cascade-guidance": CascadeGuidancePolicy(ss.params),
        "convex-guidance": ConvexGuidancePolicy(ss.params),
        LateralMPCGuidance.name: LateralMPCGuidance(ss.params, **settings),
    }
    if args.no_convex:
        del policies["convex-guidance"]
    for name, policy in policies.items():
        start = time.perf_counter()
        result = ss.evaluate(policy)
        rec = result.records
        row = {
            "p_success": round(float(result.summary["p_success"]), 4),
            "fuel_mean": round(float(result.summary["fuel_mean"]), 1),
            "missed": {c: int((~rec[c].astype(bool)).sum()) for c in CRITERIA},
            "wall_s": round(time.perf_counter() - start, 1),
        }
        if isinstance(policy, LateralMPCGuidance):
            row["mpc_ms_p50"] = round(float(np.median(policy.mpc_solve_times)) * 1e3, 2)
        print(json.dumps({"split": args.split, "scale": args.scale, "policy": name, **row}))


if __name__ == "__main__":
    main()
