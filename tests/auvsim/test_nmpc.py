"""Chapter 5 NMPC: feedback linearisation (5.1–5.18) and Taylor-series prediction (5.19–5.32)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp

from auvsim.errors import PlantError
from auvsim.plants.nonlinear import CSTR, BallBeam, BallBeamThesis, Mimo515, Mimo517
from auvsim.remus.diveturn import RemusDiveTurnNonlinear
from auvsim.runner import Disturbance, Schedule, run
from controllers.base import Measurement
from controllers.cmpc import design
from controllers.models import LinearModel
from controllers.nmpc.feedback_linearization import FeedbackLinearizationNMPC, SingularDecouplingError
from controllers.nmpc.lie import linearize_model
from controllers.nmpc.numeric import NumericLinearization
from controllers.nmpc.taylor import TaylorNMPC


def simulate(plant, controller, r, duration: float, dt: float, disturbances=()):
    """The closed loop of every scenario (``auvsim.runner.run``), with the plant state measured (chapter 5)."""
    return run(
        plant,
        controller,
        duration=duration,
        dt=dt,
        setpoint=Schedule([0.0], [np.asarray(r, dtype=float)]),
        disturbances=disturbances,
        state_feedback=True,
    )


# ---------------------------------------------------------------- hand-derived Lie algebra


def _same(a, b) -> bool:
    return all(sp.simplify(sp.sympify(p) - sp.sympify(q)) == 0 for p, q in zip(a, b, strict=True))


def test_lie_derivatives_515_by_hand():
    m = Mimo515().symbolic()
    x1, x2, x3 = m.x
    lin = linearize_model(m)
    assert lin.relative_degrees == (2, 1)
    # z = (x1, x2 + x3², x3) as printed under (5.15)
    assert _same(lin.T, [x1, x2 + x3**2, x3])
    # ÿ1 = d/dt(x2 + x3²) = x1² + (1 + x1²)u1 + 2x3(x2² + u2);  ẏ2 = x2² + u2
    assert _same(lin.alpha, [x1**2 + 2 * x3 * x2**2, x2**2])
    assert _same(lin.beta, [1 + x1**2, 2 * x3, 0, 1])
    assert lin.zero_dynamics == 0
    np.testing.assert_array_equal(lin.brunovsky.A, [[0, 1, 0], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(lin.brunovsky.B, [[0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(lin.brunovsky.C, [[1, 0, 0], [0, 0, 1]])


def test_lie_derivatives_517_by_hand():
    m = Mimo517().symbolic()
    x1, x2 = m.x
    rho2 = x1**2 + x2**2
    rho = sp.sqrt(rho2)
    lin = linearize_model(m)
    assert lin.relative_degrees == (1, 1)
    # ρ̇ = (x1ẋ1 + x2ẋ2)/ρ,  d/dt atan(x1/x2) = (x2ẋ1 − x1ẋ2)/ρ²
    assert _same(lin.alpha, [(x1**3 + x2**3) / rho, (x2 * x1**2 - x1 * x2**2) / rho2])
    assert _same(lin.beta, [x1 * (1 + x1**2) / rho, x2 / rho, x2 * (1 + x1**2) / rho2, -x1 / rho2])
    # numerically at a few states, T against the polar coordinates
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.uniform(0.2, 2.0, 2)
        np.testing.assert_allclose(lin.z(x), [np.hypot(*x), np.arctan(x[0] / x[1])], rtol=1e-12)
        _, b = lin.alpha_beta(x)
        det = -(1 + x[0] ** 2) / np.hypot(*x)
        np.testing.assert_allclose(np.linalg.det(b), det, rtol=1e-10)


def test_numeric_callables_path_matches_sympy():
    """f, G, h, ∂h/∂x as numpy callables: L_f h, L_g h exact, higher orders by central differences."""
    num = NumericLinearization(
        lambda x: np.array([x[1] + x[2] ** 2, x[0] ** 2, x[1] ** 2]),
        lambda x: np.array([[0, 0], [1 + x[0] ** 2, 0], [0, 1.0]]),
        lambda x: np.array([x[0], x[2]]),
        lambda x: np.array([[1.0, 0, 0], [0, 0, 1]]),
        3,
    )
    sym = linearize_model(Mimo515().symbolic())
    assert num.relative_degrees == sym.relative_degrees == (2, 1)
    rng = np.random.default_rng(3)
    for _ in range(4):
        x = rng.uniform(-1, 1, 3)
        np.testing.assert_allclose(num.z(x), sym.z(x), atol=1e-12)
        for a, b in zip(num.alpha_beta(x), sym.alpha_beta(x), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-8)
    runs = [
        simulate(Mimo515(), FeedbackLinearizationNMPC(lin, 5, 3, 150, None, 1e-4, dt=1e-3), [1, 1], 0.3, 1e-3)
        for lin in (num, sym)
    ]
    np.testing.assert_allclose(runs[0].y, runs[1].y, atol=1e-7)


def _rk4(fun, x, dt, k=20):
    h = dt / k
    for _ in range(k):
        k1 = fun(x)
        k2 = fun(x + h / 2 * k1)
        k3 = fun(x + h / 2 * k2)
        k4 = fun(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _T515(x):
    return np.array([x[0], x[1] + x[2] ** 2, x[2]])


def _f515(x, u):
    return np.array([x[1] + x[2] ** 2, x[0] ** 2 + (1 + x[0] ** 2) * u[0], x[1] ** 2 + u[1]])


@pytest.mark.parametrize("inner", ["continuous", "zoh"])
def test_exact_linearisation_equals_linear_cmpc(inner):
    """Plant (5.15) + law (5.5) + Laguerre CMPC in z  ==  CMPC on the Brunovsky model (hand-written)."""
    dt, K, r = 2e-3, 600, np.array([1.0, 0.5])
    p, N, Tp, R = 5.0, 3, 150.0, 1e-4
    lin = linearize_model(Mimo515().symbolic())
    ctrl = FeedbackLinearizationNMPC(lin, p, N, Tp, None, R, dt=dt, zdot="model")
    ctrl.reset(np.zeros(2), np.zeros(2))
    # the nonlinear loop
    x = np.zeros(3)
    zs_nl = []
    for i in range(K):
        zs_nl.append(_T515(x))
        mv = ctrl.step(Measurement(i * dt, np.array([x[0], x[2]]), np.zeros(2), x.copy()), r)
        v = mv.info["v"]
        if inner == "continuous":  # the law evaluated continuously with v held

            def law(xx, v=v):
                beta = np.array([[1 + xx[0] ** 2, 2 * xx[2]], [0.0, 1.0]])
                alpha = np.array([xx[0] ** 2 + 2 * xx[2] * xx[1] ** 2, xx[1] ** 2])
                return np.linalg.solve(beta, v - alpha)

            x = _rk4(lambda xx: _f515(xx, law(xx)), x, dt)
        else:  # u held over the sample, as a sampled controller applies it
            x = _rk4(lambda xx, u=mv.u: _f515(xx, u), x, dt)
    # the linear loop: ż = Az + Bv, exact discretisation, CMPC designed on hand-written (A, B, C)
    A = np.array([[0.0, 1, 0], [0, 0, 0], [0, 0, 0]])
    B = np.array([[0.0, 0], [1, 0], [0, 1]])
    C = np.array([[1.0, 0, 0], [0, 0, 1]])
    d = design(LinearModel(A, B, C), p, N, Tp, None, R)
    Phi = sla.expm(np.block([[A, B], [np.zeros((2, 5))]]) * dt)
    z, v = np.zeros(3), np.zeros(2)
    zs_lin = []
    for _ in range(K):
        zs_lin.append(z.copy())
        v = v + dt * d.udot(np.concatenate([A @ z + B @ v, C @ z]), r)
        z = Phi[:3, :3] @ z + Phi[:3, 3:] @ v
    zs_nl, zs_lin = np.array(zs_nl).T, np.array(zs_lin).T
    assert np.abs(zs_lin[0]).max() > 0.5  # it moved
    err = np.abs(zs_nl - zs_lin).max()
    assert err < (1e-6 if inner == "continuous" else 2e-2), err


def _run515_constrained(method):
    pl = Mimo515()
    lin = linearize_model(pl.symbolic())
    c = FeedbackLinearizationNMPC(
        lin, 5, 3, 150, None, 1e-4, dt=1e-3, solve_every=10, u_min=[-7, -8], u_max=[50, 10], constraint_method=method
    )
    return simulate(pl, c, [4.0, 1.5], 2.0, 1e-3)


@pytest.mark.parametrize(
    "method",
    [
        "nonlinear_slsqp",
        "nonlinear_shor",
    ],
)
def test_nonlinear_constraints_keep_u_inside_where_linear_qp_lets_peaks_through(method):
    lin_run = _run515_constrained("linear_qp")
    nl_run = _run515_constrained(method)
    lo, hi = np.array([-7.0, -8.0])[:, None], np.array([50.0, 10.0])[:, None]

    def peak(u):
        return float(np.max(np.maximum(u - hi, lo - u)))

    # the law's u (``command``: u_cmd where the controller clipped it, else the applied u)
    p_lin, p_nl = peak(lin_run.command), peak(nl_run.command)
    # the thesis's observation: the linear QP's law exceeds the limits between solves. Measured 0.078 since the
    # controller clips what it applies (and restarts the law from the clipped input); unclipped, the loop wound up
    # to 0.25, which the 0.1 of this test was written for. 0.05 keeps a factor 1.5 below the measured excess.
    assert p_lin > 0.05, p_lin
    assert p_nl < 0.02 and p_nl < p_lin / 10, (p_lin, p_nl)
    for res in (lin_run, nl_run):
        assert peak(res.u) <= 0.0  # what the plant received never leaves the limits
        np.testing.assert_allclose(res.y[:, -1], [4.0, 1.5], atol=0.1)  # and both still track


def test_unconstrained_limits_are_inactive_for_small_steps():
    pl = Mimo515()
    lin = linearize_model(pl.symbolic())
    kw = dict(dt=1e-3, u_min=[-7, -8], u_max=[50, 10])
    a = simulate(pl, FeedbackLinearizationNMPC(lin, 5, 3, 150, None, 1e-4, **kw), [1, 1], 0.5, 1e-3)
    b = simulate(pl, FeedbackLinearizationNMPC(lin, 5, 3, 150, None, 1e-4, dt=1e-3), [1, 1], 0.5, 1e-3)
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)


def test_shor_constraint_method_keeps_one_move_inside_the_limits():
    lin = linearize_model(Mimo515().symbolic())
    c = FeedbackLinearizationNMPC(
        lin, 5, 3, 150, None, 1e-4, dt=1e-3, u_min=[-7, -8], u_max=[50, 10], constraint_method="nonlinear_shor"
    )
    c.reset(np.zeros(2), np.zeros(2))
    mv = c.step(Measurement(0.0, np.zeros(2), np.zeros(2), np.zeros(3)), np.array([4.0, 1.5]))
    assert (
        np.all(np.isfinite(mv.u)) and np.all(mv.u >= [-7 - 1e-6, -8 - 1e-6]) and np.all(mv.u <= [50 + 1e-6, 10 + 1e-6])
    )


def test_input_disturbance_rejected_offset_free():
    pl = Mimo515()
    lin = linearize_model(pl.symbolic())
    res = simulate(
        pl,
        FeedbackLinearizationNMPC(lin, 15, 3, 150, None, 1e-4, dt=1e-3),
        [1, 1],
        2.0,
        1e-3,
        disturbances=[Disturbance("input", np.full(2, 15.0), 0.1, 0.6)],
    )
    np.testing.assert_allclose(res.y[:, -1], [1, 1], atol=0.02)


def test_singular_beta_is_reported_not_nan():
    lin = linearize_model(BallBeamThesis().symbolic())
    assert lin.relative_degrees == (4,)
    x3, th = sp.Symbol("x3", real=True), sp.Symbol("theta", real=True)
    assert sp.simplify(lin.beta[0, 0] + 2 * th * x3) == 0  # β = −2θx3 (plants.md)
    meas = Measurement(1.0, np.zeros(1), np.zeros(1), np.zeros(4))  # x3 = 0, θ = sin 1 ≠ 0
    for policy in ("saturate", "hold"):
        c = FeedbackLinearizationNMPC(
            lin, 5, 3, 150, None, 1e-4, dt=0.01, u_min=-3, u_max=5, theta=np.sin, alpha=0.5, singular_policy=policy
        )
        c.reset(np.zeros(1), np.array([0.25]))
        mv = c.step(meas, np.array([0.5]))
        assert np.all(np.isfinite(mv.u))
        rep = mv.info["singular"]
        assert rep.outputs == [0] and "x3" in rep.states and rep.states["x3"] == 0.0
        assert "x3" in str(rep)
        if policy == "hold":
            np.testing.assert_array_equal(mv.u, [0.25])
        else:
            assert -3 <= mv.u[0] <= 5
    c = FeedbackLinearizationNMPC(lin, 5, 3, 150, None, 1e-4, dt=0.01, theta=np.sin, alpha=0.5, singular_policy="raise")
    with pytest.raises(SingularDecouplingError, match="x3"):
        c.step(meas, np.array([0.5]))


def test_ballbeam_as_printed_closed_loop_stays_finite():
    pl = BallBeamThesis()
    c = FeedbackLinearizationNMPC(
        linearize_model(pl.symbolic()), 5, 3, 150, None, 1e-4, dt=0.01, u_min=-3, u_max=5, theta=np.sin, alpha=0.5
    )
    res = simulate(pl, c, [0.5], 2.0, 0.01)
    assert np.all(np.isfinite(res.u)) and len(c.events) > 0  # stuck at x3 = 0: reported every sample


def test_standard_ballbeam_tracks_with_hsk_design_model():
    pl = BallBeam()
    exact = linearize_model(pl.symbolic())
    assert exact.relative_degrees == (3,)  # β = 2B r φ̇: undefined at rest
    lin = linearize_model(pl.symbolic(approximate=True))
    assert lin.relative_degrees == (4,)
    c = FeedbackLinearizationNMPC(lin, 2, 3, 150, None, 1e-4, dt=0.01, alpha=0.5)
    res = simulate(pl, c, [0.3], 12.0, 0.01)
    assert abs(res.y[0, -1] - 0.3) < 0.01


def test_remus_nonlinear_diveturn_relative_degrees():
    lin = linearize_model(RemusDiveTurnNonlinear().symbolic())
    assert lin.relative_degrees == (3, 3) and lin.zero_dynamics == 0


def test_cstr_taylor_stays_inside_output_limits():
    pl = CSTR()
    c = TaylorNMPC(pl.symbolic(), dt=0.02, order=6, Np=6, u_min=[0, 0], u_max=[0.2, 5], y_max=[1, 1])
    res = simulate(pl, c, [1.2, 1.2], 20.0, 0.02)
    assert res.y.max() <= 1.0 + 1e-6, res.y.max()
    np.testing.assert_allclose(res.y[:, -1], [1.0, 1.0], atol=1e-2)  # pushed onto the limits
    assert res.u.min() >= -1e-9 and np.all(res.u <= np.array([[0.2], [5.0]]) + 1e-9)
    free = simulate(pl, TaylorNMPC(pl.symbolic(), dt=0.02, u_min=[0, 0], u_max=[0.2, 5]), [1.2, 1.2], 5.0, 0.02)
    assert free.y.max() > 1.1  # the limits do bind


def test_taylor_prediction_matches_ode():
    """x̂(jτ) against the RK4 plant: order 6 within its truncation error, far better than order 2."""
    pl = CSTR()
    x, u = np.array([0.5, 0.7]), np.array([0.1, 1.0])
    pl.reset(x)
    truth = np.array([pl.step(u, 0.02) for _ in range(6)])
    err, first = {}, {}
    for order in (2, 4, 6):
        a, B = TaylorNMPC(pl.symbolic(), dt=0.02, order=order, Np=6).predict(x, u)
        e = np.abs(a + B @ u - truth).max(axis=1)
        err[order], first[order] = e.max(), e[0]
    assert first[6] < 1e-8 and err[6] < err[4] / 5 < err[2] / 25, (first, err)


def test_cstr_guard():
    pl = CSTR(x0=[0.0, 0.4])
    with pytest.raises(PlantError, match="h = 0"):
        pl.reset()
