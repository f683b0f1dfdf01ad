"""Intermittent MPC (controllers.impc) on the coupled tanks (thesis chapter 4)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from auvsim.build import build, run_config
from auvsim.errors import AuvsimError, PlantError, ScenarioError, SimulationError
from auvsim.plants.tanks import CoupledTanks
from auvsim.scenario import load_scenario
from controllers.base import Measurement
from controllers.cmpc import design
from controllers.errors import DesignError
from controllers.impc import IMPCController, play_matrices, samples_per_interval
from controllers.laguerre import laguerre_t
from controllers.observer import discrete_gain

POLES = [-0.13, -0.63, -1.13, -1.63]
TARGET = np.array([45.0, 40.0])
CASE8_LIMITS = {"udot_min": [-0.009, -0.01], "udot_max": [0.016, 0.02], "u_min": [0.0, 0.0], "u_max": [0.58, 1.532]}


def _run(name: str, *overrides: str):
    return run_config(load_scenario(name, list(overrides)))


def _tanks_design(p: float = 1 / 15, N: int = 3):
    model = CoupledTanks().model()
    d = design(model, p, N, 100.0, [1.0, 1.0], [1.0, 1.0])
    return d, discrete_gain(d.augmented, 0.02, POLES)


# --------------------------------------------------------------------------- equivalence with CMPC
def _same(a, b, tol=1e-9):
    for name in ("y", "u", "udot", "xhat"):
        x, z = getattr(a, name), getattr(b, name)
        assert x.shape == z.shape
        np.testing.assert_allclose(x, z, rtol=0, atol=tol, err_msg=name)


def test_impc_with_open_loop_interval_dt_equals_cmpc():
    common = ["simulation.duration=30", 'controller.p="1/15"']
    cmpc = _run("tanks_cmpc_baseline", *common)
    impc = _run("tanks_impc_case1", *common, "controller.open_loop_interval=0.02")
    _same(cmpc, impc)
    assert impc.qp_solved.all()  # an optimisation at every sample


def test_constrained_impc_with_open_loop_interval_dt_equals_cmpc():
    lim = [f"constraints.{k}={v}" for k, v in CASE8_LIMITS.items()]
    common = [
        "simulation.duration=30",
        'controller.p="1/15"',
        "constraints.instants=[0.0]",
        *lim,
        "qp.options={primal_tol = 1e-10}",
    ]
    cmpc = _run("tanks_cmpc_baseline", *common, 'constraints.amplitude="sampled"')
    impc = _run("tanks_impc_case1", *common, "controller.open_loop_interval=0.02")
    assert np.any(np.isclose(cmpc.udot[0], 0.016))  # the limits are active
    _same(cmpc, impc, 1e-8)


# ---------------------------------------------------------------- closed loop on the nonlinear plant
def test_levels_settle_without_offset():
    # fast design: the error halves about every 10 s to no offset (measured with the closed-form observer gain:
    # 8.4e-3 % from 110 s, 6.0e-4 % from 150 s, 2.3e-5 % at 200 s)
    tr = _run("tanks_impc_case1", 'controller.p="10/30"', "simulation.duration=160")
    last = tr.t >= 150.0
    assert np.abs(tr.y[:, last] - TARGET[:, None]).max() < 1e-3
    assert np.sum(tr.qp_solved) == 41  # t = 0, 4, …, 160 s
    assert set(tr.qp_status[1:200]) == {"open_loop"}
    # the default design (p = 1/15) has a slow tail on h1 (the thesis linearisation (4.10) takes
    # h12 = H, ten times the real h1 − h2) but integral action removes the offset all the same
    tr = _run("tanks_impc_case4", "controller.open_loop_interval=4.0")
    err = np.abs(tr.y[:, -1] - TARGET)
    assert err.max() < 0.03
    assert np.all(np.abs(tr.y[:, tr.t >= 280.0] - TARGET[:, None]).max(axis=1) < 0.03)


@pytest.mark.parametrize("name", ["tanks_impc_case6", "tanks_impc_case7"])
def test_levels_settle_under_step_input_disturbance(name):
    # no offset: case 6's error decays as 2.5e-2 % from 180 s, 2.4e-3 % from 250 s, 4.5e-4 % at 300 s (measured)
    tr = _run(name, "simulation.duration=260")
    last = tr.t >= 250.0
    err = np.abs(tr.y[:, last] - TARGET[:, None])
    assert err.max() < 5e-3, f"offset {err.max():.4f} %"
    # the disturbance of 0.15 L/s on both inflows is absorbed by the controller: its command drops by ~0.15,
    # and the inflow the tanks receive (u: command + disturbance) is the undisturbed one
    tr0 = _run(name, "simulation.duration=260", "simulation.disturbances=[]")
    np.testing.assert_allclose(tr0.command[:, -1] - tr.command[:, -1], [0.15, 0.15], atol=2e-3)
    np.testing.assert_allclose(tr.u[:, -1], tr0.u[:, -1], atol=2e-3)


def test_faster_observer_reduces_disturbance_effect():
    slow = _run("tanks_impc_case6", "simulation.duration=120")
    fast = _run("tanks_impc_case7", "simulation.duration=120")
    assert sum(o["iae"] for o in fast.metrics()["outputs"]) < sum(o["iae"] for o in slow.metrics()["outputs"])


def test_limits_hold_at_every_fast_sample():
    tr = _run("tanks_impc_case8", "simulation.duration=80")
    v = tr.violations()
    assert set(v) == {"udot_min", "udot_max", "u_min", "u_max"}
    assert max(v.values()) < 1e-9, v
    assert np.isclose(tr.udot[0].max(), 0.016, atol=1e-6)  # active, not vacuous
    # imposing them only at the optimisation instants lets the played trajectory break them between
    loose = _run("tanks_impc_case8", "simulation.duration=80", "constraints.instants=[0.0]")
    assert max(loose.violations().values()) > 1e-3


def test_constraint_rows_cover_the_interval():
    spec = build(load_scenario("tanks_impc_case8"))
    c = spec.controller.constraints
    assert spec.controller.samples_per_interval == 100
    taus = sorted({float(lbl.split("@")[1]) for lbl in c.labels})
    np.testing.assert_allclose(taus, np.arange(100) * 0.02, atol=1e-12)


# --------------------------------------------------------------------------- predicted steps
def test_predicted_steps_against_hand_built_sequence():
    d, _ = _tanks_design()
    dt, n, num = 0.02, 10, 3
    p = 1 / 15
    P = play_matrices(d.laguerre, dt, n, num)
    # by hand, per input: l(0), l(Δt), l(2Δt), l(3Δt), then l(4Δt) held for k = 4 … 9
    ks = [0, 1, 2, 3, 4, 4, 4, 4, 4, 4]
    for k, kk in enumerate(ks):
        lk = laguerre_t(p, 3, kk * dt)
        expect = sla.block_diag(lk[None, :], lk[None, :])
        np.testing.assert_allclose(P[k], expect, rtol=1e-12, atol=1e-14)
    full = play_matrices(d.laguerre, dt, n, None)
    for k in range(n):
        lk = laguerre_t(p, 3, k * dt)
        np.testing.assert_allclose(full[k], sla.block_diag(lk[None, :], lk[None, :]), rtol=1e-12, atol=1e-14)
    # num ≥ n − 1 is the full trajectory
    np.testing.assert_allclose(play_matrices(d.laguerre, dt, n, n - 1), full)
    np.testing.assert_allclose(play_matrices(d.laguerre, dt, n, n), full)


def test_controller_plays_the_sequence_between_optimisations():
    d, L = _tanks_design()
    ctrl = IMPCController(d, 0.02, L, open_loop_interval=0.2, predicted_steps=3)
    ctrl.reset(np.array([10.0, 10.0]), np.zeros(2))
    r = TARGET
    moves = [
        ctrl.step(Measurement(t=0.02 * k, y=np.array([10.0, 10.0]) + 0.01 * k, u_prev=np.zeros(2)), r)
        for k in range(10)
    ]
    eta = ctrl.eta
    ks = [0, 1, 2, 3, 4, 4, 4, 4, 4, 4]
    for m, kk in zip(moves, ks, strict=True):
        lk = laguerre_t(1 / 15, 3, kk * 0.02)
        np.testing.assert_allclose(m.udot, [lk @ eta[:3], lk @ eta[3:]], rtol=1e-12)
    assert [m.solved for m in moves] == [True] + [False] * 9
    assert [m.status for m in moves[1:]] == ["open_loop"] * 9
    nxt = ctrl.step(Measurement(t=0.2, y=np.array([10.1, 10.1]), u_prev=np.zeros(2)), r)
    assert nxt.solved and nxt.status == "optimal"


@pytest.mark.parametrize("steps", [1, 9])
def test_case3_predicted_steps_runs_and_settles(steps):
    tr = _run("tanks_impc_case3", f"controller.predicted_steps={steps}", "simulation.duration=250")
    assert np.abs(tr.y[:, -1] - TARGET).max() < 0.05


# --------------------------------------------------------------------------- bad input
def test_open_loop_interval_not_a_multiple():
    d, L = _tanks_design()
    with pytest.raises(DesignError, match=r"open_loop_interval = 0\.03 s .* dt = 0\.02 s"):
        IMPCController(d, 0.02, L, open_loop_interval=0.03)
    with pytest.raises(ScenarioError, match=r"0\.03.*0\.02"):
        build(load_scenario("tanks_impc_case1", ["controller.open_loop_interval=0.03"]))
    with pytest.raises(DesignError, match="positive"):
        samples_per_interval(0.0, 0.02)
    assert samples_per_interval(4.0, 0.02) == 200
    assert samples_per_interval(0.3, 0.1) == 3  # 0.3/0.1 = 2.9999999999999996


def test_predicted_steps_too_large():
    d, L = _tanks_design()
    IMPCController(d, 0.02, L, open_loop_interval=0.2, predicted_steps=10)
    with pytest.raises(DesignError, match=r"predicted_steps = 11 exceeds the 10 fast samples"):
        IMPCController(d, 0.02, L, open_loop_interval=0.2, predicted_steps=11)
    with pytest.raises(DesignError, match="≥ 0"):
        IMPCController(d, 0.02, L, open_loop_interval=0.2, predicted_steps=-1)
    with pytest.raises(ScenarioError, match="predicted_steps = 201"):
        build(load_scenario("tanks_impc_case3", ["controller.predicted_steps=201"]))


def test_instants_outside_interval():
    from controllers.constraints import Limits

    d, L = _tanks_design()
    with pytest.raises(DesignError, match="open-loop interval"):
        IMPCController(d, 0.02, L, open_loop_interval=0.2, limits=Limits(u_max=1.0), instants=[0.0, 0.2])


def test_levels_outside_0_100_percent():
    # initial levels: rejected when the scenario is loaded (the schema), and by the plant itself
    with pytest.raises(ScenarioError, match=r"\[plant.levels0\] \[0\] expected a finite number ≥ 0"):
        load_scenario("tanks_impc_case7", ["plant.levels0=[-5.0, 10.0]"])
    with pytest.raises(ScenarioError, match=r"\[plant.levels0\] \[1\] expected a finite number ≤ 100"):
        load_scenario("tanks_impc_case7", ["plant.levels0=[50.0, 120.0]"])
    with pytest.raises(PlantError, match="0–100 %"):
        CoupledTanks(levels0=(50.0, 120.0))
    # a set-point outside 0–100 %: rejected before the run
    for r in ("[120.0, 40.0]", "[-5.0, 40.0]"):
        with pytest.raises(ScenarioError, match=r"must lie in \[0, 100\]"):
            build(load_scenario("tanks_impc_case7", [f"simulation.r={r}"]))
    # a tank driven above 100 % overflows: a clear stop
    plant = CoupledTanks(levels0=(99.0, 10.0))
    plant.reset()
    with pytest.raises(PlantError, match="tank 1 overflowed"):
        for _ in range(100):
            plant.step(np.array([5.0, 0.0]), 1.0)


def test_empty_tank_clamp():
    # both tanks empty at the start: the square roots of (4.8–4.9) see h = 0, the clamp keeps it physical
    tr = _run("tanks_impc_case7", "plant.levels0=[0.0, 0.0]", "simulation.duration=60")
    assert np.all(np.isfinite(tr.y)) and tr.y.min() >= 0.0
    assert np.abs(tr.y[:, -1] - TARGET).max() < 0.05
    # no inflow into a nearly empty tank: the level stops at 0, never negative, and the outflow vanishes
    plant = CoupledTanks(levels0=(0.0, 0.5), u0=(0.0, 0.0))
    plant.reset()
    for _ in range(200):
        h = plant.step(np.zeros(2), 0.1)
    assert np.all(h >= 0.0) and h[1] == 0.0


def test_bad_policy_and_limits_type():
    d, L = _tanks_design()
    with pytest.raises(DesignError, match="policy"):
        from controllers.constraints import Limits

        IMPCController(d, 0.02, L, open_loop_interval=0.2, limits=Limits(u_max=1.0), policy="ignore")
    with pytest.raises(DesignError, match="Limits"):
        IMPCController(d, 0.02, L, open_loop_interval=0.2, limits={"u_max": 1.0})  # type: ignore[arg-type]


def test_errors_are_auvsim_or_controllers_errors():
    assert issubclass(ScenarioError, AuvsimError)


@pytest.mark.parametrize("policy", ["hold", "soft", "raise"])
def test_infeasible_qp_policies(policy):
    # u2 starts at 0.243 L/s (steady at 10 %) above u_max = 0.1 and may fall only 0.01 L/s² · t: infeasible
    ov = ["simulation.duration=8", "constraints.u_max=[0.58, 0.1]", f'constraints.policy="{policy}"']
    if policy == "raise":
        with pytest.raises(SimulationError, match="QPFailure"):
            _run("tanks_impc_case8", *ov)
        return
    tr = _run("tanks_impc_case8", *ov)
    assert np.all(np.isfinite(tr.u)) and np.all(np.isfinite(tr.udot))
    assert tr.qp_status[0].startswith(policy)
    assert tr.qp_solved.sum() == 5 and not tr.qp_ok[0]
