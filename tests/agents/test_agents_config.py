"""agents.config (YAML as data) and the dataclass command line of agents.train."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from agents import config as C
from agents import train as T
from agents.dataclass_cli import flag
from agents.evaluation import EVAL_CARRIED_SETTINGS
from softland_env import ENV_ID, ENV_IDS
from softland_env.params import EnvParams

TINY = {"n_envs": 2, "policy": "MlpPolicy", "n_steps": 64, "batch_size": 64}


def test_hyperparameter_files_are_rl_zoo_format_and_plain_data() -> None:
    for algo in ("ppo", "sac"):
        text = (C.HYPERPARAMS_DIR / f"{algo}.yml").read_text()
        assert set(yaml.safe_load(text)) <= set(ENV_IDS) and ENV_ID in yaml.safe_load(text)
        hp = C.load_hyperparams(algo)
        settings = C.split_hyperparams(algo, hp)
        assert settings["n_envs"] >= 1 and settings["n_timesteps"] > 0
        assert isinstance(hp["policy_kwargs"], dict)  # a YAML mapping, never Python source
        assert settings["model_kwargs"]["policy_kwargs"] == hp["policy_kwargs"]
        assert set(settings["env_kwargs"]) <= set(EnvParams.field_names())
        assert settings["env_wrapper"] == "agents.wrappers.LitThrottle"
        lr = settings["model_kwargs"]["learning_rate"]
        assert callable(lr) and lr(1.0) == float(hp["learning_rate"][4:]) and lr(0.0) == 0.0
    assert C.load_hyperparams("ppo")["policy_kwargs"] == {
        "log_std_init": -1.0,
        "net_arch": {"pi": [64, 64], "vf": [64, 64]},
    }
    assert C.load_hyperparams("sac")["policy_kwargs"] == {"net_arch": [64, 64]}


@pytest.mark.parametrize(
    "key,value",
    [
        ("policy_kwargs", "dict(net_arch=[16, 16])"),
        ("policy_kwargs", "__import__('os').system('echo evaluated')"),
        ("normalize", "dict(norm_obs=True, norm_reward=False)"),
    ],
)
def test_a_python_expression_string_is_rejected_not_evaluated(
    tmp_path: Path, key, value, capfd
) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({ENV_ID: {**TINY, key: value}}))
    hp = C.load_hyperparams("ppo", path)
    with pytest.raises(ValueError, match=rf"{key} must be a YAML mapping .*not evaluated"):
        C.split_hyperparams("ppo", hp)
    assert "evaluated" not in capfd.readouterr().out


def test_schedules_are_parsed_not_evaluated() -> None:
    lin = C.parse_schedule("learning_rate", "lin_3e-4")
    assert lin(1.0) == 3e-4 and lin(0.5) == 0.5 * 3e-4
    assert lin(-0.02) == 0.0  # the overshooting last rollout: never a negative learning rate
    assert C.parse_schedule("clip_range", 0.2) == 0.2
    assert C.parse_schedule("learning_rate", "3e-4") == 3e-4  # YAML 1.1 reads 3e-4 as a string
    for bad in ("lin_", "exp_0.1", "lin_1e-3 + 1", "2*3", True, None, [1e-3]):
        with pytest.raises(ValueError, match="must be a number or 'lin_<float>'"):
            C.parse_schedule("learning_rate", bad)


def test_env_kwargs_are_checked_against_env_params() -> None:
    settings = C.split_hyperparams(
        "ppo", {**TINY, "env_kwargs": {"max_ignitions": 2, "dispersion_scale": 0.0}}
    )
    assert settings["env_kwargs"] == {"max_ignitions": 2, "dispersion_scale": 0.0}
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['fuel_penality'\]"):
        C.split_hyperparams("ppo", {**TINY, "env_kwargs": {"fuel_penality": 0.01}})
    with pytest.raises(ValueError, match="max_ignitions"):
        C.split_hyperparams("ppo", {**TINY, "env_kwargs": {"max_ignitions": 0}})
    with pytest.raises(ValueError, match="env_kwargs must be a YAML mapping"):
        C.split_hyperparams("ppo", {**TINY, "env_kwargs": "dict(max_ignitions=2)"})


def test_validation_carries_over_only_named_env_settings() -> None:
    assert set(EVAL_CARRIED_SETTINGS) <= set(EnvParams.field_names())
    assert not {"dispersion", "dispersion_scale"} & set(EVAL_CARRIED_SETTINGS)


def test_unsupported_and_malformed_entries() -> None:
    with pytest.raises(ValueError, match="'vec_env_wrapper' is not supported"):
        C.split_hyperparams("ppo", {**TINY, "vec_env_wrapper": "a.B"})
    assert C.split_hyperparams("ppo", {**TINY, "frame_stack": 4})["frame_stack"] == 4
    assert C.split_hyperparams("ppo", TINY)["frame_stack"] == 1
    with pytest.raises(ValueError, match="frame_stack must be an integer >= 1"):
        C.split_hyperparams("ppo", {**TINY, "frame_stack": 0})
    with pytest.raises(ValueError, match="env_wrapper must be one dotted class name"):
        C.split_hyperparams("ppo", {**TINY, "env_wrapper": ["a.B", "c.D"]})
    with pytest.raises(ValueError, match="callback 'agents.callbacks.Nope' cannot be imported"):
        C.split_hyperparams("ppo", {**TINY, "callback": "agents.callbacks.Nope"})
    with pytest.raises(ValueError, match="noise_type 'ou' is not supported"):
        C.split_hyperparams("sac", {**TINY, "noise_type": "ou"})
    s = C.split_hyperparams(
        "sac",
        {
            **TINY,
            "normalize": {"norm_reward": False},
            "train_freq": [1, "episode"],
            "noise_type": "normal",
        },
    )
    assert s["normalize"] is True and s["normalize_kwargs"] == {"norm_reward": False}
    assert s["model_kwargs"]["train_freq"] == (1, "episode")
    assert "action_noise" in s["model_kwargs"]


# -- the dataclass command line --------------------------------------------------------------------

#: A value for every field of TrainArgs, none of them its default.
EVERY_FIELD = {
    "algo": "sac",
    "env": "SoftLandingHard-v0",
    "config": "my.yml",
    "total_timesteps": 5,
    "seed": 3,
    "n_envs": 2,
    "output_dir": "out/x",
    "resume": True,
    "eval_freq": 7,
    "eval_episodes": 9,
    "checkpoint_freq": 11,
    "progress": False,
    "verbose": 2,
}


def test_cli_parses_every_field() -> None:
    names = [f.name for f in dataclasses.fields(T.TrainArgs)]
    assert sorted(names) == sorted(EVERY_FIELD), "a new field needs a value in EVERY_FIELD"
    defaults = T.TrainArgs()
    argv: list[str] = []
    for name, value in EVERY_FIELD.items():
        assert getattr(defaults, name) != value, name
        if isinstance(value, bool):
            argv.append(flag(name) if value else "--no-" + flag(name)[2:])
        else:
            argv += [flag(name), str(value)]
    assert T.parse_args(argv) == T.TrainArgs(**EVERY_FIELD)
    # the defaults of the command line are the dataclass's own
    assert T.parse_args([]) == defaults
    # the flags of before the dataclass still work (tests/agents/test_agents_resume.py runs them)
    args = T.parse_args(["--algo", "ppo", "--no-progress", "--resume", "--eval-freq", "0"])
    assert (args.progress, args.resume, args.eval_freq) == (False, True, 0)


def test_cli_rejects_unknown_flags_and_bad_values(capsys) -> None:
    for argv, needle in (
        (["--total-timestep", "5"], "unrecognized arguments"),
        (["--algo", "dqn"], "invalid choice"),
        (["--seed", "x"], "invalid int value"),
        (["--eval-freq", "-1"], "eval_freq must be an integer >= 0"),
    ):
        with pytest.raises(SystemExit) as exc:
            T.parse_args(argv)
        assert exc.value.code == 2
        assert needle in capsys.readouterr().err, argv


def test_help_shows_the_field_help_and_defaults(capsys) -> None:
    with pytest.raises(SystemExit):
        T.parse_args(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    for f in dataclasses.fields(T.TrainArgs):
        assert flag(f.name) in out
        assert " ".join(f.metadata["help"].split()) in out, f.name
    assert "(default: 25000)" in out and "(default: None)" not in out


def test_train_args_validate() -> None:
    assert T.TrainArgs(algo="PPO").algo == "ppo"
    with pytest.raises(ValueError, match="algo must be one of"):
        T.TrainArgs(algo="a2c")
    with pytest.raises(ValueError, match="n_envs must be an integer >= 1"):
        T.TrainArgs(n_envs=0)
    assert T.TrainArgs().run_dir == Path("runs/ppo")


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_rl_zoo3_trains_from_the_shipped_yaml(tmp_path: Path, algo) -> None:
    """The optional ``zoo`` extra: rl-zoo3 reads the same files (mapping policy_kwargs included)."""
    pytest.importorskip("rl_zoo3")
    import os
    import subprocess
    import sys

    import agents

    root = Path(__file__).resolve().parents[2]
    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        algo,
        "--env",
        ENV_ID,
        "--gym-packages",
        "softland_env",
        "--conf-file",
        f"agents/hyperparams/{algo}.yml",
        "-n",
        "2048",
        "--eval-freq",
        "-1",
        "-f",
        str(tmp_path),
        "--seed",
        "0",
        "--num-threads",
        "1",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (model,) = tmp_path.glob(f"{algo}/{ENV_ID}_*/{ENV_ID}.zip")
    policy = agents.load(model, algo=algo, action_transform="lit_throttle")
    assert (
        policy.model.policy_kwargs["net_arch"]
        == C.load_hyperparams(algo)["policy_kwargs"]["net_arch"]
    )


def test_warm_start_entry_is_checked() -> None:
    spec = {"imitation": {"episodes": 10}, "freeze_actor_steps": 5, "behavior_penalty": 1.0}
    out = C.split_hyperparams("sac", {**TINY, "warm_start": spec})["warm_start"]
    assert out == {
        "imitation": {"episodes": 10},
        "freeze_actor_steps": 5,
        "actor_log_std": None,
        "behavior_penalty": 1.0,
        "actor_lr_scale": 1.0,
    }
    assert C.split_hyperparams("ppo", TINY)["warm_start"] is None
    with pytest.raises(ValueError, match="warm_start: unknown key"):
        C.split_hyperparams("ppo", {**TINY, "warm_start": {"imitaton": {}}})
    with pytest.raises(ValueError, match="freeze_actor_steps must be an integer >= 0"):
        C.split_hyperparams("ppo", {**TINY, "warm_start": {"freeze_actor_steps": -1}})
    with pytest.raises(ValueError, match="behavior_penalty must be a number >= 0"):
        C.split_hyperparams("sac", {**TINY, "warm_start": {"behavior_penalty": "big"}})


def test_hyperparams_are_read_per_env(tmp_path) -> None:
    path = tmp_path / "h.yml"
    path.write_text("SoftLandingHard-v0:\n  n_envs: 3\n")
    assert C.load_hyperparams("ppo", path, "SoftLandingHard-v0")["n_envs"] == 3
    with pytest.raises(ValueError, match="no entry for 'SoftLanding-v0'.*SoftLandingHard-v0"):
        C.load_hyperparams("ppo", path)
    for name in ("ppo-finetune", "sac-finetune"):  # the shipped recipes parse
        hp = C.load_hyperparams("ppo", C.HYPERPARAMS_DIR / f"{name}.yml")
        assert C.split_hyperparams(name[:3], hp)["warm_start"]["imitation"]
    hard = C.load_hyperparams("ppo", C.HYPERPARAMS_DIR / "ppo-hard.yml", "SoftLandingHard-v0")
    assert C.split_hyperparams("ppo", hard)["frame_stack"] > 1
