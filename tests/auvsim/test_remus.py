"""REMUS 100: MJCF, hydrodynamics, the implicit added mass, the reference ODE, linear models, bad input."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvsim.errors import PlantError, SimulationError
from auvsim.remus import reference
from auvsim.remus.fins import FinActuator
from auvsim.remus.hydro import (
    added_mass_matrix,
    hydro_forces,
    rigid_body_mass_matrix,
    total_mass_matrix,
)
from auvsim.remus.kinematics import euler_from_rotation, euler_rates, quat_ned, rotation_ned, rotations_ned
from auvsim.remus.linear import RemusLinear, ThesisCoefficients, thesis_model
from auvsim.remus.params import RemusParams
from auvsim.remus.validate import MANOEUVRES, validate
from auvsim.remus.vehicle import ASSETS, STATE_NAMES, RemusVehicle, Trim, added_mass_kernel

# --- tolerances, each with its reason ---------------------------------------------------------------
# Goals of the issue for MuJoCo vs the reference (semi-implicit Euler at 10 ms is first order; measured
# 0.1-0.4 % and 0.2-0.6° over 60 s, a tenth of that at 1 ms).
POS_TOL_REL = 0.01  # position error / distance travelled
ATT_TOL_DEG = 0.5  # attitude error, degrees
SPEED_TOL_REL = 0.01  # speed error, relative
# Initial heave acceleration vs (B − W)/(m + Z-added mass): the w–q coupling of the mass matrix
# (Z_q̇ = M_ẇ = −1.93 kg·m, m z_g in M_RB) changes it by 0.7 %.
RISE_TOL_REL = 0.01
# Static attitude: the roll pendulum is damped only by the quadratic K_pp, so a small oscillation
# remains after 300 s; the time average over the last 100 s is compared.
STATIC_ATT_TOL_DEG = 0.5
# Central differences of MuJoCo's Ẋ vs of hydro + mass matrix: both are O(eps²) ≈ 1e-12 exact, the
# remaining difference is round-off through mj_forward.
JAC_TOL = 1e-5
# Thesis linear model vs our linearisation: B differs by the mass-matrix cross-coupling (Z_q̇, Y_ṙ and
# Z_uuδs, Y_uuδr act through (M_RB + M_A)⁻¹), measured 4 %.
THESIS_B_TOL_REL = 0.06
# ∂q̇/∂θ vs M_θ/(I_y − M_q̇): −5.77 printed vs −z_g W = −5.86 with Prestero's values (1.5 %), plus the
# net-buoyancy surge force −(W − B) sin θ acting through the m z_g coupling of M_RB (2.3 %); measured 4.7 %.
THESIS_MTHETA_TOL_REL = 0.06


def _uwq_block(p: RemusParams) -> np.ndarray:
    """The (u, w, q) block of M_RB + M_A, by hand from the table (CG at (0, 0, z_g))."""
    m, zg = p.m, p.r_g[2]
    return np.array([[m - p.X_udot, 0, m * zg], [0, m - p.Z_wdot, -p.Z_qdot], [m * zg, -p.M_wdot, p.Iyy - p.M_qdot]])


def _warnings(d: mujoco.MjData) -> int:
    return int(d.warning.number.sum())


# --- MJCF ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("xml", ["remus100.xml", "scene.xml"])
def test_model_loads_and_steps_without_warning(xml: str) -> None:
    m = mujoco.MjModel.from_xml_path(str(ASSETS / xml))
    d = mujoco.MjData(m)
    assert m.nv == 6 and m.nu == 2
    assert np.allclose(m.opt.gravity, 0.0)  # weight is in the hydrostatics
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.timestep == pytest.approx(0.01)
    assert np.allclose(m.actuator_ctrlrange, [[-math.radians(15), math.radians(15)]] * 2)
    for _ in range(200):
        mujoco.mj_step(m, d)
    assert _warnings(d) == 0
    veh = RemusVehicle(xml=ASSETS / xml)
    for _ in range(20):
        veh.step(np.array([0.1, -0.1]), 0.1)
    assert _warnings(veh.mj_data) == 0


def test_mjcf_inertia_is_prestero_shifted_to_the_com() -> None:
    """The MJCF's own numbers (before RemusParams overwrites them) are the table's, shifted to the COM."""
    m = mujoco.MjModel.from_xml_path(str(ASSETS / "remus100.xml"))
    p = RemusParams()
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "remus")
    zg = p.r_g[2]
    assert m.body_mass[bid] == pytest.approx(30.48)
    assert np.allclose(m.body_ipos[bid], [0, 0, -zg])  # z-up MJCF body: the CG is below the CB
    assert np.allclose(m.body_inertia[bid], [0.177 - 30.48 * zg**2, 3.45 - 30.48 * zg**2, 3.45])


def _qfrc_by_dense_solve(veh: RemusVehicle, x: np.ndarray, fins: tuple[float, float]) -> np.ndarray:
    """qfrc_applied of the implicit added mass by the module docstring's formula: q coordinates, mj_fullM, a dense
    solve, J = blockdiag(Rᵀ, I) in MJCF body axes, T = diag(1, −1, −1) to FSD, the forces term by term."""
    ap = veh.applier
    ap.set_state(x)
    m, d = veh.mj_model, veh.mj_data
    mujoco.mj_step1(m, d)  # xmat, qfrc_bias as the plant's step sees them
    M = np.zeros((6, 6))
    mujoco.mj_fullM(m, d, M)
    R = d.xmat[ap.body_id].reshape(3, 3)
    J = np.zeros((6, 6))
    J[:3, :3] = R.T
    J[3:, 3:] = np.eye(3)
    T6 = np.diag([1.0, -1, -1, 1, -1, -1])
    MA = T6 @ added_mass_matrix(veh.params) @ T6
    vb = R.T @ d.qvel[:3]
    om = d.qvel[3:]
    nu_fsd = T6 @ np.concatenate([vb, om])
    f_body = T6 @ hydro_forces(nu_fsd, T6[:3, :3] @ R @ T6[:3, :3], fins, veh.params)
    fh = J.T @ f_body
    jdqd = np.concatenate([-np.cross(om, vb), np.zeros(3)])
    MAg = J.T @ MA @ J
    qacc = np.linalg.solve(M + MAg, fh - d.qfrc_bias - J.T @ MA @ jdqd)
    return fh - MAg @ qacc - J.T @ MA @ jdqd


def test_mass_matrix_and_added_mass_formula_match_design() -> None:
    """At a random pose the applier's qfrc_applied equals the module docstring's formula (mj_fullM, dense solve)."""
    veh = RemusVehicle()
    rng = np.random.default_rng(1)
    x = np.zeros(12)
    x[3:6] = rng.uniform(-0.6, 0.6, 3)
    x[6:] = rng.uniform(-0.5, 0.5, 6) + np.array([1.5, 0, 0, 0, 0, 0])
    ap = veh.applier
    m, d = veh.mj_model, veh.mj_data
    fins = (0.1, -0.05)
    want = _qfrc_by_dense_solve(veh, x, fins)
    ap.apply(fins)
    got = d.qfrc_applied.copy()
    M = np.zeros((6, 6))
    mujoco.mj_fullM(m, d, M)
    R = d.xmat[ap.body_id].reshape(3, 3)
    J = np.zeros((6, 6))
    J[:3, :3] = R.T
    J[3:, 3:] = np.eye(3)
    T6 = np.diag([1.0, -1, -1, 1, -1, -1])
    assert np.allclose(J @ M @ J.T, T6 @ rigid_body_mass_matrix(veh.params) @ T6, atol=1e-10)
    vb = R.T @ d.qvel[:3]
    om = d.qvel[3:]
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, ap.body_id, res, 1)  # [ω; v], local
    assert np.allclose(res, np.concatenate([om, vb]), atol=1e-12)
    assert np.allclose(veh.state[6:], T6 @ res[[3, 4, 5, 0, 1, 2]], atol=1e-12)  # NED state = T₆ ν_mj
    assert np.allclose(got, want, rtol=1e-10, atol=1e-10)


# Round-off only: the applier's scalar kernel and the dense solve differ by a few ulps of the largest force
# (measured 4e-15 relative); 1e-12 leaves room without hiding a wrong term (the smallest coefficient times the
# smallest state here is above 1e-6 N).
KERNEL_TOL_REL = 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_added_mass_matrix_algebra_equals_dense_solve_on_random_states(seed: int) -> None:
    """qfrc_applied per physics step equals the dense solve to 1e-12 on random states, attitudes and fins
    (any attitude, rates up to 1 rad/s, sway/heave up to 2 m/s, with a non-default CG and buoyancy)."""
    veh = RemusVehicle({"r_g": [0.01, -0.005, 0.0196], "B": 310.0})
    rng = np.random.default_rng(seed)
    d = veh.mj_data
    worst = 0.0
    for _ in range(200):
        x = np.concatenate(
            [
                rng.uniform(-5, 5, 3),
                rng.uniform(-np.pi, np.pi, 3) * np.array([1.0, 0.45, 1.0]),
                rng.uniform(-2, 2, 3) + np.array([1.5, 0, 0]),
                rng.uniform(-1, 1, 3),
            ]
        )
        fins = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)))
        want = _qfrc_by_dense_solve(veh, x, fins)
        veh.applier.apply(fins)
        got = d.qfrc_applied.copy()
        worst = max(worst, float(np.max(np.abs(got - want)) / np.max(np.abs(want))))
    assert worst < KERNEL_TOL_REL


def test_added_mass_kernel_refuses_an_unknown_mass_pattern() -> None:
    veh = RemusVehicle()
    MA = veh.applier.MA.copy()
    MA[0, 4] = 1.0  # a u–q added-mass coupling that added_mass_matrix never builds
    with pytest.raises(PlantError, match="outside"):
        added_mass_kernel(veh.applier.Kinv, MA)


# --- kinematics (against scipy's Rotation) ----------------------------------------------------------------
def _attitudes(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)]
    )  # (φ, θ, ψ), θ away from ±π/2


def test_rotation_and_euler_angles_equal_scipy() -> None:
    """The closed-form R(φ, θ, ψ) and its inverse are scipy's intrinsic 'ZYX' (yaw-pitch-roll) rotation."""
    att = _attitudes(300, 4)
    R_sp = Rotation.from_euler("ZYX", att[:, ::-1])
    mats = R_sp.as_matrix()
    for k, (phi, th, psi) in enumerate(att):
        np.testing.assert_allclose(rotation_ned(phi, th, psi), mats[k], rtol=0, atol=1e-14)
        np.testing.assert_allclose(euler_from_rotation(mats[k]), att[k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rotations_ned(att[:, 0], att[:, 1], att[:, 2]), mats, rtol=0, atol=1e-15)
    np.testing.assert_allclose(R_sp.as_euler("ZYX")[:, ::-1], att, rtol=0, atol=1e-12)
    # the quaternions of the recording (x, y, z, w) rotate like R; MuJoCo's order is (w, x, y, z)
    q = quat_ned(att[:, 0], att[:, 1], att[:, 2])
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), mats, rtol=0, atol=1e-14)
    q_mj = np.zeros(4)
    mujoco.mju_mat2Quat(q_mj, mats[0].reshape(-1))
    assert abs(abs(float(q_mj @ q[0, [3, 0, 1, 2]])) - 1.0) < 1e-14


def test_euler_rates_are_the_derivative_of_scipys_euler_angles() -> None:
    """(φ̇, θ̇, ψ̇) = T(φ, θ) ω: rotate by the body rates ω for ±h (R exp(±hω), scipy) and difference the angles."""
    att = _attitudes(100, 5)
    rng = np.random.default_rng(6)
    h = 1e-6
    for phi, th, psi in att:
        w = rng.uniform(-1, 1, 3)
        R0 = Rotation.from_euler("ZYX", [psi, th, phi])
        e_p = (R0 * Rotation.from_rotvec(h * w)).as_euler("ZYX")[::-1]
        e_m = (R0 * Rotation.from_rotvec(-h * w)).as_euler("ZYX")[::-1]
        d = (e_p - e_m + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(euler_rates(phi, th, *w), d / (2 * h), rtol=1e-6, atol=1e-6)


def test_vehicle_state_round_trips_through_mujoco() -> None:
    """set_state → MuJoCo's quaternion → get_state returns the NED attitude (ψ wrapped) and the body velocity."""
    veh = RemusVehicle()
    rng = np.random.default_rng(7)
    for phi, th, psi in _attitudes(50, 8):
        x = np.concatenate([rng.uniform(-3, 3, 3), [phi, th, psi], rng.uniform(-1, 1, 6)])
        veh.applier.set_state(x)
        np.testing.assert_allclose(veh.applier.get_state(), x, rtol=0, atol=1e-12)


# --- fins -------------------------------------------------------------------------------------------------
def test_fin_actuator_travel_and_slew() -> None:
    p = RemusParams()
    act = FinActuator.from_params(p, 0.01)
    assert act.clip((1.0, -1.0)) == (p.fin_max, -p.fin_max)
    assert act.clip((0.01, -0.02)) == (0.01, -0.02)
    step = p.fin_rate_max * 0.01
    cmd = act.clip((0.2, -0.003))
    angles = [tuple(act.step(cmd)) for _ in range(200)]
    assert angles[0] == pytest.approx((step, -0.003), abs=1e-15)  # the large move slews, the small one jumps
    k = math.ceil(cmd[0] / step)
    np.testing.assert_allclose([a[0] for a in angles[: k - 1]], step * np.arange(1, k), rtol=1e-12)
    assert angles[k - 1][0] == cmd[0] and angles[-1] == cmd  # reaches the command exactly, then holds
    free = FinActuator(p.fin_max, p.fin_rate_max, 0.01, rate_limit=False)
    assert free.step(cmd) == list(cmd) and not free.rate_limited
    assert not FinActuator(p.fin_max, math.inf, 0.01).rate_limited
    act.reset((0.05, -0.05))
    assert act.angles == [0.05, -0.05]


def test_plant_fins_follow_the_actuator() -> None:
    """The plant clips to ±fin_max and slews at fin_rate_max through its FinActuator (fins, applied_input)."""
    veh = RemusVehicle(physics_dt=0.01)
    veh.step(np.array([1.0, -0.001]), 0.1)
    fm, rate = veh.params.fin_max, veh.params.fin_rate_max
    np.testing.assert_array_equal(veh.applied_input, [fm, -0.001])
    np.testing.assert_allclose(veh.fins, [10 * rate * 0.01, -0.001], rtol=1e-12)
    assert veh.fin_actuator.angles == list(veh.fins)
    veh.rate_limit = False
    veh.step(np.array([1.0, -0.001]), 0.1)
    np.testing.assert_array_equal(veh.fins, [fm, -0.001])


def test_snapshot_restore_brackets_a_computation() -> None:
    veh = RemusVehicle()
    veh.step(np.array([0.1, -0.05]), 0.5)
    x = veh.state
    saved = veh.snapshot()
    for _ in range(3):
        mujoco.mj_step(veh.mj_model, veh.mj_data)
    assert not np.allclose(veh.applier.get_state(), x)
    veh.restore(saved)
    np.testing.assert_array_equal(veh.state, x)
    np.testing.assert_array_equal(veh.xdot(x, (0.0, 0.0)), veh.xdot(x, (0.0, 0.0)))
    np.testing.assert_array_equal(veh.state, x)  # xdot brackets itself


# --- parameters and hydro -----------------------------------------------------------------------------
def test_params_overrides_and_errors() -> None:
    p = RemusParams.from_dict({"Y_vv": -131.0, "r_g": [0, 0, 0.02]})
    assert p.Y_vv == -131.0 and p.r_g == (0.0, 0.0, 0.02)
    assert p.replace(B=310).B == 310.0
    with pytest.raises(PlantError, match=r"unknown REMUS parameter.*'Yvv'.*valid keys are:.*Y_vv"):
        RemusParams.from_dict({"Yvv": -131})
    with pytest.raises(PlantError, match=r"X_uu.*negative"):
        RemusParams(X_uu=1.62)
    with pytest.raises(PlantError, match="K_pp"):
        RemusParams().replace(K_pp=0.13)
    with pytest.raises(PlantError, match=r"RemusParams\.m .*positive"):
        RemusParams(m=0.0)
    with pytest.raises(PlantError, match=r"RemusParams\.B .*positive"):
        RemusParams(B=-1.0)
    with pytest.raises(PlantError, match="must be a number"):
        RemusParams.from_dict({"W": "heavy"})
    with pytest.raises(PlantError, match=r"Z_ww.*negative"):
        RemusVehicle({"Z_ww": 131.0})
    assert RemusParams().trim_speed == pytest.approx(1.5436, abs=1e-4)


def test_hydro_hand_values() -> None:
    """A few terms by hand (level, pure surge; pitched at rest) — not through the code's own formulas."""
    p = RemusParams()
    f = hydro_forces([1.5, 0, 0, 0, 0, 0], [0, 0, 0], [0, 0], p)
    assert f[0] == pytest.approx(3.86 - 1.62 * 2.25)
    assert f[2] == pytest.approx(299 - 306)  # net buoyancy, body z down
    assert f[3] == pytest.approx(-0.543)
    th = 0.2
    f = hydro_forces([0, 0, 0, 0, 0, 0], [0, th, 0], [0, 0], p)
    assert f[4] == pytest.approx(-0.0196 * 299 * math.sin(th))  # (6.5) M_HS
    assert f[0] == pytest.approx(-(299 - 306) * math.sin(th) + 3.86)  # plus the constant thrust
    f = hydro_forces([1.5, 0, 0, 0, 0, 0], np.eye(3), [0.1, 0.2], p)
    assert f[1] == pytest.approx(3.86 * 0 + 9.64 * 2.25 * 0.1)
    assert f[5] == pytest.approx(-6.15 * 2.25 * 0.1)
    assert f[4] == pytest.approx(-6.15 * 2.25 * 0.2)
    MA = added_mass_matrix(p)
    assert np.allclose(MA, MA.T) and np.all(np.linalg.eigvalsh(MA) > 0)
    assert np.all(np.linalg.eigvalsh(total_mass_matrix(p)) > 0)
    with pytest.raises(PlantError, match="shape"):
        hydro_forces([1, 2, 3], [0, 0, 0], [0, 0], p)


# --- physics ------------------------------------------------------------------------------------------
def test_rise_from_rest_acceleration() -> None:
    p = RemusParams(X_prop=0.0, K_prop=0.0)
    dt = 0.001
    veh = RemusVehicle(p, x0=np.zeros(12), physics_dt=dt)
    veh.step(np.zeros(2), dt)
    wdot = veh.state[8] / dt  # semi-implicit Euler: w1 = w0 + dt·ẇ0 exactly
    simple = (p.W - p.B) / (p.m - p.Z_wdot)
    assert wdot < 0  # rises (NED z down)
    assert wdot == pytest.approx(simple, rel=RISE_TOL_REL)
    # exact: the (u, w, q) block of M_RB + M_A by hand, with Z = W − B the only force
    Mb = _uwq_block(p)
    exact = np.linalg.solve(Mb, [0, p.W - p.B, 0])[1]
    assert wdot == pytest.approx(exact, rel=1e-9)


def test_static_attitude_from_cg_offset() -> None:
    """Neutrally buoyant, at rest, CG offset: the CG settles straight below the CB (g_b ∥ r_g)."""
    rg = (0.005, 0.003, 0.0196)
    p = RemusParams(X_prop=0.0, K_prop=0.0, B=299.0, r_g=rg)
    veh = RemusVehicle(p, x0=np.zeros(12), physics_dt=0.01)
    att = []
    for k in range(300):
        veh.step(np.zeros(2), 1.0)
        if k >= 200:
            att.append(veh.state[3:5])
    phi, theta = np.degrees(np.mean(att, axis=0))
    norm = math.sqrt(sum(c * c for c in rg))
    assert theta == pytest.approx(-math.degrees(math.asin(rg[0] / norm)), abs=STATIC_ATT_TOL_DEG)
    assert phi == pytest.approx(math.degrees(math.atan2(rg[1], rg[2])), abs=STATIC_ATT_TOL_DEG)
    # the table's vehicle (x_g = y_g = 0) rising from rest stays level (only M_ww w|w| tilts it, < 1°)
    veh = RemusVehicle(RemusParams(X_prop=0.0, K_prop=0.0), x0=np.zeros(12))
    for _ in range(30):
        veh.step(np.zeros(2), 1.0)
    assert abs(math.degrees(veh.state[4])) < 1.0 and abs(veh.state[3]) < 1e-9
    assert veh.state[2] < -3.0  # it rose


@pytest.mark.parametrize(
    "B, x0, which",
    [
        (299.0, [0, 0, 0, 0, 0, 0, 1.5, 0.1, 0.1, 0.2, 0.1, 0.1], "kinetic"),
        (299.0, [0, 0, 0, 0.3, 0.2, 0, 0, 0.3, -0.3, 0.5, 0.3, -0.2], "mechanical"),
        (306.0, [0, 0, 0, 0.3, 0.2, 0, 1.5, 0, 0, 0, 0, 0], "mechanical"),
    ],
)
def test_added_mass_scheme_creates_no_energy(B: float, x0: list, which: str) -> None:
    """Coasting (propeller off): K = ½νᵀ(M_RB+M_A)ν (or K + hydrostatic potential) never increases."""
    p = RemusParams(X_prop=0.0, K_prop=0.0, B=B)
    veh = RemusVehicle(p, x0=np.array(x0, dtype=float), physics_dt=0.01)
    E = []
    for _ in range(2000):
        e = veh.kinetic_energy()
        E.append(e if which == "kinetic" else e + veh.potential_energy())
        veh.step(np.zeros(2), 0.01)
    dE = np.diff(E)
    assert np.max(dE) <= 1e-9, f"energy grew by {np.max(dE):.3g} J in one step"
    assert E[-1] < E[0]


@pytest.mark.parametrize("name", list(MANOEUVRES))
def test_mujoco_matches_reference_short(name: str) -> None:
    res = validate([name], physics_dt=0.01, t_final=10.0)
    e = res["manoeuvres"][0]
    assert e["position_error_m"] <= POS_TOL_REL * e["distance_m"]
    assert e["attitude_error_deg"] <= ATT_TOL_DEG
    assert e["speed_error_rel"] <= SPEED_TOL_REL
    assert set(e["final_mujoco"]) == set(STATE_NAMES) == set(e["final_reference"])


def test_reference_ode_level_rest_by_hand() -> None:
    """The reference's first instants at rest: w ≈ ẇ0 t with the hand-computed ẇ0 (independent of MuJoCo)."""
    p = RemusParams(X_prop=0.0, K_prop=0.0)
    _, X = reference.simulate(p, lambda _t: (0.0, 0.0), 0.01, np.zeros(12), t_eval=np.array([0.0, 0.01]))
    Mb = _uwq_block(p)
    wdot = np.linalg.solve(Mb, [0, p.W - p.B, 0])[1]
    assert X.shape == (12, 2)
    assert X[8, -1] == pytest.approx(wdot * 0.01, rel=1e-3)


# --- linearisation -----------------------------------------------------------------------------------
def _fd_reference(params: RemusParams, trim: Trim, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    dyn = reference.Dynamics(params)
    A = np.zeros((12, 12))
    B = np.zeros((12, 2))
    for j in range(12):
        h = eps * max(1.0, abs(trim.state[j]))
        xp, xm = trim.state.copy(), trim.state.copy()
        xp[j] += h
        xm[j] -= h
        A[:, j] = (dyn(xp, trim.fins) - dyn(xm, trim.fins)) / (2 * h)
    for j in range(2):
        fp, fm = trim.fins.copy(), trim.fins.copy()
        fp[j] += eps
        fm[j] -= eps
        B[:, j] = (dyn(trim.state, fp) - dyn(trim.state, fm)) / (2 * eps)
    return A, B


def test_linearisation_matches_hydro_finite_differences() -> None:
    veh = RemusVehicle()
    trim = veh.trim()
    # a true equilibrium: Ẋ = 0 except the along-track speed
    xd = veh.xdot(trim.state, trim.fins)
    assert np.max(np.abs(xd[1:])) < 1e-7
    assert xd[0] > 1.0
    assert np.all(np.abs(trim.fins) <= veh.params.fin_max)
    A, B = veh.jacobians(trim)
    Ar, Br = _fd_reference(veh.params, trim)
    assert np.allclose(A, Ar, atol=JAC_TOL, rtol=JAC_TOL)
    assert np.allclose(B, Br, atol=JAC_TOL, rtol=JAC_TOL)
    lm = veh.linearize(trim, outputs=("z", "psi"))
    assert lm.A.shape == (12, 12) and lm.B.shape == (12, 2) and lm.C.shape == (2, 12)
    red = veh.linearize(trim, outputs=("z",), states=("z", "phi", "theta", "u", "v", "w", "p", "q", "r"))
    assert red.n == 9
    with pytest.raises(PlantError, match="drive the kept"):
        veh.linearize(trim, outputs=("w",), states=("u", "w", "q"))


def test_linearisation_matches_thesis_where_terms_coincide() -> None:
    """About level flight at U = 1.54 m/s (the thesis's U), roll 0, no propeller torque."""
    veh = RemusVehicle(RemusParams(K_prop=0.0))
    U = 1.54
    x = np.zeros(12)
    x[6] = U
    A, B = veh.jacobians(Trim(x, np.zeros(2)))
    th = thesis_model()
    iq, ir, iz, iy, ipsi, ith = (STATE_NAMES.index(s) for s in ("q", "r", "z", "y", "psi", "theta"))
    # thesis order [q, r, y, z, ψ, θ]
    assert A[iz, ith] == pytest.approx(th.A[3, 5], rel=1e-6)  # ż = −U θ
    assert A[iy, ipsi] == pytest.approx(th.A[2, 4], rel=1e-6)  # ẏ = U ψ
    assert A[ith, iq] == pytest.approx(th.A[5, 0], rel=1e-6)  # θ̇ = q
    assert A[ipsi, ir] == pytest.approx(th.A[4, 1], rel=1e-6)  # ψ̇ = r
    assert A[iq, ith] == pytest.approx(th.A[0, 5], rel=THESIS_MTHETA_TOL_REL)  # M_θ/(I_y − M_q̇)
    assert B[iq, 1] == pytest.approx(th.B[0, 1], rel=THESIS_B_TOL_REL)  # M_uuδs U²/(I_y − M_q̇)
    assert B[ir, 0] == pytest.approx(th.B[1, 0], rel=THESIS_B_TOL_REL)  # N_uuδr U²/(I_z − N_ṙ)
    assert abs(B[iq, 0]) < 1e-9 and abs(B[ir, 1]) < 1e-9  # no cross-input terms at zero roll


def test_thesis_linear_model_and_plant() -> None:
    c = ThesisCoefficients()
    lm = thesis_model()
    assert lm.A.shape == (6, 6) and lm.B.shape == (6, 2) and lm.C.shape == (2, 6)
    Mq = 3.45 + 4.88
    assert lm.A[0, 5] == pytest.approx(-5.77 / Mq)
    assert lm.A[0, 0] == pytest.approx((-6.87 - 30.48 * 0.00196 * 1.54) / Mq)
    assert lm.A[1, 1] == pytest.approx(-9.4 / Mq)
    assert lm.B[0, 1] == pytest.approx(-6.15 * 1.54**2 / Mq)
    assert lm.A[3, 5] == -1.54 and lm.A[2, 4] == 1.54
    assert c.z_g == 0.00196 and c.W == 309.0  # as printed
    plant = RemusLinear()
    assert plant.reset().shape == (2,)
    u = np.array([0.01, 0.02])
    for _ in range(100):
        y = plant.step(u, 0.1)
    # against an independent integration of the same ODE
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda _t, x: lm.A @ x + lm.B @ u, (0, 10.0), np.zeros(6), rtol=1e-11, atol=1e-12)
    assert np.allclose(y, lm.C @ sol.y[:, -1], rtol=1e-7, atol=1e-9)
    assert plant.model() is not None
    with pytest.raises(PlantError, match="unknown thesis coefficient"):
        thesis_model({"Mq": -1})


# --- plant interface and bad input ------------------------------------------------------------------
def test_plant_interface() -> None:
    veh = RemusVehicle(physics_dt=0.01, control_dt=0.1)
    assert veh.input_names == ("delta_r [rad]", "delta_s [rad]")
    assert veh.output_names == ("z [m]", "theta [rad]", "psi [rad]")
    assert np.array_equal(veh.u0, np.zeros(2))
    y0 = veh.reset()
    assert y0.shape == (3,) and np.allclose(y0, 0)
    assert veh.state[6] == pytest.approx(RemusParams().trim_speed)
    y = veh.step(np.array([1.0, -1.0]), 0.1)  # beyond travel: clipped, and rate-limited
    assert y.shape == (3,)
    assert np.all(np.abs(veh.fins) <= veh.params.fin_max + 1e-15)
    assert veh.fins[0] == pytest.approx(veh.params.fin_rate_max * 0.1)
    for _ in range(20):
        veh.step(np.array([1.0, -1.0]), 0.1)
    assert np.allclose(veh.fins, [veh.params.fin_max, -veh.params.fin_max])
    assert veh.time == pytest.approx(2.1)
    # NED mapping: a dive (stern plane +) increases z and pitches the nose down (θ < 0)
    veh = RemusVehicle(RemusParams().replace(B=299.0, K_prop=0.0), outputs=("z", "theta"))
    for _ in range(50):
        y = veh.step(np.array([0.0, math.radians(10)]), 0.1)
    assert y[0] > 0.5 and y[1] < 0
    # heading is continuous through ±π
    veh = RemusVehicle(outputs=("psi",))
    for _ in range(700):
        y = veh.step(np.array([math.radians(15), 0.0]), 0.1)
    assert y[0] < -math.pi


def test_bad_input_errors() -> None:
    with pytest.raises(PlantError, match=r"0\.015.*0\.01"):
        RemusVehicle(physics_dt=0.01, control_dt=0.015)
    veh = RemusVehicle(physics_dt=0.01)
    with pytest.raises(PlantError, match=r"0\.025.*integer multiple.*0\.01"):
        veh.step(np.zeros(2), 0.025)
    with pytest.raises(PlantError, match="shape"):
        veh.step(np.zeros(3), 0.1)
    with pytest.raises(PlantError, match="non-finite"):
        veh.step(np.array([np.nan, 0.0]), 0.1)
    with pytest.raises(PlantError, match="unknown output"):
        RemusVehicle(outputs=("depth",))
    with pytest.raises(PlantError, match="unknown manoeuvre"):
        validate(["loop"])


def test_divergence_names_time_and_quantity() -> None:
    veh = RemusVehicle(RemusParams(X_prop=1.0e4), speed_bound=10.0)
    with pytest.raises(SimulationError) as err:
        for _ in range(100):
            veh.step(np.zeros(2), 0.1)
    e = err.value
    assert e.quantity == "speed"
    assert 0.0 < e.time < 1.0
    assert f"t = {e.time:.4f} s" in str(e) and "speed" in str(e)
    assert e.trajectory["X"].shape[0] == 12 and e.trajectory["t"][0] == 0.0


@pytest.mark.slow
def test_full_validation_60s() -> None:
    """All manoeuvres, full length, at a 1 ms physics step (at 10 ms random60 reaches 0.64° attitude)."""
    res = validate(physics_dt=0.001)
    for e in res["manoeuvres"]:
        assert e["position_error_m"] <= POS_TOL_REL * e["distance_m"], e["name"]
        assert e["attitude_error_deg"] <= ATT_TOL_DEG, e["name"]
        assert e["speed_error_rel"] <= SPEED_TOL_REL, e["name"]
    st = res["steady"]
    assert st["turn10"]["turning_diameter_m"]["mujoco"] == pytest.approx(
        st["turn10"]["turning_diameter_m"]["reference"], rel=0.01
    )
    assert st["dive5"]["pitch_deg"]["mujoco"] == pytest.approx(st["dive5"]["pitch_deg"]["reference"], abs=0.5)
