"""A closed-loop guidance of ours: constant-deceleration hoverslam with measured drag and thrust.

It uses only what the env's observation holds and only the design values of the stage:

- Stopping deceleration: to stop exactly at the ground from (h, V) at constant deceleration takes
  ``a_req = V^2 / (2 h)`` [m/s^2]. On the ideal path it stays constant, so tracking it each cycle
  is a feedback law that corrects any error by the next cycle.
- Drag: in free fall the accelerometer reads drag per mass alone, so the drag area per mass
  ``kappa = f / (rho(h) V^2)`` is measured, not assumed; during the burn the drag is predicted as
  ``kappa rho(h) V^2`` scaled by the mass ratio (design mass minus the fuel burned).
- Thrust: once lit, ``theta = (f - drag) / flow`` [m/s^2 per kg/s] is measured each cycle (it holds
  the unknown beta / m); before that the design value ``beta / m`` is used.
- Ignition: when ``a_req`` reaches ``ignition_margin`` times the net deceleration that full flow
  gives at the design thrust, drag left out (it helps at ignition but fades as the stage slows).
  A margin below 1 leaves room for a heavier or weaker stage
  than the design; it costs a little fuel (gravity losses of a longer, gentler burn).
- Burn: the flow that delivers ``a_req + g`` of specific force, within 195 ... 325 kg/s.
- Two-phase burn (``switch_margin > 0``, the ``two-phase-guidance`` baseline): the minimum flow
  from ignition until ``a_req`` reaches ``switch_margin`` times the net deceleration of full flow
  at the measured thrust, then the burn above. The ignition margin's room for a heavy or weak
  stage is then spent at the end of the burn, once the thrust is known, not over all of it
  (:func:`baselines.common.two_phase_flow`).

``ignition_margin`` and ``switch_margin`` are tuned on the validation scenario set, never the test
set (see ``python -m baselines.tune_guidance``).
"""

from __future__ import annotations

import numpy as np

from baselines.common import (
    BaselinePolicy,
    Measurements,
    air_density,
    check_tuning,
    flow_to_action,
    two_phase_flow,
)
from softland_env.params import EnvParams

#: Tuned on the validation set (see docs/baselines.md for the sweep).
DEFAULT_IGNITION_MARGIN = 0.93
#: The ``two-phase-guidance`` baseline's switch margin, tuned on the validation set
#: (``python -m baselines.tune_guidance --switch-margins ...``).
TWO_PHASE_SWITCH_MARGIN = 1.0


class GuidancePolicy(BaselinePolicy):
    """Constant-deceleration guidance with measured drag and thrust (see the module docstring)."""

    name = "guidance"
    memory_size = 4  # lit flag, kappa (drag area per mass), mass at kappa, second phase flag
    lit_memory_slot = 0  # the memory column set once the engine is commanded lit

    def __init__(
        self,
        stage: EnvParams | None = None,
        ignition_margin: float = DEFAULT_IGNITION_MARGIN,
        switch_margin: float = 0.0,
    ) -> None:
        """``ignition_margin`` in (0, 1]: lights when ``a_req`` reaches it times full flow's
        design deceleration. ``switch_margin`` in [0, 1]: 0 for the one-phase burn, else the
        two-phase burn's switch (see the module docstring)."""
        super().__init__(stage)
        self.ignition_margin = check_tuning("ignition_margin", ignition_margin, 0.0, 1.0, True)
        self.switch_margin = check_tuning("switch_margin", switch_margin, 0.0, 1.0)

    def initial_memory(self, n: int) -> np.ndarray:
        mem = np.zeros((n, self.memory_size))
        mem[:, 1] = self.stage.drag_area / self.stage.initial_mass
        mem[:, 2] = self.stage.initial_mass
        return mem

    def act(self, m: Measurements, memory: np.ndarray) -> np.ndarray:
        s = self.stage
        h = np.maximum(m.altitude, 1e-3)
        v = m.speed
        mass = s.initial_mass - m.fuel_used  # design mass minus what was burned
        rho_v2 = air_density(h) * v * np.abs(v)
        lit_before = memory[:, 0] > 0
        engine_on = m.flow > 0
        # free fall: the accelerometer reads drag per mass alone
        measure = ~engine_on & (rho_v2 > 1.0)
        memory[measure, 1] = m.specific_force[measure] / rho_v2[measure]
        memory[measure, 2] = mass[measure]
        drag = memory[:, 1] * rho_v2 * memory[:, 2] / mass
        theta_design = s.exhaust_velocity / mass
        theta = np.where(
            engine_on, (m.specific_force - drag) / np.maximum(m.flow, 1e-9), theta_design
        )
        a_req = np.maximum(v, 0.0) ** 2 / (2.0 * h)
        a_full = theta_design * s.max_flow - s.gravity  # drag left out: it fades as V drops
        ignite = ~lit_before & (a_req >= self.ignition_margin * a_full)
        lit = lit_before | ignite
        memory[:, 0] = lit
        flow = (a_req + s.gravity - drag) / theta
        if self.switch_margin > 0:
            flow, tracking = two_phase_flow(
                flow,
                a_req,
                theta * s.max_flow - s.gravity,
                engine_on,
                memory[:, 3] > 0,
                self.switch_margin,
                s,
            )
            memory[:, 3] = tracking
        return flow_to_action(flow, lit, s)


class TwoPhaseGuidancePolicy(GuidancePolicy):
    """The guidance with its two-phase burn: the minimum flow from ignition, then the
    constant-deceleration burn once the stopping deceleration reaches ``switch_margin`` times
    full flow's at the measured thrust (see the module docstring)."""

    name = "two-phase-guidance"

    def __init__(
        self,
        stage: EnvParams | None = None,
        ignition_margin: float = DEFAULT_IGNITION_MARGIN,
        switch_margin: float = TWO_PHASE_SWITCH_MARGIN,
    ) -> None:
        super().__init__(stage, ignition_margin, switch_margin)
