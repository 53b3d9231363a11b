"""The training environments of :mod:`agents.train` and :mod:`agents.bc`: the batched VecEnv
(or DummyVecEnv), the action wrapper's VecEnv form, frame stacking and VecNormalize."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from agents.config import import_dotted
from agents.wrappers import VEC_FORMS
from softland_env import ENV_ID

#: Train on softland_env.sb3_vec.SoftLandingVecEnv when importable (False: DummyVecEnv of gym.make).
NATIVE_VEC_ENV = True


def make_train_env(
    n_envs: int,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    env_wrapper: str | None = None,
    frame_stack: int = 1,
    env_id: str = ENV_ID,
):
    """The training VecEnv of ``env_id``: the native batched SB3 VecEnv when it is there, else
    DummyVecEnv, then SB3's VecFrameStack when ``frame_stack > 1``.

    Both report ``info["episode"]``, ``terminal_observation`` and ``is_success`` the SB3 way.
    Switching front end is this one function. ``env_wrapper``: dotted name of a gym wrapper
    (rl-zoo3's key); on the native VecEnv its VecEnv form (``agents.wrappers.VEC_FORMS``). The
    stack sits outside the wrapper: the action transform reads the env's own observation.
    """
    venv = _train_vec_env(n_envs, seed, dict(env_kwargs or {}), env_wrapper, env_id)
    if frame_stack > 1:
        from stable_baselines3.common.vec_env import VecFrameStack

        venv = VecFrameStack(venv, frame_stack)
    return venv


def _train_vec_env(
    n_envs: int, seed: int, env_kwargs: dict[str, Any], env_wrapper: str | None, env_id: str
):
    from softland_env import env_params

    params = env_params(env_id)
    wrapper_class = import_dotted(env_wrapper, "env_wrapper") if env_wrapper is not None else None
    try:
        from softland_env.sb3_vec import SoftLandingVecEnv  # native: one compiled call per step
    except ImportError:
        SoftLandingVecEnv = None
    if (
        SoftLandingVecEnv is not None
        and NATIVE_VEC_ENV
        and (env_wrapper is None or env_wrapper in VEC_FORMS)
    ):
        venv = SoftLandingVecEnv(n_envs, seed=seed, params=params, **env_kwargs)
        return VEC_FORMS[env_wrapper](venv) if env_wrapper is not None else venv
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    return make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        vec_env_cls=DummyVecEnv,
        wrapper_class=wrapper_class,
    )


def wrap_normalize(env, normalize: bool, normalize_kwargs: Mapping[str, Any], gamma: float):
    """Wrap in VecNormalize when the hyperparameters ask for it (rl-zoo3's ``normalize``)."""
    from stable_baselines3.common.vec_env import VecNormalize

    if not normalize:
        return env
    kwargs = dict(normalize_kwargs)
    kwargs.setdefault("gamma", gamma)
    return VecNormalize(env, **kwargs)
