"""convex-guidance on SoftLandingPlanar-v0: the per-call deadline (iterations, or wall clock), the
held plan, flights that do not depend on the process's earlier solves, the thrust band at the
nodes, a nominal landing (real cvxpy and Clarabel)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("cvxpy")
pytest.importorskip("clarabel")

import softland_env  # noqa: F401  (registers the envs)
from baselines import BASELINES
from baselines.cascade import M_LIT
from baselines.convex import ConvexGuidancePolicy
from softland_env.harness import ScenarioSet, evaluate
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.params import PlanarParams


def _fly(policy, scenario=None, seed=0, stop=None):
    """One episode of the gymnasium env; ``stop(state)`` ends it early (returns the memory)."""
    env = gym.make(PLANAR_ENV_ID)
    obs, _ = env.reset(seed=seed, options={"scenario": scenario or {}})
    state, start = None, np.array([True])
    info: dict = {}
    for _ in range(2000):
        action, state = policy.predict(obs[None], state=state, episode_start=start)
        start = np.array([False])
        assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
        if stop is not None and stop(state):
            return obs, state, info
        obs, _, terminated, truncated, info = env.step(action[0])
        if terminated or truncated:
            break
    return obs, state, info


def test_registered_for_the_planar_family():
    entry = {b.name: b for b in BASELINES}["convex-guidance"]
    assert entry.family == "planar"
    assert isinstance(entry.build(PlanarParams()), ConvexGuidancePolicy)


@pytest.fixture(scope="module")
def flown():
    """20 validation scenarios at x1 and the nominal one (all keys 0), one batch."""
    ss = ScenarioSet(PLANAR_ENV_ID, 20, "validation", bounds=False)
    scenarios = np.vstack([ss.scenarios, np.zeros((1, ss.scenarios.shape[1]))])
    policy = ConvexGuidancePolicy(ss.params)
    return policy, evaluate(policy, scenarios, params=ss.params)


def test_lands_the_nominal_scenario(flown):
    _, result = flown
    assert result.records["is_success"][-1]


def test_twenty_scenarios_within_the_deadline_or_counted(flown):
    policy, result = flown
    times = np.asarray(policy.solve_times)
    iterations = np.asarray(policy.solve_iterations)
    assert times.size == iterations.size >= 21 * 5  # a first plan and replans in every episode
    # the deadline is the iteration budget, and every call met it (a count, the same on every
    # machine); the wall time is measured and its overruns counted, not acted on
    assert 0 < iterations.max() < policy.iteration_budget
    assert policy.deadline_misses == 0
    assert policy.wall_overruns == int(np.sum(times > policy.deadline))
    success = result.records["is_success"][:20].astype(bool)
    assert success.mean() >= 0.85
    assert result.records["soft_vertical"].all()


def test_a_flight_does_not_depend_on_what_the_process_solved_before():
    """The same 3 scenarios flown before and after others, by new policies: the same records bit
    for bit (a leaderboard job's figures must not depend on which jobs its process ran first)."""
    from softland_env.planar import reference

    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=3.0)
    other = ScenarioSet(PLANAR_ENV_ID, 1000, "test", dispersion_scale=2.0)
    # the process's problems built anew before each: as a fresh process whose first solves
    # are of these scenarios, then of others (a solver's state from its first data must not
    # carry into later flights)
    reference._PROBLEMS.clear()
    first = ss.evaluate(ConvexGuidancePolicy(ss.params), first=3).records
    reference._PROBLEMS.clear()
    other.evaluate(ConvexGuidancePolicy(other.params), first=2)
    again = ss.evaluate(ConvexGuidancePolicy(ss.params), first=3).records
    for key in ("fuel_used", "landing_speed", "miss_distance"):
        np.testing.assert_array_equal(again[key], first[key], err_msg=key)


@pytest.mark.parametrize("clock", ["iterations", "wall"])
def test_a_missed_deadline_holds_the_last_plan(clock):
    policy = ConvexGuidancePolicy(real_time=clock == "wall")
    # fly until the burn has a plan measured with the engine running
    obs, state, _ = _fly(
        policy, stop=lambda mem: mem[0, M_LIT] > 0 and mem[0, policy.c_measured] > 0
    )
    held = policy.planned(state, 0)
    assert held is not None
    plan_cycle = state[0, policy.c_plan_cycle]
    # from now on every call misses: a deadline no solver meets
    if clock == "wall":
        policy.deadline = 1e-9
    else:
        policy.iteration_budget = 1
    misses = policy.deadline_misses
    env = gym.make(PLANAR_ENV_ID)
    env.reset(seed=0)
    mem = np.array(state, copy=True)
    for _ in range(30):  # past the replanning period: replans are due, and all miss
        action, mem = policy.predict(obs[None], state=mem, episode_start=np.array([False]))
        assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
        assert action[0, 0] > 0  # the engine stays lit on the held plan
    assert policy.deadline_misses > misses
    assert mem[0, policy.c_plan_cycle] == plan_cycle  # the same plan, held
    np.testing.assert_array_equal(policy.planned(mem, 0)["u"], held["u"])


@pytest.mark.parametrize("x0", [0.0, 40.0])
def test_the_plan_respects_the_thrust_band_at_every_node(x0):
    # lossless convexification: |u| m within [60 %, thrust_margin] of full thrust
    policy = ConvexGuidancePolicy()
    s = policy.stage
    state = np.array([x0, 520.0, 2.0, -165.0])
    mass = 19900.0
    kappa = s.drag_area / mass
    plan = policy._first_plan(state, mass, kappa, 0.0)
    assert plan is not None and plan["violation"] < 1e-2
    thrust = np.linalg.norm(plan["u"], axis=0) * np.exp(plan["z"])
    throttle = thrust / (s.max_flow * s.exhaust_velocity)
    floor = s.min_flow / s.max_flow
    # at every node but at most n_x = 5 (the state's dimension: the discrete-time caveat of
    # lossless convexification, arXiv 2410.09748), and none far below
    assert np.sum(throttle < floor - 1e-3) <= 5, throttle
    assert throttle.min() >= 0.95 * floor, throttle
    assert throttle.max() <= policy.thrust_margin + 2e-3, throttle
    # and within the pointing cone
    tilt = np.degrees(np.arctan2(np.abs(plan["u"][0]), plan["u"][1]))
    assert tilt.max() <= policy.cone + 1e-2
    assert math.isclose(plan["r"][1, -1], 0.0, abs_tol=1e-2)


def test_the_lateral_mpc_probe_lands_and_re_solves_in_flight():
    """benchmarks/probe_lateral_mpc.py (a probe, docs/baselines.md): its MPC is solved in the
    burn and the stage lands on validation scenarios at x1."""
    from benchmark_scripts import load

    probe = load("probe_lateral_mpc")
    ss = ScenarioSet(PLANAR_ENV_ID, 4, "validation")
    policy = probe.LateralMPCGuidance(ss.params)
    result = ss.evaluate(policy)
    assert result.summary["p_success"] >= 0.75
    # 12 commands a solve, about 20 solves an episode (every 0.2 s of a ~4-5 s burn)
    assert len(policy.mpc_solve_times) >= 4 * 10
