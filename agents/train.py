"""Train an SB3 agent on SoftLanding-v0 (PPO, SAC or TD3), CleanRL-style: one file, top to bottom.

::

    python -m agents.train --algo ppo           # hyperparameters: agents/hyperparams/ppo.yml
    python -m agents.train --algo sac --total-timesteps 200000 --seed 1 --output-dir runs/sac1
    python -m agents.train --algo ppo --resume  # continue runs/ppo from its last checkpoint
    softland train --algo ppo ...               # the same, through the project CLI

    from agents.train import TrainArgs, train   # the same, from Python
    train(TrainArgs(algo="ppo", total_timesteps=100_000))

The arguments are one dataclass, :class:`TrainArgs`; the command line is generated from its fields
(:mod:`agents.dataclass_cli`). The hyperparameter files are in rl-zoo3's format (top key
``SoftLanding-v0``; read as data by :mod:`agents.config`), so the same file also drives
``python -m rl_zoo3.train --algo ppo --env SoftLanding-v0 --gym-packages softland_env
--conf-file agents/hyperparams/ppo.yml``.

What a run writes under ``output_dir``:

- ``tb/``: TensorBoard logs (SB3's ``rollout/``, ``train/`` and our ``eval/`` scalars);
- ``checkpoints/``: ``rl_model_<steps>_steps.zip`` (+ replay buffer for off-policy algorithms,
  + VecNormalize statistics when used), what ``--resume`` continues from;
- ``best_model.zip``: the best model of the periodic evaluation on the harness's VALIDATION set
  (ranked by :func:`softland_env.scoring.rank_key`, the project's one ranking rule),
  ``best.json``, ``evaluations.jsonl``: every evaluation;
- ``final_model.zip``, ``config.yml`` (the hyperparameters used), ``run.json`` (command, seed,
  steps, wall time).

Every zip records the action transform of the training wrapper (``agents.policy``), so
``agents.load`` flies it on the plain env.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
import yaml

import softland_env  # noqa: F401  (registers SoftLanding-v0)
from agents.config import OFF_POLICY, import_dotted, load_hyperparams, split_hyperparams
from agents.dataclass_cli import arg, parse
from agents.policy import InferencePolicy, algo_class, record_action_transform
from agents.wrappers import ACTION_TRANSFORMS, VEC_FORMS
from softland_env import ENV_ID
from softland_env.params import EnvParams
from softland_env.scoring import rank_key

ALGOS = ("ppo", "sac", "td3")
#: Default number of validation scenarios per periodic evaluation (one batched harness run).
EVAL_EPISODES = 200
CHECKPOINT_PREFIX = "rl_model"
#: Train on softland_env.sb3_vec.SoftLandingVecEnv when importable (False: DummyVecEnv of gym.make).
NATIVE_VEC_ENV = True
#: Settings of the training env carried over to the validation evaluation. Scored at the study's
#: stage and dispersion, whatever the training env's (that is what the leaderboard asks): only the
#: episode rules and reward weights are carried over.
EVAL_CARRIED_SETTINGS = (
    "fuel_penalty",
    "soft_landing_bonus",
    "bonus_speed_scale",
    "impact_penalty",
    "max_time",
    "max_ignitions",
)
assert set(EVAL_CARRIED_SETTINGS) <= set(EnvParams.field_names()), "EnvParams renamed a setting"


# -- 1. arguments: one dataclass, also the command line --------------------------------------------


@dataclass
class TrainArgs:
    """Everything a training run takes; each field is also a ``softland train`` option."""

    algo: str = arg("ppo", "algorithm", choices=ALGOS)
    config: str | Path | Mapping[str, Any] | None = arg(
        None, "rl-zoo3 YAML file, or (Python) a mapping; default agents/hyperparams/<algo>.yml"
    )
    total_timesteps: int | None = arg(
        None, "env steps, all envs together; default the file's n_timesteps"
    )
    seed: int = arg(0, "seed of the model and of the training envs")
    n_envs: int | None = arg(None, "parallel training envs; default the file's n_envs")
    output_dir: str | Path | None = arg(None, "where everything goes; default runs/<algo>")
    resume: bool = arg(
        False,
        "continue from the newest checkpoint in output_dir/checkpoints up "
        "to the same total (replay buffer and VecNormalize restored too)",
    )
    eval_freq: int = arg(25_000, "env steps between evaluations on the validation set (0: none)")
    eval_episodes: int = arg(EVAL_EPISODES, "validation scenarios per evaluation")
    checkpoint_freq: int = arg(50_000, "env steps between checkpoints (0: none)")
    progress: bool = arg(True, "show a progress bar")
    verbose: int = arg(0, "SB3 verbosity (0, 1, 2)")

    def __post_init__(self) -> None:
        self.algo = str(self.algo).lower()
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        for name, low in (
            ("total_timesteps", 1),
            ("n_envs", 1),
            ("eval_freq", 0),
            ("eval_episodes", 1),
            ("checkpoint_freq", 0),
            ("seed", 0),
        ):
            value = getattr(self, name)
            if value is None and name in ("total_timesteps", "n_envs"):
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")

    @property
    def run_dir(self) -> Path:
        return Path(self.output_dir if self.output_dir is not None else f"runs/{self.algo}")


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    """The command line (``python -m agents.train ...``, ``softland train ...``) as
    :class:`TrainArgs`."""
    return parse(TrainArgs, argv, prog="softland train", description=__doc__.splitlines()[0])


# -- 2. environments -------------------------------------------------------------------------------


def make_train_env(
    n_envs: int,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    env_wrapper: str | None = None,
):
    """The training VecEnv: the native batched SB3 VecEnv when it is there, else DummyVecEnv.

    Both report ``info["episode"]``, ``terminal_observation`` and ``is_success`` the SB3 way.
    Switching front end is this one function. ``env_wrapper``: dotted name of a gym wrapper
    (rl-zoo3's key); on the native VecEnv its VecEnv form (``agents.wrappers.VEC_FORMS``).
    """
    env_kwargs = dict(env_kwargs or {})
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
        venv = SoftLandingVecEnv(n_envs, seed=seed, **env_kwargs)
        return VEC_FORMS[env_wrapper](venv) if env_wrapper is not None else venv
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    return make_vec_env(
        ENV_ID,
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


# -- 3. saving: every zip records its action transform ---------------------------------------------


def save_model(model: Any, path: Path, action_transform: str | None) -> None:
    """``model.save(path)`` plus the action transform recorded in the zip (:mod:`agents.policy`)."""
    model.save(path)
    record_action_transform(path, action_transform)


def eval_policy(model: Any, action_transform: str | None) -> InferencePolicy:
    """What the harness flies: the model under its VecNormalize statistics and action transform."""
    venv = model.get_vec_normalize_env() if hasattr(model, "get_vec_normalize_env") else None
    return InferencePolicy.from_model(model, venv, action_transform)


def checkpoint_callback(action_transform: str | None, **kwargs: Any):
    """SB3's CheckpointCallback, recording the action transform in each checkpoint zip."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    class _Checkpoints(CheckpointCallback):
        def _on_step(self) -> bool:
            go_on = super()._on_step()
            if self.n_calls % self.save_freq == 0:
                record_action_transform(self._checkpoint_path(extension="zip"), action_transform)
            return go_on

    return _Checkpoints(**kwargs)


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


# -- 4. periodic evaluation on the harness's validation set ----------------------------------------


def harness_eval_callback(
    output_dir: Path,
    eval_freq: int,
    n_episodes: int = EVAL_EPISODES,
    env_kwargs: Mapping[str, Any] | None = None,
    action_transform: str | None = None,
    verbose: int = 1,
):
    """An SB3 callback scoring the model on ``n_episodes`` VALIDATION scenarios every ``eval_freq``
    steps.

    Keeps ``best_model.zip``: the first evaluation with the lowest
    :func:`softland_env.scoring.rank_key` of its summary (ascending = best first), and appends
    every evaluation to ``evaluations.jsonl``. Built in a function so that SB3 is imported only
    when training.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    from softland_env.bound import fuel_bound
    from softland_env.harness import evaluate, make_scenarios

    eval_env_kwargs = {
        k: v for k, v in dict(env_kwargs or {}).items() if k in EVAL_CARRIED_SETTINGS
    }
    scenarios = make_scenarios(n_episodes, split="validation")
    bound, _ = fuel_bound(EnvParams(), scenarios)

    class _HarnessEval(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose)
            self.best: tuple | None = None
            self.last_eval = 0

        def _init_callback(self) -> None:
            self.last_eval = self.num_timesteps  # resumed runs: next evaluation eval_freq later
            best_file = output_dir / "best.json"
            if best_file.is_file():  # resumed run: keep the best so far (its key recomputed)
                self.best = rank_key(json.loads(best_file.read_text()))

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
            res = evaluate(
                eval_policy(self.model, action_transform),
                scenarios,
                fuel_bound=bound,
                env_kwargs=eval_env_kwargs,
            )
            s = res.summary
            for key in (
                "p_soft_2",
                "p_soft_6",
                "mean",
                "fuel_mean",
                "fuel_bound_ratio",
                "return_mean",
            ):
                self.logger.record(f"eval/{key}", float(s[key]))
            key = rank_key(s)
            record = {
                "timesteps": int(self.num_timesteps),
                "p_soft_2": s["p_soft_2"],
                "p_soft_6": s["p_soft_6"],
                "mean": s["mean"],
                "fuel_mean": s["fuel_mean"],
                "fuel_bound_ratio": s["fuel_bound_ratio"],
                "return_mean": s["return_mean"],
                "landed": s["landed"],
                "seconds": time.perf_counter() - t0,
            }
            with open(output_dir / "evaluations.jsonl", "a") as f:
                f.write(json.dumps(record) + "\n")
            improved = self.best is None or key < self.best
            if improved:
                self.best = key
                save_model(self.model, output_dir / "best_model.zip", action_transform)
                venv = self.model.get_vec_normalize_env()
                if venv is not None:
                    venv.save(str(output_dir / "best_vecnormalize.pkl"))
                (output_dir / "best.json").write_text(
                    json.dumps({**record, "rank": list(key)}, indent=2)
                )
            if self.verbose:
                print(
                    f"[eval {self.num_timesteps:>9d}] p_soft_2={s['p_soft_2']:.3f} "
                    f"p_soft_6={s['p_soft_6']:.3f} mean Vk={s['mean']:.2f} m/s "
                    f"fuel={s['fuel_mean']:.0f} kg ratio={s['fuel_bound_ratio']:.4f}"
                    f"{' *best*' if improved else ''}",
                    flush=True,
                )

    return _HarnessEval()


# -- 5. the run ------------------------------------------------------------------------------------


def train(args: TrainArgs, extra_callbacks: Sequence[Any] = ()) -> Path:
    """Train as ``args`` says; returns the path of the final model (``final_model.zip``).

    ``extra_callbacks``: SB3 callbacks run after the file's, the checkpoints and the validation
    evaluation (Python only; ``softland.sweeps`` reports intermediate scores to Ray Tune so).
    """
    torch.set_num_threads(1)  # measured: 2 threads on this 2-core box are 6-95x slower
    algo, seed = args.algo, args.seed
    cls = algo_class(algo)
    output_dir = args.run_dir
    output_dir.mkdir(parents=True, exist_ok=True)
    hp = load_hyperparams(algo, args.config)
    settings = split_hyperparams(algo, hp)
    n_envs = int(args.n_envs if args.n_envs is not None else settings["n_envs"])
    total = int(
        args.total_timesteps if args.total_timesteps is not None else settings["n_timesteps"]
    )
    model_kwargs = settings["model_kwargs"]
    checkpoint_dir = output_dir / "checkpoints"
    # the wrapper of the training env; its action transform is replayed at inference
    action_transform = ACTION_TRANSFORMS.get(settings["env_wrapper"])

    # 5.1 environments
    env = make_train_env(n_envs, seed, settings["env_kwargs"], settings["env_wrapper"])
    gamma = float(model_kwargs.get("gamma", 0.99))

    # 5.2 model: fresh, or the newest checkpoint
    ckpt = last_checkpoint(checkpoint_dir) if args.resume else None
    if args.resume and ckpt is None:
        print(f"--resume: no checkpoint under {checkpoint_dir}, starting afresh", file=sys.stderr)
    if ckpt is not None:
        path, steps = ckpt
        vecnorm = checkpoint_dir / f"{CHECKPOINT_PREFIX}_vecnormalize_{steps}_steps.pkl"
        if settings["normalize"]:
            from stable_baselines3.common.vec_env import VecNormalize

            env = VecNormalize.load(str(vecnorm), env)
        model = cls.load(path, env=env, tensorboard_log=str(output_dir / "tb"), seed=seed)
        model.__dict__.pop("action_transform", None)  # SB3 copies the zip's record onto the model
        buffer = checkpoint_dir / f"{CHECKPOINT_PREFIX}_replay_buffer_{steps}_steps.pkl"
        if algo in OFF_POLICY and buffer.is_file():
            model.load_replay_buffer(buffer)
        print(f"resuming from {path} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        env = wrap_normalize(env, settings["normalize"], settings["normalize_kwargs"], gamma)
        model = cls(
            settings["policy"],
            env,
            seed=seed,
            verbose=args.verbose,
            tensorboard_log=str(output_dir / "tb"),
            **model_kwargs,
        )
        (output_dir / "evaluations.jsonl").unlink(missing_ok=True)
        (output_dir / "best.json").unlink(missing_ok=True)
    (output_dir / "config.yml").write_text(
        yaml.safe_dump({ENV_ID: {**hp, "n_envs": n_envs, "n_timesteps": total}})
    )

    # 5.3 callbacks: the file's, checkpoints, validation evaluation
    from stable_baselines3.common.callbacks import CallbackList

    callbacks = list(settings["callbacks"])
    if args.checkpoint_freq > 0:
        callbacks.append(
            checkpoint_callback(
                action_transform,
                save_freq=max(args.checkpoint_freq // n_envs, 1),
                save_path=str(checkpoint_dir),
                name_prefix=CHECKPOINT_PREFIX,
                save_replay_buffer=algo in OFF_POLICY,
                save_vecnormalize=bool(settings["normalize"]),
            )
        )
    if args.eval_freq > 0:
        callbacks.append(
            harness_eval_callback(
                output_dir,
                args.eval_freq,
                args.eval_episodes,
                settings["env_kwargs"],
                action_transform,
                verbose=1,
            )
        )

    callbacks.extend(extra_callbacks)

    # 5.4 learn
    remaining = total - model.num_timesteps
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=CallbackList(callbacks),
            progress_bar=args.progress,
            reset_num_timesteps=ckpt is None,
            tb_log_name=algo,
        )
    wall = time.perf_counter() - t0

    # 5.5 save
    final = output_dir / "final_model.zip"
    save_model(model, final, action_transform)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        venv.save(str(output_dir / "vecnormalize.pkl"))
    run_file = output_dir / "run.json"
    previous = json.loads(run_file.read_text()) if (ckpt is not None and run_file.is_file()) else {}
    run = {
        "algo": algo,
        "seed": seed,
        "n_envs": n_envs,
        "total_timesteps": total,
        "num_timesteps": int(model.num_timesteps),
        "wall_time_s": float(previous.get("wall_time_s", 0.0)) + wall,
        "resumed": ckpt is not None or bool(previous.get("resumed", False)),
        "argv": sys.argv,
        "torch_threads": torch.get_num_threads(),
        "args": {
            k: (v if isinstance(v, (int, float, bool, type(None))) else str(v))
            for k, v in asdict(args).items()
        },
    }
    run_file.write_text(json.dumps(run, indent=2))
    env.close()
    return final


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m agents.train --algo ppo ...`` (also ``softland train ...``)."""
    print(train(parse_args(argv)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
