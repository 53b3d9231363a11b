"""The shipped networks flown in float64 (agents.exact): SB3's float32 actions to float32's
precision, computed so that every machine gets the same ones."""

import numpy as np
import pytest

import agents

#: the SB3 zips (a numpy policy, ``.npz``, computes in float64 already; test_jax_ppo.py)
SB3_AGENTS = [n for n in agents.available() if (agents.PRETRAINED_DIR / f"{n}.zip").is_file()]


@pytest.mark.parametrize("name", SB3_AGENTS)
def test_float64_actions_are_sb3s_to_float32_precision(name):
    policy = agents.load(name)
    assert policy.exact is not None, "every shipped kind (PPO, SAC) has a float64 actor"
    width = policy.model.observation_space.shape[0]
    obs = np.random.default_rng(0).uniform(0.0, 1.0, (256, width)).astype(np.float32)
    exact = policy.exact(policy.normalize(obs))
    sb3, _ = policy.model.predict(policy.normalize(obs), deterministic=True)
    assert exact.dtype == np.float64 and exact.shape == sb3.shape
    np.testing.assert_allclose(exact, sb3, rtol=0, atol=1e-5)
    # float32 rounding is visible: these are not SB3's numbers returned as they are
    assert np.abs(exact - sb3.astype(np.float64)).max() > 0


def test_the_harness_flies_the_float64_actions():
    policy = agents.load("ppo")
    obs = np.random.default_rng(1).uniform(0.0, 1.0, (8, 7)).astype(np.float32)
    actions, _ = policy.predict(obs)
    expected = policy.exact(policy.normalize(obs))
    if policy.action_transform is not None:
        from agents.policy import _transforms

        expected = _transforms()[policy.action_transform](obs, expected)
    np.testing.assert_array_equal(actions, expected)
