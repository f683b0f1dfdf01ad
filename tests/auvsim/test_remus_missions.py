"""REMUS missions on the MuJoCo vehicle (IMPC on its own linearisation) and the thesis §6.6.1 linear cases.

Tolerances (stated once):
* dive missions: final depth within DEPTH_TOL of the target, and the depth over the last 10 s too;
* fins: the commanded u (every sample) and the fin angles the plant actually applied (every physics
  step, RemusMission.fin_min / fin_max_seen) inside ±fin_max; the commanded rate inside ±fin_rate_max.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from auvsim.build import build, run_spec
from auvsim.plants import PLANTS
from auvsim.scenario import load_scenario
from auvsim.sweep import grid, scenario_sweep

# until auvsim.plants registers it (harmless afterwards)
PLANTS.setdefault("remus_mission", "auvsim.remus.missions:RemusMission")

DEPTH_TOL = 0.05  # m
RATE_TOL = 1e-9  # rad/s, QP tolerance on the commanded fin rate
LINEAR_CASES = [f"remus_linear_impc_case{i}" for i in range(1, 7)]
MISSIONS = [
    "remus_impc_dive10",
    "remus_impc_dive10fossen",
    "remus_impc_dive20",
    "remus_impc_heading",
    "remus_impc_turn",
]


def _run(name: str, overrides=()):
    cfg = load_scenario(name, list(overrides))
    spec = build(cfg)
    return cfg, spec, run_spec(spec)


@pytest.fixture(scope="module")
def missions():
    return {name: _run(name) for name in MISSIONS}


# ---------------------------------------------------------------------------------------------- model
def test_mission_model_is_the_vehicle_linearisation():
    from auvsim.remus.missions import RemusMission, design_states
    from auvsim.remus.vehicle import RemusVehicle

    plant = RemusMission(outputs=("z", "theta", "psi"))
    ref = RemusVehicle(outputs=("z", "theta", "psi"))
    states = design_states(("z", "theta", "psi"))
    assert states == ("z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
    lin = ref.linearize(ref.trim(), states=states)
    m = plant.model()
    np.testing.assert_allclose(m.A, lin.A, atol=1e-9)
    np.testing.assert_allclose(m.B, lin.B, atol=1e-9)
    np.testing.assert_allclose(m.C, lin.C)
    # open-loop unstable at trim (the vehicle author's figures)
    eig = np.linalg.eigvals(m.A)
    assert np.isclose(eig.real.max(), 0.91, atol=0.01)
    # starts in trim with the fins there: nothing moves with the trim fins held
    np.testing.assert_allclose(plant.u0, ref.trim().fins)
    plant.reset()
    for _ in range(100):
        plant.step(plant.u0, 0.05)
    assert abs(plant.state[2]) < 1e-3 and abs(plant.state[4] - plant.trim_point.state[4]) < 1e-4


# ------------------------------------------------------------------------------------------- missions
@pytest.mark.parametrize(
    "name, target", [("remus_impc_dive10", 10.0), ("remus_impc_dive10fossen", 10.0), ("remus_impc_dive20", 20.0)]
)
def test_dive_reaches_depth_with_fins_inside_limits(missions, name, target):
    _cfg, spec, traj = missions[name]
    plant = spec.plant
    fm, rm = plant.params.fin_max, plant.params.fin_rate_max
    z = traj.x[2]
    assert abs(z[-1] - target) < DEPTH_TOL, f"final depth {z[-1]:.3f} m"
    last = traj.t >= traj.t[-1] - 10.0
    assert np.all(np.abs(z[last] - target) < DEPTH_TOL)
    assert z.max() < target + DEPTH_TOL  # no overshoot beyond the tolerance
    # constant heading: within 5 deg all the way (the dive's roll-pitch-yaw coupling), 0.5 deg at the end
    psi = traj.x[5]
    assert np.max(np.abs(psi)) < math.radians(5.0) and abs(psi[-1]) < math.radians(0.5)
    # commanded fins at every sample and applied fins at every physics step
    assert np.all(np.abs(traj.u) <= fm + 1e-12)
    assert np.all(np.abs(traj.udot) <= rm + RATE_TOL)
    assert np.all(plant.fin_min >= -fm) and np.all(plant.fin_max_seen <= fm)
    assert plant.fin_margin() > math.radians(1.0)
    # the constraints are the fin limits
    lim = spec.limits
    np.testing.assert_allclose(lim["u_max"], [fm, fm])
    np.testing.assert_allclose(lim["udot_max"], [rm, rm])
    assert not traj.meta.get("stopped")


#: the dive's heading band: the −5.3° trim roll turns every pitch change Δθ into a heading change ≈ Δθ·sin φ
#: the rudder must take out (README, "Set-point reference models")
DIVE_HEADING_BAND = math.radians(0.5)
#: peak-to-peak fin motion allowed in any 10 s window after the first 10 s (a staircase set-point gave 7–8°)
DIVE_FIN_PP = math.radians(2.0)


@pytest.mark.parametrize("name", ["remus_impc_dive10", "remus_impc_dive10fossen"])
def test_dive10_has_no_sustained_oscillation(missions, name):
    _cfg, _spec, traj = missions[name]
    psi_err = traj.y[2] - traj.r[2]
    assert np.max(np.abs(psi_err)) < DIVE_HEADING_BAND, f"heading error {np.degrees(np.abs(psi_err).max()):.3f} deg"
    t = traj.t
    for a in np.arange(10.0, t[-1] - 10.0 + 1e-9, 0.5):
        w = (t >= a) & (t <= a + 10.0)
        for i, fin in enumerate(("rudder", "stern plane")):
            pp = np.ptp(traj.u[i, w])
            assert pp < DIVE_FIN_PP, f"{fin}: {np.degrees(pp):.2f} deg peak to peak in [{a:g}, {a + 10:g}] s"


def test_heading_change(missions):
    _cfg, spec, traj = missions["remus_impc_heading"]
    psi_ref = traj.r[2, -1]
    assert math.isclose(psi_ref, math.radians(90.0))
    assert abs(traj.x[5, -1] - psi_ref) < math.radians(0.5)
    assert np.max(np.abs(traj.x[2])) < 0.1  # depth held
    assert np.all(np.abs(traj.u) <= spec.plant.params.fin_max + 1e-12)


def test_lateral_offset_turn(missions):
    _cfg, spec, traj = missions["remus_impc_turn"]
    y = traj.x[1]
    assert abs(y[-1] - 10.0) < 0.3
    assert np.max(np.abs(traj.x[2])) < 0.1
    assert abs(traj.x[5, -1]) < math.radians(1.0)  # back on the original heading
    assert np.max(np.abs(traj.x[5])) > math.radians(5.0)  # it did turn
    assert np.all(np.abs(traj.u) <= spec.plant.params.fin_max + 1e-12)


def test_missions_designs_stable(missions):
    """Every mission's design is stable (its speed is measured by ``auvsim bench loop``, not asserted here: a
    wall-time bound failed on a loaded 2-core machine at 11.5 s against 5 s)."""
    for name, (_cfg, spec, _traj) in missions.items():
        assert spec.design.is_stable() or np.max(spec.design.closed_loop_eigenvalues().real) < 1e-6, name


# ------------------------------------------------------------------------------------- linear cases
def _step_response(model, mag, t):
    """y(t) of x' = Ax + B mag from x = 0 (exact: the augmented exponential)."""
    n = model.n
    G = np.zeros((n + 1, n + 1))
    G[:n, :n] = model.A
    G[:n, n] = model.B @ mag
    out = []
    for tk in t:
        E = sla.expm(G * tk)
        out.append(model.C @ E[:n, n])
    return np.array(out).T


@pytest.mark.parametrize("name", LINEAR_CASES)
def test_linear_case_runs_and_is_stable(name):
    over = ["simulation.duration=10"] if name.endswith("case6") else []
    cfg, spec, traj = _run(name, over)
    assert np.all(np.isfinite(traj.y)) and np.all(np.isfinite(traj.u))
    assert not traj.meta.get("stopped")
    d = spec.design
    if name.endswith("case1"):
        # inert controller (Q = 0): the outputs are the open-loop unit-step responses
        mag = np.array(cfg["simulation"]["disturbances"][0]["magnitude"])
        assert np.all(traj.u_cmd == 0.0)  # the controller's command
        assert np.all(traj.u == mag[:, None])  # what the plant received: the unit step disturbance
        idx = np.searchsorted(traj.t, [1.0, 5.0, 10.0, 20.0])
        ref = _step_response(spec.plant.model(), mag, traj.t[idx])
        np.testing.assert_allclose(traj.y[:, idx], ref, rtol=1e-6, atol=1e-9)
        return
    assert d.is_stable(), np.max(d.closed_loop_eigenvalues().real)
    if name.endswith("case6"):
        c = cfg["constraints"]
        assert spec.controller.constraints.m == 24
        assert np.all(traj.u <= np.array(c["u_max"])[:, None] + 1e-12)
        assert np.all(traj.u >= np.array(c["u_min"])[:, None] - 1e-12)
        assert np.all(traj.udot <= np.array(c["udot_max"])[:, None] + 1e-12)
        assert np.all(traj.udot >= np.array(c["udot_min"])[:, None] - 1e-12)
        assert not any(s.startswith("hold(") for s in traj.qp_status)
        return
    np.testing.assert_allclose(traj.y[:, -1], [1.0, 1.0], atol=0.02)


@pytest.mark.parametrize("name", LINEAR_CASES + MISSIONS)
def test_sweep_tables_validate(name):
    vary = scenario_sweep(name)
    if name.startswith("remus_linear"):
        assert vary, f"{name} has no [sweep] table"
    for ov in grid(vary):
        load_scenario(name, ov)


@pytest.mark.slow
def test_bench_remus_loop_real_time_factor():
    from auvsim.bench.loop import remus_loop_rows

    res = remus_loop_rows(repeats=1, micro_repeats=2000)
    row = res["vehicle"][0]
    assert row["scenario"] == "remus_impc_dive10"
    assert row["real_time_factor"] > 20.0  # goal 50; loose here, shared machines are noisy
    assert row["us_per_physics_step_hydro"] > 0.0
