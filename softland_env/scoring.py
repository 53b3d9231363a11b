"""The one ranking rule of the project, used by the leaderboard and by model selection alike."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any


def rank_key(summary: Mapping[str, Any]) -> tuple[float, float, float]:
    """Sort key of a harness summary, ascending = best first.

    Higher P(Vk <= 6 m/s) first, then higher P(Vk <= 2 m/s), then lower mean fuel relative to the
    perfect-knowledge bound (``fuel_bound_ratio``; ``fuel_mean`` [kg] where no bound was given).
    While no landing is soft, lower mean landing speed breaks the tie instead: less fuel would
    otherwise favour never lighting the engine.
    """
    p6 = float(summary["p_soft_6"])
    p2 = float(summary["p_soft_2"])
    if p2 > 0:
        fuel = summary.get("fuel_bound_ratio", summary["fuel_mean"])
        return (-p6, -p2, float(fuel))
    mean = float(summary["mean"])
    return (-p6, -p2, 1e3 + (mean if math.isfinite(mean) else 1e6))


__all__ = ["rank_key"]
