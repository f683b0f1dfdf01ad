"""Ocean current and hydrodynamic uncertainty of the REMUS: the ν_r formulation against the reference ODE, Galilean
invariance, the Gauss–Markov statistics, bad input; ``hydro_scale`` groups, the buoyancy offset and the nominal
design of a perturbed mission."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bad_input import exit2 as _exit2
from bad_input import scenario_file as _file

from auvsim.build import build, run_spec
from auvsim.errors import PlantError
from auvsim.remus import reference
from auvsim.remus.current import GaussMarkov, OceanCurrent, make_current, moving_with_water
from auvsim.remus.hydro import HydroModel, total_mass_matrix
from auvsim.remus.kinematics import rotation_ned
from auvsim.remus.missions import RemusMission
from auvsim.remus.params import HYDRO_GROUPS, RemusParams, coefficient_parts, scale_hydro
from auvsim.remus.validate import validate
from auvsim.remus.vehicle import STATE_NAMES, RemusVehicle
from auvsim.scenario import load_scenario

# MuJoCo vs the reference: the same goals as the still-water comparison (tests/auvsim/test_remus.py: semi-implicit
# Euler at 10 ms is first order; 1 % of the distance, 0.5°, 1 % speed)
POS_TOL_REL = 0.01
ATT_TOL_DEG = 0.5
SPEED_TOL_REL = 0.01


@pytest.mark.parametrize("name", ["straight_current", "turn10_current", "random60_gmcurrent"])
def test_mujoco_matches_reference_in_a_current(name: str) -> None:
    """(a) constant cross current (straight, turn; 10 s) and a Gauss–Markov current (random fins; 6 s: the reference
    restarts at each of its samples), at 10 ms."""
    e = validate([name], physics_dt=0.01, t_final=6.0 if "gm" in name else 10.0)["manoeuvres"][0]
    assert e["position_error_m"] <= POS_TOL_REL * e["distance_m"]
    assert e["attitude_error_deg"] <= ATT_TOL_DEG
    assert e["speed_error_rel"] <= SPEED_TOL_REL


# Galilean invariance. The discrete scheme is invariant in exact arithmetic too (semi-implicit Euler on the world
# velocity: v_r,k+1 = v_r,k + h a_k with the same a_k, p_k+1 = p_k + h (v_r,k+1 + v_c)), so the two runs differ by
# rounding only, which the open-loop unstable vehicle (+0.9 /s) amplifies by ≈ e^(0.9·10) ≈ 1e4 over 10 s from
# ≈ 1e-15: 1e-9 is far above that and far below any modelling difference (a missing ν̇_c term moves the vehicle by
# decimetres, see test_a_missing_rotation_term_would_be_seen).
GALILEO_POS_TOL = 1e-9  # m
GALILEO_ATT_TOL = 1e-10  # rad
GALILEO_VEL_TOL = 1e-10  # m/s, rad/s


def _run(veh: RemusVehicle, fins: tuple[float, float], T: float) -> tuple[np.ndarray, np.ndarray]:
    ts, xs = [veh.time], [veh.state]
    for _ in range(round(T / 0.1)):
        veh.step(np.array(fins), 0.1)
        ts.append(veh.time)
        xs.append(veh.state)
    return np.array(ts), np.array(xs).T


@pytest.mark.parametrize("vc", [(0.0, 0.4, 0.0), (-0.3, 0.2, 0.05)])
def test_galilean_invariance_in_a_constant_current(vc: tuple[float, float, float]) -> None:
    """(b) In a uniform constant current the motion relative to the water is the still-water motion."""
    fins = (math.radians(8.0), math.radians(-4.0))
    x0 = np.zeros(12)
    x0[6] = RemusParams().trim_speed
    still = RemusVehicle(physics_dt=0.01, rate_limit=False, x0=x0)
    cur = OceanCurrent(vc)
    moving = RemusVehicle(physics_dt=0.01, rate_limit=False, x0=moving_with_water(x0, cur), current=cur)
    t, Xs = _run(still, fins, 10.0)
    _, Xc = _run(moving, fins, 10.0)
    drift = np.array(vc)[:, None] * t[None, :]
    assert np.max(np.abs(Xc[:3] - drift - Xs[:3])) < GALILEO_POS_TOL
    assert np.max(np.abs(Xc[3:6] - Xs[3:6])) < GALILEO_ATT_TOL
    nu_r = np.stack([Xc[6:9, k] - rotation_ned(*Xc[3:6, k]).T @ np.array(vc) for k in range(t.size)], axis=1)
    assert np.max(np.abs(nu_r - Xs[6:9])) < GALILEO_VEL_TOL
    assert np.max(np.abs(Xc[9:] - Xs[9:])) < GALILEO_VEL_TOL
    # the run went somewhere: a turn and a dive of several metres, and a drift of metres
    assert np.ptp(Xs[5]) > 0.5 and np.linalg.norm(drift[:, -1]) > 2.0


# the reference ODE: the same invariance, to its integration tolerance (rtol 1e-9 over 10 s, amplified as above)
GALILEO_REF_TOL = 1e-4


def test_reference_ode_is_galilean_invariant() -> None:
    vc = np.array([0.2, -0.35, 0.0])
    cur = OceanCurrent(vc)
    p = RemusParams()
    x0 = np.zeros(12)
    x0[6] = p.trim_speed
    t = np.linspace(0.0, 10.0, 11)
    fins = lambda _t: (math.radians(8.0), 0.0)  # noqa: E731
    _, Xs = reference.simulate(p, fins, 10.0, x0, t_eval=t)
    _, Xc = reference.simulate(p, fins, 10.0, moving_with_water(x0, cur), t_eval=t, current=cur)
    assert np.max(np.abs(Xc[:3] - vc[:, None] * t - Xs[:3])) < GALILEO_REF_TOL
    assert np.max(np.abs(Xc[3:6] - Xs[3:6])) < GALILEO_REF_TOL


def test_a_missing_rotation_term_would_be_seen() -> None:
    """The −ω × ν_c part of ν̇_c matters: without M_A ν̇_c the turning vehicle leaves the invariant motion by far
    more than the tolerances above (so (b) tests the term)."""
    x0 = np.zeros(12)
    x0[6] = RemusParams().trim_speed
    cur = OceanCurrent((0.0, 0.4, 0.0))
    veh = RemusVehicle(physics_dt=0.01, rate_limit=False, x0=moving_with_water(x0, cur), current=cur)
    veh.applier._ma_c = (0.0,) * 5  # drop M_A ν̇_c
    still = RemusVehicle(physics_dt=0.01, rate_limit=False, x0=x0)
    t, Xs = _run(still, (math.radians(10.0), 0.0), 10.0)
    _, Xc = _run(veh, (math.radians(10.0), 0.0), 10.0)
    assert np.max(np.abs(Xc[:2] - np.array([[0.0], [0.4]]) * t - Xs[:2])) > 0.1


# ------------------------------------------------------------------------------------------- Gauss–Markov
def _acf(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_gauss_markov_statistics_match_tau_and_sigma() -> None:
    """(c) stationary mean 0, σ, and autocorrelation e^(−Δt/τ) of the speed and direction deviations.

    N = 200 000 samples at h = τ/20 (a = e^(−h/τ)); for an AR(1) sequence the standard errors are: mean
    σ √((1+a)/((1−a)N)), variance σ² √(2(1+a²)/((1−a²)N)), lag-L autocorrelation (Bartlett)
    √([(1+a²)(1+a^2L)/(1−a²) − 2L a^2L]/N); each check allows 4 standard errors (a false alarm ≈ 6e-5)."""
    tau, sigma, h, n = 2.0, 0.1, 0.1, 200_000
    mean = (0.3, 0.4, 0.02)
    cur = OceanCurrent(mean, GaussMarkov(tau, sigma, seed=5), dt=h)
    vel, speed, beta = cur.samples(n)
    V, b0 = math.hypot(0.3, 0.4), math.atan2(0.4, 0.3)
    a = math.exp(-h / tau)
    L = round(tau / h)
    se_mean = math.sqrt((1 + a) / ((1 - a) * n))  # × σ
    se_var = math.sqrt(2 * (1 + a * a) / ((1 - a * a) * n))  # × σ²
    se_acf = math.sqrt(((1 + a * a) * (1 + a ** (2 * L)) / (1 - a * a) - 2 * L * a ** (2 * L)) / n)
    for dev, sig in ((speed - V, sigma), (beta - b0, sigma / V)):
        assert abs(dev.mean()) < 4 * se_mean * sig
        assert abs(dev.var() / sig**2 - 1.0) < 4 * se_var
        rho = _acf(dev, L)
        assert abs(rho - math.exp(-1.0)) < 4 * se_acf
        # the correlation time estimated from it: τ̂ = −L h / ln ρ̂
        assert -L * h / math.log(rho) == pytest.approx(tau, rel=4 * se_acf / (math.exp(-1.0)))
    # speed and direction independent (a correlation of two independent AR(1): SE ≈ √((1+a²)/((1−a²)n)))
    c = np.corrcoef(speed, beta)[0, 1]
    assert abs(c) < 4 * math.sqrt((1 + a * a) / ((1 - a * a) * n))
    # the velocity is the speed along the direction, the vertical constant
    assert np.allclose(vel[0], speed * np.cos(beta)) and np.allclose(vel[1], speed * np.sin(beta))
    assert np.all(vel[2] == 0.02)


def test_gauss_markov_is_reproducible_and_seeded() -> None:
    gm = GaussMarkov(5.0, 0.05, seed=7)
    a = OceanCurrent((0.3, 0.0, 0.0), gm, dt=0.01)
    b = OceanCurrent((0.3, 0.0, 0.0), gm, dt=0.01)
    # drawn in other blocks (sample by sample vs all at once): the same path
    one = np.array([a.sample(k) for k in range(1000)])
    assert np.array_equal(one, b.samples(1000)[0].T)
    a.reset()
    assert np.array_equal(np.array([a.sample(k) for k in range(1000)]), one)
    c = OceanCurrent((0.3, 0.0, 0.0), GaussMarkov(5.0, 0.05, seed=8), dt=0.01)
    assert not np.array_equal(c.samples(1000)[0].T, one)
    # the velocity is linear between samples, its acceleration the slope
    k, f = 17, 0.25
    v = a.velocity((k + f) * 0.01)
    assert np.allclose(v, one[k] + f * (one[k + 1] - one[k]), atol=1e-15)
    assert np.allclose(a.acceleration((k + f) * 0.01), (one[k + 1] - one[k]) / 0.01)


def test_varying_current_replays_after_reset_and_moves_the_vehicle() -> None:
    spec = {"current": [0.0, 0.3, 0.0], "current_variation": {"tau": 5.0, "sigma": 0.1, "seed": 2}}
    veh = RemusVehicle(physics_dt=0.01, rate_limit=False, current=spec)
    _, X1 = _run(veh, (0.0, 0.0), 3.0)
    veh.reset()
    _, X2 = _run(veh, (0.0, 0.0), 3.0)
    assert np.array_equal(X1, X2)
    const = RemusVehicle(physics_dt=0.01, rate_limit=False, current=[0.0, 0.3, 0.0])
    _, X3 = _run(const, (0.0, 0.0), 3.0)
    assert np.max(np.abs(X1[:3] - X3[:3])) > 1e-3


def test_current_objects_refuse_bad_values() -> None:
    with pytest.raises(PlantError, match="3 finite"):
        OceanCurrent((0.1, math.nan, 0.0))
    with pytest.raises(PlantError, match="could not make way"):
        OceanCurrent((2.1, 0.0, 0.0))
    with pytest.raises(PlantError, match="tau"):
        GaussMarkov(0.0, 0.1)
    with pytest.raises(PlantError, match="sigma"):
        GaussMarkov(1.0, -0.1)
    with pytest.raises(PlantError, match="seed"):
        GaussMarkov(1.0, 0.1, seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(PlantError, match="horizontal"):
        OceanCurrent((0.0, 0.0, 0.1), GaussMarkov(1.0, 0.1), dt=0.01)
    with pytest.raises(PlantError, match="unknown"):
        make_current({"current": [0.1, 0, 0], "speed": 1})


# ------------------------------------------------------------------------------------------- dm_control
def test_dm_control_physics_in_a_current() -> None:
    from auvsim.envs.dmc import RemusPhysics, load

    x0 = np.zeros(12)
    x0[2] = 5.0
    x0[6] = RemusParams().trim_speed
    vc = (0.1, -0.3, 0.0)
    ps = RemusPhysics.from_params(physics_timestep=0.01, rate_limit=False)
    pc = RemusPhysics.from_params(physics_timestep=0.01, rate_limit=False, current=vc)
    ps.set_ned_state(x0, np.zeros(2))
    pc.set_ned_state(moving_with_water(x0, pc.current), np.zeros(2))
    ps.step(200)
    pc.step(200)
    xs, xc = ps.ned_state(), pc.ned_state()
    assert np.max(np.abs(xc[:3] - 2.0 * np.array(vc) - xs[:3])) < GALILEO_POS_TOL
    # set_current back to still water: from there it moves like the still one
    pc.set_current(None)
    assert pc.current is None and pc.applier.current is None
    # a task's episode starts in trim relative to the water: ν = ν_trim + Rᵀ v_c
    env = load("remus", "depth", task_kwargs={"current": vc}, random=0)
    ts = env.reset()
    trim = env.task.trim.state
    expected = trim[6:9] + rotation_ned(*trim[3:6]).T @ np.array(vc)
    assert np.allclose(ts.observation["velocity"][:3], expected, atol=1e-12)
    env.step(np.zeros(2))


# ------------------------------------------------------------------------------------------- bad input
_DIVE = "remus_impc_dive10"


@pytest.mark.parametrize(
    ("doc", "key", "expected"),
    [
        ({"environment.current": [0.1, 0.2]}, "[environment.current]", "expected 3 values"),
        ({"environment.current": [0.1, "fast", 0.0]}, "[environment.current]", "expected a number"),
        ({"environment.current": [0.1, float("nan"), 0.0]}, "[environment.current]", "NaN"),
        ({"environment.current": [0.0, 2.5, 0.0]}, "[environment.current]", "speed 2.5 m/s"),
        (
            {"environment.current": [0.0, 0.3, 0.0], "environment.current_variation": {"tau": 0.0, "sigma": 0.1}},
            "[environment.current_variation.tau]",
            "> 0",
        ),
        (
            {"environment.current": [0.0, 0.3, 0.0], "environment.current_variation": {"tau": -1.0, "sigma": 0.1}},
            "[environment.current_variation.tau]",
            "> 0",
        ),
        (
            {"environment.current": [0.0, 0.3, 0.0], "environment.current_variation": {"tau": 5.0, "sigma": -0.1}},
            "[environment.current_variation.sigma]",
            "≥ 0",
        ),
        (
            {
                "environment.current": [0.0, 0.3, 0.0],
                "environment.current_variation": {"tau": 5.0, "sigma": 0.1, "seed": 1.5},
            },
            "[environment.current_variation.seed]",
            "integer",
        ),
        (
            {"environment.current": [0.0, 1.5, 0.0], "environment.current_variation": {"tau": 5.0, "sigma": 0.2}},
            "[environment.current_variation.sigma]",
            "3 sigma",
        ),
        (
            {"environment.current_variation": {"tau": 5.0, "sigma": 0.1}},
            "[environment.current_variation]",
            "horizontal",
        ),
        ({"environment.speed": 1.0}, "[environment.speed]", "unknown key"),
        ({"plant.hydro_scale": {"lifts": 1.1}}, "[plant.hydro_scale.lifts]", "unknown coefficient group"),
        ({"plant.hydro_scale": {"lift": 0.0}}, "[plant.hydro_scale.lift]", "> 0"),
        ({"plant.hydro_scale": {"added_mass": float("inf")}}, "[plant.hydro_scale.added_mass]", "finite"),
        ({"plant.hydro_scale": {"buoyancy_offset": "1 deg"}}, "[plant.hydro_scale.buoyancy_offset]", "no unit"),
        ({"plant.hydro_scale": {"buoyancy_offset": -400.0}}, "[plant]", "buoyancy"),
    ],
)
def test_bad_environment_and_hydro_scale_are_exit_2(doc, key, expected, tmp_path, capsys) -> None:
    """(d) exit 2 before the run, naming the key, what was expected and what came."""
    path = _file(tmp_path, _DIVE, doc)
    for cmd in ("run", "show") if key != "[plant]" else ("run",):
        _exit2([cmd, str(path)], capsys, str(path), key, expected)


def test_a_current_on_a_plant_that_is_not_a_remus_vehicle_is_exit_2(tmp_path, capsys) -> None:
    for name in ("extruder_cmpc_case6", "remusvehicle_nmpcfl_case1", "remus_linear_impc_case1"):
        path = _file(tmp_path, name, {"environment.current": [0.0, 0.3, 0.0]})
        _exit2(["run", str(path)], capsys, "[environment.current]", "only on the MuJoCo REMUS plants")


# ------------------------------------------------------------------------------------------- hydro_scale
def _changed(a: RemusParams, b: RemusParams) -> set[str]:
    return {k for k in a.field_names() if getattr(a, k) != getattr(b, k)}


@pytest.mark.parametrize("group", list(HYDRO_GROUPS))
def test_a_scaled_group_changes_exactly_its_coefficients(group: str) -> None:
    p = RemusParams()
    f = 1.3
    q = scale_hydro(p, {group: f})
    parts = coefficient_parts(p)
    combined = {name for name, pt in parts.items() if group in pt}
    assert _changed(p, q) == set(HYDRO_GROUPS[group]) | combined
    for name in HYDRO_GROUPS[group]:
        assert getattr(q, name) == getattr(p, name) * f
    for name in combined:
        # the group's part times f, the other parts as they were
        assert getattr(q, name) == pytest.approx(getattr(p, name) + (f - 1.0) * parts[name][group], rel=1e-14)


def test_combined_coefficients_split_into_parts_that_add_up() -> None:
    for name, pt in coefficient_parts(RemusParams()).items():
        assert sum(pt.values()) == pytest.approx(getattr(RemusParams(), name), rel=1e-14, abs=1e-14)


# fin force changes: floating point of ~10 terms of size ≤ 100 N
FIN_FORCE_TOL = 1e-11


def test_fin_lift_scaling_scales_the_fin_force_of_its_angle_of_attack() -> None:
    """An independent check of the fin_lift split: the fins' force is that of their effective angle of attack,
    Y = Y_uuδr u² (δr − (v + x_fin r)/u), Z = Z_uuδs u² (δs + (w − x_fin q)/u), at the fin post x_fin, so
    scaling the fin lift by f changes the hydro wrench by (f − 1) times exactly that force and its moment."""
    p = RemusParams()
    f = 1.25
    q = scale_hydro(p, {"fin_lift": f})
    rng = np.random.default_rng(3)
    for _ in range(20):
        u = rng.uniform(0.5, 2.0)
        v, w, pr, qr, r = rng.uniform(-0.3, 0.3, 5)
        att = rng.uniform(-0.5, 0.5, 3)
        dr, ds = rng.uniform(-0.3, 0.3, 2)
        nu = np.array([u, v, w, pr, qr, r])
        d = HydroModel(q)(nu, att, [dr, ds]) - HydroModel(p)(nu, att, [dr, ds])
        xf = p.x_fin
        Ya = -p.Y_uudr * u * (v + xf * r)  # the angle-of-attack parts of the fin forces
        Za = p.Z_uuds * u * (w - xf * qr)
        Yf = p.Y_uudr * u * u * dr + Ya
        Zf = p.Z_uuds * u * u * ds + Za
        # M = −x Z, N = x Y about the CB; the deflection moments are the table's M_uuδs, N_uuδr (x_fin times the
        # fin force to the table's three digits: −6.15 for −6.1503)
        fin = np.array([0.0, Yf, Zf, 0.0, p.M_uuds * u * u * ds - xf * Za, p.N_uudr * u * u * dr + xf * Ya])
        assert np.max(np.abs(d - (f - 1.0) * fin)) < FIN_FORCE_TOL


# a few hundred newtons through MuJoCo's solve and back: rounding only
BUOYANCY_TOL = 1e-9  # N


def test_buoyancy_offset_changes_the_steady_vertical_force_by_the_offset() -> None:
    """At rest and level, (M_RB + M_A) ν̇ is the net force: more buoyancy by δB is −δB in NED Z, nothing else; from
    MuJoCo's accelerations and from the reference ODE's."""
    off = 2.5
    x = np.zeros(12)
    x[2] = 5.0
    fins = np.zeros(2)
    nominal = RemusVehicle(physics_dt=0.01)
    perturbed = RemusVehicle(physics_dt=0.01, hydro_scale={"buoyancy_offset": off})
    M = total_mass_matrix(RemusParams())
    assert np.array_equal(M, total_mass_matrix(perturbed.params))  # mass and added mass untouched
    dF = M @ (perturbed.xdot(x, fins)[6:] - nominal.xdot(x, fins)[6:])
    assert np.max(np.abs(dF - [0.0, 0.0, -off, 0.0, 0.0, 0.0])) < BUOYANCY_TOL
    dFr = M @ (reference.Dynamics(perturbed.params)(x, fins)[6:] - reference.Dynamics(RemusParams())(x, fins)[6:])
    assert np.max(np.abs(dFr - [0.0, 0.0, -off, 0.0, 0.0, 0.0])) < BUOYANCY_TOL
    assert perturbed.params.B == RemusParams().B + off and perturbed.nominal_params == RemusParams()


def test_perturbed_mission_designs_on_the_nominal_model() -> None:
    scale = {"crossflow_drag": 1.3, "lift": 1.1, "buoyancy_offset": 3.0}
    nom = RemusMission(outputs=("z", "theta", "psi"))
    per = RemusMission(outputs=("z", "theta", "psi"), hydro_scale=scale)
    m0, m1 = nom.model(), per.model()
    assert np.array_equal(m0.A, m1.A) and np.array_equal(m0.B, m1.B) and np.array_equal(m0.C, m1.C)
    assert np.array_equal(nom.trim_point.state, per.trim_point.state)
    assert np.array_equal(nom.u0, per.u0)
    # ... while the simulated vehicle is the perturbed one: its own trim needs other fins, and it flies elsewhere
    assert per.params != per.nominal_params
    assert abs(per.trim().fins[1] - nom.trim_point.fins[1]) > math.radians(0.5)
    _, Xn = _run(nom, tuple(nom.u0), 5.0)
    _, Xp = _run(per, tuple(per.u0), 5.0)
    assert abs(Xp[2, -1] - Xn[2, -1]) > 0.05


def test_the_bare_vehicle_designs_on_the_nominal_still_water_model() -> None:
    nom = RemusVehicle(outputs=("theta", "psi"))
    per = RemusVehicle(outputs=("theta", "psi"), hydro_scale={"added_mass": 1.2}, current=[0.0, 0.3, 0.0])
    assert np.array_equal(nom.model().A, per.model().A) and np.array_equal(nom.model().B, per.model().B)
    assert not np.array_equal(nom.xdot(nom.x0, [0.0, 0.0]), per.xdot(nom.x0, [0.0, 0.0]))


def test_a_run_with_hydro_scale_differs_but_the_design_is_nominal() -> None:
    cfg = load_scenario(_DIVE)
    cfg["simulation"]["duration"] = 5.0
    nominal = build(cfg)
    cfg2 = {**cfg, "plant": {**cfg["plant"], "hydro_scale": {"lift": 1.2, "added_mass": 0.9}}}
    perturbed = build(cfg2)
    assert np.array_equal(nominal.plant.model().A, perturbed.plant.model().A)
    assert np.array_equal(nominal.plant.model().B, perturbed.plant.model().B)
    tn, tp = run_spec(nominal), run_spec(perturbed)
    assert np.max(np.abs(tn.x - tp.x)) > 1e-3
    assert set(STATE_NAMES) >= set(perturbed.plant.outputs)


def test_a_run_in_a_current_drifts_with_it() -> None:
    cfg = load_scenario(_DIVE)
    cfg["simulation"]["duration"] = 5.0
    cfg2 = {**cfg, "environment": {"current": [0.0, 0.3, 0.0]}}
    tn, tc = run_spec(build(cfg)), run_spec(build(cfg2))
    # heading held by the controller: the cross current carries the vehicle east by about 0.3 m/s × 5 s
    assert tc.x[1, -1] - tn.x[1, -1] == pytest.approx(1.5, rel=0.2)
