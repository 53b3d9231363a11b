"""Action wrappers used in training (rl-zoo3's ``env_wrapper`` key) and replayed at inference.

``StayLit``: once the engine is lit, a command ``a <= 0`` means minimum throttle (60 %) instead of
a shutdown for good. Why: with per-step Gaussian exploration a lit engine is shut down within a few
cycles (the noise crosses 0), so the agent never sees a complete burn and learns "ignite at once"
or "never burn". The stage still shuts its engine down itself at zero speed. The transform is a
function of the observation alone (the throttle's observation, slot 3 of the vertical family's,
7 of the planar's, is > 0 exactly while the engine burns; only the engine command ``a[0]`` is
changed), so the trained policy is flown on the plain env by applying :func:`stay_lit` to its
actions (``agents.load`` does that for models trained with it).

``LitThrottle``: as ``StayLit``, and once lit the whole command range [-1, 1] maps onto the
throttle range (60 % at -1, 100 % at +1). Why: under ``StayLit`` a policy whose mean sits below 0
(as it must before ignition) holds the throttle at exactly 60 % and gets no gradient to modulate
it; here every command moves the throttle.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

#: Smallest positive command: engine lit at minimum flow (195 kg/s).
MIN_LIT = 1e-6


def _slots(width: int) -> tuple[int, int]:
    """The throttle's and the ignitions' observation slots of the family whose observation has
    ``width`` entries (the vertical family's 3 and 5, the planar family's 7 and 10)."""
    from softland_env import FAMILIES

    for family in FAMILIES.values():
        slots = family.observation_slots
        if family.n_obs == width and "throttle" in slots and "ignitions_left" in slots:
            return slots["throttle"], slots["ignitions_left"]
    raise ValueError(f"no env family has an observation of {width} entries with a throttle")


def stay_lit(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Actions ``a <= 0`` raised to the minimum lit command where the engine burns (obs[3] > 0)."""
    obs = np.asarray(obs).reshape(-1, np.shape(obs)[-1])
    acts = np.array(actions, dtype=np.float32).reshape(obs.shape[0], -1)
    lit = obs[:, _slots(obs.shape[1])[0]] > 0
    acts[lit, 0] = np.maximum(acts[lit, 0], MIN_LIT)
    return acts.reshape(np.shape(actions))


def lit_throttle(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Where the engine burns (obs[3] > 0), map the command [-1, 1] onto the lit range (0, 1]."""
    obs = np.asarray(obs).reshape(-1, np.shape(obs)[-1])
    acts = np.array(actions, dtype=np.float32).reshape(obs.shape[0], -1)
    lit = obs[:, _slots(obs.shape[1])[0]] > 0
    acts[lit, 0] = np.maximum(0.5 * (np.clip(acts[lit, 0], -1.0, 1.0) + 1.0), MIN_LIT)
    return acts.reshape(np.shape(actions))


def started_throttle(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """As :func:`lit_throttle`, keyed on the ignition having been commanded (observation 5, the
    ignitions left, below 1) instead of on the flow: with an ignition delay
    (``SoftLandingHard-v0``) the flow reads 0 for the delay's cycles after the command, and a
    command ``a <= 0`` then would abort the ignition."""
    obs = np.asarray(obs).reshape(-1, np.shape(obs)[-1])
    acts = np.array(actions, dtype=np.float32).reshape(obs.shape[0], -1)
    started = _started(obs)
    acts[started, 0] = np.maximum(0.5 * (np.clip(acts[started, 0], -1.0, 1.0) + 1.0), MIN_LIT)
    return acts.reshape(np.shape(actions))


def _started(obs: np.ndarray) -> np.ndarray:
    throttle, ignitions = _slots(obs.shape[1])
    return (obs[:, ignitions] < 1.0 - 1e-6) | (obs[:, throttle] > 0)


def policy_action(obs: np.ndarray, env_actions: np.ndarray, transform: str | None) -> np.ndarray:
    """The policy output that ``transform`` turns into ``env_actions``: the label an imitation
    fit needs (:mod:`agents.bc`). The inverse of :func:`stay_lit` (identity) and of
    :func:`lit_throttle` and :func:`started_throttle` (``2 a - 1`` where they map: the throttle
    floor is -1)."""
    obs = np.asarray(obs).reshape(-1, np.shape(obs)[-1])
    acts = np.array(env_actions, dtype=np.float32).reshape(obs.shape[0], -1)
    if transform in (None, "stay_lit"):
        return acts.reshape(np.shape(env_actions))
    if transform not in ("lit_throttle", "started_throttle"):
        raise ValueError(f"unknown action transform {transform!r}; known: {sorted(TRANSFORMS)}")
    lit = obs[:, _slots(obs.shape[1])[0]] > 0 if transform == "lit_throttle" else _started(obs)
    acts[lit, 0] = np.clip(2.0 * acts[lit, 0] - 1.0, -1.0, 1.0)
    return acts.reshape(np.shape(env_actions))


class StayLit(gym.Wrapper):
    """Single-env form of :func:`stay_lit` (for rl-zoo3 / ``make_vec_env``)."""

    transform = staticmethod(stay_lit)

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        action = self.transform(self._obs[None], np.asarray(action, dtype=np.float32)[None])[0]
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._obs = obs
        return obs, reward, terminated, truncated, info


class LitThrottle(StayLit):
    """Single-env form of :func:`lit_throttle`."""

    transform = staticmethod(lit_throttle)


class VecStayLit(VecEnvWrapper):
    """VecEnv form of :func:`stay_lit` (same-step autoreset: the stored obs is the next step's)."""

    transform = staticmethod(stay_lit)

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.transform(self._obs, actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        return obs, rewards, dones, infos


class VecLitThrottle(VecStayLit):
    """VecEnv form of :func:`lit_throttle`."""

    transform = staticmethod(lit_throttle)


class StartedThrottle(StayLit):
    """Single-env form of :func:`started_throttle`."""

    transform = staticmethod(started_throttle)


class VecStartedThrottle(VecStayLit):
    """VecEnv form of :func:`started_throttle`."""

    transform = staticmethod(started_throttle)


#: dotted name of a gym wrapper -> its VecEnv form, for the native training VecEnv.
VEC_FORMS = {
    "agents.wrappers.StayLit": VecStayLit,
    "agents.wrappers.LitThrottle": VecLitThrottle,
    "agents.wrappers.StartedThrottle": VecStartedThrottle,
}
#: dotted name of a gym wrapper -> its action transform at inference.
ACTION_TRANSFORMS = {
    "agents.wrappers.StayLit": "stay_lit",
    "agents.wrappers.LitThrottle": "lit_throttle",
    "agents.wrappers.StartedThrottle": "started_throttle",
}
#: action transform name -> function of (observations, actions)
TRANSFORMS = {
    "stay_lit": stay_lit,
    "lit_throttle": lit_throttle,
    "started_throttle": started_throttle,
}
