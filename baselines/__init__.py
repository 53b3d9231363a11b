"""The classical controllers: the study's open-loop programme and LQR, and our guidance laws.

:data:`BASELINES` is the one list of them: each entry says what the policy is, which env family it
flies, and on which envs its ignition margin traces the leaderboard's fuel-versus-safety frontier.
The policy registry (``softland.registry``), the leaderboard's frontier, the CLI's help and
``agents.bc``'s teachers are all derived from it, so a baseline is added here, once.
:func:`classical` builds a tunable guidance law by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from baselines.cascade import CascadeGuidancePolicy
from baselines.convex import ConvexGuidancePolicy
from baselines.filtered_guidance import FilteredGuidancePolicy, TwoPhaseFilteredGuidancePolicy
from baselines.guidance import GuidancePolicy, TwoPhaseGuidancePolicy
from baselines.lqr import LQRPolicy
from baselines.open_loop import OpenLoopPolicy


@dataclass(frozen=True)
class Baseline:
    """One classical policy: its name, a note for the leaderboard, how it is built from the env's
    settings (``build(params, **tuning)``), the env family it flies, whether its ignition margin is
    tunable (a guidance law: a frontier and an imitation teacher), and the env ids whose
    leaderboard draws its frontier."""

    name: str
    note: str
    build: Callable[..., Any]
    family: str = "vertical"
    tunable: bool = False
    frontier_envs: tuple[str, ...] = ()
    #: The most scenarios of a set the leaderboard flies it on (None: all of them): a policy that
    #: solves an optimisation in flight costs seconds an episode.
    max_episodes: int | None = None


V0, HARD, PLANAR = "SoftLanding-v0", "SoftLandingHard-v0", "SoftLandingPlanar-v0"

#: convex-guidance's scenarios per set on the leaderboard and its frontier: ~26 SOCP solves an
#: episode, ~0.4 s of one core, so 1000 per set would take the main job past its time
#: (docs/baselines.md gives its figures on the whole 1000-scenario test sets).
CONVEX_GUIDANCE_EPISODES = 100

#: Every baseline, in leaderboard order.
BASELINES: tuple[Baseline, ...] = (
    Baseline("open-loop", "study case 1", OpenLoopPolicy),
    Baseline("lqr", "study case 2", LQRPolicy),
    Baseline("guidance", "ours", GuidancePolicy, tunable=True, frontier_envs=(V0,)),
    Baseline(
        "filtered-guidance",
        "ours: Kalman-filtered, anticipates delay and lag",
        FilteredGuidancePolicy,
        tunable=True,
        frontier_envs=(HARD,),
    ),
    Baseline(
        "two-phase-guidance",
        "ours: the guidance, minimum flow until the measured thrust says go",
        TwoPhaseGuidancePolicy,
        tunable=True,
        frontier_envs=(V0,),
    ),
    Baseline(
        "two-phase-filtered-guidance",
        "ours: the filtered guidance with the two-phase burn",
        TwoPhaseFilteredGuidancePolicy,
        tunable=True,
        frontier_envs=(HARD,),
    ),
    Baseline(
        "cascade-guidance",
        "ours: cascade, lateral ZEM aimed within aim_radius of the centre",
        CascadeGuidancePolicy,
        family="planar",
        tunable=True,
        frontier_envs=(PLANAR,),
    ),
    Baseline(
        "convex-guidance",
        "ours: the convex reference's SOCP re-solved in flight, cascade's loops",
        ConvexGuidancePolicy,
        family="planar",
        max_episodes=CONVEX_GUIDANCE_EPISODES,
    ),
)

#: The tunable guidance laws by name (frontiers, imitation teachers).
CLASSICAL: dict[str, Callable[..., Any]] = {b.name: b.build for b in BASELINES if b.tunable}


def frontier_policies(env_id: str) -> tuple[str, ...]:
    """The guidance laws whose ignition-margin sweep the leaderboard of ``env_id`` draws."""
    return tuple(b.name for b in BASELINES if env_id in b.frontier_envs)


def classical(name: str, stage: Any = None, **tuning: float) -> Any:
    """The guidance law ``name`` of :data:`CLASSICAL` for ``stage`` (an ``EnvParams``), with
    ``tuning`` (``ignition_margin``, ``switch_margin``, ...) in place of its shipped values;
    ``ValueError`` listing the names for an unknown one."""
    if name not in CLASSICAL:
        raise ValueError(f"unknown classical policy {name!r}; known: {sorted(CLASSICAL)}")
    return CLASSICAL[name](stage, **tuning)


__all__ = ["BASELINES", "CLASSICAL", "Baseline", "classical", "frontier_policies"]
