"""The handover hybrid (agents.handover): its two branches are the cascade and the agent exactly,
the gate is fitted by a real (small) training, the shipped gate reproduces its card, and bad
files and settings are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from card_checks import assert_reproduces_check

import agents
from agents import handover
from agents.fit_handover import FitArgs, choose, fit
from agents.make_card import front_matter
from baselines.cascade import CascadeGuidancePolicy
from softland import registry
from softland_env.harness import ScenarioSet

ENV = "SoftLandingPlanar-v0"
LEARNED = "ppo-jax-planar"


@pytest.fixture(scope="module")
def learned():
    return agents.load(LEARNED)


@pytest.fixture(scope="module")
def x3():
    return ScenarioSet(ENV, 1000, "validation", dispersion_scale=3.0)


def _same_records(a, b):
    for key in ("is_success", "fuel_used", "landing_speed", "miss_distance", "lateral_speed"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_a_gate_that_never_hands_over_flies_the_cascade_to_the_bit(learned, x3):
    policy = handover.HandoverPolicy(learned, handover.Always(False), x3.params)
    hybrid = x3.evaluate(policy, first=24).records
    cascade = x3.evaluate(CascadeGuidancePolicy(x3.params), first=24).records
    _same_records(hybrid, cascade)
    # every episode was decided, at the decision altitude or at the cascade's ignition
    altitude = policy.features[:, 1] * 2000.0
    lit = policy.features[:, handover.GATE_FEATURES.index("lit")] > 0
    assert np.all(np.isfinite(policy.features)) and not policy.handed.any()
    assert np.all((altitude < handover.DECISION_ALTITUDE) | lit)


def test_a_gate_that_always_hands_over_at_the_start_flies_the_agent(learned, x3):
    """Decided above the start, the agent flies the whole episode: the agent alone, exactly."""
    policy = handover.HandoverPolicy(learned, handover.Always(True), x3.params, 1e5)
    hybrid = x3.evaluate(policy, first=24).records
    _same_records(hybrid, x3.evaluate(learned, first=24).records)
    assert policy.handed.all()
    # handed over at 700 m the flights differ from both: the coast is the cascade's
    late = x3.evaluate(handover.HandoverPolicy(learned, handover.Always(True)), first=24).records
    assert not np.array_equal(late["fuel_used"], hybrid["fuel_used"])


def test_the_hybrid_flies_a_gymnasium_env_one_observation_at_a_time(learned):
    """An x3 episode from gym.make, one observation per call, as the harness flies it."""
    import gymnasium as gym

    x3_set = ScenarioSet(ENV, 1000, "validation", dispersion_scale=3.0)
    scenario = dict(zip(x3_set.family.scenario_keys, x3_set.scenarios[0], strict=True))
    env = gym.make(ENV)
    policy = handover.HandoverPolicy(learned, handover.Always(True))
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    state, start, done = None, True, False
    while not done:
        action, state = policy.predict(obs, state, episode_start=start)
        assert action.shape == (3,)
        obs, _, terminated, truncated, info = env.step(action)
        start, done = False, terminated or truncated
    batch = x3_set.evaluate(handover.HandoverPolicy(learned, handover.Always(True)), first=1)
    assert info["fuel_used"] == pytest.approx(batch.records["fuel_used"][0], rel=1e-9)
    assert bool(info["is_success"]) == bool(batch.records["is_success"][0])


def test_the_fit_learns_which_branch_lands():
    """Synthetic outcomes: the cascade lands where the drift feature is small, the agent
    everywhere; the fitted gate hands over the large drifts and keeps the small ones."""
    rng = np.random.default_rng(3)
    n = 3000
    features = rng.normal(size=(n, len(handover.GATE_FEATURES)))
    drift = handover.GATE_FEATURES.index("drift_8s")
    landed = np.stack([features[:, drift] < 0.5, np.ones(n, bool)], 1).astype(np.float64)
    gate = fit(features, landed, FitArgs(epochs=15, train_episodes=100))
    gate.threshold = 0.5
    probe = np.zeros((2, len(handover.GATE_FEATURES)))
    probe[:, drift] = (-1.5, 2.5)
    np.testing.assert_array_equal(gate.hands_over(probe), [False, True])
    # the choice keeps the cascade's fuel at x1: on outcomes where handing over costs fuel
    # there and lands more at x3, the chosen threshold hands over no x1 episode
    data, reference = {}, {}
    for scale, share in ((1.0, 0.0), (2.0, 0.3), (3.0, 0.6)):
        f = rng.normal(size=(400, len(handover.GATE_FEATURES)))
        f[:, drift] = np.where(rng.uniform(size=400) < share, 2.5, -1.5)
        large = f[:, drift] > 0
        data[scale] = {
            "features": f,
            "classical": {"is_success": ~large, "fuel_used": np.full(400, 1500.0)},
            "learned": {"is_success": np.ones(400, bool), "fuel_used": np.full(400, 1560.0)},
        }
        reference[scale] = np.full(400, 1480.0)
    best, curve, cascade = choose(gate, data, reference, 5e-4)
    assert best["1"]["handed_over"] == 0.0 and best["3"]["p_success"] == 1.0
    assert cascade["p_success"] == 1.0 and len(curve) > 10


def test_the_shipped_hybrid_reproduces_its_card():
    (stem,) = handover.available()
    card = handover.card(stem)
    assert_reproduces_check(handover.load(stem), card["test_set"]["check"], ENV, stem)
    text = (handover.HYBRIDS_DIR / f"{stem}.md").read_text()
    assert text.startswith(front_matter(card))
    meta = yaml.safe_load(text[4 : text.index("\n---\n", 3)])
    assert meta["model-index"][0]["name"] == "HANDOVER" and ENV in meta["tags"]


def test_the_registry_flies_the_hybrid_by_name():
    assert registry.resolve_policy("handover", ENV) == ("hybrid", "handover-planar")
    assert "handover" in registry.policy_names(ENV)
    assert "handover" not in registry.policy_names("SoftLanding-v0")
    policy = registry.make_policy("handover", env_id=ENV)
    assert isinstance(policy, handover.HandoverPolicy)
    (spec,) = [s for s in registry.entries(env_id=ENV) if s.kind == "hybrid"]
    assert spec.name == "handover" and "learned gate" in spec.note


def test_bad_gates_and_settings_are_refused(tmp_path, learned):
    gate, meta = handover.read(handover.HYBRIDS_DIR / "handover-planar.npz")
    wrong = handover.save(tmp_path / "g.npz", gate, {**meta, "learned_sha256": "0" * 64})
    with pytest.raises(ValueError, match="fitted for 'ppo-jax-planar'"):
        handover.load(wrong)
    with pytest.raises(ValueError, match="not a saved handover gate"):
        handover.read(agents.PRETRAINED_DIR / f"{LEARNED}.npz")
    with pytest.raises(ValueError, match="unknown hybrid"):
        handover.load("no-such-hybrid")
    with pytest.raises(ValueError, match="decision_altitude"):
        handover.HandoverPolicy(learned, gate, decision_altitude=0.0)
    with pytest.raises(ValueError, match="threshold"):
        handover.HandoverGate(gate.layers, gate.feature_mean, gate.feature_std, float("nan"))
    with pytest.raises(ValueError, match="2 logits"):
        handover.HandoverGate(gate.layers[:-1], gate.feature_mean, gate.feature_std, 0.0)
    with pytest.raises(ValueError, match="learned must be a shipped agent"):
        FitArgs(learned="no-such-agent")
    assert json.loads(json.dumps(meta))["decision_altitude"] == handover.DECISION_ALTITUDE
