"""The cascade guidance on SoftLandingPlanar-v0: flights, the lateral loop's sign, input checks."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import softland_env  # noqa: F401  (registers the envs)
from baselines import BASELINES
from baselines.cascade import DEFAULT_GAINS, M_LIT, CascadeGuidancePolicy
from softland_env.harness import ScenarioSet
from softland_env.params import EnvParams
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.params import PlanarParams
from softland_env.planar.physics import constants, derivatives

#: P(success) on the first 100 validation scenarios at x1 that the test asks for; measured 100 %
#: (and 100 % on 1000 validation scenarios), so the floor leaves room for harmless changes.
SUCCESS_FLOOR = 0.95


def test_succeeds_on_validation_scenarios():
    ss = ScenarioSet(PLANAR_ENV_ID, 100, "validation", bounds=False)
    summary = ss.evaluate(CascadeGuidancePolicy(ss.params)).summary
    assert summary["p_success"] >= SUCCESS_FLOOR
    assert summary["p_soft_vertical"] == 1.0
    assert summary["p_on_pad"] >= SUCCESS_FLOOR
    # the loop aims anywhere within aim_radius of the centre, not at the centre
    assert summary["miss_distance_mean"] < DEFAULT_GAINS["aim_radius"]


def test_the_lateral_loop_aims_anywhere_within_aim_radius():
    """Inside ``aim_radius`` the position error is 0 (no tilt asked of a stage at rest there);
    beyond it, the distance beyond, with x's sign; at 0 the error is x itself."""
    policy = CascadeGuidancePolicy(aim_radius=6.0)
    x = np.array([-20.0, -6.0, -3.0, 0.0, 5.9, 8.5])
    assert np.allclose(policy.aim_error(x), [-14.0, 0.0, 0.0, 0.0, 0.0, 2.5])
    assert np.array_equal(CascadeGuidancePolicy(aim_radius=0.0).aim_error(x), x)
    zero = np.zeros(2)
    tilt = policy.lateral_command(
        policy.aim_error(np.array([4.0, 12.0])), zero, np.full(2, 6.0), np.full(2, 30.0),
        zero, zero, np.ones(2, bool),
    )  # fmt: skip
    assert tilt[0] == 0.0 and tilt[1] < 0.0  # 12 m right of the centre: lean left


def _lateral_accel(tilt: float, *, h: float, v: float, thrust: float, mass: float) -> float:
    """The horizontal acceleration [m/s^2] of the env's physics for a stage at rest sideways,
    tilted by ``tilt`` [rad], gimbal centred, still air."""
    p = PlanarParams()
    k = constants(
        p.exhaust_velocity, p.drag_area, p.normal_area, p.gravity, p.pitch_inertia,
        p.engine_arm, p.cp_offset, 0.0, 0.0, 0.0,
    )  # fmt: skip
    return derivatives(h, 0.0, v, tilt, mass, thrust, 0.0, k)[0]


@pytest.mark.parametrize("phase", ["coast", "burn"])
def test_a_stage_right_of_the_pad_commands_a_tilt_that_moves_it_left(phase):
    """x = +20 m, at rest sideways: the commanded tilt, put into the env's own physics, gives a
    horizontal acceleration toward -x. In the coast that is a POSITIVE tilt (the normal force
    pushes the stage toward its base), in the burn a negative one (the thrust leans to -x)."""
    policy = CascadeGuidancePolicy()
    p, mass = PlanarParams(), 19000.0
    h, v = (1500.0, 170.0) if phase == "coast" else (200.0, 100.0)
    thrust = 0.0 if phase == "coast" else p.exhaust_velocity * 280.0
    rho = 1.1
    lift_slope = p.normal_area * rho * v * v / mass
    tilt = policy.lateral_command(
        np.array([20.0]),
        np.array([0.0]),
        np.array([8.0]),
        np.array([thrust / mass]),
        np.array([lift_slope]),
        np.array([0.0]),
        np.array([phase == "burn"]),
    )[0]
    assert (tilt > 0) if phase == "coast" else (tilt < 0)
    assert _lateral_accel(tilt, h=h, v=v, thrust=thrust, mass=mass) < -0.05
    # the mirror image: left of the pad, pushed right
    mirror = policy.lateral_command(
        np.array([-20.0]), np.array([0.0]), np.array([8.0]), np.array([thrust / mass]),
        np.array([lift_slope]), np.array([0.0]), np.array([phase == "burn"]),
    )[0]  # fmt: skip
    assert mirror == pytest.approx(-tilt)


def _observation(x: float, h: float, v: float, flow: float) -> np.ndarray:
    """A planar observation of an upright stage at rest sideways (OBS_NAMES' scales)."""
    p = PlanarParams()
    obs = np.zeros(13, dtype=np.float32)
    obs[0] = x / 100.0
    obs[1] = h / p.initial_altitude
    obs[3] = v / 200.0
    obs[5] = 1.0
    obs[7] = flow / p.max_flow
    obs[10] = 1.0 if flow == 0 else 0.0
    obs[11] = v * v / (2 * h) / 50.0
    accel = 6.0 if flow == 0 else (p.exhaust_velocity * flow / 19000.0 + 3.0)
    obs[12] = accel / 50.0
    return obs


def test_the_actuators_turn_the_stage_the_way_the_lateral_loop_asks():
    """Right of the pad: in the coast the thrusters raise the tilt (a[2] > 0, the coast's
    positive tilt); in the burn the gimbal pitches the nose toward -x (a[1] > 0)."""
    policy = CascadeGuidancePolicy()
    coast, _ = policy.predict(_observation(20.0, 1500.0, 170.0, 0.0))
    assert coast[0] < 0 and coast[1] == 0 and coast[2] > 0
    lit = policy.initial_memory(1)
    lit[0, M_LIT] = 1.0  # lit in an earlier cycle
    burn, _ = policy.predict(_observation(20.0, 200.0, 100.0, 280.0)[None], state=lit)
    assert burn[0, 0] > 0 and burn[0, 1] > 0


def test_nominal_flight_lands_on_the_pad_upright():
    env = gym.make(PLANAR_ENV_ID)
    policy = CascadeGuidancePolicy(env.unwrapped.params)
    obs, _ = env.reset(seed=0, options={"scenario": {}})
    state, start, done, info = None, np.array([True]), False, {}
    while not done:
        action, state = policy.predict(obs[None], state=state, episode_start=start)
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action[0])
        done = terminated or truncated
    assert terminated and info["is_success"], info["failure"]
    assert info["miss_distance"] < policy.aim_radius  # the loop leaves alone what is inside it
    assert info["tilt"] < 2.0 and info["pitch_rate"] < 2.0
    assert info["landing_speed"] < 1.0 and info["lateral_speed"] < 0.5


def test_predict_batches_and_single_observations():
    policy = CascadeGuidancePolicy()
    obs = np.stack([_observation(5.0, 1500.0, 170.0, 0.0)] * 4)
    actions, memory = policy.predict(obs)
    assert actions.shape == (4, 3) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    assert memory.shape == (4, policy.memory_size)
    single, _ = policy.predict(obs[0])
    assert single.shape == (3,)
    np.testing.assert_allclose(single, actions[0])


@pytest.mark.parametrize("name", sorted(DEFAULT_GAINS))
@pytest.mark.parametrize("bad", [-1.0, float("nan"), math.inf, True, "1"])
def test_bad_gains_raise_naming_the_gain(name, bad):
    with pytest.raises(ValueError, match=name):
        CascadeGuidancePolicy(**{name: bad})


def test_other_bad_inputs_raise():
    with pytest.raises(ValueError, match="unknown gain"):
        CascadeGuidancePolicy(tilt_gain=1.0)
    with pytest.raises(ValueError, match="final_tilt"):
        CascadeGuidancePolicy(max_tilt=3.0, final_tilt=4.0)
    with pytest.raises(ValueError, match="PlanarParams"):
        CascadeGuidancePolicy(EnvParams())
    with pytest.raises(ValueError, match="ignition_margin"):
        CascadeGuidancePolicy(ignition_margin=0.0)


def test_listed_as_a_planar_baseline():
    entry = next(b for b in BASELINES if b.name == "cascade-guidance")
    assert entry.family == "planar"
    policy = entry.build(PlanarParams())
    assert isinstance(policy, CascadeGuidancePolicy) and policy.name == entry.name
    from softland.registry import baselines_for

    assert "cascade-guidance" in [s.name for s in baselines_for(PLANAR_ENV_ID)]
    assert "cascade-guidance" not in [s.name for s in baselines_for("SoftLanding-v0")]


def test_the_tuner_starts_from_given_gains_and_searches_either_policy(capsys):
    pytest.importorskip("cvxpy")
    from baselines import tune_cascade
    from baselines.convex import ConvexGuidancePolicy

    assert tune_cascade.policy_class("convex-guidance") is ConvexGuidancePolicy
    assert tune_cascade.policy_class("cascade-guidance") is CascadeGuidancePolicy
    args = ["--episodes", "4", "--scales", "1", "--gains", "max_tilt", "--factors", "1.5"]
    gains = tune_cascade.main([*args, "--start", "max_tilt=7", "taper_time=2"])
    assert gains["taper_time"] == 2.0 and gains["max_tilt"] in (7.0, 10.5)
    out = capsys.readouterr().out
    assert "| 0 | (start) |" in out and "| 1 | max_tilt | 10.5 |" in out
    for bad in ("tilt_gain=1", "max_tilt=steep"):
        with pytest.raises(SystemExit):
            tune_cascade.main([*args, "--start", bad])


def test_the_failure_probe_lights_where_asked_and_reads_the_burns_peaks():
    """benchmarks/probe_cascade_failures.py (a probe, docs/baselines.md): its forced ignition
    lights the engine where the altitude first falls to the one asked, and the peaks it reads
    from the observations are the burn's."""
    from benchmark_scripts import load

    probe = load("probe_cascade_failures")
    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "validation")
    own = probe.fly(CascadeGuidancePolicy(ss.params), ss, 4, log=True)
    asked = own["ignition_altitude"] + np.array([150.0, 50.0, 250.0, 100.0])
    forced = probe.fly(probe.ignition_at(CascadeGuidancePolicy, asked)(ss.params), ss, 4)
    fall = 200.0 * ss.params.dt  # one cycle's fall, at most
    assert np.all(forced["ignition_altitude"] <= asked + 1e-6)
    assert np.all(forced["ignition_altitude"] >= asked - fall)
    # the cascade's tilt bound and rate bound, with the attitude loop's overshoot
    assert np.all((own["peak_tilt"] > 1.0) & (own["peak_tilt"] < DEFAULT_GAINS["max_tilt"] + 3))
    assert np.all((own["peak_pitch_rate"] > 1.0) & (own["peak_pitch_rate"] < 15.0))
