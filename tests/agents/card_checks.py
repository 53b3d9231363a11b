"""The check every shipped planar policy's card carries: the figures of the first 200 test
scenarios of each scale, recorded at ship time, flown again (float64 inference: the same on every
machine)."""

from __future__ import annotations

from typing import Any

import pytest

from agents.make_card import CHECK_KEYS
from softland_env.harness import evaluate, scale_sets


def assert_reproduces_check(policy: Any, check: dict[str, Any], env_id: str, label: str) -> None:
    scales = tuple(float(s) for s in check["by_dispersion_scale"])
    for scale, scenario_set in scale_sets(env_id, scales, 1000, "test").items():
        res = evaluate(
            policy, scenario_set.scenarios[: check["episodes"]], params=scenario_set.params
        )
        expected = check["by_dispersion_scale"][f"{scale:g}"]
        assert set(expected) == {k for k in CHECK_KEYS if k in res.summary}
        for key, value in expected.items():
            assert float(res.summary[key]) == pytest.approx(value, rel=1e-12, abs=1e-12), (
                label,
                scale,
                key,
            )
