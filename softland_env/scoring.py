"""The one ranking rule of the project, used by the leaderboard and by model selection alike.

A policy is ranked on its harness summaries at one or more dispersion scales (the leaderboard's
x1, x2, x3; model selection's validation scales):

1. higher worst-case P(success) over the scales (robustness first): ``p_success``, the share of
   episodes meeting the family's success criteria (on the vertical family, a touchdown at or below
   ``soft_landing_speed``, 2 m/s by default: P(Vk <= 2 m/s));
2. then higher P(success) at the lowest scale;
3. then lower ``fuel_same_speed_ratio`` at the lowest scale: fuel relative to the perfect-knowledge
   bound of a touchdown at the speed the policy actually reached, so a policy does not look
   frugal by landing harder (``fuel_bound_ratio``, then ``fuel_mean`` [kg], where it is absent).

Summaries written before 0.5.0 have no ``p_success``; their ``p_soft_2`` is the same figure.
While no landing is a success, lower mean landing speed breaks the tie instead of fuel: less fuel
would otherwise favour never lighting the engine.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

#: The fuel keys the rule reads, best first.
FUEL_KEYS = ("fuel_same_speed_ratio", "fuel_bound_ratio", "fuel_mean")


def _fuel(summary: Mapping[str, Any]) -> float:
    for key in FUEL_KEYS:
        if key in summary:
            return float(summary[key])
    raise KeyError(f"summary has none of {FUEL_KEYS}")


def success(summary: Mapping[str, Any]) -> float:
    """A summary's P(success) (``p_success``; ``p_soft_2`` in summaries from before 0.5.0)."""
    return float(summary["p_success"] if "p_success" in summary else summary["p_soft_2"])


def _by_scale(
    summaries: Mapping[Any, Mapping[str, Any]] | Mapping[str, Any],
) -> list[Mapping[str, Any]]:
    """The summaries in increasing scale; a single summary (it has ``episodes``) stands alone."""
    if "episodes" in summaries or "p_success" in summaries or "p_soft_2" in summaries:
        return [summaries]
    return [summaries[k] for k in sorted(summaries, key=float)]


def rank_key(
    summaries: Mapping[Any, Mapping[str, Any]] | Mapping[str, Any],
) -> tuple[float, float, float]:
    """Sort key (ascending = best first) of one harness summary or of ``{scale: summary}``."""
    ordered = _by_scale(summaries)
    worst = min(success(s) for s in ordered)
    first = ordered[0]
    p2 = success(first)
    if p2 > 0:
        return (-worst, -p2, _fuel(first))
    mean = float(first["mean"])
    return (-worst, -p2, 1e3 + (mean if math.isfinite(mean) else 1e6))


__all__ = ["FUEL_KEYS", "rank_key", "success"]
