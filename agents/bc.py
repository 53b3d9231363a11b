"""Warm start by imitation (DAgger): fit an SB3 policy's deterministic action to the guidance.

Why: in our probes (see agents/README.md) PPO and SAC from scratch did not find the hoverslam in
the time box: per-step Gaussian exploration lights the single engine in the first cycles and they
settle on "ignite at once" (Vk ~ 147 m/s) or "never burn". Here the SB3 policy network (the same
PPO/SAC model as :mod:`agents.train` builds from the YAML) is fitted to
:class:`baselines.guidance.GuidancePolicy`'s actions, on states that the guidance and then the
student itself visit (DAgger: the guidance labels the student's own states, so the student learns
to recover from its own errors). Training scenarios are drawn from their own seed and a wider
dispersion; never the validation or test sets. The model is saved like a training run, so
``agents.make_card`` and ``agents.load`` treat it the same way (with the StayLit action transform:
a lit engine is never shut down by a regression error near a <= 0).

::

    python -m agents.bc --algo ppo --output-dir runs/bc_ppo
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from agents.config import load_hyperparams, split_hyperparams
from agents.dataclass_cli import arg, parse
from agents.policy import algo_class
from agents.train import ALGOS, eval_policy, make_train_env, save_model
from softland_env import ENV_ID
from softland_env.scoring import rank_key

#: Seed of the imitation scenarios (distinct from the harness's validation and test seeds).
BC_SEED = 777
#: The action transform flown at inference: a lit engine is never commanded off by a regression
#: error near a <= 0 (see agents.wrappers.StayLit).
ACTION_TRANSFORM = "stay_lit"


@dataclass
class ImitateArgs:
    """Everything an imitation run takes; each field is also a ``python -m agents.bc`` option."""

    algo: str = arg("ppo", "algorithm whose network is fitted", choices=ALGOS)
    config: str | Path | Mapping[str, Any] | None = arg(
        None, "rl-zoo3 YAML (the network and its kwargs); default agents/hyperparams/<algo>.yml"
    )
    output_dir: str | Path | None = arg(None, "where everything goes; default runs/bc_<algo>")
    seed: int = arg(0, "seed of the network and of the imitation scenarios")
    episodes: int = arg(1000, "episodes per DAgger round")
    dagger_rounds: int = arg(4, "DAgger rounds after the first fit on the guidance's own states")
    epochs: int = arg(8, "epochs over the data per round")
    dispersion_scale: float = arg(2.0, "dispersion of the imitation scenarios")
    eval_episodes: int = arg(200, "validation scenarios scoring each round")

    def __post_init__(self) -> None:
        self.algo = str(self.algo).lower()
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        for name, low in (
            ("episodes", 1),
            ("dagger_rounds", 0),
            ("epochs", 1),
            ("eval_episodes", 1),
            ("seed", 0),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not self.dispersion_scale >= 0:
            raise ValueError(f"dispersion_scale must be >= 0, got {self.dispersion_scale!r}")

    @property
    def run_dir(self) -> Path:
        return Path(self.output_dir if self.output_dir is not None else f"runs/bc_{self.algo}")


class _DaggerRecorder:
    """A harness policy: records (observation, guidance action), flies the guidance or a student."""

    def __init__(self, student: Any | None) -> None:
        from baselines.guidance import GuidancePolicy

        self.teacher = GuidancePolicy()
        self.student = student
        self.obs: list[np.ndarray] = []
        self.act: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float32)
        if self.student is not None and state is not None:
            state = np.array(state, copy=True)
            state[:, 0] = np.maximum(
                state[:, 0], obs[:, 3] > 0
            )  # the teacher knows the engine is lit
        teacher, state = self.teacher.predict(obs, state=state, episode_start=episode_start)
        flying = obs[:, 0] > 0  # finished episodes sit at altitude 0
        self.obs.append(obs[flying])
        self.act.append(np.asarray(teacher, dtype=np.float32).reshape(-1, 1)[flying])
        if self.student is None:
            return teacher, state
        actions, _ = self.student.predict(obs, deterministic=True)
        return actions, state


def collect(
    student: Any | None, n: int, seed: int, dispersion_scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Observations and guidance actions along ``n`` episodes flown by ``student`` (or guidance)."""
    from softland_env.harness import evaluate, make_scenarios

    rec = _DaggerRecorder(student)
    evaluate(rec, make_scenarios(n, seed=seed, dispersion_scale=dispersion_scale))
    return np.concatenate(rec.obs), np.concatenate(rec.act)


def deterministic_action(model: Any, obs: torch.Tensor) -> torch.Tensor:
    """The model's deterministic action, differentiable (PPO: Gaussian mean clipped to [-1, 1];
    SAC/TD3: the squashed actor output)."""
    policy = model.policy
    if hasattr(policy, "actor"):
        return (
            policy.actor(obs, deterministic=True)
            if hasattr(policy.actor, "action_dist")
            else policy.actor(obs)
        )
    mean = policy.get_distribution(obs).distribution.mean
    return torch.clamp(mean, -1.0, 1.0)  # clip as the env does: below -1 is as good as -1


def fit(
    model: Any,
    obs: np.ndarray,
    act: np.ndarray,
    epochs: int,
    lr: float = 1e-3,
    batch_size: int = 1024,
    seed: int = 0,
) -> float:
    """Fit the deterministic action to ``act`` by mean squared error; returns the last loss."""
    params = (
        list(model.policy.actor.parameters())
        if hasattr(model.policy, "actor")
        else list(model.policy.parameters())
    )
    opt = torch.optim.Adam(params, lr=lr)
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor(act, dtype=torch.float32).reshape(-1, 1)
    # the last tens of metres decide the landing speed: weight them up (obs 0 is h / 2000 m)
    w = 1.0 + 9.0 * torch.exp(-x[:, :1] / (50.0 / 2000.0))
    gen = torch.Generator().manual_seed(seed)
    loss_value = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(x.shape[0], generator=gen)
        total = 0.0
        for i in range(0, x.shape[0], batch_size):
            idx = perm[i : i + batch_size]
            loss = torch.mean(w[idx] * (deterministic_action(model, x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.numel()
        loss_value = total / x.shape[0]
    if hasattr(model.policy, "actor_target"):  # TD3: keep the target actor in step
        model.policy.actor_target.load_state_dict(model.policy.actor.state_dict())
    return loss_value


def imitate(args: ImitateArgs) -> Path:
    """Build ``args.algo``'s SB3 model from its YAML, fit it to the guidance with DAgger, keep the
    best round on the VALIDATION set (:func:`softland_env.scoring.rank_key`); returns
    ``output_dir/best_model.zip``."""
    from softland_env.bound import fuel_bound
    from softland_env.harness import evaluate, make_scenarios
    from softland_env.params import EnvParams

    torch.set_num_threads(1)  # measured: 2 threads on this 2-core box are 6-95x slower
    algo, seed, episodes, dispersion_scale = (
        args.algo,
        args.seed,
        args.episodes,
        args.dispersion_scale,
    )
    dagger_rounds, epochs = args.dagger_rounds, args.epochs
    torch.manual_seed(seed)
    output_dir = args.run_dir
    output_dir.mkdir(parents=True, exist_ok=True)
    hp = load_hyperparams(algo, args.config)
    settings = split_hyperparams(algo, hp)
    env = make_train_env(1, seed, settings["env_kwargs"], settings["env_wrapper"])
    model = algo_class(algo)(settings["policy"], env, seed=seed, **settings["model_kwargs"])
    val = make_scenarios(args.eval_episodes, split="validation")
    bound, _ = fuel_bound(EnvParams(), val)
    t0 = time.perf_counter()
    obs, act = collect(None, episodes, BC_SEED + seed, dispersion_scale)
    best = None
    log = []
    for rnd in range(dagger_rounds + 1):
        loss = fit(model, obs, act, epochs, lr=1e-3 * 0.75**rnd, seed=seed + rnd)
        s = evaluate(eval_policy(model, ACTION_TRANSFORM), val, fuel_bound=bound).summary
        rec = {
            "round": rnd,
            "samples": int(obs.shape[0]),
            "loss": loss,
            "p_soft_2": s["p_soft_2"],
            "p_soft_6": s["p_soft_6"],
            "mean": s["mean"],
            "fuel_mean": s["fuel_mean"],
            "fuel_bound_ratio": s["fuel_bound_ratio"],
            "seconds": time.perf_counter() - t0,
        }
        log.append(rec)
        print(json.dumps(rec), flush=True)
        if best is None or rank_key(s) < best:  # ascending: best first
            best = rank_key(s)
            save_model(model, output_dir / "best_model.zip", ACTION_TRANSFORM)
            (output_dir / "best.json").write_text(
                json.dumps({**rec, "timesteps": None, "rank": list(best)}, indent=2)
            )
        if rnd < dagger_rounds:  # the guidance labels the student's own states
            o, a = collect(
                eval_policy(model, ACTION_TRANSFORM),
                episodes,
                BC_SEED + 1000 * (rnd + 1) + seed,
                dispersion_scale,
            )
            obs, act = np.concatenate([obs, o]), np.concatenate([act, a])
    wall = time.perf_counter() - t0
    save_model(model, output_dir / "final_model.zip", ACTION_TRANSFORM)
    (output_dir / "config.yml").write_text(yaml.safe_dump({ENV_ID: hp}))
    (output_dir / "evaluations.jsonl").write_text("".join(json.dumps(r) + "\n" for r in log))
    (output_dir / "run.json").write_text(
        json.dumps(
            {
                "algo": algo,
                "method": "dagger-from-guidance",
                "seed": seed,
                "n_envs": 1,
                "total_timesteps": int(obs.shape[0]),
                "episodes_per_round": episodes,
                "dagger_rounds": dagger_rounds,
                "epochs": epochs,
                "dispersion_scale": dispersion_scale,
                "wall_time_s": wall,
                "argv": sys.argv,
                "torch_threads": torch.get_num_threads(),
            },
            indent=2,
        )
    )
    return output_dir / "best_model.zip"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m agents.bc --algo ppo ...``."""
    args = parse(ImitateArgs, argv, prog="python -m agents.bc", description=__doc__.splitlines()[0])
    print(imitate(args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
