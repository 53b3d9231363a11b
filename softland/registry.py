"""The one list of policies: the baselines, the study's reference case, the shipped agents, saved
SB3 models by path.

The leaderboard ranks :func:`entries` and ``softland evaluate --policy NAME`` builds
:func:`make_policy`; both read the specs below, and the CLI's help is :func:`policy_names`. The
baselines are :data:`baselines.BASELINES` (a baseline is added there, once); the shipped agents are
whatever :func:`agents.available` finds in ``agents/pretrained``, each in the env its card names;
the hybrids are :func:`agents.handover.available`'s (``agents/hybrids``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import agents
from baselines import BASELINES
from softland.reproduction import without_mass_scatter
from softland_env import ENV_ID, env_params, family_of_id


@dataclass(frozen=True)
class PolicySpec:
    """A named policy of the leaderboard.

    ``kind``: "baseline", "reference" (listed, not ranked: an easier problem), "agent" (shipped,
    pretrained), "hybrid" (a classical law and a shipped agent joined by a learned gate) or
    "model" (a saved SB3 zip given by path). ``build(params)`` makes the policy for
    the settings in use. ``scenario_transform``: what the entry changes in the scenarios before
    flying them (the reference case removes the mass deviation), or None.
    """

    name: str
    kind: str
    note: str
    build: Callable[[Any], Any]
    scenario_transform: Callable[[np.ndarray], np.ndarray] | None = None
    evaluable: bool = True  # can ``softland evaluate --policy NAME`` run it on given scenarios
    family: str | None = None  # the env family it flies (None: any, e.g. a saved model)
    max_episodes: int | None = None  # the most scenarios of a set the leaderboard flies it on


def _baseline_specs() -> tuple[PolicySpec, ...]:
    """:data:`baselines.BASELINES` as leaderboard rows, with the study's reference case (case 3:
    the LQR on scenarios without the mass deviation, an easier problem, listed but not ranked)
    after the LQR."""
    out: list[PolicySpec] = []
    for b in BASELINES:
        out.append(
            PolicySpec(
                b.name, "baseline", b.note, b.build, family=b.family, max_episodes=b.max_episodes
            )
        )
        if b.name == "lqr":
            out.append(
                PolicySpec(
                    "lqr (no mass scatter)",
                    "reference",
                    "study case 3: easier scenarios, not ranked",
                    b.build,
                    without_mass_scatter,
                    evaluable=False,
                    family=b.family,
                )
            )
    return tuple(out)


#: The baselines and the study's reference case, in leaderboard order.
BASELINE_SPECS: tuple[PolicySpec, ...] = _baseline_specs()


def baselines_for(env_id: str) -> tuple[PolicySpec, ...]:
    """The baselines (and reference) that fly ``env_id``'s family."""
    family = family_of_id(env_id).name
    return tuple(s for s in BASELINE_SPECS if s.family == family)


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
        teacher = str(card["warm_start"].get("method") or "").removeprefix("dagger-from-")
        how = f"RL fine-tuned from an imitation of {teacher}" if teacher else "RL fine-tuned"
    trained, name = agent_env(stem), agent_name(stem)
    if trained == env_id:
        return PolicySpec(name, "agent", f"pretrained ({how})", lambda _params: agents.load(stem))
    return PolicySpec(
        f"{name}@{trained}",
        "agent",
        f"pretrained on {trained} ({how}), as it is",
        lambda _params: agents.load(stem),
    )


def _hybrids() -> dict[tuple[str, str], str]:
    """(env id, name) -> file stem of every shipped hybrid (:mod:`agents.handover`)."""
    from agents import handover

    return {
        (str(c.get("env")), str(c["name"])): stem
        for stem in handover.available()
        for c in [handover.card(stem)]
    }


def _hybrid_spec(stem: str) -> PolicySpec:
    from agents import handover

    card = handover.card(stem)
    note = (
        f"hybrid: {card['classical']}'s coast, a learned gate at {card['decision_altitude']:g} m, "
        f"{registry_name(card['learned'])}'s burn where the gate hands over"
    )
    family = family_of_id(str(card["env"])).name
    return PolicySpec(
        str(card["name"]),
        "hybrid",
        note,
        lambda params: handover.load(stem, stage=params),
        family=family,
    )


def registry_name(stem: str) -> str:
    """A shipped agent's name (its card's), for notes."""
    return agent_name(stem) if stem in agents.available() else stem


def _model_spec(path: str) -> PolicySpec:
    return PolicySpec(Path(path).name, "model", str(path), lambda _params: _load_model(path))


def entries(
    include_agents: bool = True, extra_paths: list[str] | None = None, env_id: str = ENV_ID
) -> list[PolicySpec]:
    """The leaderboard's policies for ``env_id``: the baselines (built with that env's settings),
    the shipped agents, then saved models by path."""
    family = family_of_id(env_id).name  # an unknown id raises, listing the known ones
    specs = list(baselines_for(env_id))
    if include_agents:
        specs += [
            _agent_spec(name, env_id)
            for name in agents.available()
            if family_of_id(agent_env(name)).name == family
        ]
        specs += [_hybrid_spec(stem) for (env, _), stem in _hybrids().items() if env == env_id]
    specs += [_model_spec(path) for path in extra_paths or []]
    return specs


def policy_names(env_id: str = ENV_ID) -> tuple[str, ...]:
    """Names ``softland evaluate --env ENV --policy`` accepts (besides the path of a saved model):
    the baselines, the agents trained for that env, and ``name@env`` for any other shipped agent."""
    family = family_of_id(env_id).name
    own = agents_for(env_id)
    others = sorted(
        f"{name}@{env}"
        for env, name in _shipped()
        if env != env_id and family_of_id(env).name == family
    )
    hybrids = sorted(name for env, name in _hybrids() if env == env_id)
    return (
        tuple(s.name for s in baselines_for(env_id) if s.evaluable)
        + tuple(own)
        + tuple(others)
        + tuple(hybrids)
    )


def _load_model(name_or_path: str) -> Any:
    try:
        return agents.load(name_or_path)
    except ImportError as exc:
        raise ValueError(
            f"policy {name_or_path!r} needs the training extras: pip install 'softland[train]'"
        ) from exc


def resolve_policy(name_or_path: str, env_id: str = ENV_ID) -> tuple[str, Any]:
    """What ``name_or_path`` names in ``env_id``, without building or loading it:
    ``("baseline", PolicySpec)``, ``("agent", file stem)``, ``("hybrid", file stem)``,
    ``("model", path)`` or
    ``("factory", "module:function")`` (a user's policy factory, imported when built).
    ``ValueError`` for an unknown name, or an agent of another env asked for by its bare name."""
    for spec in baselines_for(env_id):  # an unknown id raises, listing the known ones
        if spec.evaluable and spec.name == name_or_path:
            return "baseline", spec
    hybrids = _hybrids()
    if (env_id, name_or_path) in hybrids:
        return "hybrid", hybrids[(env_id, name_or_path)]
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
    module, colon, attr = name_or_path.partition(":")
    if colon and module and attr.isidentifier():
        return "factory", name_or_path
    raise ValueError(
        f"unknown policy {name_or_path!r} for {env_id}: use one of {list(policy_names(env_id))}, "
        "the path of a saved SB3 model (.zip), or MODULE:FACTORY (a function of the env's "
        "settings that returns a policy)"
    )


def _factory(spec: str) -> Callable[[Any], Any]:
    """``module:function``, imported: a user's own policy factory, called with the settings."""
    import importlib

    module, _, attr = spec.partition(":")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(
            f"policy {spec!r}: cannot import {attr!r} from {module!r} ({exc})"
        ) from None
    if not callable(factory):
        raise ValueError(f"policy {spec!r}: {attr!r} is not callable")
    return factory


def make_policy(name_or_path: str, params: Any = None, env_id: str = ENV_ID) -> Any:
    """A policy with SB3's ``predict`` for ``env_id`` (built with ``params``, default that env's
    settings); ``ValueError`` for an unknown name or a bad model file (:func:`resolve_policy`)."""
    kind, target = resolve_policy(name_or_path, env_id)
    if kind == "baseline":
        return target.build(params if params is not None else env_params(env_id))
    if kind == "hybrid":
        from agents import handover

        return handover.load(target, stage=params if params is not None else env_params(env_id))
    if kind == "factory":
        return _factory(target)(params if params is not None else env_params(env_id))
    return _load_model(target)
