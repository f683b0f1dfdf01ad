"""The peers of ``auvsim bench peers`` (issue 8): each one works before it is timed.

Not timed here: every peer tracks the set-point and holds the limits on a short horizon, the N_c
sweep picks the smallest matching N_c, and the JSON has the issue's shape.
"""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from auvsim.bench.peer_controllers.discrete_mpc import DiscreteMPC, held_input
from auvsim.bench.peer_controllers.dompc import DoMPCController
from auvsim.bench.peer_controllers.pycontrol import PythonControlMPC
from auvsim.bench.peers import CASES, bench_peers, format_peers, scenario_spec, smallest_matching_nc, timed_closed_loop
from auvsim.plants.linear import LinearPlant
from auvsim.runner import Schedule, run
from controllers.constraints import Limits
from controllers.models import LinearModel, augment
from controllers.observer import default_poles, discrete_gain

HAVE_DOMPC = importlib.util.find_spec("do_mpc") is not None
HAVE_CONTROL = importlib.util.find_spec("control") is not None

# a small 2×2 plant (dc gain I, one coupling term) whose limits bind on the way to r = [1, 1]
_MODEL = LinearModel(np.array([[-1.0, 0.2], [0.0, -0.5]]), np.array([[1.0, 0.0], [0.0, 0.5]]), np.eye(2))
_LIM = Limits(udot_min=[-0.5, -0.5], udot_max=[0.5, 0.5], u_min=[0.0, 0.0], u_max=[1.3, 1.3])
_LIMD = {"udot_min": [-0.5, -0.5], "udot_max": [0.5, 0.5], "u_min": [0.0, 0.0], "u_max": [1.3, 1.3]}
_DT, _TP, _H = 0.25, 8.0, 1.0


def _small_loop(make, duration=14.0):
    aug = augment(_MODEL)
    K = discrete_gain(aug, _DT, default_poles(1.0, aug.n), plant_model=_MODEL)
    ctrl = make(K)
    plant = LinearPlant(_MODEL)
    return run(plant, ctrl, duration=duration, dt=_DT, setpoint=Schedule([0.0], np.array([[1.0, 1.0]])), limits=_LIMD)


def _check_tracks_and_holds(traj, tol=0.02):
    assert np.all(np.abs(traj.y[:, -1] - traj.r[:, -1]) < tol), traj.y[:, -1]
    v = traj.violations()
    assert max(v.values()) <= 1e-9, v
    # the limits bind: the rate limit is reached on the way up (else the test would prove nothing)
    assert np.max(traj.udot) >= 0.5 - 1e-6


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_discrete_mpc_tracks_and_holds_limits_small_plant(solver):
    Q, R = np.eye(2), 0.1 * np.eye(2)
    traj = _small_loop(lambda K: DiscreteMPC(_MODEL, _DT, K, _LIM, _TP, _H, 4, Q, R, solver=solver))
    _check_tracks_and_holds(traj)


@pytest.mark.skipif(not HAVE_DOMPC, reason="do-mpc not installed (pip install 'auvsim[peers]')")
def test_do_mpc_tracks_and_holds_limits_small_plant():
    Q, R = np.eye(2), 0.1 * np.eye(2)
    traj = _small_loop(lambda K: DoMPCController(_MODEL, _DT, K, _LIM, _TP, _H, Q, R))
    _check_tracks_and_holds(traj)


@pytest.mark.skipif(not HAVE_CONTROL, reason="python-control not installed (pip install 'auvsim[peers]')")
def test_python_control_tracks_and_holds_limits_small_plant():
    Q, R = np.eye(2), 0.1 * np.eye(2)
    traj = _small_loop(lambda K: PythonControlMPC(_MODEL, _DT, K, _LIM, 4.0, _H, Q, R), duration=12.0)
    _check_tracks_and_holds(traj, tol=0.03)


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_discrete_mpc_on_the_tanks_case_heads_for_the_setpoint_within_limits(solver):
    case = CASES["tanks"]
    cfg, spec = scenario_spec(case)
    d = spec.design
    lim = Limits(**{k: spec.limits.get(k) for k in ("udot_min", "udot_max", "u_min", "u_max")})
    Q, R = d.Q, d.R
    ctrl = DiscreteMPC(d.model, cfg["simulation"]["dt"], spec.observer_gain, lim, d.Tp, case.h, 4, Q, R, solver=solver)
    traj, times = timed_closed_loop(cfg, spec, ctrl, duration=100.0)
    e0 = np.abs(traj.r[:, 0] - traj.y[:, 0])
    e1 = np.abs(traj.r[:, -1] - traj.y[:, -1])
    assert np.all(e1 < 0.1 * e0), (e0, e1)
    assert max(traj.violations().values()) <= 1e-9
    assert times.size == traj.n_samples
    assert all(s == "optimal" for s in traj.qp_status)


def test_held_input_model_is_the_runner_exactly():
    """X_{k+1} = Φᵐ X_k + (Σ Φʲ)Γ u̇ is m runner samples with the same u̇ (no approximation)."""
    from controllers.models import sampled_augmented

    Pa, Ga = sampled_augmented(_MODEL, _DT)
    rng = np.random.default_rng(1)
    X = rng.standard_normal(Pa.shape[0])
    v = rng.standard_normal(2)
    Xs = X.copy()
    for _ in range(4):
        Xs = Pa @ Xs + Ga @ v
    np.testing.assert_allclose(np.linalg.matrix_power(Pa, 4) @ X + held_input(Pa, Ga, 4) @ v, Xs, atol=1e-12)


def test_smallest_matching_nc():
    assert smallest_matching_nc({1: 200.0, 2: 106.0, 4: 104.0, 8: 101.0}, 100.0) == 4
    assert smallest_matching_nc({4: 104.0, 1: 90.0}, 100.0) == 1  # better than CMPC counts as matched
    assert smallest_matching_nc({1: 200.0, 2: 150.0}, 100.0) is None
    assert smallest_matching_nc({}, 100.0) is None
    assert smallest_matching_nc({3: 105.0}, 100.0, tol=0.05) == 3


@pytest.fixture(scope="module")
def short_bench():
    return bench_peers(plant="extruder", duration=20.0, nc_grid=(1, 2, 3), dt_grid=(2,), peers=("discrete",))


def test_sweep_stops_at_the_first_match(short_bench):
    rows = {r["controller"]: r for r in short_bench["plants"][0]["rows"]}
    cmpc, dq = rows["cmpc"], rows["discrete_daqp"]
    sweep = dq["nc_sweep"]
    iae = {s["n_c"]: s["iae_total"] for s in sweep}
    if dq["iae_matched"]:
        assert dq["n_c"] == sweep[-1]["n_c"] == smallest_matching_nc(iae, cmpc["iae_total"])
        assert all(v > 1.05 * cmpc["iae_total"] for k, v in iae.items() if k < dq["n_c"])
    assert rows["discrete_osqp"]["n_c"] == dq["n_c"]


def test_json_shape(short_bench):
    res = json.loads(json.dumps(short_bench))
    assert list(res) == ["plants"]
    pl = res["plants"][0]
    assert pl["plant"] == "extruder"
    names = [r["controller"] for r in pl["rows"]]
    assert names == ["cmpc", "discrete_daqp", "discrete_osqp"]
    for r in pl["rows"]:
        for key in (
            "controller",
            "n_c",
            "median_us",
            "p99_us",
            "iae",
            "max_violation",
            "skipped",
            "decision_variables",
            "constraints_per_step",
            "ratio_to_cmpc",
        ):
            assert key in r, key
        assert r["skipped"] is None
        assert r["p99_us"] >= r["median_us"] > 0
        assert len(r["iae"]) == 2 and all(np.isfinite(v) and v > 0 for v in r["iae"])
        assert r["max_violation"] <= 1e-9
        assert r["n_c"] is None if r["controller"] == "cmpc" else r["n_c"] >= 1
    cmpc, daqp, osqp = pl["rows"]
    for r in pl["rows"]:  # every ratio is the row's median over CMPC's, measured in the same run
        assert r["ratio_to_cmpc"] == pytest.approx(r["median_us"] / cmpc["median_us"], rel=1e-3)
    # the two discrete MPCs solve the same QPs (one dense, one sparse): the same closed loop
    np.testing.assert_allclose(daqp["iae"], osqp["iae"], rtol=1e-3)
    assert pl["rows"][0]["decision_variables"] == 6 and pl["rows"][0]["constraints_per_step"] == 8
    text = format_peers(res)
    assert "[peers: extruder]" in text and "discrete_osqp" in text


def test_missing_peer_is_a_skipped_row(monkeypatch):
    from auvsim.bench.peer_controllers import dompc, pycontrol

    monkeypatch.setattr(dompc, "unavailable", lambda: "do-mpc is not installed (test)")
    monkeypatch.setattr(pycontrol, "unavailable", lambda: "python-control is not installed (test)")
    res = bench_peers(plant="extruder", duration=1.0, peers=("do_mpc", "python_control"))
    rows = {r["controller"]: r for r in res["plants"][0]["rows"]}
    assert rows["do_mpc"]["skipped"] == "do-mpc is not installed (test)"
    assert rows["python_control"]["skipped"].startswith("python-control is not installed")
    assert rows["do_mpc"]["median_us"] is None
    assert "skipped: do-mpc is not installed" in format_peers(res)


def test_unknown_plant():
    with pytest.raises(ValueError, match="unknown plant"):
        bench_peers(plant="boat")
