"""softland: a Gymnasium benchmark for the landing of a returning first stage.

Importing this package registers every env family's ids (:mod:`softland_env.family`):
``SoftLanding-v0`` and ``SoftLandingHard-v0`` (the vertical family), ``SoftLandingPlanar-v0``
(the planar family)::

    import gymnasium as gym
    import softland_env

    env = gym.make("SoftLanding-v0")
"""

from __future__ import annotations

from softland_env.config import SCENARIO_KEYS, STUDY_DISPERSION, sample_scenarios, validate_scenario
from softland_env.family import (
    FAMILIES,
    EnvFamily,
    env_ids,
    env_params,
    family_of_id,
    family_of_params,
)
from softland_env.params import HARD_PARAMS, EnvParams
from softland_env.vertical import ENV_ID, HARD_ENV_ID, VERTICAL, SoftLandingEnv

# isort: split
# The families register in this order (the order of ENV_IDS): the vertical one first.
from softland_env.planar.family import PLANAR, PLANAR_ENV_ID, SoftLandingPlanarEnv
from softland_env.planar.params import PlanarParams

__version__ = "0.9.0"

#: Every registered env id, family by family.
ENV_IDS = env_ids()

__all__ = [
    "ENV_ID",
    "ENV_IDS",
    "FAMILIES",
    "HARD_ENV_ID",
    "HARD_PARAMS",
    "PLANAR",
    "PLANAR_ENV_ID",
    "SCENARIO_KEYS",
    "STUDY_DISPERSION",
    "VERTICAL",
    "EnvFamily",
    "EnvParams",
    "PlanarParams",
    "SoftLandingEnv",
    "SoftLandingPlanarEnv",
    "env_params",
    "family_of_id",
    "family_of_params",
    "sample_scenarios",
    "validate_scenario",
]
