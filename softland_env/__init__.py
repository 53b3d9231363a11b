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
from softland_env.params import HARD_PARAMS, EnvParams

#: The older name of :class:`EnvParams` (the same class).
StageParameters = EnvParams

__version__ = "0.4.0"

ENV_ID = "SoftLanding-v0"
HARD_ENV_ID = "SoftLandingHard-v0"
#: Every registered env id, and its settings.
ENV_IDS = (ENV_ID, HARD_ENV_ID)
ENV_PARAMS = {ENV_ID: EnvParams(), HARD_ENV_ID: HARD_PARAMS}

for _env_id in ENV_IDS:
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="softland_env.env:SoftLandingEnv",
            vector_entry_point="softland_env.vector:SoftLandingVectorEnv",
            kwargs={} if _env_id == ENV_ID else {"params": HARD_PARAMS},
        )


def env_params(env_id: str) -> EnvParams:
    """The settings of a registered env id; ``ValueError`` listing the ids for an unknown one."""
    try:
        return ENV_PARAMS[env_id]
    except KeyError:
        raise ValueError(f"unknown env id {env_id!r}; known: {list(ENV_IDS)}") from None


__all__ = [
    "ENV_ID",
    "ENV_IDS",
    "HARD_ENV_ID",
    "HARD_PARAMS",
    "env_params",
    "SCENARIO_KEYS",
    "SOFT_LANDING_SPEED",
    "STUDY_DISPERSION",
    "EnvParams",
    "SoftLandingEnv",
    "EnvParams",
    "sample_scenarios",
    "validate_scenario",
]
