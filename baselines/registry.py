"""Policies by name: the baselines, the shipped agents, or the path of a saved SB3 model."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from softland_env.config import StageParameters

BASELINE_NAMES = ("open-loop", "lqr", "guidance")
AGENT_NAMES = ("ppo", "sac")


def _shipped_agents() -> tuple[str, ...]:
    try:
        import agents
    except ImportError:
        return ()
    return tuple(agents.available())


def policy_names() -> tuple[str, ...]:
    return BASELINE_NAMES + tuple(dict.fromkeys(AGENT_NAMES + _shipped_agents()))


def make_policy(name_or_path: str, stage: StageParameters | None = None) -> Any:
    """A policy with SB3's ``predict``; ``ValueError`` for an unknown name or a bad model file."""
    stage = stage or StageParameters()
    if name_or_path == "open-loop":
        from baselines.open_loop import OpenLoopPolicy

        return OpenLoopPolicy(stage)
    if name_or_path == "lqr":
        from baselines.lqr import LQRPolicy

        return LQRPolicy(stage)
    if name_or_path == "guidance":
        from baselines.guidance import GuidancePolicy

        return GuidancePolicy(stage)
    if (name_or_path in AGENT_NAMES or name_or_path in _shipped_agents()
            or name_or_path.endswith(".zip") or Path(name_or_path).exists()):
        try:
            import agents
        except ImportError as exc:
            raise ValueError(
                f"policy {name_or_path!r} needs the training extras: pip install 'softland[train]'"
            ) from exc
        return agents.load(name_or_path)
    raise ValueError(
        f"unknown policy {name_or_path!r}: use one of {list(policy_names())} or the path of a "
        "saved SB3 model (.zip)"
    )
