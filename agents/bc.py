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
from agents.evaluation import ScenarioSets, eval_policy, evaluation_record
from agents.policy import SUPPORTED_ALGOS, algo_class, save_model, stack_frames
from agents.train_env import make_train_env
from agents.wrappers import policy_action
from baselines import CLASSICAL
from softland_env import ENV_ID, ENV_IDS, FAMILIES, family_of_id
from softland_env.scoring import rank_key
from softland_env.transition import N_OBS as VERTICAL_N_OBS

#: Seed of the imitation scenarios (distinct from the harness's validation and test seeds).
BC_SEED = 777
#: The default action transform flown at inference: a lit engine is never commanded off by a
#: regression error near a <= 0 (see agents.wrappers.StayLit). A warm start for RL
#: (agents.train's ``warm_start``) uses the transform of the RL run's wrapper instead.
ACTION_TRANSFORM = "stay_lit"
TRANSFORM_CHOICES = ("stay_lit", "lit_throttle", "started_throttle")
#: What the imitation can learn from: "auto" (the env's one-phase guidance) or a classical name;
#: besides these, a learned policy: a shipped agent's name or a path to its .zip / .npz
#: (:class:`LearnedTeacher`).
TEACHERS = ("auto", *CLASSICAL)
#: Where the fit's squared error is taken: on the deterministic action (PPO: the Gaussian mean
#: clipped to [-1, 1]; SAC: its tanh), or on the raw output (PPO: the mean unclipped; SAC: the
#: mean before the tanh, against atanh of the label clipped to +-PRE_SQUASH_LIMIT).
FIT_SPACES = ("action", "raw")
PRE_SQUASH_LIMIT = 0.995


@dataclass
class ImitateArgs:
    """Everything an imitation run takes; each field is also a ``python -m agents.bc`` option."""

    algo: str = arg("ppo", "algorithm whose network is fitted", choices=SUPPORTED_ALGOS)
    env: str = arg(
        ENV_ID,
        "env id (its teacher: guidance on v0, filtered-guidance on Hard, the family's first "
        "guidance law elsewhere)",
        choices=ENV_IDS,
    )
    config: str | Path | Mapping[str, Any] | None = arg(
        None, "rl-zoo3 YAML (the network and its kwargs); default agents/hyperparams/<algo>.yml"
    )
    output_dir: str | Path | None = arg(None, "where everything goes; default runs/bc_<algo>")
    seed: int = arg(0, "seed of the network and of the imitation scenarios")
    episodes: int = arg(1000, "episodes per DAgger round")
    dagger_rounds: int = arg(4, "DAgger rounds after the first fit on the guidance's own states")
    epochs: int = arg(8, "epochs over the data per round")
    dispersion_scale: float = arg(2.0, "dispersion of the imitation scenarios")
    eval_episodes: int = arg(200, "validation scenarios scoring each round, per scale (x1, x3)")
    fit_space: str = arg(
        "action",
        "where the fit's error is taken: the action, or raw (before PPO's clip, SAC's tanh)",
        choices=FIT_SPACES,
    )
    teacher: str = arg(
        "auto",
        "policy imitated: auto (guidance on v0, filtered-guidance on Hard, cascade-guidance on "
        "the planar env), a classical name, or a learned policy (a shipped agent's name, such as "
        "ppo-jax, or a path to a .zip / .npz)",
    )
    teacher_switch_margin: float | None = arg(
        None, "the teacher's two-phase switch margin in place of its own (baselines.common)"
    )
    teacher_ignition_margin: float | None = arg(
        None, "the teacher's ignition margin in place of its own"
    )
    action_transform: str = arg(
        ACTION_TRANSFORM,
        "action transform the student is fitted and flown under (agents.wrappers)",
        choices=TRANSFORM_CHOICES,
    )

    def __post_init__(self) -> None:
        self.algo = str(self.algo).lower()
        if self.algo not in SUPPORTED_ALGOS:
            raise ValueError(f"algo must be one of {list(SUPPORTED_ALGOS)}, got {self.algo!r}")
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
        if self.action_transform not in TRANSFORM_CHOICES:
            raise ValueError(
                f"action_transform must be one of {TRANSFORM_CHOICES}, "
                f"got {self.action_transform!r}"
            )
        if self.teacher not in TEACHERS and not _is_learned(self.teacher):
            from agents.policy import available

            raise ValueError(
                f"teacher must be one of {list(TEACHERS)}, a shipped agent ({available()}) "
                f"or a path to a .zip / .npz, got {self.teacher!r}"
            )
        if not self.dispersion_scale >= 0:
            raise ValueError(f"dispersion_scale must be >= 0, got {self.dispersion_scale!r}")

    @property
    def run_dir(self) -> Path:
        return Path(self.output_dir if self.output_dir is not None else f"runs/bc_{self.algo}")


def _is_learned(teacher: str) -> bool:
    """Whether ``teacher`` names a learned policy: a path to a model file, or a shipped agent."""
    from agents.policy import available

    if teacher.endswith((".zip", ".npz")) or "/" in teacher:
        return True
    return teacher in available()


class LearnedTeacher:
    """A learned policy as a DAgger teacher (policy distillation): its deterministic action in
    the env's action space, its recurrent state (a frame stack) carried along the flown episode.

    ``source``: a shipped agent's name, resolved per env as ``softland ... --policy`` resolves it
    (``ppo-jax`` is ``ppo-jax-planar`` on SoftLandingPlanar-v0), or a path to its file."""

    #: A learned teacher has no lit-engine memory to be told about (cf. the classical laws).
    lit_memory_slot = None
    ignition_margin = None
    switch_margin = None

    def __init__(self, source: str, env_id: str) -> None:
        from agents.policy import available, default_stem, load, model_card

        stem = default_stem(source, env_id)
        if source not in available() or stem not in available():
            stem = source  # a path, or a name already carrying its tier
        self.policy = load(stem)
        if stem in available():  # a shipped agent: its card says where it was trained
            trained_on = model_card(stem).get("env", ENV_ID)
        else:  # a file: a numpy policy records it, an SB3 zip does not
            trained_on = getattr(self.policy, "meta", {}).get("env")
        if trained_on is not None and trained_on != env_id:
            raise ValueError(f"teacher {stem!r} was trained on {trained_on}, not on {env_id}")
        self.name = Path(stem).stem if stem.endswith((".zip", ".npz")) else stem

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=True
        )


def teacher_for(
    env_id: str,
    teacher: str = "auto",
    switch_margin: float | None = None,
    ignition_margin: float | None = None,
) -> Any:
    """The policy imitated on ``env_id``: ``teacher``, a name of :data:`baselines.CLASSICAL`,
    a learned policy (:class:`LearnedTeacher`), or "auto": ``baselines.guidance`` on
    SoftLanding-v0, ``baselines.filtered_guidance`` (Kalman filter, delay and lag anticipated) on
    the Hard tier, and on another family its first guidance law of :data:`baselines.BASELINES`
    (``cascade-guidance`` on the planar env).
    ``switch_margin`` (the two-phase switch, :func:`baselines.common.two_phase_flow`) and
    ``ignition_margin``: the teacher's, in place of its own (None: its own; a learned teacher has
    neither)."""
    from baselines import BASELINES, classical
    from softland_env import env_params

    if teacher not in TEACHERS and _is_learned(teacher):
        if switch_margin is not None or ignition_margin is not None:
            raise ValueError(f"a learned teacher ({teacher!r}) has no switch or ignition margin")
        return LearnedTeacher(teacher, env_id)
    params = env_params(env_id)
    if teacher == "auto":
        family = family_of_id(env_id).name
        if family == "vertical":
            hard = params.measured or params.ignition_delay > 0 or params.engine_time_constant > 0
            teacher = "filtered-guidance" if hard else "guidance"
        else:
            laws = [b.name for b in BASELINES if b.family == family and b.tunable]
            if not laws:
                raise ValueError(f"no guidance law of the {family} family to imitate on {env_id}")
            teacher = laws[0]
    kwargs = {
        k: v
        for k, v in (("switch_margin", switch_margin), ("ignition_margin", ignition_margin))
        if v is not None
    }
    return classical(teacher, params, **kwargs)


def observation_slots(width: int) -> dict[str, int]:
    """The named observation slots of the family whose observation has ``width`` entries (the
    newest frame's, where frames are stacked: pass the env's own width)."""
    for family in FAMILIES.values():
        if family.n_obs == width:
            return dict(family.observation_slots)
    raise ValueError(f"no env family has an observation of {width} entries")


def engine_started(observation: np.ndarray) -> np.ndarray:
    """Per row of a batch of observations, whether the engine has been lit (it burns, or its one
    ignition is spent): what a classical teacher is told where a student flies."""
    slots = observation_slots(observation.shape[1])
    return (observation[:, slots["throttle"]] > 0) | (
        observation[:, slots["ignitions_left"]] < 1.0 - 1e-6
    )


class _DaggerRecorder:
    """A harness policy: records (model input, teacher action as the student's output under
    ``transform``), flies the teacher or a student.

    The model input is the observation, or the last ``frame_stack`` of them side by side
    (:func:`agents.policy.stack_frames`). The teacher keeps its own memory (its filter) along
    the flown episode; where a student flies, the teacher is told whether the engine was lit."""

    def __init__(
        self,
        student: Any | None,
        transform: str = ACTION_TRANSFORM,
        teacher: Any | None = None,
        frame_stack: int = 1,
    ) -> None:
        from baselines.guidance import GuidancePolicy

        self.teacher = teacher if teacher is not None else GuidancePolicy()
        self.student = student
        self.transform = transform
        self.frame_stack = frame_stack
        self.obs: list[np.ndarray] = []
        self.act: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float32)
        slots = observation_slots(obs.shape[1])
        teacher_mem, student_state, stack = state if state is not None else (None, None, None)
        slot = self.teacher.lit_memory_slot
        if self.student is not None and teacher_mem is not None and slot is not None:
            teacher_mem = np.array(teacher_mem, copy=True)  # the teacher knows the engine started
            teacher_mem[:, slot] = np.maximum(teacher_mem[:, slot], engine_started(obs))
        teacher, teacher_mem = self.teacher.predict(
            obs, state=teacher_mem, episode_start=episode_start
        )
        stack = stack_frames(stack, obs, episode_start, self.frame_stack)
        flying = obs[:, slots["altitude"]] > 0  # finished episodes sit at altitude 0
        label = policy_action(
            obs, np.asarray(teacher, dtype=np.float32).reshape(obs.shape[0], -1), self.transform
        )
        self.obs.append(stack[flying])
        self.act.append(label[flying])
        if self.student is None:
            return teacher, (teacher_mem, None, stack)
        actions, student_state = self.student.predict(
            obs, state=student_state, episode_start=episode_start, deterministic=True
        )
        return actions, (teacher_mem, student_state, stack)


def collect(
    student: Any | None,
    n: int,
    seed: int,
    dispersion_scale: float,
    transform: str = ACTION_TRANSFORM,
    env_id: str = ENV_ID,
    frame_stack: int = 1,
    teacher: Any | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Model inputs and ``teacher``'s labels (default :func:`teacher_for` ``env_id``) along ``n``
    episodes of ``env_id`` flown by ``student`` (or by the teacher)."""
    from softland_env import env_params
    from softland_env.harness import evaluate, make_scenarios

    params = env_params(env_id)
    teacher = teacher_for(env_id) if teacher is None else teacher
    rec = _DaggerRecorder(student, transform, teacher, frame_stack)
    scenarios = make_scenarios(
        n,
        seed=seed,
        dispersion_scale=dispersion_scale,
        dispersion=dict(params.dispersion),
        env_id=env_id,
    )
    evaluate(
        rec,
        scenarios,
        params=params,
        noise_seed=seed,
    )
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


def raw_action(model: Any, obs: torch.Tensor) -> torch.Tensor:
    """The policy's output before its clip or squash: PPO's Gaussian mean, SAC's mean before the
    tanh (its deterministic action is the tanh of it)."""
    actor = getattr(model.policy, "actor", None)
    if actor is not None and hasattr(actor, "get_action_dist_params"):
        mean, _, _ = actor.get_action_dist_params(obs)
        return mean
    if actor is not None:
        raise ValueError("fit_space 'raw' needs a Gaussian policy (PPO or SAC)")
    return model.policy.get_distribution(obs).distribution.mean


def fit(
    model: Any,
    obs: np.ndarray,
    act: np.ndarray,
    epochs: int,
    lr: float = 1e-3,
    batch_size: int = 1024,
    seed: int = 0,
    fit_space: str = "action",
    altitude_column: int | None = None,
) -> float:
    """Fit the deterministic action to ``act`` by mean squared error; returns the last loss.

    ``altitude_column``: the column of ``obs`` holding the newest frame's altitude (over the
    initial altitude, 2000 m), whose last tens of metres weigh more; default the vertical
    family's (its slot 0 of the last frame).

    ``fit_space="raw"``: the error is taken on the output before the clip (PPO) or the tanh (SAC,
    against ``atanh`` of the labels). Why: through the clip, an output below -1 has no gradient,
    and most labels are -1 (engine off before ignition): a network whose first fit overshot below
    -1 everywhere could never learn to ignite (one PPO seed of five never lit in our runs).
    Through the tanh, the ends of the range saturate the same way."""
    if fit_space not in FIT_SPACES:
        raise ValueError(f"fit_space must be one of {FIT_SPACES}, got {fit_space!r}")
    raw = fit_space == "raw"
    squashed = hasattr(getattr(model.policy, "actor", None), "get_action_dist_params")
    params = (
        list(model.policy.actor.parameters())
        if hasattr(model.policy, "actor")
        else list(model.policy.parameters())
    )
    opt = torch.optim.Adam(params, lr=lr)
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor(act, dtype=torch.float32).reshape(x.shape[0], -1)
    if raw and squashed:
        y = torch.atanh(torch.clamp(y, -PRE_SQUASH_LIMIT, PRE_SQUASH_LIMIT))
    output = raw_action if raw else deterministic_action
    # the last tens of metres decide the landing speed: weight them up (altitude / 2000 m; the
    # newest frame's where frames are stacked: oldest first)
    if altitude_column is None:
        altitude_column = x.shape[1] - VERTICAL_N_OBS  # the vertical family's slot 0
    w = 1.0 + 9.0 * torch.exp(-x[:, altitude_column : altitude_column + 1] / (50.0 / 2000.0))
    gen = torch.Generator().manual_seed(seed)
    loss_value = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(x.shape[0], generator=gen)
        total = 0.0
        for i in range(0, x.shape[0], batch_size):
            idx = perm[i : i + batch_size]
            loss = torch.mean(w[idx] * (output(model, x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.numel()
        loss_value = total / x.shape[0]
    if hasattr(model.policy, "actor_target"):  # TD3: keep the target actor in step
        model.policy.actor_target.load_state_dict(model.policy.actor.state_dict())
    return loss_value


def imitate(args: ImitateArgs, teacher: Any | None = None) -> Path:
    """Build ``args.algo``'s SB3 model from its YAML, fit it to the guidance with DAgger, keep the
    best round on the VALIDATION set (:func:`softland_env.scoring.rank_key`); returns
    ``output_dir/best_model.zip``. ``teacher``: a teacher object in place of ``args.teacher``
    (SB3's ``predict``, batched, and the attributes of :class:`LearnedTeacher`: ``name``,
    ``lit_memory_slot``, ``ignition_margin``, ``switch_margin``)."""
    torch.set_num_threads(1)  # measured: 2 threads on this 2-core box are 6-95x slower
    algo, seed, episodes, dispersion_scale = (
        args.algo,
        args.seed,
        args.episodes,
        args.dispersion_scale,
    )
    dagger_rounds, epochs, transform = args.dagger_rounds, args.epochs, args.action_transform
    torch.manual_seed(seed)
    output_dir = args.run_dir
    output_dir.mkdir(parents=True, exist_ok=True)
    hp = load_hyperparams(algo, args.config, args.env)
    hp.pop("warm_start", None)  # an RL file's warm start: this is that warm start
    settings = split_hyperparams(algo, hp, args.env)
    k, env_id = settings["frame_stack"], args.env
    family = family_of_id(env_id)
    altitude_column = (k - 1) * family.n_obs + family.observation_slots["altitude"]
    env = make_train_env(1, seed, settings["env_kwargs"], settings["env_wrapper"], k, env_id)
    model = algo_class(algo)(settings["policy"], env, seed=seed, **settings["model_kwargs"])
    validation = ScenarioSets(args.eval_episodes, env_id=env_id)
    t0 = time.perf_counter()
    if teacher is None:
        teacher = teacher_for(
            env_id, args.teacher, args.teacher_switch_margin, args.teacher_ignition_margin
        )
    obs, act = collect(
        None, episodes, BC_SEED + seed, dispersion_scale, transform, env_id, k, teacher
    )
    best = None
    log = []
    for rnd in range(dagger_rounds + 1):
        loss = fit(
            model,
            obs,
            act,
            epochs,
            lr=1e-3 * 0.75**rnd,
            seed=seed + rnd,
            fit_space=args.fit_space,
            altitude_column=altitude_column,
        )
        scores = validation.score(eval_policy(model, transform))
        rec = evaluation_record(
            scores,
            round=rnd,
            samples=int(obs.shape[0]),
            loss=loss,
            wall_s=time.perf_counter() - t0,
        )
        log.append(rec)
        print(json.dumps(rec), flush=True)
        if best is None or rank_key(scores) < best:  # ascending: best first
            best = rank_key(scores)
            save_model(model, output_dir / "best_model.zip", transform)
            (output_dir / "best.json").write_text(json.dumps({**rec, "timesteps": None}, indent=2))
        if rnd < dagger_rounds:  # the guidance labels the student's own states
            o, a = collect(
                eval_policy(model, transform),
                episodes,
                BC_SEED + 1000 * (rnd + 1) + seed,
                dispersion_scale,
                transform,
                env_id,
                k,
                teacher,
            )
            obs, act = np.concatenate([obs, o]), np.concatenate([act, a])
    wall = time.perf_counter() - t0
    save_model(model, output_dir / "final_model.zip", transform)
    (output_dir / "config.yml").write_text(yaml.safe_dump({env_id: hp}))
    (output_dir / "evaluations.jsonl").write_text("".join(json.dumps(r) + "\n" for r in log))
    (output_dir / "run.json").write_text(
        json.dumps(
            {
                "algo": algo,
                "method": f"dagger-from-{teacher.name}",
                "teacher_ignition_margin": teacher.ignition_margin,
                "teacher_switch_margin": teacher.switch_margin,
                "env": env_id,
                "seed": seed,
                "n_envs": 1,
                "total_timesteps": int(obs.shape[0]),
                "episodes_per_round": episodes,
                "dagger_rounds": dagger_rounds,
                "epochs": epochs,
                "dispersion_scale": dispersion_scale,
                "action_transform": transform,
                "fit_space": args.fit_space,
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
