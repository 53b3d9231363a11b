"""The planar family's convex fuel reference (softland_env/planar/reference.py)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("cvxpy")
pytest.importorskip("clarabel")

from softland_env.bound import fuel_bound
from softland_env.harness import ScenarioSet, make_scenarios
from softland_env.params import EnvParams
from softland_env.planar import reference as ref
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.params import PlanarParams
from softland_env.planar.scenario import SCENARIO_KEYS

X0 = SCENARIO_KEYS.index("x0")


def _planar(vertical: np.ndarray) -> np.ndarray:
    out = np.zeros((vertical.shape[0], len(SCENARIO_KEYS)))
    out[:, : vertical.shape[1]] = vertical
    return out


def test_module_imports_without_cvxpy():
    code = (
        "import sys; import softland_env.planar.reference; "
        "assert 'cvxpy' not in sys.modules, 'cvxpy imported at module level'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_vertical_case_agrees_with_the_fuel_bound():
    # planar keys 0, no wind: the 1-D bound (free fall, then full flow) to the discretisation
    # error (docs/baselines.md, "The convex fuel reference": within 0.1 % over 50 scenarios)
    vertical = make_scenarios(6, "validation")
    bound, trigger = fuel_bound(EnvParams(), vertical)
    out = ref.fuel_reference(PlanarParams(), _planar(vertical))
    assert out["reachable"].all()
    np.testing.assert_allclose(out["min_miss"], 0.0, atol=1e-3)
    np.testing.assert_allclose(out["fuel_reference"], bound, rtol=2e-3)
    np.testing.assert_allclose(out["ignition_altitude"], trigger, atol=2.0)


@pytest.mark.parametrize("x0", [0.0, 60.0])
def test_thrust_floor_holds_at_the_nodes(x0):
    # lossless convexification: |u| = sigma within the 60-100 % band at every node but at most
    # n_x = 5 (the state's dimension; discrete-time caveat, arXiv 2410.09748)
    scenario = np.zeros(len(SCENARIO_KEYS))
    scenario[X0] = x0
    res = ref.solve_scenario(PlanarParams(), scenario)
    assert res["ok"]
    prm = PlanarParams()
    floor = prm.min_flow / prm.max_flow
    throttle = res["throttle"]
    assert np.sum(throttle < floor * (1 - 1e-3)) <= 5
    assert throttle.min() > floor - 0.05
    assert throttle.max() < 1 + 1e-3
    # the drag iteration converged
    history = np.asarray(res["drag_history"])
    assert abs(history[-1] - history[-2]) < 0.5


def test_reachability():
    scenarios = np.zeros((2, len(SCENARIO_KEYS)))
    scenarios[1, X0] = 300.0
    out = ref.fuel_reference(PlanarParams(), scenarios)
    assert out["reachable"].tolist() == [True, False]
    assert np.isfinite(out["fuel_reference"][0]) and np.isnan(out["fuel_reference"][1])
    assert out["min_miss"][0] < 1e-3
    assert out["min_miss"][1] > PlanarParams().pad_radius


def test_a_burn_left_short_by_the_drag_update_is_lengthened():
    """x1 validation scenario 4: the last drag update left the polished burn 1.7 mm/s short of a
    standstill at the ground (counted as out of reach before the burn was lengthened)."""
    ss = ScenarioSet(PLANAR_ENV_ID, 5, "validation")
    res = ref.solve_scenario(ss.params, ss.scenarios[4])
    assert res["ok"] and res["violation"] <= ref.TERMINAL_TOL and res["miss"] < 1e-3
    out = ref.fuel_reference(ss.params, ss.scenarios[4:5])
    assert out["reachable"][0] and np.isfinite(out["fuel_reference"][0])
    # the reported burn time is the reference burn's own
    assert out["burn_time"][0] == pytest.approx(res["burn_time"])


def test_a_scenarios_reference_does_not_depend_on_what_was_solved_before():
    # the x3 validation scenario whose reference an in-place-updated solver moved by 1.1 kg with
    # the scenarios solved before it (docs/baselines.md, "Drag iteration")
    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=3.0)
    ref._PROBLEMS.clear()  # as in a fresh process
    first = ref.solve_scenario(ss.params, ss.scenarios[3])
    ref._PROBLEMS.clear()  # a fresh process that solves others first
    for i in (0, 1, 2):
        ref.solve_scenario(ss.params, ss.scenarios[i])
    again = ref.solve_scenario(ss.params, ss.scenarios[3])
    for key in ("fuel", "miss", "ignition_altitude", "burn_time"):
        assert again[key] == first[key], key
