"""The SB3 algorithms :mod:`agents.train` trains SAC and TD3 with: subclasses, in the manner of
sb3-contrib, that add the RL phase's constraints of a warm start (``warm_start`` in the
hyperparameter file, :func:`agents.train.constrain_to_start`):

- :class:`SlowActorMixin` (SAC and TD3, ``actor_lr_scale``): the actor learns at a fraction of the
  critics' learning rate;
- :class:`WarmStartSAC` (``behavior_penalty``): the actor loss gains a penalty on the distance of
  its mean action to that of its imitation start.

With the defaults (scale 1, no penalty) each trains exactly as its SB3 class. The settings are
training-time only: SB3's save leaves them out, so every zip is a plain SB3 SAC / TD3 zip (its
policy is SB3's own ``SACPolicy`` / ``TD3Policy``; ``agents.load`` and ``SAC.load`` read it), and a
resumed run sets them again (its reference: the imitation's saved actor, not the checkpoint's).
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from agents.policy import N_STEP_WARNING

#: Settings of these classes that SB3's save leaves out (training-time, set again on resume).
TRAINING_ONLY = ("actor_lr_scale", "behavior_penalty", "start_actor")


class SlowActorMixin:
    """SAC/TD3: the actor learns at ``actor_lr_scale`` times the critics' learning rate.

    SB3 gives all optimizers one schedule, set at each ``train()`` call by
    ``_update_learning_rate``; this scales the actor's after it. Why: a critic that lags behind
    the actor is what an actor exploits."""

    actor_lr_scale: float = 1.0

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)  # type: ignore[misc]
        if self.actor_lr_scale != 1.0:
            for group in self.policy.actor.optimizer.param_groups:  # type: ignore[attr-defined]
                group["lr"] *= self.actor_lr_scale

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *TRAINING_ONLY]  # type: ignore[misc]


class WarmStartTD3(SlowActorMixin, TD3):
    """TD3 with :class:`SlowActorMixin`."""


class WarmStartSAC(SlowActorMixin, SAC):
    """SAC with :class:`SlowActorMixin` and a behaviour penalty towards a start actor.

    After :meth:`hold_near_start`, the actor loss is ``ent_coef * log_prob - Q`` plus
    ``behavior_penalty * |mu(s) - mu_start(s)|^2``, ``mu`` the actor's deterministic action and
    ``mu_start`` that of its start (a policy constraint in the manner of TD3+BC, Fujimoto & Gu
    2021). The critics' targets are left alone.

    Why: the critics only ever see actions near the imitated ones; where they extrapolate, the
    actor followed them, and every SAC probe without this collapsed within 50-150k steps of the
    actor's release. A penalty on the sampled action (BRAC's value penalty) also entered the
    targets and grew with the policy's own noise; this one does neither.

    The penalty enters as ``penalty / ent_coef`` added to the log-probability of the actor's
    sampled action (:meth:`penalized_log_prob`), so the entropy coefficient's loss, when the
    coefficient is learned, reads it too."""

    behavior_penalty: float = 0.0
    start_actor: th.nn.Module | None = None

    def hold_near_start(self, weight: float, reference: Mapping[str, Any] | None = None) -> None:
        """Penalize the actor's distance to a start actor with ``weight``: the actor whose state
        dict is ``reference`` (default: this model's actor, now)."""
        start = self.policy.make_actor()  # a fresh copy (deepcopy fails once a forward ran)
        start.load_state_dict(self.policy.actor.state_dict() if reference is None else reference)
        start.requires_grad_(False)
        self.start_actor = start.to(self.device)
        self.behavior_penalty = float(weight)

    def penalized_log_prob(self, obs: th.Tensor, log_prob: th.Tensor) -> th.Tensor:
        """``log_prob + behavior_penalty * |mu(obs) - mu_start(obs)|^2 / ent_coef``: what the
        actor loss reads in place of the sampled action's log-probability."""
        assert self.start_actor is not None, "hold_near_start() first"
        with th.no_grad():
            reference = self.start_actor(obs, deterministic=True)
            alpha = (
                th.exp(self.log_ent_coef.detach())
                if self.log_ent_coef is not None
                else self.ent_coef_tensor
            )
        mean_action = self.actor(obs, deterministic=True)
        penalty = self.behavior_penalty * ((mean_action - reference) ** 2).sum(dim=-1)
        return log_prob + penalty / alpha

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        if self.start_actor is None or self.behavior_penalty == 0:
            super().train(gradient_steps, batch_size)
            return
        # SB3 2.9.2's SAC.train, the actor's log-probability penalized (marked below)
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)

        ent_coef_losses, ent_coefs = [], []
        actor_losses, critic_losses = [], []

        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()

            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = self.penalized_log_prob(replay_data.observations, log_prob)  # the penalty
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():  # the critics' targets: the plain log-probability
                next_actions, next_log_prob = self.actor.action_log_prob(
                    replay_data.next_observations
                )
                next_q_values = th.cat(
                    self.critic_target(replay_data.next_observations, next_actions), dim=1
                )
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                target_q_values = (
                    replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
                )

            current_q_values = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(
                F.mse_loss(current_q, target_q_values) for current_q in current_q_values
            )
            assert isinstance(critic_loss, th.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if len(ent_coef_losses) > 0:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))


def training_class(algo: str) -> type:
    """The class :mod:`agents.train` trains ``algo`` with: SB3's PPO, :class:`WarmStartSAC`,
    :class:`WarmStartTD3` (their zips are plain SB3 zips)."""
    classes = {"ppo": PPO, "sac": WarmStartSAC, "td3": WarmStartTD3}
    if algo not in classes:
        raise ValueError(f"algo must be one of {list(classes)}, got {algo!r}")
    return classes[algo]


@contextlib.contextmanager
def loading_n_step_model() -> Iterator[None]:
    """Load SB3 models inside this without SB3's warning that their ``n_steps`` is ignored.

    The warning is wrong for a saved model: SB3 saves ``replay_buffer_class``
    (``NStepReplayBuffer``) and ``replay_buffer_kwargs`` (``{"n_steps": n, "gamma": gamma}``,
    filled in when the model was built), and ``load`` restores both before it builds the buffer,
    so a loaded model samples n-step returns with its own n and gamma; it only warns because the
    class is no longer None. A resumed run checks that with :func:`check_n_step_returns`."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=N_STEP_WARNING, category=UserWarning)
        yield


def check_n_step_returns(model: Any) -> None:
    """An off-policy ``model`` with ``n_steps > 1`` samples n-step returns from its replay buffer
    (an ``NStepReplayBuffer`` of its own n and gamma), e.g. after a load and
    ``load_replay_buffer``; ``RuntimeError`` otherwise."""
    if not isinstance(model, OffPolicyAlgorithm) or model.n_steps <= 1:
        return
    buffer = model.replay_buffer
    if not (
        isinstance(buffer, NStepReplayBuffer)
        and buffer.n_steps == model.n_steps
        and buffer.gamma == model.gamma
    ):
        raise RuntimeError(
            f"the model has n_steps={model.n_steps}, gamma={model.gamma} but its replay buffer "
            f"is a {type(buffer).__name__} (n_steps={getattr(buffer, 'n_steps', 1)}, "
            f"gamma={getattr(buffer, 'gamma', None)}): it would not learn from n-step returns"
        )
