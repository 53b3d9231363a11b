"""The classical controllers: the study's open-loop programme and LQR, and our guidance laws.

:data:`CLASSICAL` names the guidance laws whose ignition margin traces a fuel-versus-safety
frontier; :func:`classical` builds one by name (the leaderboard's frontier, agents.bc's teacher).
"""

from __future__ import annotations

from typing import Any

from baselines.filtered_guidance import FilteredGuidancePolicy, TwoPhaseFilteredGuidancePolicy
from baselines.guidance import GuidancePolicy, TwoPhaseGuidancePolicy

CLASSICAL = {
    cls.name: cls
    for cls in (
        GuidancePolicy,
        TwoPhaseGuidancePolicy,
        FilteredGuidancePolicy,
        TwoPhaseFilteredGuidancePolicy,
    )
}


def classical(name: str, stage: Any = None, **tuning: float) -> Any:
    """The guidance law ``name`` of :data:`CLASSICAL` for ``stage`` (an ``EnvParams``), with
    ``tuning`` (``ignition_margin``, ``switch_margin``, ...) in place of its shipped values;
    ``ValueError`` listing the names for an unknown one."""
    if name not in CLASSICAL:
        raise ValueError(f"unknown classical policy {name!r}; known: {sorted(CLASSICAL)}")
    return CLASSICAL[name](stage, **tuning)


__all__ = ["CLASSICAL", "classical"]
