"""The (6.16) feedback-linearisation NMPC against the MuJoCo REMUS (auvsim.remus.diveturn_vehicle).

A model-mismatch experiment. Measured (physics dt 0.01 s, control dt 0.05 s, y = 5 m, z = 2 m, 150 s):

* case1 tuning (p = 1/15, N = 3, Tp = 150, the thesis's): on the (6.16) plant IAE (y, z) = (226.6, 90.8)
  m·s, final errors < 0.01 m, fins ≤ 0.6°; on the MuJoCo vehicle the loop is **unstable**: the
  commanded rudder grows like e^{0.7 t} from t = 0, the heading passes 90° by t ≈ 15 s, IAE ≈ (900,
  1500), final depth error ≈ −21 m, the fins ride the ±15° travel. Cause: the FL law cancels (6.16)'s
  yaw/pitch damping (−1.13, −0.82 /s), stronger than MuJoCo's (−0.48, −0.50 /s) and blind to its
  sway→yaw / heave→pitch Munk couplings (linearised sway–yaw mode ≈ +0.85 /s), so the residual
  closed-loop pole (≈ +0.5–0.9 /s) is far faster than the p = 1/15 outer loop.
* p = 1 (same N, Tp, R): fast enough to stabilise it; MuJoCo IAE (112.6, 45.1) vs (6.16) (112.6, 45.1),
  final errors ≈ 2 mm, peak rudder 3.4° (about trim) vs 2.1° on (6.16).

The PLANTS registry entry is patched in here (the lead adds it to auvsim/plants/__init__.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.build import build, run_spec
from auvsim.plants import PLANTS
from auvsim.remus.diveturn_vehicle import RemusVehicleDiveTurn, map_state
from auvsim.scenario import load_scenario

ENTRY = ("remus_vehicle_diveturn", "auvsim.remus.diveturn_vehicle:RemusVehicleDiveTurn")
FIN_MAX = math.radians(15.0)


@pytest.fixture(scope="module", autouse=True)
def _registry():
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(PLANTS, *ENTRY)
        yield


@pytest.fixture(scope="module")
def plant(_registry):
    return RemusVehicleDiveTurn()


def _run(name: str, overrides=()):
    cfg = load_scenario(name, list(overrides))
    spec = build(cfg)
    sim = cfg["simulation"]
    tr = run_spec(spec)
    e = tr.r - tr.y
    stats = {"iae": np.sum(np.abs(e), axis=1) * sim["dt"], "final": e[:, -1], "u_peak": np.abs(tr.u).max(axis=1)}
    return spec.plant, tr, stats


# -- state mapping ----------------------------------------------------------------------------
@pytest.mark.parametrize("angles", ["body", "velocity"])
def test_trim_maps_to_the_616_equilibrium(angles):
    p = RemusVehicleDiveTurn(model=angles)
    x0 = p.trim_point.state
    xm = p.state
    np.testing.assert_allclose(xm, 0.0, atol=1e-12)
    np.testing.assert_allclose(p.output(), 0.0, atol=1e-12)
    np.testing.assert_allclose(p.model_rhs(xm, np.zeros(2)), 0.0, atol=1e-12)  # (6.16) equilibrium
    np.testing.assert_allclose(p.mapped_derivative(x0, np.zeros(2)), 0.0, atol=1e-7)  # MuJoCo's too
    # u = 0 is the trim fins
    p.step(np.zeros(2), 0.05)
    np.testing.assert_allclose(p.fins, p.fins_trim, atol=1e-12)
    np.testing.assert_allclose(p.state, 0.0, atol=1e-6)
    assert p.fins_trim[1] < math.radians(-9)  # stern plane ≈ −9.34° (buoyant vehicle)


def test_mapping_is_relative_to_trim_and_continuous(plant):
    x = plant.trim_point.state.copy()
    x[1], x[2], x[4], x[5] = 3.0, 1.5, x[4] + 0.1, 2 * math.pi + 0.2
    xm = map_state(x, (0.0, 0.0), "body", plant.trim_point.state)
    np.testing.assert_allclose(xm[:4], [3.0, 1.5, 0.1, 2 * math.pi + 0.2 - plant.trim_point.state[5]], atol=1e-12)


STATES = [  # (NED index, perturbation) pairs and deflections about trim
    ((), (0.05, 0.0)),
    ((), (0.0, 0.05)),
    (((10, 0.03),), (0.0, 0.0)),
    (((11, 0.03),), (0.02, 0.0)),
    (((4, 0.05),), (0.0, 0.02)),
    (((5, 0.1), (7, 0.05)), (0.0, 0.0)),
    (((4, -0.04), (8, 0.03), (10, -0.02)), (-0.03, 0.03)),
]


@pytest.mark.parametrize("pert,u", STATES)
def test_mapped_derivatives_match_616_within_model_difference(plant, pert, u):
    """d/dt of the mapped state (along MuJoCo's Ẋ) vs (6.16)'s f(x) + G(x)u.

    Tolerances are the model difference, not numerics: θ, ψ rows exact (the body mapping makes
    θ̇ = q, ψ̇ = r/cos θ identities); y, z rows differ by the speed (1.478 vs 1.54 m/s) and the sway/heave
    velocity (perturbations and trim AoA); r, q rows by fin effectiveness (−1.55 vs −1.75 /s² per rad),
    damping (−0.48 vs −1.13, −0.50 vs −0.82 /s, plus quadratic drag) and the Munk couplings
    (|∂ṙ/∂v|, |∂q̇/∂w| ≈ 4.5 /(m·s)) that (6.16) does not have.
    """
    x0 = plant.trim_point.state
    x = x0.copy()
    for i, d in pert:
        x[i] += d
    u = np.asarray(u, float)
    xm = map_state(x, plant.origin, "body", x0)
    mj = plant.mapped_derivative(x, u)
    md = plant.model_rhs(xm, u)
    dv, dw = abs(x[7] - x0[7]), abs(x[8] - x0[8])
    V = float(np.linalg.norm(x[6:9]))
    tol_pos = abs(V - plant.U) * 1.05 + dv + dw + abs(x0[8]) * abs(xm[2]) + 2e-3
    assert abs(mj[0] - md[0]) <= tol_pos
    assert abs(mj[1] - md[1]) <= tol_pos
    np.testing.assert_allclose(mj[2:4], md[2:4], atol=1e-6)
    tol_rate = (
        0.25 * np.abs(u).sum() * 1.75 + 0.6 * (abs(xm[4]) + abs(xm[5])) + 5.0 * (dv + dw) + 0.1 * abs(xm[2]) + 2e-3
    )
    assert np.all(np.abs(mj[4:] - md[4:]) <= tol_rate), (mj, md, tol_rate)
    # and the fin effectiveness has the same sign (u is "about trim", no sign flip)
    if np.any(u):
        g = plant.mapped_derivative(x0, u)[4:]  # (ṙ, q̇) at trim: rudder → r, stern plane → q
        nz = u != 0
        assert np.all(np.sign(g[nz]) == -np.sign(u[nz]))


def test_symbolic_is_616(plant):
    from controllers.nmpc.feedback_linearization import linearize_model

    lin = linearize_model(plant.symbolic())
    assert list(lin.relative_degrees) == [3, 3]
    assert plant.model().A.shape == (6, 6)


# -- closed loop -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def case1(_registry):
    return _run("remusvehicle_nmpcfl_case1")


@pytest.fixture(scope="module")
def case1_616():
    return _run("remusdiveturn_nmpcfl_case1")


def test_case1_runs_fins_within_travel(case1):
    p, tr, _ = case1
    assert np.all(np.isfinite(tr.y)) and np.all(np.isfinite(tr.x)) and np.all(np.isfinite(tr.u))
    lo, hi = p.fin_extremes()
    assert np.all(lo >= -FIN_MAX - 1e-12) and np.all(hi <= FIN_MAX + 1e-12)


def test_case1_thesis_tuning_is_unstable_on_the_vehicle(case1, case1_616):
    """The honest result: p = 1/15 converges on (6.16) but not on MuJoCo (see module docstring)."""
    _, _, s6 = case1_616
    assert np.all(np.abs(s6["final"]) < 0.02) and np.all(s6["iae"] < [240, 100])
    _, tr, st = case1
    assert np.all(st["iae"] > 3 * s6["iae"])
    assert np.max(np.abs(tr.x[3])) > 1.0  # heading departs by more than 57°
    assert abs(st["final"][1]) > 5.0  # and the depth is lost


def test_faster_outer_loop_heads_to_setpoints_like_616():
    over = ["controller.p=1.0"]
    p, tr, st = _run("remusvehicle_nmpcfl_case1", over)
    _, _, s6 = _run("remusdiveturn_nmpcfl_case1", over)
    assert np.all(np.isfinite(tr.y))
    lo, hi = p.fin_extremes()
    assert np.all(lo >= -FIN_MAX - 1e-12) and np.all(hi <= FIN_MAX + 1e-12)
    assert np.all(np.abs(st["final"]) < 0.02)
    np.testing.assert_allclose(st["iae"], s6["iae"], rtol=0.03)
    k = int(100 / 0.05)
    assert np.all(np.abs(tr.r[:, k:] - tr.y[:, k:]).max(axis=1) < 0.1)
    assert np.all(st["u_peak"] < math.radians(5.0))
