"""Training callbacks usable from rl-zoo3 hyperparameter files (``callback:`` key) and
agents.train."""

from __future__ import annotations

import torch
from stable_baselines3.common.callbacks import BaseCallback


class InitialActionBias(BaseCallback):
    """Start training from a policy whose mean action is ``bias`` (engine off when ``bias < 0``).

    Why: SB3 initialises the mean action near 0, so with per-step Gaussian noise the engine is lit
    (a > 0) in the first cycle of nearly every episode, and the stage stops far above the ground;
    PPO and SAC then settle on "ignite at once". A negative bias makes the untrained policy keep
    the engine off and light it at a random moment (about once per ``1/Phi(bias/std)`` cycles), so
    ignition altitudes are explored. Applied once, at the start of a fresh run (not on resume).

    The bias is added to the output layer that gives the mean action: ``action_net`` for PPO,
    ``actor.mu`` for SAC and TD3 (pre-tanh; TD3's target actor too).
    """

    def __init__(self, bias: float = -1.0, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.bias = float(bias)

    def _on_training_start(self) -> None:
        if self.model.num_timesteps > 0:  # resumed: the policy is already trained
            return
        policy = self.model.policy
        layers = []
        if hasattr(policy, "action_net"):
            layers.append(policy.action_net)
        for name in ("actor", "actor_target"):
            mu = getattr(getattr(policy, name, None), "mu", None)
            if isinstance(mu, torch.nn.Sequential):  # TD3: the whole MLP; its last Linear
                mu = [m for m in mu if isinstance(m, torch.nn.Linear)][-1]
            if mu is not None:
                layers.append(mu)
        if not layers:
            raise ValueError(f"InitialActionBias: no mean-action layer on {type(policy).__name__}")
        with torch.no_grad():
            for layer in layers:
                layer.bias.fill_(self.bias)
        if self.verbose:
            print(f"InitialActionBias: mean-action bias set to {self.bias}")

    def _on_step(self) -> bool:
        return True
