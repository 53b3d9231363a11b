"""An interrupted training run (Ctrl-C) resumes from its last checkpoint to the same total."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


TRAIN_CONFIG = """\
SoftLanding-v0:
  n_envs: 2
  n_timesteps: 2048
  policy: MlpPolicy
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {net_arch: [16]}
  env_kwargs:
    max_time: 4.0
"""


#: ``python -m agents.train``, with Python's Ctrl-C handler set explicitly. Python installs it at
#: start only where SIGINT is at its default; a test run whose parent ignores SIGINT (nohup, a
#: background job) hands SIG_IGN down, and the Ctrl-C below would then do nothing.
TRAIN_WITH_CTRL_C = (
    "import runpy, signal; "
    "signal.signal(signal.SIGINT, signal.default_int_handler); "
    "runpy.run_module('agents.train', run_name='__main__', alter_sys=True)"
)


def _complete_zip(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            return "policy.pth" in z.namelist() and z.testzip() is None
    except (zipfile.BadZipFile, OSError, EOFError):
        return False


@pytest.mark.slow
def test_interrupted_training_resumes_to_the_same_total(tmp_path):
    pytest.importorskip("agents.train")
    total = 2048  # a whole number of rollouts (2 envs x 64 steps) and of checkpoints
    config = tmp_path / "ppo_tiny.yml"
    config.write_text(TRAIN_CONFIG)
    run = tmp_path / "run"
    cmd = [
        sys.executable,
        "-c",
        TRAIN_WITH_CTRL_C,
        "--algo",
        "ppo",
        "--config",
        str(config),
        "--total-timesteps",
        str(total),
        "--output-dir",
        str(run),
        "--eval-freq",
        "0",
        "--checkpoint-freq",
        "512",
        "--no-progress",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    first = run / "checkpoints" / "rl_model_512_steps.zip"
    deadline = time.monotonic() + 90
    try:
        while not _complete_zip(first):
            assert proc.poll() is None, f"ended before its first checkpoint: {proc.communicate()}"
            assert time.monotonic() < deadline, "no checkpoint within 90 s"
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    assert not (run / "final_model.zip").exists() and not (run / "run.json").exists()

    resumed = subprocess.run(
        cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    line = next(x for x in resumed.stderr.splitlines() if x.startswith("resuming from"))
    start = int(line.rsplit(" at ", 1)[1].split()[0])
    assert 512 <= start < total, line
    info = json.loads((run / "run.json").read_text())
    assert info["resumed"] is True
    assert info["num_timesteps"] == info["total_timesteps"] == total
    assert _complete_zip(run / "final_model.zip")
    with zipfile.ZipFile(run / "final_model.zip") as z:
        assert json.loads(z.read("data"))["num_timesteps"] == total
