"""The planar family (SoftLandingPlanar-v0): the stage in a vertical plane, with attitude, a
gimballed engine, cold-gas attitude thrusters, wind and Dryden gusts.

- :mod:`~softland_env.planar.params`: :class:`PlanarParams`, every setting;
- :mod:`~softland_env.planar.scenario`: the dispersed variables and their sigmas;
- :mod:`~softland_env.planar.physics`: the equations of motion and their integration;
- :mod:`~softland_env.planar.transition`: the kernels (the vertical family's signatures);
- :mod:`~softland_env.planar.records`: end-of-episode records and the success criteria.
"""

from __future__ import annotations

from softland_env.planar.params import PlanarParams
from softland_env.planar.records import RECORD_BOOL_KEYS, RECORD_FLOAT_KEYS, record_blocks
from softland_env.planar.scenario import (
    PLANAR_DISPERSION,
    SCENARIO_KEYS,
    validate_dispersion,
    validate_scenario,
)

__all__ = [
    "PLANAR_DISPERSION",
    "PlanarParams",
    "RECORD_BOOL_KEYS",
    "RECORD_FLOAT_KEYS",
    "SCENARIO_KEYS",
    "record_blocks",
    "validate_dispersion",
    "validate_scenario",
]
