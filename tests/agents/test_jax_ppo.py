"""agents.jax_ppo (PPO on the JAX twin) and agents.npz_policy (its export, flown by numpy): the
numpy inference against the JAX network, the action transforms against agents.wrappers', and a
short real run of two seeds in one program that trains, saves and is flown by softland evaluate."""

from __future__ import annotations

import json

import numpy as np
import pytest

jax = pytest.importorskip("jax")
pytest.importorskip("optax")

import jax.numpy as jnp  # noqa: E402

from agents import jax_ppo as J  # noqa: E402
from agents.npz_policy import NumpyPolicy, load_npz  # noqa: E402
from agents.wrappers import TRANSFORMS  # noqa: E402

SLOTS = J.env_slots("SoftLanding-v0")


def _observations(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = rng.uniform(0.0, 1.0, (n, 7)).astype(np.float32)
    obs[:, 3] = np.where(rng.uniform(size=n) < 0.5, 0.0, rng.uniform(0.6, 1.0, n))  # throttle
    obs[:, 5] = rng.integers(0, 2, n)  # ignitions left
    return obs


@pytest.mark.parametrize("name", [None, "stay_lit", "lit_throttle", "started_throttle"])
def test_jax_transforms_are_agents_wrappers(name):
    obs = _observations(512, 1)
    actions = np.random.default_rng(2).uniform(-1.5, 1.5, (512, 1)).astype(np.float32)
    got = np.asarray(J.transform_actions(name, jnp.asarray(obs), jnp.asarray(actions), SLOTS))
    expected = actions if name is None else TRANSFORMS[name](obs, actions)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-7)


@pytest.mark.parametrize("normalize", [False, True])
def test_numpy_inference_equals_the_jax_policy(tmp_path, normalize):
    cfg = J.JaxPPOArgs(total_steps=8192, normalize_obs=normalize)
    net = J.init_network(jax.random.PRNGKey(3), 7, 64, 1, -1.0, -1.0)
    # a trained-looking network: perturb every weight (the init's action layer is near 0)
    leaves, tree = jax.tree.flatten(net)
    keys = jax.random.split(jax.random.PRNGKey(4), len(leaves))
    leaves = [
        v + 0.3 * jax.random.normal(k, v.shape, v.dtype) for v, k in zip(leaves, keys, strict=True)
    ]
    net = jax.tree.unflatten(tree, leaves)
    obs = _observations(256)
    rms = J._rms_update(J._rms_init(7), jnp.asarray(_observations(1000, 5) * 3.0 + 0.5))
    path = J.export(cfg, net, rms, tmp_path / "p.npz")
    policy = load_npz(path)
    assert isinstance(policy, NumpyPolicy) and policy.action_transform == "lit_throttle"
    x = J._normalise(rms, jnp.asarray(obs), normalize)
    mean, _, _ = J.network(net, x)
    np.testing.assert_allclose(policy.mean_action(policy.normalize(obs)), mean, atol=2e-5)
    jax_actions = J.transform_actions(
        "lit_throttle", jnp.asarray(obs), jnp.clip(mean, -1, 1), SLOTS
    )
    actions, state = policy.predict(obs)
    assert state is None and actions.shape == (256, 1) and actions.dtype == np.float32
    np.testing.assert_allclose(actions, jax_actions, atol=2e-5)
    assert np.ptp(actions) > 0.1  # not a constant policy: the comparison means something
    # a single observation, as SB3's predict takes one
    one, _ = policy.predict(obs[7])
    np.testing.assert_array_equal(one, actions[7])


def test_numpy_policy_frame_stack_is_vecframestacks(tmp_path):
    cfg = J.JaxPPOArgs(env="SoftLandingHard-v0", total_steps=8192)
    assert cfg.frame_stack == 8 and cfg.action_transform == "started_throttle"
    net = J.init_network(jax.random.PRNGKey(0), 7 * 8, 16, 1, -1.0, 0.3)
    policy = load_npz(J.export(cfg, net, J._rms_init(56), tmp_path / "h.npz"))
    obs = _observations(4)
    a1, s1 = policy.predict(obs, episode_start=np.ones(4, bool))
    assert s1.shape == (4, 56) and np.all(s1[:, :-7] == 0) and np.all(s1[:, -7:] == obs)
    stack = J._push_frame(jnp.zeros((4, 56), jnp.float32), jnp.asarray(obs), jnp.ones(4, bool))
    np.testing.assert_array_equal(s1, stack)
    a2, s2 = policy.predict(obs[::-1], state=s1)
    stack2 = J._push_frame(stack, jnp.asarray(obs[::-1]), jnp.zeros(4, bool))
    np.testing.assert_array_equal(s2, stack2)


@pytest.mark.slow
def test_a_short_run_trains_saves_and_is_flown_by_softland_evaluate(tmp_path, capsys):
    from softland.cli import main

    out = tmp_path / "run"
    argv = [
        "train", "--backend", "jax", "--algo", "ppo", "--seeds", "0-1",
        "--total-steps", "4096", "--n-envs", "16", "--n-steps", "64", "--minibatch-size", "512",
        "--n-epochs", "2", "--hidden", "16", "--eval-every", "2", "--eval-episodes", "16",
        "--report-episodes", "20", "--no-throughput", "--snapshots", "--output-dir", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    report = json.loads((out / "seeds_report.json").read_text())
    assert report["seeds"] == [0, 1] and report["backend"] == "jax"
    assert report["evaluation"]["split"] == "validation"
    agg = report["aggregate"]
    assert {"p_soft_2_x1", "p_soft_2_x3", "fuel_same_speed_ratio_x1"} <= set(agg)
    assert len(agg["p_soft_2_x2"]["values"]) == 2
    curve = json.loads((out / "seed_0" / "curve.json").read_text())
    assert curve["steps"] == [2048, 4096] and np.all(np.isfinite(curve["v_loss"]))
    p0, p1 = load_npz(out / "seed_0" / "policy.npz"), load_npz(out / "seed_1" / "policy.npz")
    assert p0.meta["seed"] == 0 and p1.meta["seed"] == 1
    init = J.init_network(jax.random.split(jax.random.PRNGKey(0), 3)[1], 7, 16, 1, -1.0, -1.0)
    assert not np.allclose(p0.layers[0][0], np.asarray(init["actor"][0]["w"]))  # it trained
    assert not np.allclose(p0.layers[0][0], p1.layers[0][0])  # two seeds, two policies
    for seed in (0, 1):  # --snapshots: the policy the run ended with, whatever it kept
        snaps = sorted((out / f"seed_{seed}" / "snapshots").glob("*.npz"))
        assert [p.name for p in snaps] == ["000004096.npz"]
        snap = load_npz(snaps[0])
        assert snap.meta["seed"] == seed and snap.meta["selected_at_steps"] == 4096
        assert not np.allclose(snap.layers[0][0], np.asarray(init["actor"][0]["w"]))
    capsys.readouterr()
    path = str(out / "seed_0" / "policy.npz")
    assert main(["evaluate", "--env", "SoftLanding-v0", "--policy", path, "--episodes", "20"]) == 0
    assert "20 episodes" in capsys.readouterr().out


def test_ablation_lanes_carry_their_settings():
    cfg = J.JaxPPOArgs(total_steps=8192)
    hp = J.lane_settings(cfg, 3, transform=[None, "stay_lit", "lit_throttle"], bias=[0, -1, -1])
    assert hp["transform"].tolist() == [0, 1, 2] and hp["bias"].tolist() == [0, -1, -1]
    assert hp["shaping_weight"].tolist() == [0.1] * 3 and not hp["normalize_obs"].any()
    obs = jnp.asarray(_observations(64))
    actions = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (64, 1)), jnp.float32)
    for name, code in J.TRANSFORM_CODES.items():
        np.testing.assert_array_equal(
            J.transform_by_code(jnp.asarray(code), obs, actions, SLOTS),
            J.transform_actions(name, obs, actions, SLOTS),
        )


def test_a_lanes_dispersion_and_shaping_are_the_envs_own_settings():
    cfg = J.JaxPPOArgs(total_steps=8192, dispersion_scale=2.0)
    _, params = J.make_env(cfg.env, cfg.env_settings())
    lane = J._lane_params(cfg, params)(params, {"shaping_weight": 0.0, "dispersion_scale": 3.0})
    settings = {**cfg.env_settings(), "dispersion_scale": 3.0, "shaping_weight": 0.0}
    _, expected = J.make_env(cfg.env, settings)  # what gym.make would fly at x3
    np.testing.assert_allclose(lane.sigma, expected.sigma, rtol=1e-12)
    assert lane.shaping_weight == 0.0 and lane.sigma != params.sigma
    hp = J.lane_settings(cfg, 2, ent_coef=[0.0, 0.01], dispersion_scale=[2.0, 3.0])
    assert hp["ent_coef"].tolist() == pytest.approx([0.0, 0.01])
    assert hp["dispersion_scale"].tolist() == [2.0, 3.0]


_SPLIT_RUN = """
import sys
import numpy as np
from agents import jax_ppo as J
assert J.use_cpu_devices(2) == 2
import jax
cfg = J.JaxPPOArgs(**{kwargs})
r = J.run(cfg, [0, 1], chunk=1)  # the compiled program called once per period, as the CLI does
assert len(jax.devices()) == 2
np.savez(sys.argv[1], w=r["out"]["final"]["net"]["actor"][0]["w"], mean=r["out"]["curve"]["mean"])
"""


@pytest.mark.slow
def test_seeds_split_over_two_cpu_devices_train_as_on_one(tmp_path):
    import subprocess
    import sys

    kwargs = dict(
        total_steps=2048,
        n_envs=16,
        n_steps=64,
        minibatch_size=512,
        n_epochs=2,
        hidden=16,
        eval_every=1,
        eval_episodes=8,
    )  # fmt: skip: two updates, two periods
    path = tmp_path / "split.npz"
    script = _SPLIT_RUN.replace("{kwargs}", repr(kwargs))
    subprocess.run([sys.executable, "-c", script, str(path)], check=True, timeout=600)
    split = np.load(path)
    whole = J.run(J.JaxPPOArgs(**kwargs), [0, 1])["out"]
    np.testing.assert_allclose(split["mean"], whole["curve"]["mean"], rtol=1e-9)
    np.testing.assert_allclose(split["w"], whole["final"]["net"]["actor"][0]["w"], atol=1e-6)
    assert not np.allclose(split["w"][0], split["w"][1])  # two seeds, two lanes, two devices


@pytest.mark.parametrize("shape", [(7, 64), (64, 64), (64, 1)])
def test_orthogonal_init_is_jaxs_without_lapack(shape):
    key = jax.random.PRNGKey(5)
    expected = jax.nn.initializers.orthogonal(1.4)(key, shape, dtype=jnp.float32)
    np.testing.assert_allclose(J._orthogonal(key, shape, 1.4), expected, atol=2e-6)


def test_the_training_program_makes_no_lapack_call():
    # a vmapped LAPACK QR (jax's orthogonal initialiser) deadlocked XLA's CPU pool now and then
    import re

    cfg = J.JaxPPOArgs(total_steps=8192)
    train, _ = J.build(cfg)
    keys = jax.vmap(jax.random.PRNGKey)(np.asarray([0, 1], dtype=np.uint32))
    with jax.enable_x64(True):
        text = jax.jit(jax.vmap(train)).lower(keys, J.lane_settings(cfg, 2)).as_text()
    assert not re.search(r"custom_call @lapack", text)
    assert "stablehlo.while" in text  # the program was lowered whole


def test_the_planar_touchdown_penalties_ramp_from_zero():
    _, planar = J.make_env("SoftLandingPlanar-v0")
    early = J.ramp_penalties(planar, 0, 4.0)
    late = J.ramp_penalties(planar, 3, 4.0)
    for name in J.TOUCHDOWN_PENALTIES:
        assert float(getattr(early, name)) == pytest.approx(0.25 * float(getattr(planar, name)))
        assert float(getattr(late, name)) == pytest.approx(float(getattr(planar, name)))
        again = float(getattr(J.ramp_penalties(planar, 9, 4.0), name))
        assert again == pytest.approx(float(getattr(planar, name)))
    assert early.fuel_penalty == planar.fuel_penalty  # the rest of the reward as it is
    assert J.ramp_penalties(planar, 0, 0.0) is planar
    _, vertical = J.make_env("SoftLanding-v0")
    assert J.ramp_penalties(vertical, 0, 4.0) is vertical  # no touchdown penalties there
    with pytest.raises(ValueError, match="penalty-ramp"):
        J.JaxPPOArgs(penalty_ramp=1.5)


def test_the_fuel_penalty_ramps_between_its_shares_of_the_run_then_holds():
    _, planar = J.make_env("SoftLandingPlanar-v0", {"fuel_penalty": 0.01})
    cfg = J.JaxPPOArgs(final_fuel_penalty=0.03, fuel_ramp_start=0.4, fuel_ramp_end=0.8)
    fuel = [float(J.ramp_fuel(planar, i, 10, cfg).fuel_penalty) for i in range(10)]
    # periods 0-3 before the ramp, 4-7 on it (the end of period i is i + 1 of 10), then held
    np.testing.assert_allclose(fuel, [0.01] * 4 + [0.015, 0.02, 0.025, 0.03, 0.03, 0.03])
    assert J.ramp_fuel(planar, 5, 10, J.JaxPPOArgs()) is planar  # no ramp by default
    with pytest.raises(ValueError, match="fuel-ramp"):
        J.JaxPPOArgs(fuel_ramp_start=0.8, fuel_ramp_end=0.4)


@pytest.mark.slow
def test_a_planar_run_validates_on_the_familys_success_as_the_harness_scores(tmp_path):
    """A real (tiny) run on SoftLandingPlanar-v0: the program's own validation figures of the
    policy it kept are what the harness measures flying the exported numpy policy on the same
    validation scenarios (P(success) on every criterion, the mean landing speed)."""
    from softland_env.harness import ScenarioSet

    cfg = J.JaxPPOArgs(
        env="SoftLandingPlanar-v0", total_steps=2048, n_envs=16, n_steps=64,
        minibatch_size=512, n_epochs=1, hidden=16, eval_every=1, eval_episodes=16,
        output_dir=str(tmp_path),
    )  # fmt: skip
    out = J.train_seeds(cfg, [0], log=lambda _line: None)
    rec = out["records"][0]
    curve = rec["curve"]
    assert {"p_success", "p_soft_2", "mean"} <= set(curve) and len(curve["steps"]) == 2
    policy = load_npz(rec["model"])
    assert policy.layers[-1][0].shape[1] == 3 and policy.action_transform == "lit_throttle"
    kept = curve["steps"].index(rec["selected_at_steps"])
    result = ScenarioSet("SoftLandingPlanar-v0", 16, "validation", bounds=False).evaluate(policy)
    assert result.summary["p_success"] == pytest.approx(curve["p_success"][kept][0])
    speed = np.asarray(result.records["landing_speed"], dtype=float)
    landed = np.isfinite(speed) & (speed >= 0)
    capped = np.where(landed, speed, 200.0).mean()
    assert capped == pytest.approx(curve["mean"][kept][0], rel=1e-4)


def test_the_success_bonus_is_paid_at_successful_touchdowns_only():
    reward = jnp.asarray([0.5, -2.0, 3.0])
    success = jnp.asarray([False, True, False])
    out = J.training_reward(reward, success, 10.0)
    assert out.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(out), [0.5, 8.0, 3.0])
    np.testing.assert_allclose(np.asarray(J.training_reward(reward, success, 0.0)), reward)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="success-bonus"):
            J.JaxPPOArgs(success_bonus=bad)


def test_the_twins_success_flag_is_set_at_touchdown_alone():
    """The bonus rides on info['is_success']: false on every step but a successful touchdown."""
    env, params = J.make_env("SoftLandingPlanar-v0")
    key = jax.random.PRNGKey(0)
    obs, state = env.reset(key, params)
    step = jax.jit(env.step)
    flags = []
    for i in range(40):
        obs, state, _, done, info = step(
            jax.random.fold_in(key, i), state, jnp.asarray([-1.0, 0.0, 0.0]), params
        )
        flags.append(bool(info["is_success"]))
        assert not bool(done)
    assert not any(flags)  # 40 cycles of free fall: no touchdown, no success


def test_the_success_margin_tightens_the_training_criteria_alone():
    _, planar = J.make_env("SoftLandingPlanar-v0")
    tight = J.tighten_criteria(planar, 0.8)
    for name in J.SUCCESS_CRITERIA:
        assert float(getattr(tight, name)) == pytest.approx(0.8 * float(getattr(planar, name)))
    assert tight.miss_penalty == planar.miss_penalty and tight.gravity == planar.gravity
    assert J.tighten_criteria(planar, 1.0) is planar
    _, vertical = J.make_env("SoftLanding-v0")
    assert float(J.tighten_criteria(vertical, 0.5).soft_landing_speed) == pytest.approx(
        0.5 * float(vertical.soft_landing_speed)
    )
    # a touchdown at 1.8 m/s succeeds under the env's 2 m/s, not under the margin's 1.6
    from softland_env.jax.planar import landed_on_every_criterion

    _, s0 = J.make_env("SoftLandingPlanar-v0")[0].reset(jax.random.PRNGKey(0), planar)
    landed = s0.replace(
        landing_speed=jnp.asarray(1.8), landing_lateral_speed=jnp.asarray(0.1),
        landing_miss=jnp.asarray(1.0), landing_tilt=jnp.asarray(0.5),
        landing_pitch_rate=jnp.asarray(0.5),
    )  # fmt: skip
    assert bool(landed_on_every_criterion(landed, planar))
    assert not bool(landed_on_every_criterion(landed, tight))
    for bad in (0.0, 1.2):
        with pytest.raises(ValueError, match="success-margin"):
            J.JaxPPOArgs(success_margin=bad)


def test_the_drift_price_is_full_at_no_drift_and_gone_from_the_drift_scale_on():
    from softland_env.planar.observation import predicted_drift
    from softland_env.planar.transition import LATERAL_SPEED_SCALE, N_OBS, POSITION_SCALE

    cfg = J.JaxPPOArgs(env="SoftLandingPlanar-v0", drift_fuel_penalty=0.1, drift_scale=25.0)
    obs = np.zeros((5, N_OBS), np.float32)
    # x [m] and vx [m/s]: drifts |x + 12 vx| of 0, 12.5, 25, 50 and 12.5 (the other way)
    for row, (x, vx) in enumerate(
        [(12.0, -1.0), (0.5, 1.0), (1.0, 2.0), (-2.0, -4.0), (-0.5, -1.0)]
    ):
        obs[row, 0], obs[row, 2] = x / POSITION_SCALE, vx / LATERAL_SPEED_SCALE
    np.testing.assert_allclose(predicted_drift(obs), [0.0, 12.5, 25.0, 50.0, 12.5], atol=1e-5)
    price = np.asarray(J.drift_price(jnp.asarray(obs), 0.5, cfg))
    np.testing.assert_allclose(price, [0.05, 0.025, 0.0, 0.0, 0.025], atol=1e-7)


def test_the_drift_charge_over_an_episode_is_the_price_times_the_fuel_beyond_the_floor():
    cfg = J.JaxPPOArgs(env="SoftLandingPlanar-v0", drift_fuel_penalty=0.1, drift_fuel_floor=1400.0)
    first = jnp.zeros((2, 13), jnp.float32)  # no drift: the full price
    fuel = np.array([[0.0, 0.0], [900.0, 300.0], [1450.0, 600.0], [1530.0, 900.0]], np.float32)
    total = sum(
        np.asarray(J.drift_fuel_charge(jnp.asarray(b), jnp.asarray(a), first, 1.0, cfg))
        for a, b in zip(fuel[:-1], fuel[1:], strict=True)
    )
    np.testing.assert_allclose(total, [0.1 * 130.0, 0.0], rtol=1e-5)  # 1530 kg; 900 kg (free)


def test_the_drift_is_read_at_the_decision_altitude_when_asked():
    """--drift-altitude 700: the observation read is the latest above 700 m, frozen below it,
    and a new episode's first; without it, the episode's first throughout."""
    cfg = J.JaxPPOArgs(env="SoftLandingPlanar-v0", drift_fuel_penalty=0.1, drift_altitude=700.0)
    first = jnp.zeros((3, 13), jnp.float32)
    obs = jnp.zeros((3, 13), jnp.float32).at[:, 0].set(jnp.array([0.1, 0.2, 0.3]))
    obs = obs.at[:, 1].set(jnp.array([900.0, 600.0, 600.0]) / 2000.0)
    done = jnp.array([False, False, True])
    read = np.asarray(J.drift_observation(first, obs, done, 1, 2000.0, cfg))
    np.testing.assert_allclose(read[:, 0], [0.1, 0.0, 0.3])  # above: taken; below: kept; new
    plain = J.JaxPPOArgs(env="SoftLandingPlanar-v0", drift_fuel_penalty=0.1)
    read = np.asarray(J.drift_observation(first, obs, done, 1, 2000.0, plain))
    np.testing.assert_allclose(read[:, 0], [0.0, 0.0, 0.3])
    with pytest.raises(ValueError, match="drift-altitude"):
        J.JaxPPOArgs(env="SoftLandingPlanar-v0", drift_altitude=-1.0)


def test_the_drift_price_needs_a_planar_env_and_sane_settings():
    with pytest.raises(ValueError, match="planar"):
        J.JaxPPOArgs(env="SoftLanding-v0", drift_fuel_penalty=0.1)
    for bad in ({"drift_fuel_penalty": -0.1}, {"drift_scale": 0.0}, {"drift_fuel_floor": -1.0}):
        with pytest.raises(ValueError, match="drift"):
            J.JaxPPOArgs(env="SoftLandingPlanar-v0", **bad)
