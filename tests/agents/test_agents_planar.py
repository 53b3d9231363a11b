"""SoftLandingPlanar-v0's agents: a short real training run through the command line, the action
transform on the engine command only, the imitation's teacher and labels on the planar
observation, and every shipped planar agent against its card (the first 200 test scenarios of each
scale, recorded at ship time, flown again) and its Hugging Face front matter."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from card_checks import assert_reproduces_check

import agents
from agents.bc import ImitateArgs, LearnedTeacher, collect, observation_slots, teacher_for
from agents.make_card import front_matter
from agents.wrappers import lit_throttle, policy_action
from softland import registry
from softland.cli import main as softland_main
from softland_env import family_of_id
from softland_env.harness import ScenarioSet

ENV = "SoftLandingPlanar-v0"
PLANAR_AGENTS = [s for s in agents.available() if registry.agent_env(s) == ENV]


@pytest.mark.slow
def test_train_ppo_on_the_planar_env_runs_and_is_flown(tmp_path):
    out = tmp_path / "planar"
    code = softland_main(
        [
            "train",
            "--env",
            ENV,
            "--algo",
            "ppo",
            "--total-timesteps",
            "2048",
            "--seed",
            "0",
            "--output-dir",
            str(out),
            "--eval-freq",
            "1024",
            "--eval-episodes",
            "8",
            "--no-progress",
        ]
    )
    assert code == 0 and (out / "final_model.zip").is_file()
    policy = agents.load(out / "final_model.zip")
    assert policy.action_transform == "lit_throttle"
    assert policy.model.action_space.shape == (3,)
    result = ScenarioSet(ENV, episodes=8, split="validation").evaluate(policy)
    assert result.summary["episodes"] == 8 and 0.0 <= result.summary["p_success"] <= 1.0


def test_the_throttle_transform_touches_the_engine_command_only():
    obs = np.zeros((2, 13), dtype=np.float32)
    obs[0, 7] = 0.6  # planar: the throttle's slot; row 0 burns
    actions = np.array([[-1.0, -0.5, 0.25], [-1.0, -0.5, 0.25]], dtype=np.float32)
    out = lit_throttle(obs, actions)
    assert out[0, 0] > 0 and out[1, 0] == -1.0  # lit row mapped onto the lit range
    np.testing.assert_array_equal(out[:, 1:], actions[:, 1:])  # gimbal and thrusters untouched
    vertical = np.zeros((1, 7), dtype=np.float32)
    vertical[0, 3] = 0.6
    assert lit_throttle(vertical, np.array([[-1.0]], dtype=np.float32))[0, 0] > 0
    # the imitation's labels invert the transform: flown under it, a label gives the teacher's
    teacher = np.array([[0.5, -0.5, 0.25], [-1.0, 0.0, -0.75]], dtype=np.float32)
    labels = policy_action(obs, teacher, "lit_throttle")
    np.testing.assert_allclose(lit_throttle(obs, labels), teacher, atol=1e-6)


def test_the_imitation_teaches_cascade_guidance_on_the_planar_observation():
    teacher = teacher_for(ENV, switch_margin=0.0)
    assert teacher.name == "cascade-guidance" and teacher.switch_margin == 0.0
    assert teacher_for("SoftLanding-v0").name == "guidance"
    slots = observation_slots(13)
    assert slots == family_of_id(ENV).observation_slots and slots["altitude"] == 1
    obs, act = collect(None, 3, seed=5, dispersion_scale=1.0, transform="lit_throttle", env_id=ENV)
    assert obs.shape[1] == 13 and act.shape == (obs.shape[0], 3)
    assert np.all(obs[:, slots["altitude"]] > 0)  # only the flying cycles are labelled
    # the teacher flies its own episodes: its labels, transformed back, are its actions there
    assert np.all(np.abs(act) <= 1.0 + 1e-6) and np.any(act[:, 1] != 0) and np.any(act[:, 2] != 0)


def test_a_learned_policy_teaches_from_the_same_stack_of_observations():
    """Distillation: ppo-jax (4 stacked observations) labels the frames the student sees, and
    its labels, flown through the transform, are its own actions on those frames."""
    teacher = teacher_for(ENV, "ppo-jax")  # resolved per env, as --policy ppo-jax is
    assert isinstance(teacher, LearnedTeacher) and teacher.name == "ppo-jax-planar"
    policy = teacher.policy
    assert policy.frame_stack == 4
    obs, act = collect(None, 3, 5, 1.0, "lit_throttle", ENV, frame_stack=4, teacher=teacher)
    assert obs.shape[1] == 4 * 13 and act.shape == (obs.shape[0], 3)
    newest = obs[:, -13:]
    assert np.all(newest[:, observation_slots(13)["altitude"]] > 0)
    own = lit_throttle(newest, np.clip(policy.mean_action(obs), -1, 1).astype(np.float32))
    np.testing.assert_allclose(lit_throttle(newest, act), own, atol=1e-5)
    assert np.any(newest[:, 7] > 0)  # the engine burns in these episodes
    with pytest.raises(ValueError, match="trained on SoftLandingPlanar-v0"):
        teacher_for("SoftLanding-v0", "ppo-jax-planar")
    with pytest.raises(ValueError, match="trained on SoftLanding-v0, not on SoftLandingPlanar"):
        teacher_for(ENV, "sac-scratch")  # an SB3 zip of v0's: its card says so
    with pytest.raises(ValueError, match="no switch or ignition margin"):
        teacher_for(ENV, "ppo-jax", switch_margin=0.0)
    with pytest.raises(ValueError, match="a shipped agent"):
        ImitateArgs(env=ENV, teacher="no-such-agent")


def test_the_registry_finds_the_planar_agents_by_their_names():
    for stem in PLANAR_AGENTS:
        name = registry.agent_name(stem)
        assert registry.resolve_policy(name, ENV) == ("agent", stem)
        assert name in registry.policy_names(ENV)


@pytest.mark.parametrize("stem", PLANAR_AGENTS)
def test_shipped_planar_agent_reproduces_its_card(stem):
    """The card's figures on the first 200 test scenarios of each scale, computed when it was
    shipped, come out the same: float64 inference (agents.exact), the harness's fixed sets."""
    card = agents.model_card(stem)
    check = card["test_set"]["check"]
    assert_reproduces_check(agents.load(stem), check, ENV, stem)
    for scale in check["by_dispersion_scale"]:
        expected = check["by_dispersion_scale"][scale]
        # the 200 are the first of the card's 1000: its success rate is within reach of theirs
        full = card["test_set"]["by_dispersion_scale"][scale]
        assert abs(full["p_success"] - expected["p_success"]) < 0.15, (stem, scale)


@pytest.mark.parametrize("stem", agents.available())
def test_every_card_has_hugging_face_front_matter(stem):
    text = (agents.PRETRAINED_DIR / f"{stem}.md").read_text()
    assert text.startswith("---\n")
    meta = yaml.safe_load(text[4 : text.index("\n---\n", 3)])
    card = json.loads((agents.PRETRAINED_DIR / f"{stem}.json").read_text())
    env = card.get("env", "SoftLanding-v0")
    # a numpy policy trained by the JAX trainer is carded as jax, an SB3 zip as stable-baselines3
    is_npz = (agents.PRETRAINED_DIR / f"{stem}.npz").is_file()
    library = "jax" if is_npz else "stable-baselines3"
    assert meta["library_name"] == library
    assert env in meta["tags"] and library in meta["tags"]
    (entry,) = meta["model-index"]
    (result,) = entry["results"]
    assert entry["name"] == card["algo"].upper()
    assert result["task"]["type"] == "reinforcement-learning"
    assert result["dataset"] == {"name": env, "type": env}
    rates = [m["value"] for m in result["metrics"] if m["type"] == "success_rate"]
    figures = card["test_set"]["by_dispersion_scale"].values()
    assert rates == [round(100 * f.get("p_success", f.get("p_soft_2")), 1) for f in figures]
    assert all(m["verified"] is False and m["name"] for m in result["metrics"])
    # the front matter is what the card generator writes from the JSON card
    assert text.startswith(front_matter(card))
