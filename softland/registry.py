"""The one list of policies: the baselines, the study's reference case, the shipped agents, saved
SB3 models by path.

The leaderboard ranks :func:`entries` and ``softland evaluate --policy NAME`` builds
:func:`make_policy`; both read the specs below, so a policy is added in one place. The baselines
are listed here; the shipped agents are whatever :func:`agents.available` finds in
``agents/pretrained``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import agents
from baselines.filtered_guidance import FilteredGuidancePolicy, TwoPhaseFilteredGuidancePolicy
from baselines.guidance import GuidancePolicy, TwoPhaseGuidancePolicy
from baselines.lqr import LQRPolicy
from baselines.open_loop import OpenLoopPolicy
from softland.reproduction import without_mass_scatter
from softland_env import ENV_ID, env_params
from softland_env.params import EnvParams

KINDS = ("baseline", "reference", "agent", "model")


@dataclass(frozen=True)
class PolicySpec:
    """A named policy of the leaderboard.

    ``kind``: "baseline", "reference" (listed, not ranked: an easier problem), "agent" (shipped,
    pretrained) or "model" (a saved SB3 zip given by path). ``build(params)`` makes the policy for
    the settings in use. ``scenario_transform``: what the entry changes in the scenarios before
    flying them (the reference case removes the mass deviation), or None.
    """

    name: str
    kind: str
    note: str
    build: Callable[[EnvParams], Any]
    scenario_transform: Callable[[np.ndarray], np.ndarray] | None = None
    evaluable: bool = True  # can ``softland evaluate --policy NAME`` run it on given scenarios


#: The baselines and the study's reference case, in leaderboard order.
BASELINES: tuple[PolicySpec, ...] = (
    PolicySpec("open-loop", "baseline", "study case 1", OpenLoopPolicy),
    PolicySpec("lqr", "baseline", "study case 2", LQRPolicy),
    PolicySpec(
        "lqr (no mass scatter)",
        "reference",
        "study case 3: easier scenarios, not ranked",
        LQRPolicy,
        without_mass_scatter,
        evaluable=False,
    ),
    PolicySpec("guidance", "baseline", "ours", GuidancePolicy),
    PolicySpec(
        "filtered-guidance",
        "baseline",
        "ours: Kalman-filtered, anticipates delay and lag",
        FilteredGuidancePolicy,
    ),
    PolicySpec(
        "two-phase-guidance",
        "baseline",
        "ours: the guidance, minimum flow until the measured thrust says go",
        TwoPhaseGuidancePolicy,
    ),
    PolicySpec(
        "two-phase-filtered-guidance",
        "baseline",
        "ours: the filtered guidance with the two-phase burn",
        TwoPhaseFilteredGuidancePolicy,
    ),
)


def agent_env(stem: str) -> str:
    """The env a shipped agent (file ``agents/pretrained/<stem>.zip``) was trained for: its model
    card's ``env`` (the cards before SoftLandingHard-v0 existed are SoftLanding-v0's)."""
    return str(agents.model_card(stem).get("env", ENV_ID))


def agent_name(stem: str) -> str:
    """A shipped agent's name in the env it was trained for: its card's ``name`` (the file stem
    where the card has none). Names are unique per env, not across envs: SoftLanding-v0's ``ppo``
    is ``ppo.zip``, SoftLandingHard-v0's is ``ppo-hard.zip``."""
    return str(agents.model_card(stem).get("name", stem))


def _shipped() -> dict[tuple[str, str], str]:
    """(env id, name) -> file stem of every shipped agent."""
    return {(agent_env(stem), agent_name(stem)): stem for stem in agents.available()}


def agents_for(env_id: str) -> list[str]:
    """The names of the shipped agents trained for ``env_id``: what ``--policy NAME`` finds
    there."""
    return sorted(name for env, name in _shipped() if env == env_id)


def _agent_spec(stem: str, env_id: str) -> PolicySpec:
    """A shipped agent's row in ``env_id``'s leaderboard: under its name in the env it was trained
    for, as ``name@trained-env`` (flown as it is) in any other."""
    card = agents.model_card(stem)
    how = "DAgger imitation of guidance" if "DAgger" in card.get("notes", "") else "RL"
    if card.get("warm_start"):
        how = "RL fine-tuned from an imitation start"
    trained, name = agent_env(stem), agent_name(stem)
    if trained == env_id:
        return PolicySpec(name, "agent", f"pretrained ({how})", lambda _params: agents.load(stem))
    return PolicySpec(
        f"{name}@{trained}",
        "agent",
        f"pretrained on {trained} ({how}), as it is",
        lambda _params: agents.load(stem),
    )


def _model_spec(path: str) -> PolicySpec:
    return PolicySpec(Path(path).name, "model", str(path), lambda _params: _load_model(path))


def entries(
    include_agents: bool = True, extra_paths: list[str] | None = None, env_id: str = ENV_ID
) -> list[PolicySpec]:
    """The leaderboard's policies for ``env_id``: the baselines (built with that env's settings),
    the shipped agents, then saved models by path."""
    env_params(env_id)  # an unknown id raises, listing the known ones
    specs = list(BASELINES)
    if include_agents:
        specs += [_agent_spec(name, env_id) for name in agents.available()]
    specs += [_model_spec(path) for path in extra_paths or []]
    return specs


def policy_names(env_id: str = ENV_ID) -> tuple[str, ...]:
    """Names ``softland evaluate --env ENV --policy`` accepts (besides the path of a saved model):
    the baselines, the agents trained for that env, and ``name@env`` for any other shipped agent."""
    own = agents_for(env_id)
    others = sorted(f"{name}@{env}" for env, name in _shipped() if env != env_id)
    return tuple(s.name for s in BASELINES if s.evaluable) + tuple(own) + tuple(others)


def _load_model(name_or_path: str) -> Any:
    try:
        return agents.load(name_or_path)
    except ImportError as exc:
        raise ValueError(
            f"policy {name_or_path!r} needs the training extras: pip install 'softland[train]'"
        ) from exc


def resolve_policy(name_or_path: str, env_id: str = ENV_ID) -> tuple[str, Any]:
    """What ``name_or_path`` names in ``env_id``, without building or loading it:
    ``("baseline", PolicySpec)``, ``("agent", file stem)`` or ``("model", path)``.
    ``ValueError`` for an unknown name, or an agent of another env asked for by its bare name."""
    env_params(env_id)  # an unknown id raises, listing the known ones
    for spec in BASELINES:
        if spec.evaluable and spec.name == name_or_path:
            return "baseline", spec
    shipped = _shipped()
    if (env_id, name_or_path) in shipped:
        return "agent", shipped[(env_id, name_or_path)]
    name, _, trained = name_or_path.partition("@")
    if trained and (trained, name) in shipped:
        return "agent", shipped[(trained, name)]  # an agent of another env, flown as it is
    elsewhere = sorted(env for env, n in shipped if n == name_or_path)
    if elsewhere:
        raise ValueError(
            f"no shipped agent {name_or_path!r} for {env_id}: the agents trained for it are "
            f"{agents_for(env_id) or 'none'}; {name_or_path!r} was trained for "
            f"{', '.join(elsewhere)} (fly it here as it is with --policy "
            f"{name_or_path}@{elsewhere[0]})"
        )
    if name_or_path.endswith(".zip") or Path(name_or_path).exists():
        return "model", name_or_path
    raise ValueError(
        f"unknown policy {name_or_path!r} for {env_id}: use one of {list(policy_names(env_id))} "
        "or the path of a saved SB3 model (.zip)"
    )


def make_policy(name_or_path: str, stage: EnvParams | None = None, env_id: str = ENV_ID) -> Any:
    """A policy with SB3's ``predict`` for ``env_id`` (built with ``stage``, default that env's
    settings); ``ValueError`` for an unknown name or a bad model file (:func:`resolve_policy`)."""
    kind, target = resolve_policy(name_or_path, env_id)
    if kind == "baseline":
        return target.build(stage or env_params(env_id))
    return _load_model(target)
