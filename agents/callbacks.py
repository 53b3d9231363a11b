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

    The bias is set on the engine command's output (``a[0]``; the planar family's gimbal and
    thruster outputs keep SB3's initial 0) of the layer that gives the mean action:
    ``action_net`` for PPO, ``actor.mu`` for SAC and TD3 (pre-tanh; TD3's target actor too).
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
                layer.bias[:1].fill_(self.bias)  # the engine command only (a[0] in every family)
        if self.verbose:
            print(f"InitialActionBias: mean-action bias set to {self.bias}")

    def _on_step(self) -> bool:
        return True


def actor_parameters(policy: torch.nn.Module) -> list[torch.nn.Parameter]:
    """The parameters that shape the action distribution and nothing else: SAC/TD3's ``actor``;
    PPO's policy branch, action head and ``log_std`` (a network shared with the value function
    has no such split: ``ValueError``)."""
    actor = getattr(policy, "actor", None)
    if isinstance(actor, torch.nn.Module):
        return list(actor.parameters())
    extractor = getattr(policy, "mlp_extractor", None)
    if extractor is None:
        raise ValueError(f"no actor of its own on {type(policy).__name__}")
    shared = getattr(extractor, "shared_net", None)
    if shared is not None and any(True for _ in shared.parameters()):
        raise ValueError("the policy and value networks share layers: nothing to freeze apart")
    params = list(extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    log_std = getattr(policy, "log_std", None)
    if isinstance(log_std, torch.nn.Parameter):
        params.append(log_std)
    features = getattr(policy, "pi_features_extractor", None)
    if features is not None and features is not getattr(policy, "vf_features_extractor", None):
        params += list(features.parameters())
    return params


class FreezeActor(BaseCallback):
    """Train only the critic for the first ``steps`` env steps of a warm-started run.

    Why: an imitation start (:mod:`agents.bc`) fits the actor alone; the critic starts random.
    The first advantages are then noise, and a few policy updates on them undo the imitation
    (seen on PPO and SAC in our probes). With the actor frozen the critic learns the imitated
    policy's values first; RL changes the actor only once its advantages mean something.
    """

    def __init__(self, steps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"FreezeActor: steps must be an integer >= 0, got {steps!r}")
        self.steps = steps
        self.frozen = False

    def _set(self, trainable: bool) -> None:
        for p in actor_parameters(self.model.policy):
            p.requires_grad_(trainable)
        self.frozen = not trainable
        if self.verbose:
            print(
                f"FreezeActor: actor {'trainable' if trainable else 'frozen'} "
                f"at {self.num_timesteps} steps"
            )

    def _on_training_start(self) -> None:
        if self.num_timesteps < self.steps:
            self._set(False)

    def _on_step(self) -> bool:
        if self.frozen and self.num_timesteps >= self.steps:
            self._set(True)
        return True

    def _on_training_end(self) -> None:
        if self.frozen:
            self._set(True)  # a saved model is left trainable
