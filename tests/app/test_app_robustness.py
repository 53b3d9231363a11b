"""Robustness of the application: the CLI and the leaderboard give the same results in a fresh
process and bit for bit, name what is wrong in bad input and write nothing then, and a crash in
the middle of writing keeps the previous files. See docs/robustness.md.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from softland.cli import main
from softland_env.vertical import SoftLandingEnv

ROOT = Path(__file__).resolve().parents[2]
LEADERBOARD_FILES = (
    "leaderboard.md",
    "leaderboard.csv",
    "leaderboard.json",
    "leaderboard_cdf.png",
    "fuel_vs_soft.png",
    "leaderboard_hard_cdf.png",
    "fuel_vs_soft_hard.png",
    "frontier.png",
    "frontier_hard.png",
    "frontier_planar.png",
    "leaderboard_planar_cdf.png",
    "fuel_vs_soft_planar.png",
)


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a fresh interpreter (its own hash seed), as a user runs it."""
    env = {**os.environ, "PYTHONHASHSEED": "12345", "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "softland.cli", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# -- determinism -----------------------------------------------------------------------------------


def test_cli_summary_identical_in_a_fresh_process(capsys):
    args = [
        "evaluate",
        "--policy",
        "guidance",
        "--episodes",
        "40",
        "--dispersion-scale",
        "2",
        "--json",
        "--no-progress",
    ]
    assert main(args) == 0
    here = json.loads(capsys.readouterr().out)
    proc = _cli(*args)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == here


@pytest.fixture(scope="module")
def leaderboard_runs(tmp_path_factory):
    """The same leaderboard command run twice, each in its own folder (same relative --output-dir,
    since the command line is written into leaderboard.md)."""
    dirs = []
    cwd = os.getcwd()
    for name in ("first", "second"):
        d = tmp_path_factory.mktemp(name)
        os.chdir(d)
        try:
            assert (
                main(
                    [
                        "leaderboard",
                        "--episodes",
                        "12",
                        "--no-agents",
                        "--no-progress",
                        "--output-dir",
                        "out",
                    ]
                )
                == 0
            )
        finally:
            os.chdir(cwd)
        dirs.append(d / "out")
    return dirs


def test_leaderboard_files_bit_for_bit(leaderboard_runs, capsys):
    first, second = leaderboard_runs
    capsys.readouterr()
    for name in LEADERBOARD_FILES:  # PNGs too: matplotlib's Agg PNGs carry no timestamp
        a, b = (first / name).read_bytes(), (second / name).read_bytes()
        assert len(a) > 0 and a == b, name
    assert sorted(p.name for p in first.iterdir()) == sorted(LEADERBOARD_FILES)  # no stray temps
    _check_leaderboard_says(first)


def _check_leaderboard_says(first: Path) -> None:
    """What the leaderboard's files say (every env, the baselines, the frontiers); one test with
    the bit-for-bit check, so that the two runs are made once under pytest-xdist too."""
    md = (first / "leaderboard.md").read_text()
    v0, hard = md.split("## SoftLandingHard-v0")
    assert "## SoftLanding-v0" in v0 and re.search(r"\| 1 \| two-phase-(filtered-)?guidance \|", v0)
    assert "against the classical frontiers" in v0 and (first / "frontier.png").stat().st_size
    assert "| guidance: fuel/same-speed x1 |" in v0 and "two-phase-guidance: fuel" in v0
    assert "| guidance |" in hard
    # on Hard the plain guidance does not land: the filtered guidances' margins are swept there
    assert "| filtered-guidance: fuel/same-speed x1 |" in hard
    assert "two-phase-filtered-guidance: fuel" in hard
    assert (first / "frontier_hard.png").stat().st_size
    rows = (first / "leaderboard.csv").read_text().splitlines()
    per_env = {
        env: len([r for r in rows[1:] if r.startswith(f"{env},")]) // 3
        for env in ("SoftLanding-v0", "SoftLandingHard-v0", "SoftLandingPlanar-v0")
    }
    assert per_env["SoftLanding-v0"] >= 4 and per_env["SoftLandingPlanar-v0"] >= 1
    assert per_env["SoftLandingHard-v0"] == per_env["SoftLanding-v0"]
    assert len(rows) == 1 + 3 * sum(per_env.values())
    assert "## SoftLandingPlanar-v0" in md
    assert re.search(
        r"\| 1 \| (cascade|convex)-guidance \|", md.split("## SoftLandingPlanar-v0")[1]
    )


# -- bad input: a clear error naming what is wrong, and no partial output --------------------------


def test_cli_unknown_policy_in_a_subprocess(tmp_path):
    out = tmp_path / "out"
    proc = _cli("evaluate", "--policy", "hoverslam9000", "--episodes", "5", "--output", str(out))
    assert proc.returncode == 2
    assert "unknown policy 'hoverslam9000'" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()


@pytest.mark.parametrize(
    "content,match",
    [
        ('[{"mass": 0.01}, {"masss": 0.01}]', r"unknown key.*masss"),
        ('{"mass": 0.01}', "non-empty JSON list"),
        ("[]", "non-empty JSON list"),
        ('[{"mass": NaN}]', r"scenario\['mass'\] must be finite"),
        ('[{"speed": -1.5}]', r"scenario\['speed'\]"),
        ('[{"cx": "x"}]', r"scenario\['cx'\] must be a number"),
        ("[[0.1, 0.2]]", "mapping"),
        ('[{"mass": 0.01}', "not valid JSON"),
    ],
)
def test_bad_scenario_file_writes_nothing(tmp_path, capsys, content, match):
    path = tmp_path / "scenarios.json"
    path.write_text(content)
    out = tmp_path / "out"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "lqr",
                "--scenario-file",
                str(path),
                "--output",
                str(out),
                "--no-progress",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert str(path) in err and "Traceback" not in err
    assert re.search(match, err), err
    assert not out.exists()


def test_cli_argument_errors(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    cases = [
        (["evaluate", "--policy", "lqr", "--episodes", "0"], "--episodes"),
        (["evaluate", "--policy", "lqr", "--seed", "-3"], "--seed"),
        (["evaluate", "--policy", "lqr", "--dispersion-scale", "nan"], "dispersion_scale"),
        (["evaluate", "--policy", "lqr", "--dispersion-scale", "-1"], "dispersion_scale"),
        (["evaluate", "--policy", "lqr", "--episodes", "5", "--output", str(a_file)], "--output"),
        (
            ["evaluate", "--policy", "lqr", "--episodes", "5", "--output", str(a_file / "sub")],
            "is a file",
        ),
        (
            [
                "leaderboard",
                "--episodes",
                "5",
                "--no-agents",
                "--no-progress",
                "--output-dir",
                str(a_file),
            ],
            "--output-dir",
        ),
        (
            [
                "leaderboard",
                "--policy",
                str(tmp_path / "nope.zip"),
                "--output-dir",
                str(tmp_path / "lb"),
            ],
            "no such file",
        ),
        (["reproduce", "--episodes", "5", "--figures-dir", str(a_file)], "--figures-dir"),
    ]
    for argv, needle in cases:
        t0 = time.perf_counter()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, (argv, err)
        assert time.perf_counter() - t0 < 5.0, f"{argv}: the error came after the work"
    assert a_file.read_text() == "not a folder" and not (tmp_path / "lb").exists()


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    """A real (untrained) PPO zip and an A2C zip, saved by SB3."""
    pytest.importorskip("agents")
    torch = pytest.importorskip("torch")
    from stable_baselines3 import A2C, PPO

    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("models")
    kwargs = {"policy_kwargs": {"net_arch": [8]}, "device": "cpu", "seed": 0}
    PPO("MlpPolicy", SoftLandingEnv(), n_steps=64, batch_size=64, **kwargs).save(d / "ppo.zip")
    A2C("MlpPolicy", SoftLandingEnv(), **kwargs).save(d / "a2c.zip")
    return d


def test_model_files_missing_truncated_foreign(model_files, tmp_path, capsys):
    import agents
    from softland.registry import make_policy

    good = model_files / "ppo.zip"
    assert agents.detect_algo(good) == "ppo"
    make_policy(str(good))  # the real file loads
    data = good.read_bytes()
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(data[: len(data) // 3])
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"PK\x03\x04 not really a zip")
    mid = len(data) // 2  # a damaged member (SB3 stores them uncompressed: the CRC catches it)
    flipped = bytearray(data)
    flipped[mid : mid + 16] = bytes(b ^ 0xFF for b in data[mid : mid + 16])
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(bytes(flipped))
    other_zip = tmp_path / "other.zip"
    with zipfile.ZipFile(other_zip, "w") as z:
        z.writestr("readme.txt", "hello")
    cases = [
        (tmp_path / "missing.zip", "does not exist"),
        (truncated, "truncated or corrupt"),
        (garbage, "truncated or corrupt"),
        (corrupt, "corrupt"),
        (other_zip, "Stable-Baselines3 model"),
        (model_files / "a2c.zip", "unsupported model"),
    ]
    for path, needle in cases:
        with pytest.raises(ValueError, match=needle) as exc:
            make_policy(str(path))
        assert str(path) in str(exc.value)
        out = tmp_path / f"out_{path.stem}"
        assert (
            main(
                [
                    "evaluate",
                    "--policy",
                    str(path),
                    "--episodes",
                    "3",
                    "--output",
                    str(out),
                    "--no-progress",
                ]
            )
            == 2
        )
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, err
        assert not out.exists()
    with pytest.raises(ValueError, match="holds a PPO model, not SAC"):
        agents.load(good, algo="sac")
    assert truncated.read_bytes() == data[: len(data) // 3]  # inputs are never touched


# -- atomic files ----------------------------------------------------------------------------------


def _fake_entries(p_soft):
    from softland.leaderboard import Entry
    from softland_env.harness import summarize

    speeds = np.array([0.5, 1.0, 3.0, 9.0])
    s = summarize(speeds, np.full(4, 1700.0), np.full(4, 1690.0))
    s.update(p_soft_2=p_soft)
    return [Entry("fake", "baseline", None, results={1.0: s}, landing_speeds={1.0: speeds})]


@pytest.mark.parametrize(
    "crash", [RuntimeError("disk on fire"), KeyboardInterrupt()], ids=["error", "ctrl-c"]
)
def test_crash_mid_write_keeps_the_previous_leaderboard(
    leaderboard_runs, tmp_path, monkeypatch, crash
):
    from softland import leaderboard

    out = tmp_path / "out"
    out.mkdir()
    for name in LEADERBOARD_FILES:
        (out / name).write_bytes((leaderboard_runs[0] / name).read_bytes())
    before = (out / "leaderboard.json").read_bytes()
    real_dump = json.dump

    def dump_then_crash(obj, f, **kwargs):
        f.write('{"fake": {"1.0": {"p_soft_2": ')  # half a file reaches the temp file...
        f.flush()
        raise crash  # ...then the process dies

    monkeypatch.setattr(json, "dump", dump_then_crash)
    with pytest.raises(type(crash)):
        leaderboard.write_outputs(
            {"SoftLanding-v0": _fake_entries(0.123)}, (1.0,), out, 4, "softland leaderboard"
        )
    monkeypatch.setattr(json, "dump", real_dump)
    assert (out / "leaderboard.json").read_bytes() == before
    json.loads(before)  # still a complete file
    assert sorted(p.name for p in out.iterdir()) == sorted(LEADERBOARD_FILES), "temp file left"
    # the files written before the crash were replaced whole
    assert "| 1 | fake |" in (out / "leaderboard.md").read_text()


def test_an_env_without_policies_is_left_out_of_the_leaderboard(tmp_path, capsys):
    import toy_family  # registers ToyDescent-v0: no baseline or agent flies it

    out = tmp_path / "out"
    code = main(
        [
            "leaderboard",
            "--env",
            toy_family.TOY_ID,
            "--env",
            "SoftLandingPlanar-v0",
            "--episodes",
            "10",
            "--scales",
            "1",
            "--no-agents",
            "--no-progress",
            "--output-dir",
            str(out),
        ]
    )
    assert code == 0
    assert "no policy for ToyDescent-v0" in capsys.readouterr().err
    assert "## ToyDescent-v0" not in (out / "leaderboard.md").read_text()
    assert not list(out.glob("*toydescent*"))
    assert main(["leaderboard", "--env", toy_family.TOY_ID, "--output-dir", str(out)]) == 2
