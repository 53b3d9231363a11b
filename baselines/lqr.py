"""Case 2 of the study: the Letov-style LQR correction of the thrust, and its ignition correction.

Deviations from the design trajectory, ``y1 = h - h*(tau)``, ``y2 = V - V*(tau)``, linearised with
the mass held constant::

    dy1/dt = -y2
    dy2/dt = a y2 + b du,     a = -cx rho(h) S V / m,   b = -beta / m

Cost: the integral of y1^2 + y2^2 + du^2 (N = I, q = 1). The study solves the algebraic Riccati
equation in closed form (:func:`riccati_closed_form`, checked against scipy in the tests) and
commands ``du = -b p21 y1 - b p22 y2`` every cycle, with a and b from the current measurements and
the estimated mass (design mass minus the fuel burned); ``u = u* + du`` within 195 ... 325 kg/s.

Choices the study leaves open (see docs/reproduction.md for their effect):

- ``alignment``: ``"ignition"`` (default) reads h*, V* at the time since the actual ignition;
  ``"clock"`` at the time since the start of the leg, shifted by the design ignition time.
- ``ignition_correction``: ``"phase"`` (default) applies the study's correction causally: each
  cycle of the free fall compares the measured speed with the design free-fall speed at the same
  altitude and ignites once ``h <= h_on + 1.1 V (V - V*) m* / ((u* + 20) beta)``; ``"none"``
  ignites at the design height.
"""

from __future__ import annotations

import numpy as np

from baselines.common import BaselinePolicy, Measurements, air_density, flow_to_action
from baselines.programme import design_programme, design_trajectory, freefall_phase_curve
from softland_env.params import EnvParams

ALIGNMENTS = ("ignition", "clock")
IGNITION_CORRECTIONS = ("phase", "none")


def riccati_closed_form(a: np.ndarray | float, b: np.ndarray | float):
    """The study's closed-form solution (p11, p12, p22) of N + A'P + PA - PBB'P/q = 0."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    p12 = 1.0 / b
    p22 = (a + np.sqrt(a * a - b * b * (-1.0 + 2.0 / b))) / (b * b)
    p11 = p12 * (a - b * b * p22)
    return p11, p12, p22


def lqr_correction(h, v, mass, y1, y2, stage: EnvParams):
    """The study's flow correction du [kg/s] for deviations y1 [m], y2 [m/s] (arrays)."""
    a = -stage.drag_coefficient * air_density(h) * stage.reference_area * v / mass
    b = -stage.exhaust_velocity / mass
    _p11, p12, p22 = riccati_closed_form(a, b)
    return -b * p12 * y1 - b * p22 * y2


class LetovLQR:
    """The design tables and the law, shared by the env policy and the study's reproduction."""

    def __init__(
        self,
        stage: EnvParams,
        grid: bool,
        alignment: str = "ignition",
        ignition_correction: str = "phase",
    ) -> None:
        if alignment not in ALIGNMENTS:
            raise ValueError(f"alignment must be one of {ALIGNMENTS}, got {alignment!r}")
        if ignition_correction not in IGNITION_CORRECTIONS:
            raise ValueError(
                f"ignition_correction must be one of {IGNITION_CORRECTIONS}, "
                f"got {ignition_correction!r}"
            )
        self.stage = stage
        self.alignment = alignment
        self.ignition_correction = ignition_correction
        prog = design_programme(stage)
        self.programme = prog
        self.tau, self.h_ref, self.v_ref, _m = design_trajectory(stage, prog, grid=grid)
        if grid:
            self.flow_ref = prog.grid_flow
            self.trigger_altitude = prog.grid_trigger_altitude
            self.ignition_time = prog.grid_ignition_cycle * stage.dt
        else:
            self.flow_ref = prog.flow
            self.trigger_altitude = prog.ignition_altitude
            self.ignition_time = prog.ignition_time
        self.ff_h, self.ff_v = freefall_phase_curve(stage)
        self.v_on = float(np.interp(self.trigger_altitude, self.ff_h, self.ff_v))
        # h*, V* at tau = k dt for k = 0, 1, ... cycles since ignition, the values np.interp
        # gives there (``right=0.0`` from the last entry on): what :meth:`flow` reads for the
        # policy's integer cycle counts, without an interpolation per row and cycle.
        cycles = np.arange(int(np.ceil(self.tau[-1] / stage.dt)) + 2, dtype=np.float64)
        self._cycle_tau = cycles * stage.dt
        self._cycle_h_ref = np.interp(self._cycle_tau, self.tau, self.h_ref, right=0.0)
        self._cycle_v_ref = np.interp(self._cycle_tau, self.tau, self.v_ref, right=0.0)
        assert self._cycle_tau[-1] > self.tau[-1]  # the last entry holds for every later cycle

    def trigger(self, h: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Ignition altitude [m] for the coming cycle, from the current measurement."""
        base = np.full(np.shape(h), self.trigger_altitude)
        if self.ignition_correction == "none":
            return base
        v_design = np.interp(h, self.ff_h, self.ff_v)
        excess = np.maximum(v - v_design, 0.0)
        s = self.stage
        shift = 1.1 * v * excess * s.initial_mass / ((self.flow_ref + 20.0) * s.exhaust_velocity)
        return base + shift

    def flow(self, h, v, fuel_used, tau, cycles=None) -> np.ndarray:
        """Commanded flow [kg/s] at ``tau`` [s] on the design trajectory's time axis.

        ``cycles``: where ``tau`` is ``cycles * dt`` for whole cycle counts >= 0 (the policy's
        own clock), those counts: h*, V* are then read from their table (the same numbers)."""
        if cycles is not None:
            last = self._cycle_tau.shape[0] - 1
            k = np.minimum(cycles, last).astype(np.intp)
            h_ref = self._cycle_h_ref[k]
            v_ref = self._cycle_v_ref[k]
        else:
            h_ref = np.interp(tau, self.tau, self.h_ref, right=0.0)
            v_ref = np.interp(tau, self.tau, self.v_ref, right=0.0)
        mass = self.stage.initial_mass - fuel_used
        du = lqr_correction(h, v, mass, h - h_ref, v - v_ref, self.stage)
        return np.clip(self.flow_ref + du, self.stage.min_flow, self.stage.max_flow)


class LQRPolicy(BaselinePolicy):
    """The study's LQR-corrected programme, acting through the env's 0.04 s cycle."""

    name = "lqr"
    memory_size = 3  # cycles since the start, cycles since ignition (-1 before), lit flag

    def __init__(
        self,
        stage: EnvParams | None = None,
        alignment: str = "ignition",
        ignition_correction: str = "phase",
    ) -> None:
        super().__init__(stage)
        self.law = LetovLQR(
            self.stage, grid=True, alignment=alignment, ignition_correction=ignition_correction
        )

    def initial_memory(self, n: int) -> np.ndarray:
        mem = np.zeros((n, self.memory_size))
        mem[:, 1] = -1.0
        return mem

    def act(self, m: Measurements, memory: np.ndarray) -> np.ndarray:
        dt = self.stage.dt
        lit_before = memory[:, 2] > 0
        # Each law is evaluated on the rows it applies to only (the same values element by
        # element): before ignition the trigger, after it the flow correction.
        ignite = np.zeros(lit_before.shape, dtype=bool)
        unlit = np.flatnonzero(~lit_before)
        if unlit.size:
            h, v = m.altitude[unlit], m.speed[unlit]
            ignite[unlit] = h <= self.law.trigger(h, v)
        lit = lit_before | ignite
        memory[ignite, 1] = 0.0
        if self.law.alignment == "ignition":
            tau = memory[:, 1] * dt
        else:
            tau = memory[:, 0] * dt - self.law.ignition_time
        flow = np.full(lit_before.shape, float(self.law.flow_ref))
        burning = np.flatnonzero(lit_before)
        if burning.size:
            cycles = None
            if self.law.alignment == "ignition":
                counts = memory[burning, 1]
                if np.all(counts >= 0.0) and np.array_equal(counts, np.floor(counts)):
                    cycles = counts  # tau = counts * dt, read from the law's table
            flow[burning] = self.law.flow(
                m.altitude[burning], m.speed[burning], m.fuel_used[burning], tau[burning], cycles
            )
        memory[:, 0] += 1.0
        memory[lit, 1] += 1.0
        memory[:, 2] = lit
        return flow_to_action(flow, lit, self.stage)
