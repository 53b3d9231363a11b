"""Inference: load a saved SB3 model and fly it on the plain env's raw observations.

::

    import agents
    policy = agents.load("ppo")          # shipped agent, or agents.load("runs/ppo/best_model.zip")
    actions, _ = policy.predict(observations, deterministic=True)

Nothing here imports the training code (:mod:`agents.train`): loading a policy needs torch and
Stable-Baselines3's model classes, not the YAML, the training env or the callbacks.

A model trained under an action wrapper (:mod:`agents.wrappers`) records which one in its zip:
the key ``action_transform`` of the zip's ``data`` record (the JSON SB3 writes), e.g.
``"lit_throttle"``. :func:`load` reads it from there and hands it to :class:`InferencePolicy`,
which applies it explicitly at ``predict`` time; the SB3 model object itself is kept plain.
:func:`record_action_transform` writes the record (the training code calls it after each save).
A model trained elsewhere (e.g. by rl-zoo3 with ``env_wrapper: agents.wrappers.LitThrottle``) has
no record: pass ``load(path, action_transform="lit_throttle")``.
"""

from __future__ import annotations

import json
import os
import pickle
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.inference import check_transform as _check_transform
from agents.inference import stack_frames
from agents.inference import transforms as _transforms

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
SUPPORTED_ALGOS = ("ppo", "sac", "td3")
#: Key of the zip's ``data`` record naming the action transform the model was trained under.
TRANSFORM_KEY = "action_transform"
#: SB3's warning, on loading a model saved with ``n_steps > 1``, that its n_steps is ignored (it is
#: not: see agents.algorithms.loading_n_step_model).
N_STEP_WARNING = r"`n_steps=\d+` is ignored because a custom `replay_buffer_class`"

__all__ = [
    "PRETRAINED_DIR",
    "SUPPORTED_ALGOS",
    "InferencePolicy",
    "algo_class",
    "available",
    "default_stem",
    "detect_algo",
    "load",
    "model_card",
    "frame_stack_of",
    "record_action_transform",
    "save_model",
    "saved_action_transform",
    "stack_frames",
    "vecnormalize_path",
]


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` ("ppo", "sac" or "td3")."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ValueError(f"algo must be one of {list(classes)}, got {algo!r}")
    return classes[algo]


def available() -> list[str]:
    """Names of the shipped pretrained agents, sorted: SB3 models (``agents/pretrained/<name>.zip``)
    and numpy policies (``<name>.npz``, :mod:`agents.npz_policy`)."""
    return sorted(p.stem for pattern in ("*.zip", "*.npz") for p in PRETRAINED_DIR.glob(pattern))


def pretrained_file(name: str) -> Path:
    """The file of the shipped agent ``name``: ``agents/pretrained/<name>.zip`` (an SB3 model),
    else ``<name>.npz`` (a numpy policy); ``ValueError`` for a name not shipped."""
    for suffix in (".zip", ".npz"):
        path = PRETRAINED_DIR / f"{name}{suffix}"
        if path.is_file():
            return path
    raise ValueError(f"unknown agent {name!r}: shipped agents are {available()}")


def default_stem(name: str, env_id: str) -> str:
    """The file stem of the agent ``name`` of ``env_id``: ``name`` on SoftLanding-v0,
    ``<name>-<tier>`` elsewhere (``ppo-hard`` on SoftLandingHard-v0, ``ppo-planar`` on
    SoftLandingPlanar-v0)."""
    from softland_env import ENV_ID, HARD_ENV_ID

    if env_id == ENV_ID:
        return name
    if env_id == HARD_ENV_ID:
        return f"{name}-hard"
    tier = env_id.removeprefix("SoftLanding").split("-")[0].lower()
    return f"{name}-{tier}" if tier else name


def model_card(name: str) -> dict[str, Any]:
    """The machine-readable model card ``agents/pretrained/<name>.json`` of a shipped agent."""
    path = PRETRAINED_DIR / f"{name}.json"
    if not path.is_file():
        raise ValueError(f"no model card for {name!r}; shipped agents: {available()}")
    return json.loads(path.read_text())


def _read_data(path: str | os.PathLike) -> dict[str, Any]:
    """The ``data`` record of a complete, undamaged SB3 zip (``ValueError`` otherwise)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(
                    f"{str(path)!r} is not a complete Stable-Baselines3 model "
                    "(no 'data' / 'policy.pth' member: truncated or corrupt, "
                    "or another kind of zip)"
                )
            bad = archive.testzip()  # CRC of every member: catches truncated or corrupted files
            if bad is not None:
                raise ValueError(f"model file {str(path)!r} is corrupt (member {bad!r})")
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, EOFError, OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"model file {str(path)!r} is not a readable SB3 zip (truncated or corrupt?): {exc}"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(f"model file {str(path)!r}: its 'data' record is not a JSON object")
    return data


def _algo_of(path: Path, data: dict[str, Any]) -> str:
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module.startswith("stable_baselines3.td3"):
        return "td3"
    if module.startswith("stable_baselines3.common.policies") and "clip_range" in data:
        return "ppo"  # ActorCriticPolicy is shared with A2C; only PPO saves clip_range
    raise ValueError(
        f"model file {str(path)!r} holds an unsupported model (policy {module!r}); "
        f"supported: {list(SUPPORTED_ALGOS)}"
    )


def detect_algo(path: str | os.PathLike) -> str:
    """The algorithm ("ppo", "sac", "td3") an SB3 ``.zip`` was saved by, from its ``data`` record.

    Raises ``ValueError`` for a missing file, a file that is not a complete SB3 zip, or another
    algorithm.
    """
    return _algo_of(Path(path), _read_data(path))


def saved_action_transform(path: str | os.PathLike) -> str | None:
    """The action transform recorded in an SB3 zip (``None``: none recorded)."""
    return _check_transform(_read_data(path).get(TRANSFORM_KEY))


def record_action_transform(path: str | os.PathLike, action_transform: str | None) -> None:
    """Record ``action_transform`` in the ``data`` record of the SB3 zip at ``path`` (in place).

    The zip is rewritten member by member (same order and compression) into a temporary file
    beside it, then moved over it: an interrupted call leaves the old, complete zip.
    """
    _check_transform(action_transform)
    path = Path(path)
    data = _read_data(path)
    if data.get(TRANSFORM_KEY) == action_transform and (
        action_transform is not None or TRANSFORM_KEY not in data
    ):
        return
    data.pop(TRANSFORM_KEY, None)
    if action_transform is not None:
        data[TRANSFORM_KEY] = action_transform
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp, "w") as dst:
            for info in src.infolist():
                payload = (
                    json.dumps(data, indent=4).encode()
                    if info.filename == "data"
                    else src.read(info)
                )
                dst.writestr(info, payload)
        os.chmod(tmp, os.stat(path).st_mode & 0o777)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_model(model: Any, path: str | os.PathLike, action_transform: str | None) -> None:
    """``model.save(path)`` plus ``action_transform`` recorded in the zip (what the training code
    writes after each save)."""
    model.save(path)
    record_action_transform(path, action_transform)


def _constant_zero(_progress_remaining: float) -> float:
    return 0.0


#: Objects of a saved model that only training uses, substituted when they cannot be unpickled.
_TRAINING_ONLY = {
    "learning_rate": 0.0,
    "lr_schedule": _constant_zero,
    "clip_range": _constant_zero,
    "clip_range_vf": None,
    "exploration_schedule": _constant_zero,
}


def vecnormalize_path(model_path: str | os.PathLike) -> Path | None:
    """The VecNormalize statistics saved with a model, if any.

    Looked for as ``<stem>_vecnormalize.pkl`` next to the zip (shipped agents, best models of
    :mod:`agents.train`) or ``vecnormalize.pkl`` for ``final_model.zip``.
    """
    model_path = Path(model_path)
    candidates = [model_path.with_name(f"{model_path.stem}_vecnormalize.pkl")]
    if model_path.stem == "best_model":
        candidates.append(model_path.with_name("best_vecnormalize.pkl"))
    if model_path.stem == "final_model":
        candidates.append(model_path.with_name("vecnormalize.pkl"))
    return next((p for p in candidates if p.is_file()), None)


def frame_stack_of(model: Any) -> int:
    """How many env observations ``model``'s input holds side by side (1: no frame stacking)."""
    from softland_env import FAMILIES

    width = int(np.prod(model.observation_space.shape))
    for family in FAMILIES.values():  # registration order: the vertical family's 7 first
        if width % family.n_obs == 0:
            return max(width // family.n_obs, 1)
    return 1


class InferencePolicy:
    """SB3's ``predict`` on raw observations of the plain env, for a model trained under wrappers.

    Applies the saved VecNormalize observation statistics (mean, variance, clip) as VecNormalize
    does at evaluation time, then the model, then the action transform of the training wrapper
    (``"stay_lit"`` or ``"lit_throttle"``, see :mod:`agents.wrappers`; ``None``: none), so that the
    harness can fly the model on the plain env. The transform is this object's attribute
    ``action_transform``, never an attribute of the SB3 model.
    """

    def __init__(
        self,
        model: Any,
        obs_mean: np.ndarray | None = None,
        obs_var: np.ndarray | None = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        action_transform: str | None = None,
        vecnormalize: Any = None,
    ) -> None:
        self.model = model
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self.obs_std = (
            None if obs_var is None else np.sqrt(np.asarray(obs_var, np.float64) + epsilon)
        )
        self.clip_obs = float(clip_obs)
        self.action_transform = _check_transform(action_transform)
        self.vecnormalize = vecnormalize  # kept for save(); only its statistics are used here
        from agents.exact import exact_actor

        #: The deterministic actions in float64 (:mod:`agents.exact`), or None: SB3's predict.
        self.exact: Any = exact_actor(model.policy)

    @classmethod
    def from_model(
        cls, model: Any, venv: Any = None, action_transform: str | None = None
    ) -> InferencePolicy:
        """From a model, (optionally) its VecNormalize (only the statistics are used) and the
        action transform it was trained under."""
        kwargs: dict[str, Any] = {"action_transform": action_transform}
        if venv is not None and getattr(venv, "norm_obs", False):
            kwargs.update(
                obs_mean=venv.obs_rms.mean,
                obs_var=venv.obs_rms.var,
                clip_obs=venv.clip_obs,
                epsilon=venv.epsilon,
                vecnormalize=venv,
            )
        return cls(model, **kwargs)

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        if self.obs_mean is None:
            return np.asarray(observation, dtype=np.float32)
        obs = (np.asarray(observation, dtype=np.float64) - self.obs_mean) / self.obs_std
        return np.clip(obs, -self.clip_obs, self.clip_obs).astype(np.float32)

    @property
    def frame_stack(self) -> int:
        """Observations the model sees at once (SB3's VecFrameStack in training: its input is
        that many of the env's observations side by side, oldest first); 1 without stacking."""
        return frame_stack_of(self.model)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        k = self.frame_stack
        if k > 1:  # the recurrent state is the stack, rebuilt as VecFrameStack builds it
            state = stack_frames(state, observation, episode_start, k)
            if deterministic and self.exact is not None:
                actions = self.exact(self.normalize(state))
            else:
                actions, _ = self.model.predict(self.normalize(state), deterministic=deterministic)
        elif deterministic and self.exact is not None and state is None:
            actions = self.exact(self.normalize(observation))
        else:
            actions, state = self.model.predict(
                self.normalize(observation),
                state=state,
                episode_start=episode_start,
                deterministic=deterministic,
            )
        if self.action_transform is not None:
            actions = _transforms()[self.action_transform](observation, actions)
        return actions, state

    def save(self, path: str | os.PathLike) -> Path:
        """Save the model zip with its action transform recorded (and its VecNormalize statistics
        as ``<stem>_vecnormalize.pkl``), so that :func:`load` gives this policy back."""
        path = Path(path)
        self.model.save(path)
        record_action_transform(path, self.action_transform)
        if self.vecnormalize is not None:
            self.vecnormalize.save(str(path.with_name(f"{path.stem}_vecnormalize.pkl")))
        return path


def load(
    name_or_path: str | os.PathLike,
    algo: str | None = None,
    device: str = "cpu",
    action_transform: str | None = None,
) -> InferencePolicy:
    """A policy with SB3's ``predict`` on raw observations (an :class:`InferencePolicy`).

    Parameters
    ----------
    name_or_path:
        a shipped agent's name (see :func:`available`) or a path to an SB3 ``.zip``.
    algo:
        the algorithm expected ("ppo", "sac", "td3"); default: the shipped agent's, or whatever the
        zip holds. A zip of another algorithm raises ``ValueError``.
    device:
        torch device of the model ("cpu": these networks are tiny).
    action_transform:
        force the inference action transform ("stay_lit" or "lit_throttle", see
        :mod:`agents.wrappers`), e.g. for a model trained by rl-zoo3 with
        ``env_wrapper: agents.wrappers.LitThrottle``; default: what the zip records.

    Raises ``ValueError`` for an unknown name, a missing file, a truncated/corrupt zip, a zip that
    is not an SB3 model, an unknown action transform or an algorithm other than ``algo``.
    """
    import torch

    torch.set_num_threads(1)  # measured: 2 threads on 2 cores are 6-95x slower for these nets
    text = os.fspath(name_or_path)
    if algo is not None and algo.lower() not in SUPPORTED_ALGOS:
        raise ValueError(f"algo must be one of {list(SUPPORTED_ALGOS)}, got {algo!r}")
    _check_transform(action_transform)
    looks_like_path = text.endswith((".zip", ".npz")) or os.sep in text or "/" in text
    if not looks_like_path:
        if text not in available():
            raise ValueError(
                f"unknown agent {text!r}: shipped agents are {available()}, "
                "or pass a path to a .zip"
            )
        path = pretrained_file(text)
        if algo is None:
            algo = text if text in SUPPORTED_ALGOS else None
    else:
        path = Path(text)
    if path.suffix == ".npz":  # a numpy policy (the JAX trainer's export): no torch, no SB3
        from agents.npz_policy import load_npz

        return load_npz(path)  # type: ignore[return-value]
    data = _read_data(path)
    found = _algo_of(path, data)
    if algo is not None and found != algo.lower():
        raise ValueError(
            f"model file {str(path)!r} holds a {found.upper()} model, not {algo.upper()}"
        )
    if action_transform is None:
        action_transform = _check_transform(data.get(TRANSFORM_KEY))
    try:
        with warnings.catch_warnings():  # SB3 2.9.2 warns wrongly that a loaded n_steps is
            # ignored: the zip's replay_buffer_kwargs carry it (N_STEP_WARNING)
            warnings.filterwarnings("ignore", message=N_STEP_WARNING, category=UserWarning)
            try:
                model = algo_class(found).load(path, device=device)
            except ImportError:
                # a schedule pickled by reference to a package not installed here (e.g. rl-zoo3's
                # SimpleLinearSchedule): training-only objects, replaced as rl-zoo3's enjoy does
                model = algo_class(found).load(path, device=device, custom_objects=_TRAINING_ONLY)
    except Exception as exc:  # torch/pickle errors of a damaged member
        raise ValueError(f"model file {str(path)!r} could not be loaded: {exc}") from None
    # SB3's load copies every key of the data record onto the model: the transform is ours
    model.__dict__.pop(TRANSFORM_KEY, None)
    stats = vecnormalize_path(path)
    venv = None
    if stats is not None:
        with open(stats, "rb") as f:
            venv = pickle.load(f)  # a VecNormalize without its venv: only the statistics are used
    return InferencePolicy.from_model(model, venv, action_transform)
