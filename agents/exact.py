"""The shipped networks' deterministic actions computed in float64, for results that travel.

torch's float32 kernels differ between CPUs in the last bits (vectorised sums in another order),
so the same agent flown on two machines gave leaderboard figures that differ in the 7th digit.
Here the actor's layers are applied in float64 (their parameters converted at each call, so a
model still training is seen as it is) to the float32 observation the network was trained on:
the actions agree with SB3's float32 ``predict`` to ~1e-6 and, float64 rounding being far below
anything the harness resolves, are the same on every machine.

:func:`exact_actor` supports what the project ships: PPO (``ActorCriticPolicy`` with a diagonal
Gaussian) and SAC, each with the flattening features extractor; for anything else it returns
None and the caller keeps SB3's own ``predict``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def exact_actor(policy: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """A function from a batch of (normalised) observations to SB3's deterministic actions,
    computed in float64, or None if ``policy`` is of a kind this module does not cover."""
    import torch as th
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from stable_baselines3.sac.policies import SACPolicy

    space = policy.action_space
    if not isinstance(space, spaces.Box):
        return None
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)

    def as_input(obs: np.ndarray) -> Any:
        # the network's input as in training (float32), its arithmetic in float64
        x = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        return th.as_tensor(x.astype(np.float64))

    def unscale(a: np.ndarray) -> np.ndarray:
        return low + 0.5 * (a + 1.0) * (high - low)

    def in_float64(module: Any, x: Any) -> Any:
        # the module's parameters as they are now, in float64: a model still training is seen live
        params = {name: p.detach().double() for name, p in module.named_parameters()}
        return th.func.functional_call(module, params, (x,))

    if isinstance(policy, SACPolicy):
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            return None

        def sac_actions(obs: np.ndarray) -> np.ndarray:
            with th.no_grad():
                mean = in_float64(actor.mu, in_float64(actor.latent_pi, as_input(obs)))
                return unscale(th.tanh(mean).numpy())

        return sac_actions
    if isinstance(policy, ActorCriticPolicy) and isinstance(
        policy.action_dist, DiagGaussianDistribution
    ):
        if not isinstance(policy.pi_features_extractor, FlattenExtractor):
            return None
        squash = bool(policy.squash_output)

        def ppo_actions(obs: np.ndarray) -> np.ndarray:
            with th.no_grad():
                latent = in_float64(policy.mlp_extractor.policy_net, as_input(obs))
                a = in_float64(policy.action_net, latent).numpy()
            return unscale(a) if squash else np.clip(a, low, high)

        return ppo_actions
    return None


__all__ = ["exact_actor"]
