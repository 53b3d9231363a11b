"""The stored fuel-versus-safety curve of convex-guidance (baselines.stored_frontier) and how the
leaderboard's frontier reads it."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("cvxpy")
pytest.importorskip("clarabel")

from baselines import stored_frontier
from softland.leaderboard import Frontier, frontier_markdown

PLANAR = "SoftLandingPlanar-v0"


def test_the_shipped_curve_matches_todays_sources():
    """A change of convex-guidance, the cascade or the planar physics without computing the
    curve again fails here (the leaderboard would leave the curve out)."""
    current, stale = stored_frontier.load(PLANAR)
    assert stale == [], "the sources changed: python -m baselines.stored_frontier --workers 2"
    entry = current["convex-guidance"]
    assert entry["fuel_key"] == "fuel_reference_ratio" and entry["split"] == "validation"
    margins = [m for m, _f, _p in entry["curve"]]
    assert margins == list(stored_frontier.MARGINS)
    for _margin, fuel, p in entry["curve"]:
        assert 1.0 < fuel < 1.1 and 0.0 < p < 1.0
    # an earlier ignition costs fuel at x1
    assert entry["curve"][0][1] > entry["curve"][-1][1]


def test_a_changed_source_leaves_the_curve_out_and_names_the_command(monkeypatch):
    monkeypatch.setattr(stored_frontier, "sources_hash", lambda: "something else")
    current, stale = stored_frontier.load(PLANAR)
    assert current == {}
    assert len(stale) == 1 and "python -m baselines.stored_frontier" in stale[0]
    assert stored_frontier.load("SoftLanding-v0") == ({}, [])


def test_compute_flies_each_margin_at_x1_and_x3(tmp_path, monkeypatch):
    entry = stored_frontier.compute(episodes=3, margins=(0.9, 1.0), progress=False)
    assert [p[0] for p in entry["curve"]] == [0.9, 1.0]
    assert [(p["margin"], p["scale"]) for p in entry["points"]] == [
        (0.9, 1.0),
        (0.9, 3.0),
        (1.0, 1.0),
        (1.0, 3.0),
    ]
    assert all(p["deadline_misses"] >= 0 for p in entry["points"])
    assert entry["sources_hash"] == stored_frontier.sources_hash()
    monkeypatch.setattr(stored_frontier, "DATA_DIR", tmp_path)
    path = stored_frontier.store(entry)
    assert json.loads(path.read_text())["curve"] == entry["curve"]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"policy": "lqr"}, "no stored curve"),
        ({"episodes": 0}, "1..1000"),
        ({"workers": 0}, ">= 1"),
    ],
)
def test_compute_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stored_frontier.compute(progress=False, **kwargs)


def test_the_frontier_tables_list_the_stored_curve_and_judge_against_it():
    entry = {
        "curve": [[0.9, 1.02, 0.70], [1.0, 1.01, 0.65]],
        "episodes": 300,
        "command": "python -m baselines.stored_frontier --policy convex-guidance --episodes 300",
        "version": "9.9.9",
        "seconds": 12.0,
        "fuel_key": "fuel_reference_ratio",
        "same_scenarios": {"cascade-guidance": [(0.9, 1.025, 0.72), (1.0, 1.015, 0.60)]},
    }
    frontier = Frontier(
        curves={"cascade-guidance": [(0.9, 1.03, 0.71), (1.0, 1.02, 0.66)]},
        points=[("agent", 1.005, 0.72), ("thirsty", 1.05, 0.60)],
        episodes=1000,
        fuel_key="fuel_reference_ratio",
        vertical=False,
        left_out=["convex-guidance"],
        stored={"convex-guidance": entry},
        stale=["other's stored curve predates a change"],
    )
    md = frontier_markdown(frontier, "results/frontier_planar.png")
    assert "convex-guidance's curve, stored" in md and "first 300" in md
    assert "| 0.9 | 1.0200 | 70.0 | 1.0250 | 72.0 |" in md
    assert "cascade-guidance, same scenarios: fuel/reference x1" in md
    assert "| policy | fuel/reference x1 | P(success) x3 % | beats cascade-guidance | beats " in md
    assert md.count("| policy |") == 1
    assert "| agent | 1.0050 | 72.0 | yes | yes |" in md
    assert "| thirsty | 1.0500 | 60.0 | no (less safe than all of it) |" in md
    assert "Not flown here" not in md  # its stored curve stands for it
    assert "Not drawn: other's stored curve predates a change." in md


def test_the_cascade_is_swept_on_the_stored_curves_own_scenarios():
    from softland.leaderboard import same_scenario_curves

    entry = {"curve": [[0.93, 1.0, 0.5], [1.0, 1.0, 0.5]], "episodes": 20}
    curves = same_scenario_curves(PLANAR, entry, "fuel_reference_ratio")
    assert list(curves) == ["cascade-guidance"]
    (m93, f93, p93), (m100, f100, p100) = curves["cascade-guidance"]
    assert (m93, m100) == (0.93, 1.0) and 0.0 <= p100 <= p93 <= 1.0
    assert f100 < f93  # the later ignition burns less


def test_the_sources_hash_reads_code_not_comments_or_docstrings():
    from softland_env.planar.reference_store import syntax_text

    src = 'def f(x):\n    """Twice x."""\n    return 2 * x  # doubled\n'
    reworded = 'def f(x):\n    """Two times x, reworded."""\n\n    return 2 * x\n'
    changed = 'def f(x):\n    """Twice x."""\n    return 3 * x  # doubled\n'
    assert syntax_text(reworded) == syntax_text(src)
    assert syntax_text(changed) != syntax_text(src)
