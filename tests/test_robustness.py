"""Robustness: determinism, bad input, atomic files, resumable training, pickling and worker
processes, and the physics at the edges of the envelope. See docs/robustness.md.

The property tests over arbitrary actions and scenarios are in tests/test_properties.py; the
single-vs-vector equivalence is in tests/test_vector.py.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from reference import reference_episode

import softland_env  # noqa: F401 - registers SoftLanding-v0
from baselines.guidance import GuidancePolicy
from softland_env import transition as tr
from softland.cli import main
from softland_env.config import SCENARIO_KEYS, STUDY_DISPERSION, TRUNCATION_SIGMAS
from softland_env.env import SoftLandingEnv
from softland_env.harness import EvaluationResult, evaluate, make_scenarios
from softland_env.io import atomic_write

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "SoftLanding-v0"
LEADERBOARD_FILES = ("leaderboard.md", "leaderboard.csv", "leaderboard.json",
                     "leaderboard_cdf.png", "fuel_vs_soft.png", "leaderboard_hard_cdf.png",
                     "fuel_vs_soft_hard.png")
#: Every combination of +-4 sigma on the five variables (32 scenarios).
CORNERS = np.array([
    [sign * TRUNCATION_SIGMAS * STUDY_DISPERSION[k] for sign, k in zip(signs, SCENARIO_KEYS)]
    for signs in itertools.product((-1.0, 1.0), repeat=5)
])


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a fresh interpreter (its own hash seed), as a user runs it."""
    env = {**os.environ, "PYTHONHASHSEED": "12345", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "softland.cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _continue(env, actions):
    """Step on without a reset, then one more (unseeded) reset: the generator state counts too."""
    out = []
    for a in actions:
        obs, r, te, tr_, info = env.step(np.array([a], dtype=np.float32))
        out += [obs.tobytes(), repr((r, te, tr_, info))]
        if te or tr_:
            break
    out.append(repr(env.reset()[1]))
    return out


def _fly_constant(env, action, scenario, max_steps=5000):
    env.reset(options={"scenario": scenario})
    for _ in range(max_steps):
        obs, _r, te, tr_, info = env.step(np.array([action]))
        if te or tr_:
            return obs, te, info
    raise AssertionError("episode did not end")


# -- determinism -----------------------------------------------------------------------------------


def test_harness_summaries_identical_across_runs_and_batches():
    sc = make_scenarios(150, dispersion_scale=2.0)
    a = evaluate(GuidancePolicy(), sc)
    b = evaluate(GuidancePolicy(), sc)
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    assert a.summary == b.summary
    for key in a.records:
        assert a.records[key].tobytes() == b.records[key].tobytes(), key
    # An episode's numbers do not depend on the other scenarios of the batch.
    part = evaluate(GuidancePolicy(), sc[40:77])
    for key in part.records:
        assert part.records[key].tobytes() == a.records[key][40:77].tobytes(), key


def test_harness_records_equal_the_gymnasium_env():
    """What the harness reports is exactly what a user gets stepping gym.make's env."""
    sc = make_scenarios(4, split="validation", dispersion_scale=3.0)
    records = evaluate(GuidancePolicy(), sc).records
    for i, row in enumerate(sc):
        env = gym.make(ENV_ID)
        policy = GuidancePolicy()
        obs, _ = env.reset(options={"scenario": dict(zip(SCENARIO_KEYS, row))})
        memory = None
        while True:
            action, memory = policy.predict(obs, state=memory)
            obs, _r, te, tr_, info = env.step(action)
            if te or tr_:
                break
        for key in ("landing_speed", "fuel_used", "touchdown_time", "burn_time"):
            assert info[key] == records[key][i], (i, key)


def test_cli_summary_identical_in_a_fresh_process(capsys):
    args = ["evaluate", "--policy", "guidance", "--episodes", "40", "--dispersion-scale", "2",
            "--json", "--no-progress"]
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
            assert main(["leaderboard", "--episodes", "30", "--no-agents", "--no-progress",
                         "--output-dir", "out"]) == 0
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


# -- bad input: a clear error naming what is wrong, and no partial output --------------------------


@pytest.mark.parametrize(
    "action",
    [np.array([np.nan], np.float32), np.array([-np.inf]), np.zeros(0), np.zeros((1, 1)),
     np.zeros((2, 1)), "full", None, [0.1, 0.2], {"throttle": 1.0}],
    ids=["nan", "-inf", "empty", "(1,1)", "(2,1)", "str", "None", "list2", "dict"],
)
def test_bad_actions_through_gym_make(action):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    env.step(np.array([-1.0], np.float32))
    before = env.unwrapped.state_vector
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state_vector, before)
    env.step(np.array([-1.0], np.float32))  # still usable


@pytest.mark.parametrize(
    "options,match",
    [({"scenario": {"mass": float("nan")}}, r"scenario\['mass'\]"),
     ({"scenario": {"beta": -1.0}}, r"scenario\['beta'\]"),
     ({"scenario": {"cx": "big"}}, r"scenario\['cx'\].*number"),
     ({"scenario": ["mass", 0.01]}, "mapping"),
     ({"scenario": {"Mass": 0.01}}, "unknown key.*Mass"),
     ({"scenarios": [{}]}, "unknown key.*scenarios")],
)
def test_bad_reset_options_name_the_problem(options, match):
    env = SoftLandingEnv()
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)


def test_harness_rejects_misshapen_scenarios_and_actions():
    guidance = GuidancePolicy()
    for bad in (np.zeros((10, 4)), np.zeros(5), np.zeros((0, 5)), []):
        with pytest.raises(ValueError, match="scenarios must be"):
            evaluate(guidance, bad)

    def two_per_row(obs):  # e.g. a policy built for another action space
        return np.zeros((obs.shape[0], 2))

    def one_short(obs):
        return np.zeros(obs.shape[0] - 1)

    for policy in (two_per_row, one_short):
        policy.batched = True
        with pytest.raises(ValueError, match=r"policy returned actions of shape"):
            evaluate(policy, np.zeros((3, 5)))

    with pytest.raises(ValueError, match="NaN or infinite"):
        evaluate(lambda o: np.array([np.inf]), np.zeros((2, 5)))
    with pytest.raises(ValueError, match=r"scenario\['speed'\]"):
        evaluate(guidance, np.array([[0.0, np.nan, 0.0, 0.0, 0.0]]))


def test_cli_unknown_policy_in_a_subprocess(tmp_path):
    out = tmp_path / "out"
    proc = _cli("evaluate", "--policy", "hoverslam9000", "--episodes", "5", "--output", str(out))
    assert proc.returncode == 2
    assert "unknown policy 'hoverslam9000'" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()


@pytest.mark.parametrize(
    "content,match",
    [('[{"mass": 0.01}, {"masss": 0.01}]', r"unknown key.*masss"),
     ('{"mass": 0.01}', "non-empty JSON list"),
     ("[]", "non-empty JSON list"),
     ('[{"mass": NaN}]', r"scenario\['mass'\] must be finite"),
     ('[{"speed": -1.5}]', r"scenario\['speed'\]"),
     ('[{"cx": "x"}]', r"scenario\['cx'\] must be a number"),
     ('[[0.1, 0.2]]', "mapping"),
     ('[{"mass": 0.01}', "not valid JSON")],
)
def test_bad_scenario_file_writes_nothing(tmp_path, capsys, content, match):
    path = tmp_path / "scenarios.json"
    path.write_text(content)
    out = tmp_path / "out"
    assert main(["evaluate", "--policy", "lqr", "--scenario-file", str(path), "--output", str(out),
                 "--no-progress"]) == 2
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
        (["evaluate", "--policy", "lqr", "--episodes", "5", "--output", str(a_file / "sub")],
         "is a file"),
        (["leaderboard", "--episodes", "5", "--no-agents", "--no-progress", "--output-dir",
          str(a_file)], "--output-dir"),
        (["leaderboard", "--policy", str(tmp_path / "nope.zip"), "--output-dir",
          str(tmp_path / "lb")], "no such file"),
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
        assert main(["evaluate", "--policy", str(path), "--episodes", "3", "--output", str(out),
                     "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, err
        assert not out.exists()
    with pytest.raises(ValueError, match="holds a PPO model, not SAC"):
        agents.load(good, algo="sac")
    assert truncated.read_bytes() == data[: len(data) // 3]  # inputs are never touched


# -- atomic files -----------------------------------------------------------------------------------


def _fake_entries(p_soft):
    from softland_env.harness import summarize
    from softland.leaderboard import Entry

    speeds = np.array([0.5, 1.0, 3.0, 9.0])
    s = summarize(speeds, np.full(4, 1700.0), np.full(4, 1690.0))
    s.update(p_soft_2=p_soft)
    return [Entry("fake", "baseline", None, results={1.0: s}, landing_speeds={1.0: speeds})]


@pytest.mark.parametrize("crash", [RuntimeError("disk on fire"), KeyboardInterrupt()],
                         ids=["error", "ctrl-c"])
def test_crash_mid_write_keeps_the_previous_leaderboard(leaderboard_runs, tmp_path, monkeypatch,
                                                        crash):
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
        leaderboard.write_outputs({"SoftLanding-v0": _fake_entries(0.123)}, (1.0,), out, 4,
                                  "softland leaderboard")
    monkeypatch.setattr(json, "dump", real_dump)
    assert (out / "leaderboard.json").read_bytes() == before
    json.loads(before)  # still a complete file
    assert sorted(p.name for p in out.iterdir()) == sorted(LEADERBOARD_FILES), "temp file left"
    # the files written before the crash were replaced whole
    assert "| 1 | fake |" in (out / "leaderboard.md").read_text()


def test_crash_mid_csv_keeps_the_previous_evaluation(tmp_path, monkeypatch):
    import csv

    result = evaluate(GuidancePolicy(), make_scenarios(5))
    paths = result.save(tmp_path, "guidance")
    before = {k: p.read_bytes() for k, p in paths.items()}

    def rows_then_crash(self, rows):
        self.writerow(next(iter(rows)))
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv.DictWriter, "writerows", rows_then_crash)
    worse = EvaluationResult(result.records, result.scenarios, {"episodes": -1}, {})
    with pytest.raises(OSError, match="No space"):
        worse.save(tmp_path, "guidance")
    assert {k: p.read_bytes() for k, p in paths.items()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["guidance.csv", "guidance.json"]

    def boom(f):
        f.write("partial")
        raise ValueError("stop")

    target = tmp_path / "new.txt"
    with pytest.raises(ValueError):
        atomic_write(target, boom)
    assert not target.exists() and len(list(tmp_path.iterdir())) == 2


# -- an interrupted training run resumes from its checkpoint ----------------------------------------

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


def _complete_zip(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            return "policy.pth" in z.namelist() and z.testzip() is None
    except (zipfile.BadZipFile, OSError, EOFError):
        return False


def test_interrupted_training_resumes_to_the_same_total(tmp_path):
    pytest.importorskip("agents.train")
    total = 2048  # a whole number of rollouts (2 envs x 64 steps) and of checkpoints
    config = tmp_path / "ppo_tiny.yml"
    config.write_text(TRAIN_CONFIG)
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "agents.train", "--algo", "ppo", "--config", str(config),
           "--total-timesteps", str(total), "--output-dir", str(run), "--eval-freq", "0",
           "--checkpoint-freq", "512", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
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

    resumed = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=120)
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


# -- pickling, copies, worker processes -------------------------------------------------------------


def _actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, n)


@pytest.mark.parametrize("make", [lambda: gym.make(ENV_ID, max_ignitions=2),
                                  lambda: SoftLandingEnv(max_ignitions=2, render_mode="rgb_array")],
                         ids=["gym.make", "raw+render"])
def test_pickle_and_deepcopy_mid_episode_continue_identically(make):
    env = make()
    env.reset(seed=5)
    for a in _actions(120, seed=1):
        env.step(np.array([a], dtype=np.float32))
    if env.render_mode == "rgb_array":
        env.render()
    pickled = pickle.loads(pickle.dumps(env))
    copied = copy.deepcopy(env)
    rest = _actions(600, seed=2)
    reference = _continue(env, rest)
    assert len(reference) > 3
    assert _continue(pickled, rest) == reference
    assert _continue(copied, rest) == reference


def test_vector_envs_pickle_and_copy():
    pytest.importorskip("softland_env.vector")
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=9)
    acts = _actions(3 * 400, seed=3).reshape(400, 3, 1).astype(np.float32)
    for a in acts[:50]:
        envs.step(a)
    twins = [pickle.loads(pickle.dumps(envs)), copy.deepcopy(envs)]

    def run(e):
        return [np.concatenate([np.ravel(x) for x in e.step(a)[:4]]).tobytes() for a in acts[50:]]

    ref = run(envs)
    for twin in twins:
        assert run(twin) == ref


def test_sb3_subproc_vec_env_matches_dummy():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import multiprocessing as mp

    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    kwargs = {"max_time": 3.0, "max_ignitions": 2}
    sub = make_vec_env(ENV_ID, n_envs=2, seed=4, env_kwargs=kwargs, vec_env_cls=SubprocVecEnv,
                       vec_env_kwargs={"start_method": method})
    dummy = make_vec_env(ENV_ID, n_envs=2, seed=4, env_kwargs=kwargs, vec_env_cls=DummyVecEnv)
    try:
        np.testing.assert_array_equal(sub.reset(), dummy.reset())
        ends = 0
        for a in _actions(2 * 300, seed=6).reshape(300, 2, 1).astype(np.float32):
            o1, r1, d1, i1 = sub.step(a)
            o2, r2, d2, i2 = dummy.step(a)
            np.testing.assert_array_equal(o1, o2)
            # DummyVecEnv keeps rewards in a float32 buffer, SubprocVecEnv stacks the floats
            np.testing.assert_array_equal(r1.astype(np.float32), r2)
            np.testing.assert_array_equal(d1, d2)
            for x, y in zip(i1, i2):
                if "terminal_observation" in y:
                    ends += 1
                    np.testing.assert_array_equal(x["terminal_observation"],
                                                  y["terminal_observation"])
                    np.testing.assert_equal(x["landing_speed"], y["landing_speed"])
                    assert x["episode"]["r"] == y["episode"]["r"]
        assert ends >= 4
        assert sub.get_attr("max_ignitions") == [2, 2]
    finally:
        sub.close()
        dummy.close()


# -- physics at the edges ---------------------------------------------------------------------------


def _reference(env, flows):
    p = env._physical
    return reference_episode(flows, env.stage.initial_altitude, p[tr.P_INITIAL_SPEED],
                             p[tr.P_INITIAL_MASS], p[tr.P_EXHAUST_VELOCITY], p[tr.P_DRAG_AREA])


@pytest.mark.parametrize("scenario", [{}, dict(zip(SCENARIO_KEYS, CORNERS[0])),
                                      dict(zip(SCENARIO_KEYS, CORNERS[-1]))],
                         ids=["nominal", "all-4sigma", "all+4sigma"])
def test_engine_never_lit_lands_at_the_free_fall_speed(scenario):
    env = SoftLandingEnv()
    obs, terminated, info = _fly_constant(env, -1.0, scenario)
    vk, fuel, t, stopped = _reference(env, [])
    assert terminated and np.isfinite(info["landing_speed"])
    assert abs(info["landing_speed"] - vk) < 1e-3 and abs(info["touchdown_time"] - t) < 1e-4
    assert 170 < vk < 210  # the study's free fall reaches ~184 m/s
    assert info["fuel_used"] == 0.0 and info["burn_time"] == 0.0 and fuel == 0.0
    assert np.isnan(info["ignition_altitude"]) and np.isnan(info["stop_altitude"])
    assert not info["engine_stopped_above_ground"] and not stopped
    assert obs[5] == 1.0  # the ignition was never used


@pytest.mark.parametrize("scenario", [{}, dict(zip(SCENARIO_KEYS, CORNERS[5]))],
                         ids=["nominal", "corner"])
def test_engine_lit_at_2000_m_stops_high_then_falls_hard(scenario):
    env = SoftLandingEnv()
    obs, terminated, info = _fly_constant(env, 1.0, scenario)  # full throttle from the first cycle
    vk, fuel, t, stopped = _reference(env, [325.0] * 5000)
    assert terminated and np.isfinite(info["landing_speed"])
    assert info["ignition_altitude"] == 2000.0
    assert info["engine_stopped_above_ground"] and stopped and info["stop_altitude"] > 1500.0
    assert info["landing_speed"] > 100.0  # a free fall of some 1.6 km
    assert abs(info["landing_speed"] - vk) < 0.05 and abs(info["touchdown_time"] - t) < 1e-3
    assert abs(info["fuel_used"] - fuel) < 0.5
    assert info["fuel_used"] == pytest.approx(325.0 * info["burn_time"], rel=1e-12)
    assert obs[3] == 0.0 and obs[5] == 0.0


def _fly_constant_from_here(env, action=1.0):
    for _ in range(5000):
        obs, _r, te, tr_, info = env.step(np.array([action]))
        if te or tr_:
            return obs, te, info
    raise AssertionError("episode did not end")


def test_relight_after_the_stop_burns_while_falling():
    """max_ignitions=2: the engine stops itself at V = 0, the stage falls, a relight burns (V > 0)
    until V = 0 again, and then no ignition is left."""
    env = SoftLandingEnv(max_ignitions=2)
    env.reset(options={"scenario": {}})
    k = 0
    while True:
        obs, _r, te, _tr, _i = env.step(np.array([1.0]))
        k += 1
        if obs[3] == 0.0:  # stopped by V = 0
            break
    s = env.state_vector
    assert not te and s[tr.S_STOP_ALTITUDE] > 1500 and s[tr.S_IGNITIONS_LEFT] == 1
    assert 0.0 < s[tr.S_SPEED] < 9.81 * 0.04 + 1e-9  # what is left of the cycle was free fall
    # keep the engine off until the stage falls fast again, then relight
    while env.state_vector[tr.S_SPEED] < 100.0:
        env.step(np.array([-1.0]))
    before = env.state_vector
    obs, _r, te, _tr, _i = env.step(np.array([1.0]))
    after = env.state_vector
    assert obs[3] == 1.0 and after[tr.S_IGNITIONS_LEFT] == 0
    assert after[tr.S_FUEL_USED] - before[tr.S_FUEL_USED] == pytest.approx(325.0 * 0.04, rel=1e-9)
    assert after[tr.S_SPEED] < before[tr.S_SPEED]
    while obs[3] > 0:
        obs, _r, te, _tr, info = env.step(np.array([1.0]))
    assert not te and 0.0 < env.state_vector[tr.S_SPEED] < 0.4  # second stop at V = 0
    assert env.state_vector[tr.S_STOP_ALTITUDE] == s[tr.S_STOP_ALTITUDE]  # the first stop is kept
    obs, *_ = env.step(np.array([1.0]))
    assert obs[3] == 0.0  # no ignition left
    _o, te, info = _fly_constant_from_here(env)
    assert te and info["landing_speed"] > 50
    assert info["fuel_used"] == pytest.approx(325.0 * info["burn_time"], rel=1e-12)


def test_engine_lit_at_zero_speed_shuts_down_at_once():
    """Documented: an engine lit while V <= 0 shuts down at once (no fuel, the stage falls).
    V = 0 at the start of a cycle is set directly: in flight the stop lies inside a cycle."""
    env = SoftLandingEnv(max_ignitions=2)
    env.reset(options={"scenario": {}})
    env._state[tr.S_ALTITUDE] = 900.0
    env._state[tr.S_SPEED] = 0.0
    obs, _r, te, _tr, _i = env.step(np.array([1.0]))
    s = env.state_vector
    assert not te and obs[3] == 0.0 and s[tr.S_FLOW] == 0.0
    assert s[tr.S_FUEL_USED] == 0.0 and s[tr.S_BURN_TIME] == 0.0
    assert s[tr.S_SPEED] == pytest.approx(9.81 * 0.04, rel=1e-3) and s[tr.S_ALTITUDE] < 900.0
    assert s[tr.S_STOP_ALTITUDE] == 900.0 and s[tr.S_IGNITIONS_LEFT] == 1  # the try used one
    env.step(np.array([1.0]))  # falling now (V > 0): the second ignition burns, until V = 0
    s = env.state_vector
    assert s[tr.S_IGNITIONS_LEFT] == 0 and 0.0 < s[tr.S_FUEL_USED] < 325.0 * 0.04
    assert s[tr.S_FUEL_USED] == pytest.approx(325.0 * s[tr.S_BURN_TIME], rel=1e-12)


def test_touchdown_at_the_instant_of_the_stop_counts_as_a_landing():
    """A perfect hoverslam: the stage reaches the ground as its speed reaches 0 (the altitude was
    found by bisection; the state is set directly at the start of the cycle). Before the clamp in
    physics.advance (commit 355ca6a) the located touchdown came out at -1.5e-11 m/s and the record
    read "not landed" (landing_speed NaN, is_success False) although the episode terminated."""
    env = SoftLandingEnv()
    env.reset(options={"scenario": {}})
    env._state[tr.S_ALTITUDE] = 0.010374443572703205
    env._state[tr.S_SPEED] = 1.0
    env._state[tr.S_MASS] = 15500.0
    env._state[tr.S_FLOW] = 325.0
    _obs, _r, terminated, truncated, info = env.step(np.array([1.0]))
    assert terminated and not truncated
    assert info["landing_speed"] >= 0.0 and info["is_success"], info
    assert info["landing_speed"] < 1e-6 and np.isfinite(info["touchdown_time"])


def test_all_32_four_sigma_corners():
    corners = CORNERS
    assert corners.shape == (32, 5) and len({tuple(np.sign(r)) for r in corners}) == 32
    guided = evaluate(GuidancePolicy(), corners)
    r = guided.records
    assert guided.summary["landed"] == 32 and not r["truncated"].any()
    for key in ("landing_speed", "fuel_used", "touchdown_time", "burn_time"):
        assert np.all(np.isfinite(r[key])), key
    assert np.all(r["landing_speed"] < 2.0), r["landing_speed"]
    assert np.all(r["fuel_used"] <= 325.0 * r["burn_time"] * (1 + 1e-12))
    free = evaluate(lambda o: np.array([-1.0]), corners).records
    assert np.all(np.isfinite(free["landing_speed"])) and np.all(free["landing_speed"] > 150)
    full = evaluate(lambda o: np.array([1.0]), corners).records
    assert np.all(np.isfinite(full["landing_speed"]))
    assert np.all(full["engine_stopped_above_ground"])
