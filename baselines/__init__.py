"""The classical controllers: the study's open-loop programme and LQR, and our guidance laws.

:data:`CLASSICAL` names the guidance laws whose ignition margin traces a fuel-versus-safety
frontier; each is built as ``CLASSICAL[name](stage, ignition_margin=...)``.
"""

from __future__ import annotations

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

__all__ = ["CLASSICAL"]
