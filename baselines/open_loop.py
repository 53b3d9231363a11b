"""Case 1 of the study: the open-loop bang-bang programme (free fall, then constant flow)."""

from __future__ import annotations

import numpy as np

from baselines.common import BaselinePolicy, Measurements, flow_to_action
from baselines.programme import design_programme
from softland_env.params import EnvParams


class OpenLoopPolicy(BaselinePolicy):
    """Free fall; ignite when the measured altitude falls to the trigger; hold the flow to the end.

    Acting through the env, the policy sees the altitude once per 0.04 s cycle, so it runs the
    programme built on that grid (``DesignProgramme.grid_*``): ignition at the first cycle boundary
    at or below ``grid_trigger_altitude`` (midway between the two boundaries around the exact
    ignition of the nominal run), at ``grid_flow`` (re-shot so the nominal run lands at ~0 m/s).
    The study's own trigger, located inside the cycle, is flown in ``softland.reproduction``.
    """

    name = "open-loop"
    memory_size = 1  # 1 once lit

    def __init__(self, stage: EnvParams | None = None) -> None:
        super().__init__(stage)
        self.programme = design_programme(self.stage)
        self.trigger_altitude = self.programme.grid_trigger_altitude
        self.flow = self.programme.grid_flow

    def act(self, m: Measurements, memory: np.ndarray) -> np.ndarray:
        lit = (memory[:, 0] > 0) | (m.altitude <= self.trigger_altitude)
        memory[:, 0] = lit
        return flow_to_action(np.full(m.altitude.shape, self.flow), lit, self.stage)
