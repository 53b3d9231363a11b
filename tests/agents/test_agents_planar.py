"""``softland train --env SoftLandingPlanar-v0 --algo ppo``: a short real run of the planar family
through the command line, its model flown by the harness with the training's action transform on
the engine command only."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.wrappers import lit_throttle
from softland.cli import main as softland_main
from softland_env.harness import ScenarioSet

ENV = "SoftLandingPlanar-v0"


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
