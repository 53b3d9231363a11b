"""softland record: one episode to a GIF or an MP4 (softland.record)."""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("PIL")
iio = pytest.importorskip("imageio.v3")

from softland.record import add_parser, record_episode, run  # noqa: E402
from softland.registry import make_policy  # noqa: E402
from softland_env import ENV_ID  # noqa: E402


@pytest.fixture(scope="module")
def policy():
    return make_policy("two-phase-guidance", env_id=ENV_ID)


@pytest.fixture(scope="module")
def render_shape():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    shape = env.render().shape
    env.close()
    return shape


def test_gif_of_an_episode(tmp_path, policy, render_shape):
    path = record_episode(ENV_ID, policy, 1, tmp_path / "episode.gif")
    assert path == tmp_path / "episode.gif"
    frames = iio.imread(path, mode="RGB")
    assert frames.ndim == 4 and frames.shape[0] > 1
    assert frames.shape[1:] == render_shape
    assert len(np.unique(frames.reshape(frames.shape[0], -1), axis=0)) > 1  # it moves
    assert path.stat().st_size < 3_000_000


def test_max_frames_and_fps(tmp_path, policy):
    path = record_episode(ENV_ID, policy, 1, tmp_path / "short.gif", fps=25, max_frames=12)
    assert iio.imread(path, mode="RGB").shape[0] == 12


def test_mp4(tmp_path, policy, render_shape):
    pytest.importorskip("imageio_ffmpeg")
    path = record_episode(ENV_ID, policy, 1, tmp_path / "short.mp4", max_frames=10)
    frames = iio.imread(path)
    assert frames.shape[0] >= 9
    assert frames.shape[1:] == render_shape


@pytest.mark.parametrize("name", ["episode.avi", "episode", "episode.gif.txt"])
def test_bad_suffix_raises(tmp_path, policy, name):
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        record_episode(ENV_ID, policy, 0, tmp_path / name)


def test_missing_folder_and_unknown_env_raise(tmp_path, policy):
    with pytest.raises(ValueError, match="does not exist"):
        record_episode(ENV_ID, policy, 0, tmp_path / "nowhere" / "episode.gif")
    with pytest.raises(ValueError, match="unknown env"):
        record_episode("SoftLandingNope-v0", policy, 0, tmp_path / "episode.gif")
    with pytest.raises(ValueError, match="fps"):
        record_episode(ENV_ID, policy, 0, tmp_path / "episode.gif", fps=0)


def test_record_subcommand(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="softland")
    add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "cli.gif"
    args = parser.parse_args(
        [
            "record",
            "--policy",
            "two-phase-guidance",
            "--seed",
            "2",
            "--output",
            str(out),
            "--max-frames",
            "8",
        ]
    )
    assert args.env == ENV_ID
    assert run(args) == 0
    assert out.exists() and str(out) in capsys.readouterr().out
    bad = parser.parse_args(["record", "--env", "Nope-v0", "--policy", "lqr", "--output", str(out)])
    with pytest.raises(ValueError, match="unknown env"):
        run(bad)
    with pytest.raises(ValueError, match="unknown|policy|no "):
        run(parser.parse_args(["record", "--policy", "no-such-policy", "--output", str(out)]))
