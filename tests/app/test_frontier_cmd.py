"""softland frontier: policies and a run's snapshots judged against the classical curves."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import agents
from softland.cli import main
from softland.leaderboard import frontier_point, frontier_sets
from softland_env.planar.family import PLANAR_ENV_ID

EPISODES = 8


@pytest.fixture(scope="module")
def judged(tmp_path_factory):
    """A run folder of two seeds (the shipped planar ppo-jax as seed 0's three snapshots, the
    first before ``--from-step``; nothing under seed 1's) judged beside a baseline on 8
    validation scenarios per level."""
    root = tmp_path_factory.mktemp("frontier")
    snaps = root / "run" / "seed_0" / "snapshots"
    snaps.mkdir(parents=True)
    (root / "run" / "seed_1" / "snapshots").mkdir(parents=True)
    shipped = Path(agents.__file__).parent / "pretrained" / "ppo-jax-planar.npz"
    for steps in ("000196608", "000393216", "000786432"):  # the first is before --from-step
        shutil.copy(shipped, snaps / f"{steps}.npz")
    argv = [
        "frontier", "cascade-guidance", str(root / "run"),
        "--env", PLANAR_ENV_ID, "--episodes", str(EPISODES), "--no-progress",
        "--from-step", "393216",
        "--plot", str(root / "f.png"), "--json", str(root / "f.json"),
    ]  # fmt: skip
    assert main(argv) == 0
    return root, json.loads((root / "f.json").read_text()), shipped


def test_a_runs_snapshots_are_flown_in_step_order_as_one_path(judged):
    root, record, shipped = judged
    assert list(record["runs"]) == ["run/seed_0"]  # a seed without snapshots draws no path
    path = record["runs"]["run/seed_0"]
    assert [p["snapshot"] for p in path] == ["000393216", "000786432"]
    # each point is the policy flown on the frontier's scenarios, as the leaderboard flies it
    x1_set, x3_set = frontier_sets(PLANAR_ENV_ID, EPISODES)
    fuel, p, _key = frontier_point(agents.load(str(shipped)), x1_set, x3_set, "fuel_mean")
    assert path[0]["fuel"] == pytest.approx(fuel, rel=1e-12) and path[0]["p_success_x3"] == p
    assert path[1]["fuel"] == path[0]["fuel"]  # the same policy twice, the same point
    assert (root / "f.png").stat().st_size > 10_000


def test_each_point_is_judged_by_the_leaderboards_rule(judged):
    _root, record, _ = judged
    curve = record["curves"]["cascade-guidance"]["points"]
    assert len(curve) == 12  # the leaderboard's ignition margins
    (point,) = record["policies"]
    assert point["policy"] == "cascade-guidance"
    for rows in [[point], record["runs"]["run/seed_0"]]:
        for r in rows:
            f, p = r["fuel"], r["p_success_x3"]
            beats = any(
                c["fuel"] >= f
                and c["p_success_x3"] <= p
                and (c["fuel"] > f or c["p_success_x3"] < p)
                for c in curve
            )
            dominated = any(
                c["fuel"] <= f
                and c["p_success_x3"] >= p
                and (c["fuel"] < f or c["p_success_x3"] > p)
                for c in curve
            )
            if p < min(c["p_success_x3"] for c in curve):
                expected = "no (less safe than all of it)"
            else:
                expected = "yes" if beats and not dominated else ("no" if dominated else "on it")
            assert r["beats"]["cascade-guidance"] == expected


def test_a_folder_without_snapshots_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    argv = ["frontier", str(tmp_path / "empty"), "--env", PLANAR_ENV_ID, "--no-progress"]
    assert main(argv) == 2
    assert "--snapshots" in capsys.readouterr().err
    assert main(["frontier", "no-such-policy", "--env", PLANAR_ENV_ID, "--no-progress"]) == 2
    assert main(["frontier", "cascade-guidance", "--episodes", "0", "--no-progress"]) == 2
    capsys.readouterr()
    assert main(["frontier", "cascade-guidance", "--env", "NoSuchEnv-v0", "--no-progress"]) == 2
    assert "unknown env id" in capsys.readouterr().err
