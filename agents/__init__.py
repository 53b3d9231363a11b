"""Stable-Baselines3 agents for SoftLanding-v0 and SoftLandingHard-v0: shipped pretrained models,
inference and training.

::

    import agents
    from softland_env.harness import evaluate, make_scenarios

    policy = agents.load("ppo")          # shipped agent, or agents.load("runs/ppo/best_model.zip")
    print(evaluate(policy, make_scenarios(1000, split="test")).summary["p_soft_2"])

``load`` returns an :class:`~agents.policy.InferencePolicy` with SB3's
``predict(observation, state=None, episode_start=None, deterministic=True)`` on raw observations:
it applies the VecNormalize observation statistics saved next to the model (when it was trained
with them), the frame stack of a model trained on stacked observations (carried in its
recurrent ``state``, rebuilt as SB3's VecFrameStack builds it) and the action transform of the
wrapper it was trained under (recorded in the zip). Shipped agents are loaded by file stem
(``agents.load("ppo-hard")``); the project's registry lists them by name per env
(``softland evaluate --env SoftLandingHard-v0 --policy ppo``).

Inference lives in :mod:`agents.policy` (and :mod:`agents.wrappers`); importing ``agents`` or
calling :func:`load` never imports the training code (:mod:`agents.train`, :mod:`agents.config`,
:mod:`agents.bc`).
"""

from __future__ import annotations

from agents.policy import (
    PRETRAINED_DIR,
    SUPPORTED_ALGOS,
    InferencePolicy,
    available,
    detect_algo,
    load,
    model_card,
    vecnormalize_path,
)

__all__ = [
    "PRETRAINED_DIR",
    "SUPPORTED_ALGOS",
    "InferencePolicy",
    "available",
    "detect_algo",
    "load",
    "model_card",
    "vecnormalize_path",
]
