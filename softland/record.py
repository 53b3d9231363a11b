"""Videos of one episode: ``softland record`` (:func:`record_episode`, :func:`add_parser`,
:func:`run`).

One episode of a registered env (``gymnasium.make(env_id, render_mode="rgb_array")``) is flown with
a policy that has SB3's ``predict`` (called on a batch of one observation, with its recurrent state
carried over, ``deterministic=True``); every frame of ``env.render()`` is kept and written as a
GIF (with Pillow) or an MP4 (with imageio and imageio-ffmpeg) by the output's suffix
(``pip install 'softland[video]'``).

The video plays in real time: at the frame rate asked for (``fps``; by default the env's
``metadata["render_fps"]`` for an MP4, and at most :data:`GIF_FPS` for a GIF) every k-th frame is
kept, ``k = round(render_fps / fps)``, and the video runs at ``render_fps / k``. A GIF is kept
small: at most :data:`GIF_MAX_FRAMES` frames (longer episodes keep fewer, still in real time) and
at most :data:`GIF_MAX_WIDTH` pixels wide (wider frames are scaled down), with one palette and
only the pixels that changed stored in each frame. Its frames after the first carry transparency
(the unchanged pixels), so read it back as RGB: ``imageio.v3.imread(path, mode="RGB")``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

SUFFIXES = (".gif", ".mp4")
#: Highest frame rate of a GIF by default [1/s] (every 2nd frame of a 25 fps env).
GIF_FPS = 12.5
#: Most frames in a GIF: a longer episode keeps every k-th frame for a larger k.
GIF_MAX_FRAMES = 240
#: Widest GIF [px]: wider frames are scaled down (the aspect ratio kept).
GIF_MAX_WIDTH = 720

_VIDEO_EXTRA = "pip install 'softland[video]'"


def _check_output(output: Path) -> str:
    suffix = output.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(
            f"cannot record to {str(output)!r}: the output must end in .gif or .mp4, "
            f"not {suffix or 'no suffix'!r}"
        )
    folder = output.resolve().parent
    if not folder.is_dir():
        raise ValueError(
            f"cannot record to {str(output)!r}: the folder {str(folder)!r} does not exist"
        )
    if not os.access(folder, os.W_OK):
        raise ValueError(
            f"cannot record to {str(output)!r}: the folder {str(folder)!r} is not writable"
        )
    if output.is_dir():
        raise ValueError(f"cannot record to {str(output)!r}: it is a folder")
    return suffix


def _check_env(env_id: str) -> None:
    import gymnasium

    import softland_env  # noqa: F401  (registers the families' ids)

    if env_id not in gymnasium.registry:
        known = sorted(k for k in gymnasium.registry if k.startswith("SoftLanding"))
        raise ValueError(f"unknown env {env_id!r}; the softland envs are {', '.join(known)}")


def _check_writers(suffix: str) -> None:
    try:
        if suffix == ".gif":
            import PIL  # noqa: F401
        else:
            import imageio  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
    except ImportError as exc:
        what = "a GIF needs Pillow" if suffix == ".gif" else "an MP4 needs imageio-ffmpeg"
        raise ImportError(f"recording {what}: {_VIDEO_EXTRA}") from exc


def fly_episode(
    env_id: str, policy: Any, seed: int | None, max_frames: int | None = None
) -> tuple[list[np.ndarray], float]:
    """The frames of one episode (the reset's, then one per step) and the env's render rate."""
    import gymnasium

    _check_env(env_id)
    env = gymnasium.make(env_id, render_mode="rgb_array")
    try:
        native = float(env.metadata.get("render_fps") or 25)
        obs, _ = env.reset(seed=seed)
        frames = [np.asarray(env.render())]
        state: Any = None
        start = np.ones(1, dtype=bool)
        while max_frames is None or len(frames) < max_frames:
            actions, state = policy.predict(
                np.asarray(obs)[None], state=state, episode_start=start, deterministic=True
            )
            start = np.zeros(1, dtype=bool)
            obs, _, terminated, truncated, _ = env.step(np.asarray(actions)[0])
            frames.append(np.asarray(env.render()))
            if terminated or truncated:
                break
    finally:
        env.close()
    return frames, native


def _shrink(frame: np.ndarray, width: int) -> np.ndarray:
    from PIL import Image

    h, w = frame.shape[:2]
    height = max(2, int(round(h * width / w)))
    return np.asarray(Image.fromarray(frame).resize((width, height), Image.Resampling.LANCZOS))


def record_episode(
    env_id: str,
    policy: Any,
    seed: int | None,
    output: str | os.PathLike[str],
    fps: float | None = None,
    max_frames: int | None = None,
) -> Path:
    """Fly one episode of ``env_id`` with ``policy`` from ``seed`` and write it to ``output``
    (.gif or .mp4); returns the path written.

    ``fps``: the video's frame rate (see the module docstring); ``max_frames``: stop the episode
    after this many frames (None: fly it to its end). ``ValueError`` for an unknown suffix, an
    output folder that does not exist or cannot be written, an unknown env or a bad ``fps``;
    ``ImportError`` without Pillow (GIF) or imageio-ffmpeg (MP4)."""
    output = Path(output)
    suffix = _check_output(output)
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be at least 1, got {max_frames!r}")
    _check_writers(suffix)
    _check_env(env_id)
    frames, native = fly_episode(env_id, policy, seed, max_frames)
    gif = suffix == ".gif"
    wanted = fps if fps is not None else (min(native, GIF_FPS) if gif else native)
    step = max(1, int(round(native / wanted)))
    if gif:
        step = max(step, math.ceil(len(frames) / GIF_MAX_FRAMES))
    kept = frames[::step]
    if frames and (len(frames) - 1) % step:
        kept.append(frames[-1])  # always end on the last frame (the touchdown)
    rate = native / step
    if gif:
        if kept[0].shape[1] > GIF_MAX_WIDTH:
            kept = [_shrink(f, GIF_MAX_WIDTH) for f in kept]
        duration = int(round(1000.0 / rate / 10.0)) * 10  # GIFs count in hundredths of a second
        durations = [duration] * len(kept)
        durations[-1] = max(duration, 1500)  # hold the last frame
        _write_gif(output, kept, durations)
    else:
        import imageio.v2 as iio2

        writer = iio2.get_writer(
            str(output),
            format="FFMPEG",
            mode="I",
            fps=rate,
            codec="libx264",
            pixelformat="yuv420p",
            quality=8,
            macro_block_size=2,
        )
        try:
            for frame in kept:
                writer.append_data(_even(frame))
        finally:
            writer.close()
    return output


def _write_gif(output: Path, frames: list[np.ndarray], durations: list[int]) -> None:
    """An animated GIF, small: one palette for every frame (255 colours from a sample of them, by
    Pillow's fast octree, which keeps the rare saturated colours of a flame; no dithering), and
    in each frame after the first the pixels unchanged since the previous one left transparent
    (Pillow's ``optimize``), so that a still sky costs nothing."""
    from PIL import Image

    pick = sorted({*range(0, len(frames), max(1, len(frames) // 16)), len(frames) - 1})
    sample = Image.fromarray(np.concatenate([frames[i] for i in pick], axis=0))
    palette = sample.quantize(
        colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
    )
    images = [
        Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames
    ]
    images[0].save(
        output,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=durations,
        loop=0,
        optimize=True,
        disposal=1,
    )


def _even(frame: np.ndarray) -> np.ndarray:
    """``frame`` padded to even sides (yuv420p needs them) by repeating its last row/column."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``record`` subcommand to an argparse ``subparsers`` object; returns its parser."""
    from softland_env import ENV_ID

    parser = subparsers.add_parser(
        "record",
        help="fly one episode with a policy and save it as a GIF or an MP4",
        description="Fly one episode of an env with a policy and save its rendering as a GIF "
        "or an MP4 (by the output's suffix; needs pip install 'softland[video]').",
    )
    parser.add_argument("--env", default=ENV_ID, help=f"a registered env id (default {ENV_ID})")
    parser.add_argument(
        "--policy",
        required=True,
        help="a baseline (two-phase-guidance, lqr, ...), a shipped agent of the env, "
        "MODULE:FACTORY or the path of a saved SB3 model",
    )
    parser.add_argument("--seed", type=int, default=0, help="the episode's seed (default 0)")
    parser.add_argument("--output", required=True, help="FILE.gif or FILE.mp4")
    parser.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frame rate of the video (default: the env's, at most 12.5 for a GIF); "
        "the video plays in real time",
    )
    parser.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    return parser


def run(args: argparse.Namespace) -> int:
    """``softland record``: build the policy, record the episode, print the path; returns 0.

    Raises ``ValueError`` (with the reason) for a bad env, policy, output or missing imageio."""
    from softland.registry import make_policy

    _check_output(Path(args.output))
    _check_env(args.env)
    policy = make_policy(args.policy, env_id=args.env)
    try:
        path = record_episode(
            args.env,
            policy,
            args.seed,
            args.output,
            fps=args.fps,
            max_frames=getattr(args, "max_frames", None),
        )
    except ImportError as exc:
        raise ValueError(str(exc)) from exc
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


__all__ = ["GIF_FPS", "GIF_MAX_FRAMES", "GIF_MAX_WIDTH", "add_parser", "record_episode", "run"]
