"""The native vector env (Gymnasium) and its SB3 VecEnv: equivalence with single envs, autoreset,
options, errors, and a short real PPO run."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import softland_env  # registers SoftLanding-v0
from softland_env import transition as tr
from softland_env.batch import EnvBatch
from softland_env.vertical import SoftLandingVectorEnv

ENV_ID = "SoftLanding-v0"


def make_vec(num_envs: int, **kwargs: Any) -> SoftLandingVectorEnv:
    return gym.make_vec(
        ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


def assert_same(a: Any, b: Any, path: str = "") -> None:
    """Exact equality of nested infos/arrays, NaN equal to NaN, types and dtypes included."""
    assert type(a) is type(b), f"{path}: {type(a)} != {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, np.ndarray):
        assert (a.dtype, a.shape) == (b.dtype, b.shape), (
            f"{path}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
        )
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b or (a != a and b != b), f"{path}: {a!r} != {b!r}"


def info_row(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Env ``i``'s entries of a vector info dict (masks dropped)."""
    return {
        key: info_row(value, i) if isinstance(value, dict) else value[i]
        for key, value in infos.items()
        if not key.startswith("_")
    }


def random_actions(n_steps: int, num_envs: int, seed: int = 0) -> np.ndarray:
    """Throttle commands with the engine lit about 2/3 of the time, so episodes vary."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.5, 1.0, size=(n_steps, num_envs, 1)).astype(np.float32)


# -- construction ----------------------------------------------------------------------------------


def test_make_vec_returns_native_vector_env():
    envs = make_vec(4, dispersion_scale=2.0)
    single = gym.make(ENV_ID)
    assert isinstance(envs, SoftLandingVectorEnv)
    assert envs.num_envs == 4
    assert envs.spec is not None and envs.spec.id == ENV_ID
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == gym.vector.utils.batch_space(single.observation_space, 4)
    assert envs.action_space == gym.vector.utils.batch_space(single.action_space, 4)
    obs, info = envs.reset(seed=0)
    assert obs.dtype == np.float32 and obs in envs.observation_space
    assert info["_scenario"].all()
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space
    assert rew.dtype == np.float64 and term.dtype == np.bool_ and trunc.dtype == np.bool_
    assert info == {}  # nothing finished: the common step builds no info
    envs.close()


@pytest.mark.filterwarnings("ignore:.*render_mode")
@pytest.mark.parametrize(
    "kwargs",
    [{"max_ignitions": 0}, {"dispersion": {"nope": 0.1}}, {"max_time": -1.0}, {"render_mode": "x"}],
)
def test_invalid_arguments_rejected_like_single_env(kwargs):
    with pytest.raises(ValueError):
        gym.make(ENV_ID, **kwargs).unwrapped  # noqa: B018
    with pytest.raises(ValueError):
        make_vec(2, **kwargs)


def test_invalid_num_envs():
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError):
            SoftLandingVectorEnv(num_envs=bad)


# -- equivalence -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, n_steps",
    [({"max_ignitions": 3}, 420), ({"max_time": 3.0, "dispersion_scale": 2.0}, 300)],
)
def test_vector_env_equals_single_envs(kwargs, n_steps):
    """N gym.make envs seeded s+i, autoreset on the next step, vs one make_vec seeded s."""
    n, seed = 6, 11
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    envs = make_vec(n, **kwargs)
    obs_v, _ = envs.reset(seed=seed)
    obs_s = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(obs_v, obs_s)
    pending = [False] * n
    ends = terminations = 0
    for actions in random_actions(n_steps, n):
        obs_v, rew_v, term_v, trunc_v, info_v = envs.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:  # next-step autoreset: reset obs, reward 0, no flags
                obs, _ = env.reset()
                rew, term, trunc, info = 0.0, False, False, {}
            else:
                obs, rew, term, trunc, info = env.step(actions[i])
            pending[i] = term or trunc
            np.testing.assert_array_equal(obs_v[i], obs)
            assert rew_v[i] == rew and term_v[i] == term and trunc_v[i] == trunc
            if term or trunc:
                ends += 1
                terminations += term
                assert info_v["_landing_speed"][i]
                np.testing.assert_equal(info_v["landing_speed"][i], info["landing_speed"])
                assert info_v["is_success"][i] == info["is_success"]
                assert info_v["fuel_used"][i] == info["fuel_used"]
            elif "_landing_speed" in info_v:
                assert not info_v["_landing_speed"][i]
    assert ends >= n  # every env crossed at least one episode end
    if "max_time" in kwargs:
        assert terminations < ends  # truncations happened
    else:
        assert terminations == ends


def test_infos_equal_sync_vector_env():
    """Reset and step infos (episode-end records, scenarios, masks, dtypes) as SyncVectorEnv's."""
    n, kwargs = 5, {"max_time": 2.0, "max_ignitions": 2}
    envs = make_vec(n, **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
    for a, b in zip(envs.reset(seed=3), sync.reset(seed=3), strict=True):
        assert_same(a, b)
    finished = 0
    for t, actions in enumerate(random_actions(160, n, seed=4)):
        out_v, out_s = envs.step(actions), sync.step(actions)
        for name, a, b in zip(("obs", "rew", "term", "trunc", "info"), out_v, out_s, strict=True):
            assert_same(a, b, f"step {t} {name}")
        finished += int(out_v[2].sum() + out_v[3].sum())
    assert finished >= 2 * n


def landing_policy(obs: np.ndarray) -> np.ndarray:
    """A crude hoverslam: ignite at 30 m/s^2 of stopping deceleration, then throttle to match it."""
    stop = obs[:, 6] * 50.0  # m/s^2
    mass = 20000.0 - obs[:, 4] * 2000.0  # kg, nominal
    flow = mass * (stop + 9.81) / 2766.0  # kg/s
    throttle = np.clip((flow - 195.0) / 130.0, 0.05, 1.0)
    lit = (obs[:, 3] > 0) | (stop > 30.0)
    return np.where(lit, throttle, -1.0).astype(np.float32)[:, None]


def test_landings_match_single_env_records():
    """Powered landings: every record (landing speed, success, ...) equals the single env's."""
    n, kwargs = 4, {"dispersion_scale": 2.0, "soft_landing_speed": 3.0}
    envs = make_vec(n, **kwargs)
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    obs_v, _ = envs.reset(seed=100)
    obs_s = np.stack([env.reset(seed=100 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(obs_v, obs_s)
    records: dict[int, dict] = {}
    vector_infos: dict[int, dict] = {}
    for _ in range(600):
        actions = landing_policy(obs_v)
        obs_v, _, term, trunc, info = envs.step(actions)
        for i, env in enumerate(singles):
            if i in records:
                continue
            obs, _, te, tru, rec = env.step(actions[i])
            np.testing.assert_array_equal(obs, obs_v[i])
            if te or tru:
                assert te and term[i]
                records[i] = rec
                vector_infos[i] = info_row(info, i)
        if len(records) == n:
            break
    assert len(records) == n
    assert all(r["landing_speed"] < 10.0 for r in records.values())
    successes = [r["is_success"] for r in records.values()]
    assert any(successes) and not all(successes)
    for i, rec in records.items():
        for key, value in rec.items():
            got = vector_infos[i][key]
            if key == "scenario":
                assert got == value
            else:
                np.testing.assert_equal(got, value, err_msg=key)


def test_batch_record_equals_episode_record():
    batch = EnvBatch(3)
    batch.reset_rows(range(3), seeds=[1, 2, 3])
    from softland_env.batch import episode_record

    for i in range(3):
        expected = episode_record(
            batch.family, batch.params, batch.state[i], batch.scenario_dict(i), 2.0
        )
        assert_same(batch.episode_record(i), expected)


# -- autoreset and options -------------------------------------------------------------------------


def test_next_step_autoreset():
    n = 3
    envs = make_vec(
        n, max_time=0.2, dispersion_scale=0.0
    )  # truncation after 5 cycles, no dispersion
    first, _ = envs.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, info = envs.step(np.ones((n, 1), np.float32))
    assert trunc.all() and not term.any()
    assert info["_touchdown_time"].all() and np.isnan(info["touchdown_time"]).all()
    # The next step resets every env whatever the action, reward 0, no flags.
    obs, rew, term, trunc, info = envs.step(np.array([[1.0], [-1.0], [0.3]], np.float32))
    np.testing.assert_array_equal(obs, first)
    np.testing.assert_array_equal(rew, 0.0)
    assert not term.any() and not trunc.any()
    assert info["_scenario"].all() and "landing_speed" not in info
    # ...and the step after is an ordinary one.
    obs, rew, term, trunc, info = envs.step(np.ones((n, 1), np.float32))
    assert (rew < 0).all() and info == {}


def test_reset_options_scenario_scenarios_and_mask():
    n = 4
    envs = make_vec(n)
    single = gym.make(ENV_ID)
    scenario = {"mass": -0.05, "speed": 0.05}
    obs, info = envs.reset(seed=0, options={"scenario": scenario})
    ref, _ = single.reset(options={"scenario": scenario})
    np.testing.assert_array_equal(obs, np.tile(ref, (n, 1)))
    np.testing.assert_array_equal(info["scenario"]["mass"], -0.05)

    scenarios = [{"speed": 0.01 * i} for i in range(n)]
    obs, info = envs.reset(options={"scenarios": scenarios})
    for i in range(n):
        np.testing.assert_array_equal(obs[i], single.reset(options={"scenario": scenarios[i]})[0])
    assert envs.batch.scenario_dict(2)["speed"] == 0.02
    obs, info = envs.reset(seed=5, options={"scenarios": [None, {"cx": 0.02}, None, None]})
    np.testing.assert_array_equal(obs[0], single.reset(seed=5)[0])  # None: drawn as usual
    assert info["scenario"]["cx"][1] == 0.02

    # Reset only envs 1 and 3, the others keep flying.
    for _ in range(10):
        obs, *_ = envs.step(np.full((n, 1), 0.5, np.float32))
    mask = np.array([False, True, False, True])
    obs_m, info = envs.reset(seed=[None, 7, None, 9], options={"reset_mask": mask})
    np.testing.assert_array_equal(obs_m[~mask], obs[~mask])
    np.testing.assert_array_equal(obs_m[1], single.reset(seed=7)[0])
    np.testing.assert_array_equal(obs_m[3], single.reset(seed=9)[0])
    np.testing.assert_array_equal(info["_scenario"], mask)


def test_reset_option_errors():
    envs = make_vec(2)
    with pytest.raises(ValueError, match="unknown"):
        envs.reset(options={"bogus": 1})
    with pytest.raises(ValueError):
        envs.reset(options={"scenario": {"mass": 0.0}, "scenarios": [{}, {}]})
    with pytest.raises(ValueError):
        envs.reset(options={"scenarios": [{}]})
    with pytest.raises(ValueError):
        envs.reset(options={"scenario": {"mass": -2.0}})
    with pytest.raises(TypeError):
        envs.reset(options={"reset_mask": [True, False]})
    with pytest.raises(ValueError):
        envs.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(RuntimeError):
        envs.step(np.zeros((2, 1), np.float32))  # never reset


def test_seeding_determinism_and_fresh_arrays():
    envs = make_vec(3)
    obs1, _ = envs.reset(seed=42)
    obs2, _ = envs.reset(seed=[42, 43, 44])
    np.testing.assert_array_equal(obs1, obs2)
    assert not np.array_equal(obs1[0], obs1[1])  # each env draws its own scenario
    a, *_ = envs.step(np.full((3, 1), 0.5, np.float32))
    a_copy = a.copy()
    b, *_ = envs.step(np.full((3, 1), 0.5, np.float32))
    assert a is not b and not np.shares_memory(a, b)
    np.testing.assert_array_equal(a, a_copy)  # earlier results are never overwritten


def test_bad_actions_raise_before_state_changes():
    envs = make_vec(3)
    envs.reset(seed=0)
    before = envs.batch.state.copy()
    for bad in (
        np.array([[0.5], [np.nan], [0.5]], np.float32),
        np.array([[0.5], [np.inf], [0.5]]),
        np.zeros((2, 1), np.float32),
        np.zeros((3, 2), np.float32),
        "fast",
    ):
        with pytest.raises(ValueError):
            envs.step(bad)
    np.testing.assert_array_equal(envs.batch.state, before)
    envs.step(np.zeros(3))  # shape (N,) is accepted too


def test_gymnasium_record_episode_statistics():
    envs = gym.wrappers.vector.RecordEpisodeStatistics(make_vec(2, max_time=0.4))
    envs.reset(seed=0)
    total = np.zeros(2)
    for _ in range(10):
        _, rew, term, trunc, info = envs.step(np.full((2, 1), 0.5, np.float32))
        total += rew
        if (term | trunc).any():
            break
    assert info["_episode"].all()
    np.testing.assert_allclose(info["episode"]["r"], total, rtol=1e-6)
    np.testing.assert_array_equal(info["episode"]["l"], 10)


def test_render_env_zero():
    envs = make_vec(2, render_mode="rgb_array")
    envs.reset(seed=0)
    frame = envs.render()
    assert (
        isinstance(frame, np.ndarray) and frame.shape == (480, 360, 3) and frame.dtype == np.uint8
    )
    envs.close()


# -- Stable-Baselines3 adapter ---------------------------------------------------------------------


def test_sb3_adapter_matches_dummy_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    from softland_env.sb3_vec import SoftLandingVecEnv

    n, kwargs = 5, {"max_time": 3.0, "max_ignitions": 3}
    native = SoftLandingVecEnv(n, seed=3, **kwargs)
    dummy = make_vec_env(ENV_ID, n_envs=n, seed=3, env_kwargs=kwargs)  # Monitor-wrapped envs
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    assert native.reset_infos[0]["scenario"] == dummy.reset_infos[0]["scenario"]
    dones = truncations = 0
    for actions in random_actions(200, n, seed=5):
        obs, rew, done, infos = native.step(actions)
        obs_d, rew_d, done_d, infos_d = dummy.step(actions)
        np.testing.assert_array_equal(obs, obs_d)
        np.testing.assert_array_equal(rew, rew_d)
        np.testing.assert_array_equal(done, done_d)
        assert obs.dtype == np.float32 and rew.dtype == np.float32 and done.dtype == np.bool_
        for info, info_d in zip(infos, infos_d, strict=True):
            assert info.keys() == info_d.keys()
            for key, value in info.items():
                if key == "episode":
                    assert value["r"] == info_d[key]["r"] and value["l"] == info_d[key]["l"]
                else:
                    np.testing.assert_equal(value, info_d[key], err_msg=key)
            if "terminal_observation" in info:
                dones += 1
                truncations += info["TimeLimit.truncated"]
    assert dones >= n and truncations > 0

    with pytest.warns(UserWarning, match="already wrapped with a `Monitor`"):
        monitored = VecMonitor(SoftLandingVecEnv(2, seed=0, max_time=0.4))
    monitored.reset()
    for _ in range(10):
        _, _, done, infos = monitored.step(np.full((2, 1), 0.5, np.float32))
    assert done.all() and infos[0]["episode"]["l"] == 10


def test_sb3_adapter_attribute_api():
    from stable_baselines3.common.monitor import Monitor

    from softland_env.sb3_vec import SoftLandingVecEnv

    venv = SoftLandingVecEnv(3, seed=0, max_time=5.0)
    venv.reset()
    assert venv.get_attr("render_mode") == [None] * 3
    assert venv.get_attr("max_time", indices=[0, 2]) == [5.0, 5.0]
    assert venv.get_attr("scenario", 1)[0] == venv.batch.scenario_dict(1)
    assert venv.has_attr("params") and not venv.has_attr("no_such_thing")
    venv.set_attr("soft_landing_speed", 3.0, indices=1)
    assert venv.get_attr("soft_landing_speed") == [2.0, 3.0, 2.0]
    with pytest.raises(AttributeError):
        venv.set_attr("max_time", 1.0)
    zero = {k: 0.0 for k in softland_env.SCENARIO_KEYS}
    venv.set_attr("sigma", zero, indices=0)
    venv.reset()
    assert venv.get_attr("scenario", 0)[0] == zero  # the new sigma applies at the next reset
    assert venv.env_method("episode_info", indices=0)[0]["fuel_used"] == 0.0
    assert venv.env_is_wrapped(Monitor) == [True] * 3  # Monitor's "episode" info is built in
    assert venv.env_is_wrapped(gym.wrappers.TimeLimit) == [False] * 3
    assert len(venv.seed(5)) == 3
    venv.set_options({"scenario": {"mass": 0.03}})
    obs = venv.reset()
    ref, _ = gym.make(ENV_ID).reset(options={"scenario": {"mass": 0.03}})
    np.testing.assert_array_equal(obs, np.tile(ref, (3, 1)))
    assert venv.reset_infos[2]["scenario"]["mass"] == 0.03
    venv.set_options({"bogus": 1})
    with pytest.raises(ValueError):
        venv.reset()
    with pytest.raises(ValueError):
        venv.step(np.full((3, 1), np.nan, np.float32))
    venv.close()


@pytest.mark.slow
def test_sb3_ppo_trains_saves_reloads(tmp_path):
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO

    from softland_env.sb3_vec import SoftLandingVecEnv

    torch.set_num_threads(1)
    # max_time 4 s: episodes end within the run, so SB3's episode logging is exercised.
    venv = SoftLandingVecEnv(8, seed=0, max_time=4.0)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    assert model.num_timesteps == 2048
    assert len(model.ep_info_buffer) > 0 and len(model.ep_success_buffer) > 0
    assert {"r", "l", "t"} <= set(model.ep_info_buffer[0])
    path = tmp_path / "ppo_softland.zip"
    model.save(path)
    loaded = PPO.load(path, env=SoftLandingVecEnv(8, seed=1), device="cpu")
    obs = venv.reset()
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    loaded.learn(total_timesteps=256)  # the reloaded model keeps training on the native VecEnv
    import warnings

    from stable_baselines3.common.evaluation import evaluate_policy

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "not wrapped with a Monitor" warning
        rewards, lengths = evaluate_policy(
            loaded,
            SoftLandingVecEnv(4, seed=2, max_time=1.0),
            n_eval_episodes=4,
            return_episode_rewards=True,
        )
    assert lengths == [25] * 4 and all(np.isfinite(rewards))


def test_observation_kernels_consistent():
    """observe() on selected rows and observe_batch() agree (the reset path uses the former)."""
    batch = EnvBatch(4)
    batch.reset_rows(range(4), seeds=[0, 1, 2, 3])
    a = np.empty((4, tr.N_OBS), np.float32)
    b = np.empty((4, tr.N_OBS), np.float32)
    batch.observe(a)
    batch.observe(b, range(4))
    np.testing.assert_array_equal(a, b)


# -- fast paths: batched resets, inlined and threaded step kernels ------------------------------


def assert_bits_equal(a: np.ndarray, b: np.ndarray, msg: str = "") -> None:
    """Equality of the bytes (so -0.0 != 0.0 and NaN payloads count)."""
    assert a.dtype == b.dtype and a.shape == b.shape, msg
    assert np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes(), msg


def reference_reset(stage, max_ignitions, rng, sigma, scenario=None):
    """One env's rows as SoftLandingEnv.reset builds them (sample_scenarios + initial_rows)."""
    from softland_env.config import sample_scenarios

    if scenario is None:
        scenario = sample_scenarios(rng, sigma)
    from softland_env.batch import initial_rows
    from softland_env.vertical import VERTICAL

    state = np.zeros(tr.N_STATE)
    params = np.zeros(tr.N_PARAMS)
    cfg = stage.replace(
        max_ignitions=max_ignitions, fuel_penalty=0.0, soft_landing_bonus=0.0, impact_penalty=0.0
    ).kernel_vector()
    initial_rows(VERTICAL, cfg, scenario, state, params)
    return state, params, scenario


def test_batched_reset_equals_single_env_reset():
    """reset_rows (normals drawn per env, rows filled by one kernel) == sample_scenarios +
    initial_rows on each env's own generator: per-env sigmas with zeros, fixed scenarios, seeds,
    and the redraw of a normal beyond 4 sigma."""
    from gymnasium.utils import seeding

    from softland_env.config import SCENARIO_KEYS, TRUNCATION_SIGMAS

    # A seed whose first draws include one beyond 4 sigma (the redraw path).
    truncated_seed = next(
        s
        for s in range(200_000)
        if (np.abs(seeding.np_random(s)[0].standard_normal(5)) > TRUNCATION_SIGMAS).any()
    )
    n = 12
    kwargs = {"dispersion_scale": 3.0, "max_ignitions": 2, "initial_speed": 150}
    batch = EnvBatch(n, **kwargs)
    batch.set_attr(
        "sigma", {"mass": 0.0, "speed": 0.01, "cx": 0.0, "density": 0.02, "beta": 0.0}, 3
    )
    batch.set_attr("sigma", dict.fromkeys(SCENARIO_KEYS, 0.0), 5)
    seeds = [truncated_seed] + list(range(100, 100 + n - 1))
    fixed = [None] * n
    fixed[7] = {"mass": 0.03, "beta": -0.01}
    refs = [seeding.np_random(s)[0] for s in seeds]
    for round_ in range(4):
        batch.reset_rows(
            range(n), seeds=seeds if round_ == 0 else None, scenarios=fixed if round_ == 1 else None
        )
        for i in range(n):
            scenario = fixed[i] if round_ == 1 else None
            state, params, scen = reference_reset(
                batch.params, batch.max_ignitions, refs[i], batch.sigma[i], scenario
            )
            assert_bits_equal(batch.state[i], state, f"round {round_} env {i} state")
            assert_bits_equal(batch.physical[i], params, f"round {round_} env {i} params")
            assert batch.scenario_dict(i) == {k: float(scen.get(k, 0.0)) for k in SCENARIO_KEYS}
    # Partial resets (negative index as Python's) leave the other rows alone.
    before = batch.state.copy()
    batch.reset_rows([2, -1])
    unchanged = [i for i in range(n) if i not in (2, n - 1)]
    assert_bits_equal(batch.state[unchanged], before[unchanged])
    for i in (2, n - 1):
        state, _, _ = reference_reset(batch.params, batch.max_ignitions, refs[i], batch.sigma[i])
        assert_bits_equal(batch.state[i], state)
    with pytest.raises(IndexError):
        batch.reset_rows([n])


def test_step_rows_equals_single_env_kernels():
    """The inlined kernel (and its threaded copy) == the single env's env_step and observe called
    row by row, bit for bit, through ignitions, stops, burnouts, touchdowns and truncations."""
    n = 64
    kwargs = {
        "max_ignitions": 3,
        "max_time": 10.0,
        "dry_mass": 18550.0,
        "dispersion_scale": 3.0,
    }
    batch = EnvBatch(n, **kwargs)
    batch.reset_rows(range(n), seeds=list(range(n)))
    rng = np.random.default_rng(0)
    states = [batch.state.copy() for _ in range(3)]
    all_rows = np.ones(n, dtype=np.bool_)

    def reference(state, params, cfg, actions, active, obs, rewards, terminated, truncated):
        for i in range(state.shape[0]):
            r, te, trunc = tr.env_step(state[i], params[i], cfg, actions[i])
            rewards[i], terminated[i], truncated[i] = r, te, trunc
            tr.observe(state[i], cfg, obs[i])

    kernels = (reference, tr.step_rows, tr.step_rows_parallel)
    finished = 0
    for t in range(400):
        # rows by thirds: random throttle, full throttle (stops in the air, relights, burns
        # out), engine off (touchdown)
        actions = rng.uniform(-1.0, 1.0, n)
        actions[1::3] = 1.0
        actions[2::3] = -1.0
        outs = []
        for kernel, state in zip(kernels, states, strict=True):
            out = (
                np.empty((n, tr.N_OBS), np.float32),
                np.empty(n),
                np.empty(n, np.bool_),
                np.empty(n, np.bool_),
            )
            kernel(state, batch.physical, batch.cfg, actions, all_rows, *out)
            outs.append(out)
        for out, state in zip(outs[1:], states[1:], strict=True):
            assert_bits_equal(state, states[0], f"step {t}")
            for a, b in zip(out, outs[0], strict=True):
                assert_bits_equal(a, b, f"step {t}")
        finished += int(outs[0][2].sum() + outs[0][3].sum())
    assert finished > 0
    # every path of a cycle was taken: touchdowns, stops in the air, burnouts, truncations
    state = states[0]
    assert (state[:, tr.S_LANDING_SPEED] >= 0).any() and (state[:, tr.S_STOP_ALTITUDE] > 0).any()
    assert (state[:, tr.S_MASS] == batch.params.dry_mass).any()
    assert (state[:, tr.S_TIME] >= 10.0 - 1e-9).any()


@pytest.mark.parametrize("front", ["gymnasium", "sb3"])
def test_parallel_step_equals_serial(front, monkeypatch):
    """parallel=True, False and None (auto: threads here) fly the same episodes, bit for bit,
    over a few hundred steps with autoresets."""
    import softland_env.batch as batch_module
    from softland_env.sb3_vec import SoftLandingVecEnv

    monkeypatch.setattr(
        batch_module, "PARALLEL_MIN_ENVS", 1
    )  # auto picks threads at a test-sized N
    n, kwargs = 37, {"max_time": 3.0, "max_ignitions": 2, "dispersion_scale": 2.0}
    envs = {}
    for parallel in (False, True, None):
        if front == "gymnasium":
            envs[parallel] = SoftLandingVectorEnv(n, parallel=parallel, **kwargs)
        else:
            envs[parallel] = SoftLandingVecEnv(n, seed=11, parallel=parallel, **kwargs)
    assert not envs[False].batch.parallel and envs[True].batch.parallel
    assert envs[None].batch.parallel == batch_module.use_parallel(n)

    def same(a: Any, b: Any, path: str) -> None:
        if isinstance(a, (tuple, list)):
            assert type(a) is type(b) and len(a) == len(b), path
            for k, (x, y) in enumerate(zip(a, b, strict=True)):
                same(x, y, f"{path}[{k}]")
        else:
            assert_same(a, b, path)
            if isinstance(a, np.ndarray):
                assert_bits_equal(a, b, path)

    first = {p: (e.reset(seed=11) if front == "gymnasium" else e.reset()) for p, e in envs.items()}
    for p in (True, None):
        same(first[p], first[False], "reset")
    ends = 0
    for t, actions in enumerate(random_actions(300, n, seed=12)):
        if front == "gymnasium":
            outs = {p: e.step(actions) for p, e in envs.items()}
            ends += int(outs[False][2].sum() + outs[False][3].sum())
        else:
            outs = {p: e.step(actions) for p, e in envs.items()}
            for out in outs.values():  # wall-clock stamps differ
                for info in out[3]:
                    info.get("episode", {}).pop("t", None)
            ends += int(outs[False][2].sum())
        for p in (True, None):
            same(outs[p], outs[False], f"step {t} parallel={p}")
            assert_bits_equal(envs[p].batch.state, envs[False].batch.state, f"step {t}")
    assert ends >= n


def test_parallel_argument():
    from softland_env.batch import PARALLEL_MIN_ENVS, use_parallel

    assert not use_parallel(PARALLEL_MIN_ENVS - 1)
    assert not EnvBatch(4).parallel
    assert EnvBatch(PARALLEL_MIN_ENVS).parallel == use_parallel(PARALLEL_MIN_ENVS)
    assert EnvBatch(4, parallel=True).parallel
    envs = make_vec(2, parallel=True)
    assert envs.batch.parallel
    with pytest.raises(ValueError, match="parallel"):
        EnvBatch(4, parallel="yes")


def test_checked_actions_equals_check_action_value():
    from softland_env.batch import check_action_value, checked_actions

    rng = np.random.default_rng(0)
    for actions in (
        rng.uniform(-2, 2, (5, 1)).astype(np.float32),
        rng.uniform(-2, 2, 5),
        [0, 1, -1, 2, 0],
        rng.uniform(-2, 2, (5, 1))[::1, :],
        np.asfortranarray(rng.uniform(-2, 2, (5, 1))),
    ):
        expected = check_action_value(actions, 5)
        got = checked_actions(actions, 5)
        assert got.dtype == np.float64 and got.shape == (5,)
        assert_bits_equal(got, expected)
    for bad in (np.array([0.0, np.nan, 0, 0, 0]), np.full((5, 1), np.inf, np.float32), np.zeros(4)):
        with pytest.raises(ValueError):
            checked_actions(bad, 5)


def test_masked_step_leaves_inactive_rows_alone():
    """The harness's path: rows outside the active mask keep their state and outputs, and the
    active rows step exactly as in an unmasked batch."""
    n = 16
    masked, full = EnvBatch(n, dispersion_scale=2.0), EnvBatch(n, dispersion_scale=2.0)
    for b in (masked, full):
        b.reset_rows(range(n), seeds=list(range(n)))
    active = np.zeros(n, dtype=np.bool_)
    active[::3] = True
    rng = np.random.default_rng(1)
    for _ in range(50):
        actions = rng.uniform(-1, 1, n)
        frozen = masked.state[~active].copy()
        out = (
            np.full((n, tr.N_OBS), 7, np.float32),
            np.full(n, 7.0),
            np.zeros(n, np.bool_),
            np.zeros(n, np.bool_),
        )
        masked.step(actions, *out, active=active)
        ref = full.step_fresh(actions)
        assert_bits_equal(masked.state[~active], frozen)
        assert (out[0][~active] == 7).all() and (out[1][~active] == 7).all()
        assert_bits_equal(masked.state[active], full.state[active])
        assert_bits_equal(out[0][active], ref[0][active])
