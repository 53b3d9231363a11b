"""softland: a Gymnasium benchmark for the vertical soft landing of a returning first stage.

Importing this package registers ``SoftLanding-v0``::

    import gymnasium as gym
    import softland_env

    env = gym.make("SoftLanding-v0")
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from softland_env.config import (
    SCENARIO_KEYS,
    STUDY_DISPERSION,
    sample_scenarios,
    validate_scenario,
)
from softland_env.env import SOFT_LANDING_SPEED, SoftLandingEnv
from softland_env.params import EnvParams

#: The older name of :class:`EnvParams` (the same class).
StageParameters = EnvParams

__version__ = "0.1.0"

ENV_ID = "SoftLanding-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="softland_env.env:SoftLandingEnv",
        vector_entry_point="softland_env.vector:SoftLandingVectorEnv",
    )

__all__ = [
    "ENV_ID",
    "SCENARIO_KEYS",
    "SOFT_LANDING_SPEED",
    "STUDY_DISPERSION",
    "EnvParams",
    "SoftLandingEnv",
    "EnvParams",
    "sample_scenarios",
    "validate_scenario",
]
