"""benchmarks/probe_switch.py: cascade-guidance or ppo-jax per episode, by the predicted drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

import agents
from baselines.cascade import CascadeGuidancePolicy
from benchmark_scripts import load
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID

probe = load("probe_switch")
KEYS = ("fuel_used", "landing_speed", "miss_distance", "lateral_speed")


@pytest.fixture(scope="module")
def flown():
    """Six x3 validation scenarios flown by each law alone."""
    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=3.0)
    cascade = ss.evaluate(CascadeGuidancePolicy(ss.params), first=6).records
    learned = ss.evaluate(agents.load(probe.LEARNED), first=6).records
    return ss, cascade, learned


def _switch(ss, drift):
    return probe.DriftSwitch(CascadeGuidancePolicy(ss.params), agents.load(probe.LEARNED), drift)


@pytest.mark.parametrize("drift", [0.0, math.inf, 20.0])
def test_each_episode_is_flown_by_the_law_its_first_observation_picks(flown, drift):
    ss, cascade, learned = flown
    switch = _switch(ss, drift)
    records = ss.evaluate(switch, first=6).records
    picks = np.array(switch.picks)
    assert picks.shape == (6,)
    if drift == 0:
        assert picks.all()
    elif drift == math.inf:
        assert not picks.any()
    else:  # these six hold both kinds
        assert 0 < picks.sum() < 6, picks
    for key in KEYS:
        expected = np.where(picks, learned[key], cascade[key])
        np.testing.assert_array_equal(records[key], expected, err_msg=key)


def test_the_predicted_drift_reads_the_observation_in_metres():
    switch = _switch(ScenarioSet(PLANAR_ENV_ID, 2, "validation"), 10.0)
    obs = np.zeros((2, 13), np.float32)
    obs[0, 0] = 0.05  # x = 5 m
    obs[1, 2] = -0.05  # vx = -1 m/s, 12 m in 12 s
    np.testing.assert_allclose(switch.predicted_drift(obs), [5.0, 12.0], rtol=1e-6)
    with pytest.raises(ValueError, match="drift"):
        _switch(ScenarioSet(PLANAR_ENV_ID, 2, "validation"), -1.0)


def test_the_sweep_is_drawn_on_the_frontiers_axes(tmp_path, monkeypatch, capsys):
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[2])  # results/frontier.json is read
    out = tmp_path / "switch.png"
    probe.plot([(0.0, 1.05, 0.88), (20.0, 1.016, 0.79), (math.inf, 1.0156, 0.71)], str(out), "t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out
