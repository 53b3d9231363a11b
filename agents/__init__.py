"""Stable-Baselines3 agents for SoftLanding-v0: training (:mod:`agents.train`) and shipped pretrained models.

::

    import agents
    from softland_env.harness import evaluate, make_scenarios

    policy = agents.load("ppo")          # shipped agent, or agents.load("runs/ppo/best_model.zip")
    print(evaluate(policy, make_scenarios(1000, split="test")).summary["p_soft_2"])

``load`` returns an object with SB3's ``predict(observation, state=None, episode_start=None,
deterministic=True)`` on raw observations: the SB3 model itself, or a thin wrapper applying the
VecNormalize observation statistics saved next to the model when it was trained with them.
"""

from __future__ import annotations

import json
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
SUPPORTED_ALGOS = ("ppo", "sac", "td3")

__all__ = ["PRETRAINED_DIR", "available", "detect_algo", "load", "model_card", "vecnormalize_path"]


def available() -> list[str]:
    """Names of the shipped pretrained agents (``agents/pretrained/<name>.zip``), sorted."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.zip"))


def model_card(name: str) -> dict[str, Any]:
    """The machine-readable model card ``agents/pretrained/<name>.json`` of a shipped agent."""
    path = PRETRAINED_DIR / f"{name}.json"
    if not path.is_file():
        raise ValueError(f"no model card for {name!r}; shipped agents: {available()}")
    return json.loads(path.read_text())


def detect_algo(path: str | os.PathLike) -> str:
    """The algorithm ("ppo", "sac", "td3") an SB3 ``.zip`` was saved by, from its ``data`` record.

    Raises ``ValueError`` for a missing file, a file that is not a complete SB3 zip, or another
    algorithm.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(f"{str(path)!r} is not a complete Stable-Baselines3 model "
                                 "(no 'data' / 'policy.pth' member: truncated or corrupt, "
                                 "or another kind of zip)")
            bad = archive.testzip()  # CRC of every member: catches truncated or corrupted files
            if bad is not None:
                raise ValueError(f"model file {str(path)!r} is corrupt (member {bad!r})")
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, EOFError, OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"model file {str(path)!r} is not a readable SB3 zip "
                         f"(truncated or corrupt?): {exc}") from None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module.startswith("stable_baselines3.td3"):
        return "td3"
    if module.startswith("stable_baselines3.common.policies") and "clip_range" in data:
        return "ppo"  # ActorCriticPolicy is shared with A2C; only PPO saves clip_range
    raise ValueError(f"model file {str(path)!r} holds an unsupported model (policy {module!r}); "
                     f"supported: {list(SUPPORTED_ALGOS)}")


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


def load(name_or_path: str | os.PathLike, algo: str | None = None, device: str = "cpu",
         action_transform: str | None = None) -> Any:
    """A policy with SB3's ``predict`` on raw observations.

    Parameters
    ----------
    name_or_path:
        a shipped agent's name (see :func:`available`: "ppo", "sac") or a path to an SB3 ``.zip``.
    algo:
        the algorithm expected ("ppo", "sac", "td3"); default: the shipped agent's, or whatever the
        zip holds. A zip of another algorithm raises ``ValueError``.
    device:
        torch device of the model ("cpu": these networks are tiny).
    action_transform:
        force the inference action transform ("stay_lit", see :mod:`agents.wrappers`), e.g. for a
        model trained by rl-zoo3 with ``env_wrapper: agents.wrappers.StayLit``; default: what
        :mod:`agents.train` recorded in the zip.

    Raises ``ValueError`` for an unknown name, a missing file, a truncated/corrupt zip or an
    algorithm other than ``algo``.
    """
    import torch

    torch.set_num_threads(1)  # measured: 2 threads on 2 cores are 6-95x slower for these nets
    text = os.fspath(name_or_path)
    if algo is not None and algo.lower() not in SUPPORTED_ALGOS:
        raise ValueError(f"algo must be one of {list(SUPPORTED_ALGOS)}, got {algo!r}")
    looks_like_path = text.endswith(".zip") or os.sep in text or "/" in text
    if not looks_like_path:
        if text not in available():
            raise ValueError(f"unknown agent {text!r}: shipped agents are {available()}, "
                             "or pass a path to a .zip")
        path = PRETRAINED_DIR / f"{text}.zip"
        if algo is None:
            algo = text if text in SUPPORTED_ALGOS else None
    else:
        path = Path(text)
    found = detect_algo(path)
    if algo is not None and found != algo.lower():
        raise ValueError(f"model file {str(path)!r} holds a {found.upper()} model, "
                         f"not {algo.upper()}")
    from agents.train import InferencePolicy, algo_class

    try:
        model = algo_class(found).load(path, device=device)
    except Exception as exc:  # torch/pickle errors of a damaged member
        raise ValueError(f"model file {str(path)!r} could not be loaded: {exc}") from None
    if action_transform is not None:
        model.action_transform = action_transform
    stats = vecnormalize_path(path)
    venv = None
    if stats is not None:
        with open(stats, "rb") as f:
            venv = pickle.load(f)  # a VecNormalize without its venv: only the statistics are used
    if (venv is None or not getattr(venv, "norm_obs", False)) and not getattr(
        model, "action_transform", None
    ):
        return model
    return InferencePolicy.from_model(model, venv)
