"""The planar family's physics core: its reduction to SoftLanding-v0, an independent solve_ivp
integration, its settings, its gusts and its sign conventions."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softland_env import transition as vt
from softland_env.batch import initial_rows
from softland_env.params import EnvParams
from softland_env.planar import physics as pp
from softland_env.planar import transition as tr
from softland_env.planar.params import KERNEL_FIELDS, PlanarParams, slot
from softland_env.planar.records import (
    RECORD_BOOL_KEYS,
    RECORD_FLOAT_KEYS,
    episode_record,
    record_blocks,
)
from softland_env.planar.scenario import (
    PLANAR_DISPERSION,
    SCENARIO_KEYS,
    validate_dispersion,
    validate_scenario,
)
from softland_env.vertical import VERTICAL

RHO = (1.22235514, -0.11422776, 0.00368329, -0.404e-3)
DEG = math.pi / 180.0

#: Still air: the reduction and the reference flights set their own wind.
CALM = {"gust_intensity": 0.0}


def _fly(params, scenario, programme, key=0, record=None):
    """Fly one episode; ``programme(k)`` gives cycle k's action (3 values). Returns the final
    state row and the physical row; ``record`` (a list) collects the state row after each cycle."""
    cfg, state, physical = tr.start_episode(params, scenario, key)
    k = 0
    while True:
        _r, te, trunc = tr.env_step(state, physical, cfg, np.asarray(programme(k), dtype=float))
        k += 1
        if record is not None:
            record.append(state.copy())
        if te or trunc:
            return state, physical


# -- 1. the reduction to SoftLanding-v0 --------------------------------------------------------


def _throttle_programme(ignition, first, later, switch):
    """Off until cycle ``ignition``, then ``first``, from cycle ``switch`` on ``later``."""

    def throttle(k):
        if k < ignition:
            return -1.0
        return first if k < switch else later

    return throttle


REDUCTION_SCENARIOS = [
    {},
    {"mass": 0.04, "speed": -0.03, "cx": 0.05, "density": -0.02, "beta": 0.01},
    {"mass": -0.03, "speed": 0.04, "cx": -0.04, "density": 0.03, "beta": -0.008},
]
REDUCTION_PROGRAMMES = [
    _throttle_programme(225, 0.9, 0.95, 255),  # lights, throttles, stops 5 cm up: lands at 1 m/s
    _throttle_programme(222, 0.846, 0.6, 300),
    _throttle_programme(218, 1.0, 0.3, 280),
    _throttle_programme(200, 0.5, 1.0, 260),
]


@pytest.mark.parametrize("engine", [{}, {"ignition_delay": 0.3, "engine_time_constant": 0.15}])
@pytest.mark.parametrize("programme", REDUCTION_PROGRAMMES)
@pytest.mark.parametrize("scenario", REDUCTION_SCENARIOS)
def test_reduces_to_the_vertical_family_exactly(scenario, programme, engine):
    """No wind, no gusts, planar scenario keys 0, gimbal and thrusters 0: altitude, vertical speed,
    mass, landing speed, fuel and burn time are the vertical family's, cycle by cycle."""
    vparams = EnvParams(**engine)
    vcfg = vparams.kernel_vector()
    vstate = np.zeros(vt.state_width(0))
    vphysical = np.zeros(vt.N_PARAMS)
    initial_rows(VERTICAL, vcfg, scenario, vstate, vphysical)
    params = PlanarParams(**CALM, **engine)
    cfg, state, physical = tr.start_episode(params, scenario)
    worst = 0.0
    for k in range(2000):
        a = programme(k)
        r1, te1, tr1 = vt.env_step(vstate, vphysical, vcfg, np.float64(a))
        r2, te2, tr2 = tr.env_step(state, physical, cfg, np.array([a, 0.0, 0.0]))
        for vs, ps in ((vt.S_ALTITUDE, tr.S_ALTITUDE), (vt.S_SPEED, tr.S_SPEED)):
            worst = max(worst, abs(vstate[vs] - state[ps]))
        worst = max(worst, abs(vstate[vt.S_MASS] - state[tr.S_MASS]))
        assert (te1, tr1) == (te2, tr2)
        assert r2 == pytest.approx(r1, abs=1e-9)
        if te1 or tr1:
            break
    assert te1, "the programme must end in a touchdown"
    assert worst <= 1e-9
    for vs, ps in (
        (vt.S_LANDING_SPEED, tr.S_LANDING_SPEED),
        (vt.S_FUEL_USED, tr.S_FUEL_USED),
        (vt.S_TIME, tr.S_TIME),
        (vt.S_BURN_TIME, tr.S_BURN_TIME),
        (vt.S_STOP_ALTITUDE, tr.S_STOP_ALTITUDE),
        (vt.S_IGNITION_ALTITUDE, tr.S_IGNITION_ALTITUDE),
    ):
        assert abs(vstate[vs] - state[ps]) <= 1e-9
    for s in (tr.S_X, tr.S_LATERAL_SPEED, tr.S_PITCH, tr.S_PITCH_RATE, tr.S_GIMBAL):
        assert state[s] == 0.0
    assert state[tr.S_LANDING_SPEED] >= 0.0


def test_some_reduction_programme_lands_softly_and_one_stops_above_ground():
    """The programmes above cover a near-soft landing and a stop at v = 0 above the ground."""
    params = PlanarParams(**CALM)
    landing, stopped = [], []
    for prog in REDUCTION_PROGRAMMES:
        state, _ = _fly(params, {}, lambda k, prog=prog: (prog(k), 0.0, 0.0))
        landing.append(state[tr.S_LANDING_SPEED])
        stopped.append(state[tr.S_STOP_ALTITUDE] > 0)
    assert min(landing) < 2.0
    assert any(stopped)


# -- 2. against solve_ivp ------------------------------------------------------------------------


def _rho(h):
    k = h / 1000.0
    return max(RHO[0] + RHO[1] * k + RHO[2] * k**2 + RHO[3] * k**3, 0.0)


def _gimbal_path(delta0, command, rate):
    """The gimbal angle over a cycle as a function of time from its start, and the arrival time."""
    gap = command - delta0
    t_arrive = abs(gap) / rate if gap != 0 else 0.0

    def delta(t):
        return command if t >= t_arrive else delta0 + math.copysign(rate, gap) * t

    return delta, t_arrive


def reference_planar(p, scenario, flows, gimbal_cmds, moments, dt=0.04):
    """An independent integration of the planar equations in vector form (solve_ivp, DOP853,
    rtol 1e-10), per-cycle flow [kg/s], gimbal command [rad] and cold-gas moment [N m]; the
    engine shuts down for good when v reaches 0 with it lit. Returns the touchdown state
    ``(t, x, vx, v, theta, q, m)``."""
    beta = p.exhaust_velocity * (1 + scenario.get("beta", 0.0))
    dens = 1 + scenario.get("density", 0.0)
    drag_area = 0.5 * p.drag_coefficient * p.reference_area * (1 + scenario.get("cx", 0.0)) * dens
    normal_area = 0.5 * p.normal_force_slope * p.reference_area * dens
    wind = np.array([p.wind_speed + scenario.get("wind", 0.0), 0.0])
    g = p.gravity
    rate = p.gimbal_rate_limit * DEG

    def rhs(t, y, u, delta_of, t0, moment):
        x, z, vx, vz, th, q, m = y  # z up, vz up
        nose = np.array([math.sin(th), math.cos(th)])
        normal = np.array([math.cos(th), -math.sin(th)])
        rel = np.array([vx, vz]) - wind
        speed = np.linalg.norm(rel)
        rho = _rho(z)
        aero = -drag_area * rho * speed * rel - normal_area * rho * speed * (rel @ normal) * normal
        d = delta_of(t - t0)
        thrust_dir = np.array([math.sin(th + d), math.cos(th + d)])
        force = beta * u * thrust_dir + aero
        arm_cp = p.cp_offset * nose
        arm_engine = -p.engine_arm * nose
        engine_force = beta * u * thrust_dir
        # pitch moment positive toward +theta (clockwise in x-right, z-up): r_z F_x - r_x F_z
        moment_total = (
            arm_cp[1] * aero[0]
            - arm_cp[0] * aero[1]
            + arm_engine[1] * engine_force[0]
            - arm_engine[0] * engine_force[1]
            + moment
        )
        return [vx, vz, force[0] / m, force[1] / m - g, q, moment_total / p.pitch_inertia, -u]

    def ground(t, y, *args):
        return y[1]

    ground.terminal = True
    ground.direction = -1

    def stop(t, y, *args):
        return y[3]  # the upward vertical speed reaches 0 from below

    stop.terminal = True
    stop.direction = 1
    m0 = p.initial_mass * (1 + scenario.get("mass", 0.0))
    v0 = p.initial_speed * (1 + scenario.get("speed", 0.0))
    y = np.array(
        [
            scenario.get("x0", 0.0),
            p.initial_altitude,
            scenario.get("vx0", 0.0),
            -v0,
            scenario.get("tilt0", 0.0) * DEG,
            scenario.get("pitch_rate0", 0.0) * DEG,
            m0,
        ]
    )
    t = 0.0
    delta = 0.0
    dead = False
    lit = False
    for k in range(len(flows)):
        u = 0.0 if dead else float(flows[k])
        if u > 0:
            lit = True
        elif lit:
            dead = True
        t0 = k * dt
        delta_of, t_arrive = _gimbal_path(delta, gimbal_cmds[k], rate)
        cuts = [t0] + ([t0 + t_arrive] if 0 < t_arrive < dt else []) + [t0 + dt]
        for b in cuts[1:]:
            while t < b - 1e-15:
                events = [ground, stop] if u > 0 else [ground]
                sol = solve_ivp(
                    rhs,
                    (t, b),
                    y,
                    args=(u, delta_of, t0, moments[k]),
                    events=events,
                    rtol=1e-10,
                    atol=1e-10,
                    method="DOP853",
                )
                if sol.t_events[0].size:
                    yy = sol.y_events[0][0]
                    return sol.t_events[0][0], yy[0], yy[2], -yy[3], yy[4], yy[5], yy[6]
                if u > 0 and sol.t_events[1].size:
                    t = sol.t_events[1][0]
                    y = sol.y_events[1][0].copy()
                    y[3] = 0.0
                    u = 0.0
                    dead = True
                    continue
                t = b
                y = sol.y[:, -1]
        delta = delta_of(dt)
    raise RuntimeError("reference run did not land")


REFERENCE_SETTINGS = dict(gust_intensity=0.0, wind_speed=6.0)
REFERENCE_SCENARIO = {
    "mass": 0.02,
    "cx": -0.03,
    "density": 0.02,
    "x0": 25.0,
    "vx0": 1.5,
    "tilt0": 2.0,
    "pitch_rate0": -0.5,
}


def _reference_programme(ignition, throttle):
    def programme(k):
        a = -1.0 if k < ignition else throttle
        gimbal = 0.8 * math.sin(0.07 * k) if k >= ignition - 20 else 0.0
        rcs = 0.6 if 40 <= k < 90 else (-0.4 if 120 <= k < 200 else 0.0)
        if k >= ignition:
            # slews over more than a cycle (the kink falls inside one), then holds
            gimbal = -0.08 if k < ignition + 40 else 0.12
        return a, gimbal, rcs

    return programme


@pytest.mark.parametrize("ignition,throttle", [(222, 0.9), (205, 1.0), (230, 1.0)])
def test_matches_solve_ivp_with_gimbal_thrusters_and_wind(ignition, throttle):
    params = PlanarParams(**REFERENCE_SETTINGS)
    programme = _reference_programme(ignition, throttle)
    actions = []
    state, _ = _fly(
        params, REFERENCE_SCENARIO, lambda k: actions.append(programme(k)) or programme(k)
    )
    flows = [float(vt.throttle_to_flow(a[0], params.min_flow, params.max_flow)) for a in actions]
    cmds = [max(-1.0, min(1.0, a[1])) * params.gimbal_limit * DEG for a in actions]
    moments = [a[2] * params.rcs_torque for a in actions]
    t, x, vx, v, th, q, m = reference_planar(params, REFERENCE_SCENARIO, flows, cmds, moments)
    rec = episode_record(state, params)
    assert abs(rec["landing_speed"] - v) < 0.05
    assert abs(rec["fuel_used"] - (params.initial_mass * 1.02 - m)) < 0.5
    assert abs(rec["touchdown_time"] - t) < 1e-3
    assert abs(state[tr.S_X] - x) < 0.01
    assert abs(state[tr.S_LATERAL_SPEED] - vx) < 1e-3
    assert abs(state[tr.S_PITCH] - th) < 1e-5
    assert abs(state[tr.S_PITCH_RATE] - q) < 1e-5
    # the flight exercises what it claims: a real tilt, a lateral drift and the thrusters
    assert rec["rcs_impulse"] > 0 and abs(state[tr.S_PITCH]) > 1e-3 and abs(x - 25.0) > 1.0


# -- 3. settings, scenarios, gusts ---------------------------------------------------------------


def test_every_vertical_setting_is_there_with_its_default():
    vertical, planar = EnvParams(), PlanarParams()
    for f in dataclasses.fields(EnvParams):
        assert f.name in PlanarParams.field_names(), f.name
        if f.name != "dispersion":
            assert getattr(planar, f.name) == getattr(vertical, f.name), f.name
    for f in dataclasses.fields(PlanarParams):
        assert f.metadata["unit"] and f.metadata["doc"], f.name
    cfg = planar.kernel_vector()
    for name in KERNEL_FIELDS:
        assert cfg[slot(name)] == float(getattr(planar, name))
    assert PlanarParams.slot("gimbal_limit_rad") == slot("gimbal_limit_rad")
    assert planar.replace(rcs_torque=1.0).rcs_torque == 1.0
    assert planar.as_dict()["dispersion"] == planar.sigma


@pytest.mark.parametrize(
    "name,value",
    [
        ("pitch_inertia", 0.0),
        ("engine_arm", -1.0),
        ("cp_offset", math.nan),
        ("normal_force_slope", -0.5),
        ("gimbal_limit", 0.0),
        ("gimbal_limit", 95.0),
        ("gimbal_rate_limit", 0.0),
        ("rcs_torque", -1.0),
        ("rcs_arm", 0.0),
        ("wind_speed", math.inf),
        ("gust_intensity", -0.1),
        ("pad_radius", 0.0),
        ("max_lateral_speed", -1.0),
        ("max_tilt", 120.0),
        ("max_pitch_rate", 0.0),
        ("miss_penalty", math.nan),
        ("tilt_penalty", "1"),
        ("attitude_noise", -1.0),
        ("gravity", -9.81),
        ("max_ignitions", 0),
    ],
)
def test_bad_settings_raise_naming_the_setting(name, value):
    with pytest.raises(ValueError, match=name):
        PlanarParams(**{name: value})
    with pytest.raises(ValueError, match=name):
        PlanarParams().replace(**{name: value})


def test_scenarios_and_dispersion_are_validated():
    full = validate_scenario({"x0": 3.0, "mass": 0.01})
    assert list(full) == list(SCENARIO_KEYS) and full["x0"] == 3.0 and full["wind"] == 0.0
    with pytest.raises(ValueError, match="bogus"):
        validate_scenario({"bogus": 1.0})
    with pytest.raises(ValueError, match="mass"):
        validate_scenario({"mass": -1.0})
    with pytest.raises(ValueError, match="wind"):
        validate_scenario({"wind": math.nan})
    assert validate_scenario({"x0": -50.0})["x0"] == -50.0  # absolute values may be negative
    sigma = validate_dispersion({"wind": 1.0}, 2.0)
    assert sigma["wind"] == 2.0 and sigma["x0"] == 2 * PLANAR_DISPERSION["x0"]
    with pytest.raises(ValueError, match="tilt0"):
        validate_dispersion({"tilt0": -1.0})
    with pytest.raises(ValueError, match="unknown"):
        PlanarParams(dispersion={"nope": 1.0})
    assert PlanarParams(dispersion_scale=0.5).sigma["x0"] == 0.5 * PLANAR_DISPERSION["x0"]


def _gust_history(key, params, cycles=150):
    rows = []
    _fly(params, {}, lambda k: (-1.0, 0.0, 0.0), key=key, record=rows)
    return np.array([[r[tr.S_GUST_X], r[tr.S_GUST_Z]] for r in rows[:cycles]])


def test_gusts_are_reproducible_per_key():
    params = PlanarParams(gust_intensity=1.5)
    a = _gust_history(12345, params)
    b = _gust_history(12345, params)
    c = _gust_history(54321, params)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1
    assert np.abs(a).max() > 0.1
    # the gusts move the stage: the same key with no gusts flies another trajectory
    s_gust, _ = _fly(params, {}, lambda k: (-1.0, 0.0, 0.0), key=12345)
    s_calm, _ = _fly(params.replace(gust_intensity=0.0), {}, lambda k: (-1.0, 0.0, 0.0), key=1)
    assert abs(s_gust[tr.S_X] - s_calm[tr.S_X]) > 1e-3
    assert s_calm[tr.S_X] == 0.0


def test_gust_statistics_match_the_dryden_sigmas():
    """The filter's stationary sigma and correlation are the model's (fixed altitude, airspeed)."""
    h, speed, dt = 10.0, 150.0, 0.04
    sigma_u, sigma_w, length_u, length_w = pp.dryden(h, 1.0)
    assert sigma_w == 1.0 and sigma_u == pytest.approx(1.0 / (0.177 + 0.000823 * h / 0.3048) ** 0.4)
    n = 100_000
    eta = np.empty((n, 2))
    eu, ew = pp.gust_initial(777.0)
    for i in range(n):
        eu, ew = pp.gust_step(eu, ew, 777.0, i + 1, h, speed, dt)
        eta[i] = eu, ew
    gx, gz = sigma_u * eta[:, 0], sigma_w * eta[:, 1]
    assert gx.std() == pytest.approx(sigma_u, rel=0.05)
    assert gz.std() == pytest.approx(sigma_w, rel=0.05)
    assert abs(gx.mean()) < 0.1 * sigma_u
    lag1 = np.corrcoef(eta[:-1, 0], eta[1:, 0])[0, 1]
    assert lag1 == pytest.approx(math.exp(-speed * dt / length_u), abs=0.01)
    # across episodes: the first gust is a draw of the stationary distribution
    params = PlanarParams(gust_intensity=2.0)
    first = []
    for key in range(1, 1501):
        _cfg, state, _ = tr.start_episode(params, {}, key)
        first.append(state[tr.S_GUST_X])
    su = pp.dryden(params.initial_altitude, 2.0)[0]
    assert np.std(first) == pytest.approx(su, rel=0.1)


def test_dryden_scales_follow_altitude():
    low = pp.dryden(30.0, 1.0)
    high = pp.dryden(300.0, 1.0)
    top = pp.dryden(2000.0, 1.0)
    assert low[0] > high[0] > 1.0 - 1e-3  # sigma_u / sigma_w falls toward 1 at 1000 ft
    assert low[2] < high[2] and low[3] == pytest.approx(30.0)
    assert top[0] == pytest.approx(1.0, abs=1e-3) and top[2] == pytest.approx(304.8, rel=1e-3)


# -- 4. sign conventions ----------------------------------------------------------------------


def _coast(cp_offset, tilt0=5.0, cycles=150):
    params = PlanarParams(**CALM, cp_offset=cp_offset)
    rows = []
    _fly(params, {"tilt0": tilt0}, lambda k: (-1.0, 0.0, 0.0), record=rows)
    return np.array([r[tr.S_PITCH] for r in rows[:cycles]]) / DEG


def test_cp_toward_the_nose_is_statically_stable():
    stable = _coast(5.0)
    assert stable[0] < 5.0  # turns back at once
    assert stable.min() < 1.0  # swings back through the vertical (an undamped weathercock)
    assert np.abs(stable).max() <= 5.0 + 1e-9
    unstable = _coast(-5.0)
    assert unstable[-1] > 20.0  # diverges
    neutral = _coast(0.0)
    assert neutral[-1] == pytest.approx(5.0, abs=1e-9)


def test_thruster_and_gimbal_signs():
    params = PlanarParams(**CALM, cp_offset=0.0)
    cfg, state, physical = tr.start_episode(params, {})
    for _ in range(10):
        tr.env_step(state, physical, cfg, np.array([-1.0, 0.0, 1.0]))
    assert state[tr.S_PITCH] > 0 and state[tr.S_PITCH_RATE] > 0
    assert state[tr.S_RCS_IMPULSE] == pytest.approx(params.rcs_torque * 0.4 / params.rcs_arm)
    # positive gimbal under thrust: pushes toward +x, pitches the nose toward -x
    cfg, state, physical = tr.start_episode(params, {})
    for k in range(230):
        tr.env_step(state, physical, cfg, np.array([1.0 if k >= 200 else -1.0, 1.0, 0.0]))
    assert state[tr.S_GIMBAL] == pytest.approx(params.gimbal_limit * DEG)
    assert state[tr.S_LATERAL_SPEED] > 0 and state[tr.S_PITCH_RATE] < 0


def test_gimbal_is_rate_limited():
    params = PlanarParams(**CALM)
    cfg, state, physical = tr.start_episode(params, {})
    tr.env_step(state, physical, cfg, np.array([-1.0, 1.0, 0.0]))
    assert state[tr.S_GIMBAL] == pytest.approx(params.gimbal_rate_limit * DEG * params.dt)
    for _ in range(20):
        tr.env_step(state, physical, cfg, np.array([-1.0, 1.0, 0.0]))
    assert state[tr.S_GIMBAL] == params.gimbal_limit * DEG
    tr.env_step(state, physical, cfg, np.array([-1.0, 5.0, math.nan]))  # clipped; NaN is 0
    assert state[tr.S_GIMBAL] == params.gimbal_limit * DEG and state[tr.S_RCS_IMPULSE] == 0.0


# -- records, observation, batched kernels ---------------------------------------------------


def test_records_and_success_criteria():
    params = PlanarParams()
    width = tr.state_width(params)
    rows = np.zeros((3, width))
    for r in rows:
        r[tr.S_LANDING_SPEED] = 1.0
        r[tr.S_LANDING_LATERAL_SPEED] = 0.5
        r[tr.S_LANDING_MISS] = 3.0
        r[tr.S_LANDING_TILT] = 2.0
        r[tr.S_LANDING_PITCH_RATE] = 1.0
        r[tr.S_STOP_ALTITUDE] = -1.0
        r[tr.S_IGNITION_ALTITUDE] = 450.0
    rows[1, tr.S_LANDING_MISS] = 12.0  # off the pad
    rows[2, tr.S_LANDING_SPEED] = -1.0  # not landed
    floats, flags = record_blocks(rows, params)
    assert floats.shape == (len(RECORD_FLOAT_KEYS), 3) and flags.shape == (len(RECORD_BOOL_KEYS), 3)
    rec = dict(zip(RECORD_BOOL_KEYS, flags, strict=True))
    assert list(rec["is_success"]) == [True, False, False]
    assert list(rec["on_pad"]) == [True, False, False]
    assert rec["soft_lateral"][1] and rec["upright"][1] and rec["steady"][1]
    assert np.isnan(floats[RECORD_FLOAT_KEYS.index("miss_distance"), 2])
    assert not record_blocks(rows[:1], params, soft_landing_speed=0.5)[1][0, 0]


def test_step_rows_match_env_step_and_observation_is_sane():
    params = PlanarParams(gust_intensity=1.0)
    cfg = params.kernel_vector()
    n = 4
    scenarios = [{"x0": 5.0 * i, "tilt0": i - 1.5, "wind": 2.0 - i} for i in range(n)]
    state = np.zeros((n, tr.state_width(params)))
    physical = np.zeros((n, tr.N_PARAMS))
    singles = []
    for i, s in enumerate(scenarios):
        _c, st, ph = tr.start_episode(params, s, key=100 + i)
        state[i], physical[i] = st, ph
        singles.append((st.copy(), ph.copy()))
    obs = np.zeros((n, tr.N_OBS), dtype=np.float32)
    rewards = np.zeros(n)
    te = np.zeros(n, dtype=np.bool_)
    trunc = np.zeros(n, dtype=np.bool_)
    actions = np.array([[-1.0, 0.3 * i - 0.5, 0.2 * i - 0.3] for i in range(n)])
    par = state.copy()
    par_physical = physical.copy()
    par_obs = obs.copy()
    for _ in range(30):
        tr.step_rows(state, physical, cfg, actions, np.zeros(0, np.bool_), obs, rewards, te, trunc)
        tr.step_rows_parallel(
            par, par_physical, cfg, actions, np.zeros(0, np.bool_), par_obs, rewards, te, trunc
        )
        for i, (st, ph) in enumerate(singles):
            tr.env_step(st, ph, cfg, actions[i])
    for i, (st, _ph) in enumerate(singles):
        np.testing.assert_array_equal(state[i], st)
    np.testing.assert_array_equal(state, par)
    np.testing.assert_array_equal(obs, par_obs)
    one = np.zeros(tr.N_OBS, dtype=np.float32)
    tr.observe(state[3], cfg, one)
    np.testing.assert_array_equal(one, obs[3])
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) < 10)
    assert obs[0, 4] ** 2 + obs[0, 5] ** 2 == pytest.approx(1.0, rel=1e-6)


def test_sensor_noise_and_delay_change_only_the_observation():
    base = PlanarParams(**CALM)
    noisy = PlanarParams(**CALM, position_noise=0.5, attitude_noise=0.2, sensor_delay=0.08)
    outs = []
    for params in (base, noisy):
        cfg, state, physical = tr.start_episode(params, {"x0": 10.0}, key=99)
        for _ in range(50):
            tr.env_step(state, physical, cfg, np.array([-1.0, 0.0, 0.2]))
        obs = np.zeros(tr.N_OBS, dtype=np.float32)
        tr.observe(state, cfg, obs)
        outs.append((state[: tr.S_HISTORY].copy(), obs))
    np.testing.assert_array_equal(outs[0][0][: tr.S_NOISE_KEY], outs[1][0][: tr.S_NOISE_KEY])
    assert outs[0][1][0] != outs[1][1][0] and outs[0][1][4] != outs[1][1][4]
    assert outs[0][1][7] == outs[1][1][7]  # the throttle is the engine's own, exact reading
