"""Train a Stable-Baselines3 agent on SoftLanding-v0 (PPO, SAC or TD3), CleanRL-style: one file, top to bottom.

::

    python -m agents.train --algo ppo                      # hyperparameters: agents/hyperparams/ppo.yml
    python -m agents.train --algo sac --total-timesteps 200000 --seed 1 --output-dir runs/sac1
    python -m agents.train --algo ppo --resume             # continue runs/ppo from its last checkpoint

The hyperparameter files are in rl-zoo3's format (top key ``SoftLanding-v0``), so the same file also
drives ``python -m rl_zoo3.train --algo ppo --env SoftLanding-v0 --gym-packages softland_env
--conf-file agents/hyperparams/ppo.yml``.

What a run writes under ``output_dir``:

- ``tb/``: TensorBoard logs (SB3's ``rollout/``, ``train/`` and our ``eval/`` scalars);
- ``checkpoints/``: ``rl_model_<steps>_steps.zip`` (+ replay buffer for off-policy algorithms,
  + VecNormalize statistics when used), what ``--resume`` continues from;
- ``best_model.zip``: the best model of the periodic evaluation on the harness's VALIDATION set
  (ranked by P(Vk <= 2 m/s), then by mean fuel), ``evaluations.jsonl``: every evaluation;
- ``final_model.zip``, ``config.yml`` (the hyperparameters used), ``run.json`` (command, seed,
  steps, wall time).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

import softland_env  # noqa: F401  (registers SoftLanding-v0)
from softland_env import ENV_ID

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ALGOS = ("ppo", "sac", "td3")
OFF_POLICY = ("sac", "td3")
#: Default number of validation scenarios per periodic evaluation (one batched harness run).
EVAL_EPISODES = 200
CHECKPOINT_PREFIX = "rl_model"
#: Train on softland_env.sb3_vec.SoftLandingVecEnv when importable (False: DummyVecEnv of gym.make).
NATIVE_VEC_ENV = True


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` ("ppo", "sac" or "td3")."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ValueError(f"algo must be one of {list(classes)}, got {algo!r}")
    return classes[algo]


# -- hyperparameters (rl-zoo3's YAML format) ------------------------------------------------------


def load_hyperparams(algo: str, config: str | Path | Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``SoftLanding-v0`` entry of an rl-zoo3 hyperparameter file (default ``hyperparams/<algo>.yml``).

    ``config`` may be a path to such a file or an already-parsed mapping (either the entry itself or
    a file's content with the ``SoftLanding-v0`` top key).
    """
    if config is None:
        config = HYPERPARAMS_DIR / f"{algo}.yml"
    if isinstance(config, Mapping):
        data: Any = dict(config)
    else:
        path = Path(config)
        if not path.is_file():
            raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
        data = yaml.safe_load(path.read_text())
    if isinstance(data, Mapping) and ENV_ID in data:
        data = data[ENV_ID]
    if not isinstance(data, Mapping):
        raise ValueError(f"hyperparameters must be a mapping (under the key {ENV_ID!r})")
    return dict(data)


def linear_schedule(initial: float) -> Callable[[float], float]:
    """rl-zoo3's ``lin_<value>``: decays linearly from ``initial`` to 0 over the run."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def make_callbacks(spec: Any) -> list[Any]:
    """Callbacks from rl-zoo3's ``callback`` entry: a dotted class name, or a list of names / {name: kwargs}."""
    import importlib

    if not spec:
        return []
    items = spec if isinstance(spec, list) else [spec]
    out = []
    for item in items:
        name, kwargs = (next(iter(item.items())) if isinstance(item, Mapping) else (item, {}))
        module, _, cls_name = str(name).rpartition(".")
        out.append(getattr(importlib.import_module(module), cls_name)(**(kwargs or {})))
    return out


def split_hyperparams(algo: str, hp: Mapping[str, Any]) -> dict[str, Any]:
    """Split rl-zoo3 hyperparameters into env settings and the algorithm's constructor kwargs."""
    from stable_baselines3.common.noise import NormalActionNoise

    hp = dict(hp)
    out: dict[str, Any] = {
        "n_envs": int(hp.pop("n_envs", 1)),
        "n_timesteps": int(float(hp.pop("n_timesteps", 1e6))),
        "policy": hp.pop("policy", "MlpPolicy"),
        "env_kwargs": dict(hp.pop("env_kwargs", None) or {}),
        "normalize": hp.pop("normalize", False),
    }
    out["callbacks"] = make_callbacks(hp.pop("callback", None))
    out["env_wrapper"] = hp.pop("env_wrapper", None)
    if out["env_wrapper"] is not None and not isinstance(out["env_wrapper"], str):
        raise ValueError("env_wrapper must be one dotted class name (e.g. agents.wrappers.StayLit)")
    for key in ("frame_stack", "vec_env_wrapper"):
        if hp.get(key):
            raise ValueError(f"hyperparameter {key!r} is not supported by agents.train")
        hp.pop(key, None)
    if isinstance(out["normalize"], str):  # rl-zoo3 allows "{'norm_obs': True, ...}"
        out["normalize"] = eval(out["normalize"], {"__builtins__": {}}, {"True": True, "False": False})
    policy_kwargs = hp.pop("policy_kwargs", None)
    if isinstance(policy_kwargs, str):  # rl-zoo3 writes it as Python source
        policy_kwargs = eval(policy_kwargs, {"__builtins__": {}}, {"dict": dict, "nn": torch.nn})
    if policy_kwargs:
        hp["policy_kwargs"] = policy_kwargs
    for key in ("learning_rate", "clip_range"):
        value = hp.get(key)
        if isinstance(value, str) and value.startswith("lin_"):
            hp[key] = linear_schedule(float(value[4:]))
        elif isinstance(value, str):
            hp[key] = float(value)
    noise_type = hp.pop("noise_type", None)
    noise_std = float(hp.pop("noise_std", 0.1))
    if noise_type == "normal":
        hp["action_noise"] = NormalActionNoise(np.zeros(1), noise_std * np.ones(1))
    elif noise_type is not None:
        raise ValueError(f"noise_type {noise_type!r} is not supported (only 'normal')")
    if algo in OFF_POLICY and isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    out["model_kwargs"] = hp
    return out


# -- environments ---------------------------------------------------------------------------------


def make_train_env(n_envs: int, seed: int, env_kwargs: Mapping[str, Any] | None = None,
                   env_wrapper: str | None = None):
    """The training VecEnv: the native batched SB3 VecEnv when it is there, else DummyVecEnv.

    Both report ``info["episode"]``, ``terminal_observation`` and ``is_success`` the SB3 way.
    Switching front end is this one function. ``env_wrapper``: dotted name of a gym wrapper
    (rl-zoo3's key); on the native VecEnv its VecEnv form (``agents.wrappers.VEC_FORMS``).
    """
    import importlib

    from agents.wrappers import VEC_FORMS

    env_kwargs = dict(env_kwargs or {})
    wrapper_class = None
    if env_wrapper is not None:
        module, _, name = env_wrapper.rpartition(".")
        wrapper_class = getattr(importlib.import_module(module), name)
    try:
        from softland_env.sb3_vec import SoftLandingVecEnv  # native: one compiled call per step
    except ImportError:
        SoftLandingVecEnv = None
    if SoftLandingVecEnv is not None and NATIVE_VEC_ENV and (
        env_wrapper is None or env_wrapper in VEC_FORMS
    ):
        venv = SoftLandingVecEnv(n_envs, seed=seed, **env_kwargs)
        return VEC_FORMS[env_wrapper](venv) if env_wrapper is not None else venv
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    return make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                        vec_env_cls=DummyVecEnv, wrapper_class=wrapper_class)


def wrap_normalize(env, normalize: bool | Mapping[str, Any], gamma: float):
    """Wrap in VecNormalize when the hyperparameters ask for it (rl-zoo3's ``normalize``)."""
    from stable_baselines3.common.vec_env import VecNormalize

    if not normalize:
        return env
    kwargs = dict(normalize) if isinstance(normalize, Mapping) else {}
    kwargs.setdefault("gamma", gamma)
    return VecNormalize(env, **kwargs)


# -- periodic evaluation on the harness's validation set ------------------------------------------


class InferencePolicy:
    """SB3's ``predict`` on raw observations of the plain env, for a model trained under wrappers.

    Applies the saved VecNormalize observation statistics (mean, variance, clip) as VecNormalize
    does at evaluation time, and the action transform of the training wrapper (``"stay_lit"``,
    see :mod:`agents.wrappers`), so that the harness can fly the model on the plain env.
    """

    def __init__(self, model: Any, obs_mean: np.ndarray | None = None,
                 obs_var: np.ndarray | None = None, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 action_transform: str | None = None) -> None:
        self.model = model
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self.obs_std = None if obs_var is None else np.sqrt(np.asarray(obs_var, np.float64) + epsilon)
        self.clip_obs = float(clip_obs)
        from agents.wrappers import TRANSFORMS

        if action_transform is not None and action_transform not in TRANSFORMS:
            raise ValueError(f"unknown action transform {action_transform!r}; "
                             f"known: {sorted(TRANSFORMS)}")
        self.action_transform = action_transform

    @classmethod
    def from_model(cls, model: Any, venv: Any = None) -> "InferencePolicy":
        """From a model and (optionally) its VecNormalize (only its statistics are used)."""
        kwargs: dict[str, Any] = {"action_transform": getattr(model, "action_transform", None)}
        if venv is not None and getattr(venv, "norm_obs", False):
            kwargs.update(obs_mean=venv.obs_rms.mean, obs_var=venv.obs_rms.var,
                          clip_obs=venv.clip_obs, epsilon=venv.epsilon)
        return cls(model, **kwargs)

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        if self.obs_mean is None:
            return np.asarray(observation, dtype=np.float32)
        obs = (np.asarray(observation, dtype=np.float64) - self.obs_mean) / self.obs_std
        return np.clip(obs, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        actions, state = self.model.predict(self.normalize(observation), state=state,
                                            episode_start=episode_start,
                                            deterministic=deterministic)
        if self.action_transform is not None:
            from agents.wrappers import TRANSFORMS

            actions = TRANSFORMS[self.action_transform](observation, actions)
        return actions, state


def eval_policy(model: Any) -> Any:
    """What the harness flies: the model, or :class:`InferencePolicy` around it when it was
    trained under VecNormalize or an action wrapper."""
    venv = model.get_vec_normalize_env() if hasattr(model, "get_vec_normalize_env") else None
    if (venv is not None and venv.norm_obs) or getattr(model, "action_transform", None):
        return InferencePolicy.from_model(model, venv)
    return model


def rank_key(summary: Mapping[str, Any]) -> tuple[float, float]:
    """Larger is better: P(Vk <= 2 m/s) first, then less fuel (relative to the fuel bound).

    While no landing is soft, the tie is broken by the mean landing speed instead (less fuel
    would otherwise favour the engine never lit).
    """
    p2 = float(summary["p_soft_2"])
    if p2 > 0:
        return (p2, -float(summary.get("fuel_bound_ratio", summary["fuel_mean"])))
    mean = float(summary["mean"]) if math.isfinite(summary["mean"]) else 1e6
    return (p2, -1e3 - mean)


def harness_eval_callback(
    output_dir: Path,
    eval_freq: int,
    n_episodes: int = EVAL_EPISODES,
    env_kwargs: Mapping[str, Any] | None = None,
    verbose: int = 1,
):
    """An SB3 callback scoring the model on ``n_episodes`` VALIDATION scenarios every ``eval_freq`` steps.

    Keeps ``best_model.zip`` (ranked by :func:`rank_key`) and appends to ``evaluations.jsonl``.
    Built in a function so that SB3 is imported only when training.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    from baselines.programme import fuel_bound
    from softland_env.config import StageParameters
    from softland_env.harness import evaluate, make_scenarios

    # Scored at the study's dispersion, whatever the training dispersion: that is what the
    # leaderboard asks; only the stage-independent settings of the env are carried over.
    eval_env_kwargs = {k: v for k, v in dict(env_kwargs or {}).items()
                       if k in ("fuel_penalty", "soft_landing_bonus", "bonus_speed_scale",
                                "impact_penalty", "max_time", "max_ignitions")}
    scenarios = make_scenarios(n_episodes, split="validation")
    bound, _ = fuel_bound(StageParameters(), scenarios)

    class _HarnessEval(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose)
            self.best: tuple[float, float] | None = None
            self.last_eval = 0

        def _init_callback(self) -> None:
            self.last_eval = self.num_timesteps  # resumed runs: next evaluation eval_freq later
            best_file = output_dir / "best.json"
            if best_file.is_file():  # resumed run: keep the best so far
                self.best = tuple(json.loads(best_file.read_text())["rank"])

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last_eval >= eval_freq:
                self.last_eval = self.num_timesteps
                self.run_eval()
            return True

        def _on_training_end(self) -> None:
            if self.num_timesteps > self.last_eval:
                self.run_eval()

        def run_eval(self) -> None:
            t0 = time.perf_counter()
            res = evaluate(eval_policy(self.model), scenarios, fuel_bound=bound,
                           env_kwargs=eval_env_kwargs)
            s = res.summary
            for key in ("p_soft_2", "p_soft_6", "mean", "fuel_mean", "fuel_bound_ratio", "return_mean"):
                self.logger.record(f"eval/{key}", float(s[key]))
            key = rank_key(s)
            record = {"timesteps": int(self.num_timesteps), "p_soft_2": s["p_soft_2"],
                      "p_soft_6": s["p_soft_6"], "mean": s["mean"], "fuel_mean": s["fuel_mean"],
                      "fuel_bound_ratio": s["fuel_bound_ratio"], "return_mean": s["return_mean"],
                      "landed": s["landed"], "seconds": time.perf_counter() - t0}
            with open(output_dir / "evaluations.jsonl", "a") as f:
                f.write(json.dumps(record) + "\n")
            improved = self.best is None or key > self.best
            if improved:
                self.best = key
                self.model.save(output_dir / "best_model.zip")
                venv = self.model.get_vec_normalize_env()
                if venv is not None:
                    venv.save(str(output_dir / "best_vecnormalize.pkl"))
                (output_dir / "best.json").write_text(json.dumps({**record, "rank": list(key)}, indent=2))
            if self.verbose:
                print(f"[eval {self.num_timesteps:>9d}] p_soft_2={s['p_soft_2']:.3f} "
                      f"p_soft_6={s['p_soft_6']:.3f} mean Vk={s['mean']:.2f} m/s "
                      f"fuel={s['fuel_mean']:.0f} kg ratio={s['fuel_bound_ratio']:.4f}"
                      f"{' *best*' if improved else ''}", flush=True)

    return _HarnessEval()


# -- checkpoints and resume -----------------------------------------------------------------------


def last_checkpoint(checkpoint_dir: Path) -> tuple[Path, int] | None:
    """The newest ``rl_model_<steps>_steps.zip`` under ``checkpoint_dir`` and its step count."""
    found = []
    for path in checkpoint_dir.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        middle = path.stem[len(CHECKPOINT_PREFIX) + 1 : -len("_steps")]
        if middle.isdigit():
            found.append((int(middle), path))
    # SB3 writes checkpoints in place: one interrupted mid-save is a truncated zip; skip those
    for steps, path in sorted(found, reverse=True):
        if _complete_zip(path):
            return path, steps
    return None


def _complete_zip(path: Path) -> bool:
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            return "data" in zf.namelist() and zf.testzip() is None
    except (zipfile.BadZipFile, OSError):
        return False


# -- training -------------------------------------------------------------------------------------


def train(
    algo: str,
    *,
    config: str | Path | Mapping[str, Any] | None = None,
    total_timesteps: int | None = None,
    seed: int = 0,
    n_envs: int | None = None,
    output_dir: str | Path | None = None,
    resume: bool = False,
    eval_freq: int = 25_000,
    eval_episodes: int = EVAL_EPISODES,
    checkpoint_freq: int = 50_000,
    progress_bar: bool = True,
    verbose: int = 0,
) -> Path:
    """Train ``algo`` on SoftLanding-v0; returns the path of the final model (``final_model.zip``).

    Parameters
    ----------
    algo: "ppo", "sac" or "td3".
    config: rl-zoo3 hyperparameter file or mapping; default ``agents/hyperparams/<algo>.yml``.
    total_timesteps: env steps (all envs together); default the file's ``n_timesteps``.
    seed: seed of the model and of the training envs.
    n_envs: parallel training envs; default the file's ``n_envs``.
    output_dir: where everything goes (default ``runs/<algo>``).
    resume: continue from the newest checkpoint in ``output_dir/checkpoints`` up to the same
        ``total_timesteps`` (replay buffer and VecNormalize statistics restored too).
    eval_freq: env steps between evaluations on ``eval_episodes`` validation scenarios (0: none).
    checkpoint_freq: env steps between checkpoints (0: none).
    """
    torch.set_num_threads(1)  # measured: 2 threads on this 2-core box are 6-95x slower
    algo = algo.lower()
    cls = algo_class(algo)
    output_dir = Path(output_dir if output_dir is not None else f"runs/{algo}")
    output_dir.mkdir(parents=True, exist_ok=True)
    hp = load_hyperparams(algo, config)
    settings = split_hyperparams(algo, hp)
    n_envs = int(n_envs if n_envs is not None else settings["n_envs"])
    total = int(total_timesteps if total_timesteps is not None else settings["n_timesteps"])
    model_kwargs = settings["model_kwargs"]
    checkpoint_dir = output_dir / "checkpoints"

    # 1. environments
    env = make_train_env(n_envs, seed, settings["env_kwargs"], settings["env_wrapper"])
    gamma = float(model_kwargs.get("gamma", 0.99))

    # 2. model: fresh, or the newest checkpoint
    ckpt = last_checkpoint(checkpoint_dir) if resume else None
    if resume and ckpt is None:
        print(f"--resume: no checkpoint under {checkpoint_dir}, starting afresh", file=sys.stderr)
    if ckpt is not None:
        path, steps = ckpt
        vecnorm = checkpoint_dir / f"{CHECKPOINT_PREFIX}_vecnormalize_{steps}_steps.pkl"
        if settings["normalize"]:
            from stable_baselines3.common.vec_env import VecNormalize

            env = VecNormalize.load(str(vecnorm), env)
        model = cls.load(path, env=env, tensorboard_log=str(output_dir / "tb"), seed=seed)
        buffer = checkpoint_dir / f"{CHECKPOINT_PREFIX}_replay_buffer_{steps}_steps.pkl"
        if algo in OFF_POLICY and buffer.is_file():
            model.load_replay_buffer(buffer)
        print(f"resuming from {path} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        env = wrap_normalize(env, settings["normalize"], gamma)
        model = cls(settings["policy"], env, seed=seed, verbose=verbose,
                    tensorboard_log=str(output_dir / "tb"), **model_kwargs)
        # saved in the zip's data: agents.load applies the same action transform at inference
        from agents.wrappers import ACTION_TRANSFORMS

        model.action_transform = ACTION_TRANSFORMS.get(settings["env_wrapper"])
        (output_dir / "evaluations.jsonl").unlink(missing_ok=True)
        (output_dir / "best.json").unlink(missing_ok=True)
    (output_dir / "config.yml").write_text(yaml.safe_dump({ENV_ID: {**hp, "n_envs": n_envs,
                                                                    "n_timesteps": total}}))

    # 3. callbacks: checkpoints, validation evaluation
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    callbacks = list(settings["callbacks"])
    if checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(
            save_freq=max(checkpoint_freq // n_envs, 1), save_path=str(checkpoint_dir),
            name_prefix=CHECKPOINT_PREFIX, save_replay_buffer=algo in OFF_POLICY,
            save_vecnormalize=bool(settings["normalize"]),
        ))
    if eval_freq > 0:
        callbacks.append(harness_eval_callback(output_dir, eval_freq, eval_episodes,
                                             settings["env_kwargs"], verbose=1))

    # 4. learn
    remaining = total - model.num_timesteps
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks),
                    progress_bar=progress_bar, reset_num_timesteps=ckpt is None,
                    tb_log_name=algo)
    wall = time.perf_counter() - t0

    # 5. save
    final = output_dir / "final_model.zip"
    model.save(final)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        venv.save(str(output_dir / "vecnormalize.pkl"))
    run_file = output_dir / "run.json"
    previous = json.loads(run_file.read_text()) if (ckpt is not None and run_file.is_file()) else {}
    run = {
        "algo": algo, "seed": seed, "n_envs": n_envs, "total_timesteps": total,
        "num_timesteps": int(model.num_timesteps),
        "wall_time_s": float(previous.get("wall_time_s", 0.0)) + wall,
        "resumed": ckpt is not None or bool(previous.get("resumed", False)),
        "argv": sys.argv, "torch_threads": torch.get_num_threads(),
    }
    run_file.write_text(json.dumps(run, indent=2))
    env.close()
    return final


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m agents.train --algo ppo ...`` (also ``softland train ...``)."""
    parser = argparse.ArgumentParser(prog="softland train", description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=ALGOS, default="ppo")
    parser.add_argument("--total-timesteps", type=int, default=None,
                        help="env steps, all envs together (default: the file's n_timesteps)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=None)
    parser.add_argument("--output-dir", default=None, help="default runs/<algo>")
    parser.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    parser.add_argument("--config", default=None,
                        help="rl-zoo3 YAML (default agents/hyperparams/<algo>.yml)")
    parser.add_argument("--eval-freq", type=int, default=25_000,
                        help="env steps between validation evaluations (0: none)")
    parser.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES)
    parser.add_argument("--checkpoint-freq", type=int, default=50_000)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--verbose", type=int, default=0)
    args = parser.parse_args(argv)
    final = train(
        args.algo, config=args.config, total_timesteps=args.total_timesteps, seed=args.seed,
        n_envs=args.n_envs, output_dir=args.output_dir, resume=args.resume,
        eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq, progress_bar=not args.no_progress,
        verbose=args.verbose,
    )
    print(final)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
