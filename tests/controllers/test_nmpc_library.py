"""The chapter 5 NMPCs as a library: small nonlinear models defined here, integrated with solve_ivp.

Feedback linearisation (5.1)–(5.12): Lie derivatives and relative degrees against hand derivations,
the symbolic and numeric linearisations against each other, the closed loop on
x1' = x2, x2' = −sin x1 + (1 + x1²) u against the linear Laguerre design on the double integrator
(a loop written here from :func:`controllers.cmpc.design`), and the input limits on what is applied.
Taylor prediction (5.19)–(5.31): the series against the integrated model, and the closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from controllers.base import Measurement
from controllers.cmpc import design
from controllers.errors import DesignError
from controllers.nmpc.feedback_linearization import FeedbackLinearizationNMPC, SingularDecouplingError
from controllers.nmpc.lie import brunovsky_model, linearize
from controllers.nmpc.numeric import NumericLinearization
from controllers.nmpc.taylor import TaylorNMPC, taylor_derivatives

X1, X2, X3 = sp.symbols("x1 x2 x3", real=True)


def _same(a: sp.Matrix | list, b: list) -> bool:
    """Entry by entry, a − b simplifies to 0."""
    return all(sp.simplify(sp.sympify(p) - sp.sympify(q)) == 0 for p, q in zip(list(a), b, strict=True))


@dataclass
class Model:
    """A model as the NMPCs take it: sympy x, f, G, h (and θ)."""

    x: tuple
    f: sp.Matrix
    G: sp.Matrix
    h: sp.Matrix
    theta: tuple = ()


#: x1' = x2, x2' = −sin x1 + (1 + x1²) u, y = x1: relative degree 2, β = 1 + x1² > 0 everywhere
PENDULUM = Model((X1, X2), sp.Matrix([X2, -sp.sin(X1)]), sp.Matrix([[0], [1 + X1**2]]), sp.Matrix([X1]))


def _simulate(ctrl, f, G, h, x0, r, duration, dt, laws=None):
    """Closed loop with u held over each interval; the plant ẋ = f(x) + G(x)u by solve_ivp.

    ``laws``: a list that gets the control law's own u at each sample (``Move.u_unsaturated`` where the
    controller saturated it, else the u it returned).

    Returns
    -------
    t : (k,), y : (k, m), u : (k, m) — the applied input at each sample
    """
    x = np.asarray(x0, dtype=float)
    u = np.zeros(G(x).shape[1])
    ctrl.reset(h(x), u)
    ts, ys, us = [], [], []
    for i in range(round(duration / dt)):
        t = i * dt
        mv = ctrl.step(Measurement(t=t, y=h(x), u_prev=u, x=x.copy()), np.asarray(r, dtype=float))
        u = np.asarray(mv.u if mv.u is not None else u + dt * mv.udot, dtype=float)
        if laws is not None:
            laws.append(np.asarray(u if mv.u_unsaturated is None else mv.u_unsaturated, dtype=float))
        ts.append(t), ys.append(h(x)), us.append(u.copy())
        sol = solve_ivp(lambda _t, s, u=u: f(s) + G(s) @ u, (t, t + dt), x, rtol=1e-11, atol=1e-13, method="DOP853")
        x = sol.y[:, -1]
    return np.array(ts), np.array(ys), np.array(us)


def _pendulum_plant():
    return (
        lambda x: np.array([x[1], -np.sin(x[0])]),
        lambda x: np.array([[0.0], [1.0 + x[0] ** 2]]),
        lambda x: np.array([x[0]]),
    )


# ----------------------------------------------------------------------- Lie derivatives by hand


def test_relative_degree_three_by_hand():
    # x1' = sin x2, x2' = x3, x3' = −x1 + (2 + cos x1) u, y = x1:
    # L_f h = sin x2, L_f² h = x3 cos x2, L_f³ h = −x3² sin x2 − x1 cos x2, L_g L_f² h = cos x2 (2 + cos x1)
    f = [sp.sin(X2), X3, -X1]
    G = [0, 0, 2 + sp.cos(X1)]
    lin = linearize((X1, X2, X3), f, G, [X1])
    assert lin.relative_degrees == (3,)
    assert lin.zero_dynamics == 0
    assert _same(lin.T, [X1, sp.sin(X2), X3 * sp.cos(X2)])
    assert _same(lin.alpha, [-(X3**2) * sp.sin(X2) - X1 * sp.cos(X2)])
    assert _same(lin.beta, [sp.cos(X2) * (2 + sp.cos(X1))])
    assert _same(lin.lie[0], [X1, sp.sin(X2), X3 * sp.cos(X2), -(X3**2) * sp.sin(X2) - X1 * sp.cos(X2)])
    B = lin.brunovsky
    np.testing.assert_array_equal(B.A, [[0, 1, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(B.B, [[0], [0], [1]])
    np.testing.assert_array_equal(B.C, [[1, 0, 0]])
    # numbers: the lambdified pieces at a state
    x = np.array([0.3, -0.7, 1.1])
    a, b = lin.alpha_beta(x)
    np.testing.assert_allclose(a, [-(1.1**2) * np.sin(-0.7) - 0.3 * np.cos(-0.7)], rtol=1e-14)
    np.testing.assert_allclose(b, [[np.cos(-0.7) * (2 + np.cos(0.3))]], rtol=1e-14)


def test_mimo_relative_degrees_and_decoupling_matrix_by_hand():
    # x1' = x2 + x3², x2' = x1 x3 + u1, x3' = −x3 + x1 u2 + u2; y = (x1, x3)
    # y1: L_f h1 = x2 + x3², L_g (L_f h1) = [1, 2x3(1 + x1)];  y2: L_g h2 = [0, 1 + x1]
    f = [X2 + X3**2, X1 * X3, -X3]
    G = [[0, 0], [1, 0], [0, 1 + X1]]
    lin = linearize((X1, X2, X3), f, G, [X1, X3])
    assert lin.relative_degrees == (2, 1)
    assert _same(lin.T, [X1, X2 + X3**2, X3])
    assert _same(lin.alpha, [X1 * X3 - 2 * X3**2, -X3])
    assert _same(lin.beta, [1, 2 * X3 * (1 + X1), 0, 1 + X1])
    assert sp.simplify(lin.det_beta - (1 + X1)) == 0
    np.testing.assert_array_equal(brunovsky_model((2, 1)).A, [[0, 1, 0], [0, 0, 0], [0, 0, 0]])
    # the numeric linearisation of the same model agrees (exact first derivatives, differences above)
    num = NumericLinearization(
        lambda x: np.array([x[1] + x[2] ** 2, x[0] * x[2], -x[2]]),
        lambda x: np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0 + x[0]]]),
        lambda x: np.array([x[0], x[2]]),
        lambda x: np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        3,
    )
    assert num.relative_degrees == (2, 1)
    for x in np.random.default_rng(1).uniform(-1, 1, (4, 3)):
        np.testing.assert_allclose(num.z(x), lin.z(x), atol=1e-12)
        for p, q in zip(num.alpha_beta(x), lin.alpha_beta(x), strict=True):
            np.testing.assert_allclose(p, q, atol=1e-8)
        for p, q in zip(num.jacobians(x), lin.jacobians(x), strict=True):
            np.testing.assert_allclose(p, q, atol=1e-5)


def test_singular_beta_is_reported_with_its_state_and_raise_policy_raises():
    # β = cos x2 (2 + cos x1) vanishes at x2 = π/2
    lin = linearize((X1, X2, X3), [sp.sin(X2), X3, -X1], [0, 0, 2 + sp.cos(X1)], [X1])
    x = np.array([0.2, np.pi / 2, 0.0])
    _, b = lin.alpha_beta(x)
    rep = lin.report(0.5, b, x, np.zeros(0))
    assert rep.outputs == [0]
    assert set(rep.states) == {"x1", "x2"}  # det β = cos x2 (2 + cos x1)
    assert rep.states["x2"] == pytest.approx(np.pi / 2)
    ctrl = FeedbackLinearizationNMPC(lin, 2.0, 3, 3.0, None, 0.1, dt=0.01, singular_policy="raise")
    ctrl.reset(np.zeros(1), np.zeros(1))
    with pytest.raises(SingularDecouplingError, match="β singular") as exc:
        ctrl.step(Measurement(t=0.5, y=np.array([0.2]), u_prev=np.zeros(1), x=x), np.array([1.0]))
    assert exc.value.report.states["x2"] == pytest.approx(np.pi / 2)
    # "hold" keeps the last input and records the event instead
    hold = FeedbackLinearizationNMPC(lin, 2.0, 3, 3.0, None, 0.1, dt=0.01, singular_policy="hold")
    hold.reset(np.zeros(1), np.array([0.25]))
    mv = hold.step(Measurement(t=0.5, y=np.array([0.2]), u_prev=np.array([0.25]), x=x), np.array([1.0]))
    np.testing.assert_array_equal(mv.u, [0.25])
    assert len(hold.events) == 1 and "singular" in mv.info


# ------------------------------------------------------------- exact linearisation = linear design


def _linear_laguerre_response(r: float, duration: float, dt: float, p, N, Tp, R):
    """The linear Laguerre design on the double integrator, v held over each interval: a second method.

    The loop is the velocity form written out: X = [ż; y] with ż = Az + Bv_prev, η = η(X, r),
    v = v_prev + Δt Λ(0) η; the double integrator is stepped exactly (z1 += Δt z2 + Δt²/2 v, z2 += Δt v).
    """
    bm = brunovsky_model((2,))
    d = design(bm, p, N, Tp, None, R)
    z, v, ys = np.zeros(2), np.zeros(1), []
    step = dt * d.laguerre.Lambda(0.0)
    for _ in range(round(duration / dt)):
        X = np.concatenate([bm.A @ z + bm.B @ v, bm.C @ z])
        v = v + step @ d.eta(X, np.array([r]))
        ys.append(z[0])
        z = np.array([z[0] + dt * z[1] + 0.5 * dt**2 * v[0], z[1] + dt * v[0]])
    return np.array(ys)


def test_exact_linearisation_gives_the_linear_laguerre_response():
    """On x2' = −sin x1 + (1 + x1²)u the FL-NMPC's output is the linear design's, up to the hold.

    The law u = β⁻¹(v − α) is evaluated at the sample and held, so the realised v drifts over the
    interval: the gap to the linear response is O(Δt) and halves with Δt (first order, measured
    ratio 2.0, gap 2.5e-4 at Δt = 2 ms), while the output itself moves by 1.
    """
    p, N, Tp, R, r, T = 2.0, 3, 3.0, 0.1, 1.0, 4.0
    gaps = []
    for dt in (0.004, 0.002):
        ctrl = FeedbackLinearizationNMPC(PENDULUM, p, N, Tp, None, R, dt=dt, zdot="model")
        _, y, _ = _simulate(ctrl, *_pendulum_plant(), [0.0, 0.0], [r], T, dt)
        ref = _linear_laguerre_response(r, T, dt, p, N, Tp, R)
        assert ref.max() > 0.9 * r  # the linear design moves the output by about r
        gaps.append(float(np.max(np.abs(y[:, 0] - ref))))
    assert gaps[1] < 1e-3, gaps  # measured 2.5e-4
    assert 1.8 < gaps[0] / gaps[1] < 2.2, gaps  # O(Δt), measured 2.0: the only difference is the hold


def test_fl_nmpc_on_the_numeric_linearisation_matches_the_symbolic_one():
    num = NumericLinearization(
        lambda x: np.array([x[1], -np.sin(x[0])]),
        lambda x: np.array([[0.0], [1.0 + x[0] ** 2]]),
        lambda x: np.array([x[0]]),
        lambda x: np.array([[1.0, 0.0]]),
        2,
    )
    runs = [
        _simulate(
            FeedbackLinearizationNMPC(lin, 2.0, 3, 3.0, None, 0.1, dt=0.01), *_pendulum_plant(), [0, 0], [1], 2, 0.01
        )
        for lin in (num, PENDULUM)
    ]
    np.testing.assert_allclose(runs[0][1], runs[1][1], atol=1e-7)


def _constrained_run(method: str, solve_every: int):
    ctrl = FeedbackLinearizationNMPC(
        PENDULUM,
        2.0,
        3,
        3.0,
        None,
        0.1,
        dt=0.01,
        u_min=-0.5,
        u_max=0.5,
        constraint_method=method,
        solve_every=solve_every,
    )
    laws: list[np.ndarray] = []
    _, y, u = _simulate(ctrl, *_pendulum_plant(), [0, 0], [1.0], 6.0, 0.01, laws)
    law = np.array(laws)
    # what is applied never leaves the limits, whatever the method: the controller saturates the law's u
    assert np.all((u >= -0.5) & (u <= 0.5)), (method, solve_every, u.min(), u.max())
    # the counter agrees with the samples where the law's u was clipped
    clipped = np.any(law != u, axis=1)
    assert ctrl.saturation["samples"] == int(clipped.sum())
    assert ctrl.saturation["max"] == pytest.approx(float(np.max(np.abs(law - u), initial=0.0)), abs=0.0)
    return y, u, float(np.max(np.maximum(law - 0.5, -0.5 - law)))  # the largest excess of the law's own u


def test_constrained_fl_nmpc_keeps_the_applied_input_inside_its_limits():
    """|u| ≤ 0.5 (at y = 1 the plant needs u = sin(1)/2 = 0.42; unconstrained the step asks for 0.8).

    Solved every sample, the linear QP (5.10) holds the limit exactly; solved every 5 samples it lets the
    law's u through the limits between solves (peaks measured on the law's u before the controller's
    saturation: 5.4e-3 measured), which the nonlinear constraints (5.11)–(5.12) remove up to their Euler
    prediction of x (3.7e-5, SLSQP and r-algorithm alike). What is applied stays inside in every case
    (checked in the runs).
    """
    free = FeedbackLinearizationNMPC(PENDULUM, 2.0, 3, 3.0, None, 0.1, dt=0.01)
    _, _, u_free = _simulate(free, *_pendulum_plant(), [0, 0], [1.0], 3.0, 0.01)
    assert u_free.max() > 0.7  # not vacuous
    y, u, excess = _constrained_run("linear_qp", 1)
    assert excess < 1e-9 and u.max() > 0.5 - 1e-6  # held, and binding
    assert abs(y[-1, 0] - 1.0) < 0.03
    _, _, peaks = _constrained_run("linear_qp", 5)
    # measured: 5.4e-3 (0.031 before the saturation: clipping, and v reset to the realised α + βu, keep the
    # loop nearer the limits' interior, so the law asks for less beyond them)
    assert peaks > 3e-3
    for method in ("nonlinear_slsqp", "nonlinear_shor"):
        y, u, excess = _constrained_run(method, 5)
        # measured 3.7e-5 for both: the Euler prediction's error; 145 times smaller than the linear QP's
        assert excess < 1e-4 and excess < peaks / 50, (method, excess, peaks)
        assert abs(y[-1, 0] - 1.0) < 0.03


def test_fl_nmpc_rejects_bad_arguments():
    with pytest.raises(DesignError, match="dt"):
        FeedbackLinearizationNMPC(PENDULUM, 2.0, 3, 3.0, dt=0.0)
    with pytest.raises(DesignError, match="constraint_method"):
        FeedbackLinearizationNMPC(PENDULUM, 2.0, 3, 3.0, dt=0.01, constraint_method="magic")
    ctrl = FeedbackLinearizationNMPC(PENDULUM, 2.0, 3, 3.0, dt=0.01)
    with pytest.raises(DesignError, match="plant state"):
        ctrl.step(Measurement(t=0.0, y=np.zeros(1), u_prev=np.zeros(1)), np.ones(1))


# ----------------------------------------------------------------------------- Taylor prediction

#: x' = −x³ + u, y = x
CUBIC = Model((X1,), sp.Matrix([-(X1**3)]), sp.Matrix([[1]]), sp.Matrix([X1]))


def test_taylor_derivatives_by_hand():
    u = sp.Symbol("u")
    fd, gd = taylor_derivatives((X1,), CUBIC.f, CUBIC.G, 3, (u,))
    # f^[1] = ∂f/∂x (f + g u) = −3x²(−x³ + u);  f^[2] = ∂f^[1]/∂x (f + g u);  g^[k ≥ 1] = 0 (g constant)
    f1 = -3 * X1**2 * (-(X1**3) + u)
    assert _same(fd[1], [f1])
    assert _same(fd[2], [sp.diff(f1, X1) * (-(X1**3) + u)])
    assert _same(gd[1], [0]) and _same(gd[2], [0])


def test_taylor_prediction_converges_to_the_integrated_model():
    """x̂(τ) of (5.23) against solve_ivp with U held: the error falls like τ^{ρ+1}."""
    x0, U = np.array([0.6]), np.array([0.4])
    errs = []
    for tau in (0.02, 0.01):
        c = TaylorNMPC(CUBIC, dt=tau, order=4, Np=3)
        a, B = c.predict(x0, U)
        xhat = a + B @ U
        sol = solve_ivp(
            lambda _t, s: -(s**3) + U, (0, 3 * tau), x0, t_eval=tau * np.arange(1, 4), rtol=1e-13, atol=1e-15
        )
        errs.append(float(np.max(np.abs(xhat[:, 0] - sol.y[0]))))
    assert errs[1] < 1e-9, errs  # measured 1.4e-10
    assert errs[0] / errs[1] > 20, errs  # order 4: 2⁵ = 32 in theory, measured 32


def test_taylor_nmpc_tracks_and_holds_input_and_output_limits():
    f = lambda x: -(x**3)  # noqa: E731
    G = lambda x: np.ones((1, 1))  # noqa: E731
    h = lambda x: np.asarray(x, dtype=float).copy()  # noqa: E731
    c = TaylorNMPC(CUBIC, dt=0.02, order=6, Np=6, Q=1.0, R=1e-3, u_min=0.0, u_max=1.5)
    _, y, u = _simulate(c, f, G, h, [0.0], [0.8], 4.0, 0.02)
    assert abs(y[-1, 0] - 0.8) < 1e-3  # offset-free on its own model
    assert u.min() >= 0.0 and u.max() <= 1.5
    assert u.max() == pytest.approx(1.5)  # the limit binds on the way up
    capped = TaylorNMPC(CUBIC, dt=0.02, order=6, Np=6, Q=1.0, R=1e-3, u_max=1.5, y_max=0.7)
    _, y2, _ = _simulate(capped, f, G, h, [0.0], [0.8], 4.0, 0.02)
    assert y2.max() <= 0.7 + 1e-6  # the output limit holds on the plant
    assert y2[-1, 0] == pytest.approx(0.7, abs=1e-3)  # and is where it settles
