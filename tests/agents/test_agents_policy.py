"""agents.policy: loading (shipped agents and errors), the inference wrapper, no training import."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents.policy import (
    TRANSFORM_KEY,
    InferencePolicy,
    record_action_transform,
    saved_action_transform,
)
from agents.wrappers import ACTION_TRANSFORMS, lit_throttle, stay_lit
from softland_env import ENV_ID

ROOT = Path(__file__).resolve().parents[2]
#: Observations and the actions of every shipped agent on them, computed by the code at git HEAD
#: 192f7cb (before the training/inference split) with tests/agents/make_shipped_actions.py.
REFERENCE = Path(__file__).with_name("shipped_actions_head.npz")
#: Equal as float32 inference outputs are: what rounding on another CPU moves, not a change.
SAME_FLOAT32 = {"rtol": 1e-5, "atol": 1e-5}


def test_load_does_not_import_the_training_code() -> None:
    code = (
        "import json, sys, agents\n"
        "policy = agents.load('ppo')\n"
        "policy.predict([[0.5, 0.5, 0.0, 0.0, 0.0, 1.0, 0.2]])\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] == 'agents')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    loaded = set(json.loads(out.strip().splitlines()[-1]))
    assert "agents.train" not in loaded
    assert loaded <= {
        "agents",
        "agents.policy",
        "agents.inference",
        "agents.wrappers",
        "agents.exact",
    }, loaded


def test_shipped_agents_give_the_actions_of_before_the_split() -> None:
    ref = np.load(REFERENCE)
    obs = ref["observations"]
    # the agents of before the split ("ppo" and "sac" were renamed "*-scratch" in 0.3.0, their
    # zips unchanged, and the npz keys with them)
    names = sorted(k for k in ref.files if k != "observations")
    assert names == ["ppo-imitation", "ppo-scratch", "sac-imitation", "sac-scratch"]
    assert set(names) <= set(agents.available())
    for name in names:
        policy = agents.load(name)
        actions, _ = policy.predict(obs, deterministic=True)
        # float32 inference: another CPU (its BLAS kernels) rounds differently, by up to ~6e-7
        np.testing.assert_allclose(actions, ref[name], **SAME_FLOAT32, err_msg=name)
        # and a real change fails: the mean action's output bias moved by 1e-4
        net = policy.model.policy
        layer = net.action_net if hasattr(net, "action_net") else net.actor.mu
        with torch.no_grad():
            layer.bias.add_(1e-4)
        moved, _ = policy.predict(obs, deterministic=True)
        assert not np.allclose(moved, ref[name], **SAME_FLOAT32), name


def test_loading_a_shipped_n_step_sac_does_not_warn() -> None:
    """SB3 warns on loading a model saved with n_steps > 1 that its n_steps is ignored; it is not
    (agents.algorithms.loading_n_step_model): agents.load leaves that warning out."""
    import warnings

    assert agents.model_card("sac")["hyperparameters"][ENV_ID]["n_steps"] > 1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy = agents.load("sac")
    assert not [w for w in caught if "n_steps" in str(w.message)]
    assert policy.model.replay_buffer.n_steps == policy.model.n_steps > 1


def test_shipped_cards_zips_and_loader_agree_on_the_transform() -> None:
    for name in agents.available():
        card = agents.model_card(name)
        if (agents.PRETRAINED_DIR / f"{name}.npz").is_file():  # a numpy policy records its own
            policy = agents.load(name)
            assert card["action_transform"] == policy.meta["action_transform"], name
            assert policy.action_transform == card["action_transform"], name
            continue
        wrapper = card["hyperparameters"][card.get("env", ENV_ID)]["env_wrapper"]
        recorded = saved_action_transform(agents.PRETRAINED_DIR / f"{name}.zip")
        policy = agents.load(name)
        assert ACTION_TRANSFORMS[wrapper] == recorded == policy.action_transform, name
        # the SB3 model object carries no transform: the wrapper object does
        assert not hasattr(policy.model, TRANSFORM_KEY), name


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    obs = np.load(REFERENCE)["observations"]
    policy = agents.load("sac")
    saved = policy.save(tmp_path / "again.zip")
    assert saved_action_transform(saved) == "lit_throttle"
    again = agents.load(saved, algo="sac")
    assert isinstance(again, InferencePolicy) and again.action_transform == "lit_throttle"
    np.testing.assert_array_equal(again.predict(obs)[0], policy.predict(obs)[0])
    # forced at load time, e.g. for a zip trained by rl-zoo3 (no record)
    record_action_transform(saved, None)
    assert saved_action_transform(saved) is None
    with zipfile.ZipFile(saved) as z:
        assert z.testzip() is None and TRANSFORM_KEY not in json.loads(z.read("data"))
    assert agents.load(saved).action_transform is None
    forced = agents.load(saved, action_transform="lit_throttle")
    np.testing.assert_array_equal(forced.predict(obs)[0], policy.predict(obs)[0])
    with pytest.raises(ValueError, match="unknown action transform"):
        agents.load(saved, action_transform="stay_on")


def test_inference_policy_applies_the_transform_explicitly() -> None:
    model = agents.load("ppo").model
    obs = np.load(REFERENCE)["observations"]
    sb3, _ = model.predict(obs, deterministic=True)
    raw, _ = InferencePolicy(model, action_transform=None).predict(obs)  # float64, agents.exact
    np.testing.assert_allclose(raw, sb3, rtol=0, atol=1e-5)
    for name, fn in (("lit_throttle", lit_throttle), ("stay_lit", stay_lit)):
        actions, _ = InferencePolicy(model, action_transform=name).predict(obs)
        np.testing.assert_array_equal(actions, fn(obs, raw))


def test_available_lists_shipped_agents() -> None:
    assert set(agents.available()) == {
        "ppo",
        "ppo-hard",
        "ppo-imitation",
        "ppo-jax",
        "ppo-jax-hard",
        "ppo-jax-planar",
        "ppo-planar",
        "ppo-scratch",
        "sac",
        "sac-imitation",
        "sac-planar",
        "sac-scratch",
    }


# -- load() errors -------------------------------------------------------------------------------


def test_load_unknown_name() -> None:
    with pytest.raises(ValueError, match="unknown agent"):
        agents.load("dqn")


def test_load_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        agents.load(tmp_path / "nope.zip")


def test_load_truncated_zip(tmp_path: Path) -> None:
    data = (agents.PRETRAINED_DIR / "ppo.zip").read_bytes()
    bad = tmp_path / "truncated.zip"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        agents.load(bad)


def test_load_corrupt_member(tmp_path: Path) -> None:
    src = agents.PRETRAINED_DIR / "ppo.zip"
    bad = tmp_path / "corrupt.zip"
    with zipfile.ZipFile(src) as zin:
        info = zin.getinfo("policy.pth")
    data = bytearray(src.read_bytes())
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for i in range(start + 10, start + 40):  # flip bytes inside the member: its CRC fails
        data[i] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt"):
        agents.load(bad)


def test_load_not_an_sb3_zip(tmp_path: Path) -> None:
    bad = tmp_path / "other.zip"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="not a complete Stable-Baselines3 model"):
        agents.load(bad)


def test_load_other_algorithm() -> None:
    with pytest.raises(ValueError, match="SAC model, not PPO"):
        agents.load(agents.PRETRAINED_DIR / "sac.zip", algo="ppo")
    with pytest.raises(ValueError, match="PPO model, not SAC"):
        agents.load(agents.PRETRAINED_DIR / "ppo.zip", algo="sac")


def test_lit_throttle_maps_the_whole_range_once_lit() -> None:
    obs = np.zeros((4, 7), dtype=np.float32)
    obs[2:, 3] = 0.6  # engine burning in rows 2, 3
    acts = np.array([[-1.0], [0.5], [-1.0], [0.0]], dtype=np.float32)
    np.testing.assert_allclose(lit_throttle(obs, acts)[:, 0], [-1.0, 0.5, 1e-6, 0.5])
    np.testing.assert_allclose(stay_lit(obs, acts)[:, 0], [-1.0, 0.5, 1e-6, 1e-6])
