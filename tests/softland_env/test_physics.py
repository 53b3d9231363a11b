"""The physics core against an independent solve_ivp integration, and its event handling."""

import numpy as np
import pytest

from reference import reference_episode
from softland_env import transition as tr
from softland_env.physics import EV_LEVEL, EV_STOP, advance, air_density
from softland_env.vertical import SoftLandingEnv

SEQUENCES = [
    # (ignition cycle, action): hard landing at full flow; shutdowns at V = 0 above the ground
    (230, 1.0),
    (222, 0.846),
    (200, 0.5),
    (150, 0.3),
]


def _fly(env, scenario, ign_cycle, action):
    env.reset(options={"scenario": scenario})
    flows, k = [], 0
    while True:
        a = action if k >= ign_cycle else -1.0
        flows.append(float(tr.throttle_to_flow(a, 195.0, 325.0)))
        _obs, _r, term, trunc, info = env.step(np.array([a]))
        k += 1
        if term or trunc:
            return flows, info


@pytest.mark.parametrize("ign_cycle,action", SEQUENCES)
@pytest.mark.parametrize(
    "scenario", [{}, {"mass": 0.04, "speed": -0.03, "cx": 0.05, "density": -0.02, "beta": 0.01}]
)
def test_matches_solve_ivp(ign_cycle, action, scenario):
    env = SoftLandingEnv()
    flows, info = _fly(env, scenario, ign_cycle, action)
    p = env._physical
    vk, fuel, t, stopped = reference_episode(
        flows,
        2000.0,
        p[tr.P_INITIAL_SPEED],
        p[tr.P_INITIAL_MASS],
        p[tr.P_EXHAUST_VELOCITY],
        p[tr.P_DRAG_AREA],
    )
    assert abs(info["landing_speed"] - vk) < 0.05
    assert abs(info["fuel_used"] - fuel) < 0.5
    assert abs(info["touchdown_time"] - t) < 1e-3
    assert info["engine_stopped_above_ground"] == stopped


def test_some_sequence_stops_above_ground():
    env = SoftLandingEnv()
    _flows, info = _fly(env, {}, 200, 0.5)
    assert info["engine_stopped_above_ground"]
    assert info["stop_altitude"] > 0


def test_density_never_negative_and_decreasing():
    hs = np.linspace(0, 30000, 301)
    rho = np.array([air_density(h) for h in hs])
    assert np.all(rho >= 0)
    assert rho[0] == pytest.approx(1.22235514)
    assert np.all(np.diff(rho[hs < 10000]) < 0)  # the cubic reaches 0 near 10.3 km


def test_drag_opposes_motion():
    # falling (v > 0) drag decelerates: less downward acceleration than g
    h, v, m, *_ = advance(1000.0, 100.0, 20000.0, 0.0, 0.04, 2766.0, 4.3, 9.81, 15000.0, 0.0, 1)
    assert v - 100.0 < 9.81 * 0.04


def test_touchdown_inside_a_stopping_cycle_is_found():
    # A stage 0.5 mm up at 0.25 m/s under full thrust touches the ground before its speed reaches
    # 0 (stopping takes 0.8 mm), although the thrust would have it 2 cm up by the cycle's end.
    h, v, m, flow, elapsed, ev, stop = advance(
        0.0005, 0.25, 18500.0, 325.0, 0.04, 2766.0, 4.3, 9.81, 15000.0, 0.0, 1
    )
    assert ev & EV_LEVEL
    assert h == 0.0 and 0.0 <= v < 0.25 and 0 < elapsed < 0.04
    assert v == pytest.approx(np.sqrt(0.25**2 - 2 * (2766 * 325 / 18500 - 9.81) * 0.0005), rel=1e-3)


def test_stop_then_free_fall_in_same_cycle():
    h, v, m, flow, elapsed, ev, stop = advance(
        50.0, 0.3, 18500.0, 325.0, 0.04, 2766.0, 4.3, 9.81, 15000.0, 0.0, 1
    )
    assert ev & EV_STOP and not ev & EV_LEVEL
    assert flow == 0.0 and v > 0 and elapsed == pytest.approx(0.04)


def test_engine_lit_while_stopped_shuts_down_at_once():
    h, v, m, flow, elapsed, ev, stop = advance(
        100.0, 0.0, 18500.0, 325.0, 0.04, 2766.0, 4.3, 9.81, 15000.0, 0.0, 1
    )
    assert ev & EV_STOP and flow == 0.0 and m == 18500.0 and v > 0


def test_burnout_is_exact():
    h, v, m, flow, elapsed, ev, stop = advance(
        1000.0, 100.0, 15005.0, 325.0, 0.04, 2766.0, 4.3, 9.81, 15000.0, 0.0, 1
    )
    assert m == 15000.0 and flow == 0.0


def test_substeps_agree():
    env1 = SoftLandingEnv()
    env4 = SoftLandingEnv(substeps=4)
    _f, i1 = _fly(env1, {"mass": 0.03}, 222, 0.9)
    _f, i4 = _fly(env4, {"mass": 0.03}, 222, 0.9)
    assert abs(i1["landing_speed"] - i4["landing_speed"]) < 1e-3


def test_plain_python_path_gives_the_same_episode():
    """Without numba (SOFTLAND_DISABLE_NUMBA=1) the same source runs as Python: same landing."""
    import json
    import os
    import subprocess
    import sys

    code = (
        "import json, numpy as np\n"
        "from softland_env.physics import HAVE_NUMBA\n"
        "from softland_env.vertical import SoftLandingEnv\n"
        "env = SoftLandingEnv(); obs, _ = env.reset(seed=5)\n"
        "while True:\n"
        "    obs, r, te, tr, info = env.step(np.array([-1.0 if obs[0] > 0.224 else 0.85]))\n"
        "    if te or tr: break\n"
        "print(json.dumps([HAVE_NUMBA, info['landing_speed'], info['fuel_used']]))\n"
    )
    out = {}
    for flag in ("1", "0"):
        env = dict(os.environ, SOFTLAND_DISABLE_NUMBA=flag)
        res = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        out[flag] = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["1"][0] is False
    np.testing.assert_allclose(out["1"][1:], out["0"][1:], rtol=1e-12, atol=1e-9)
