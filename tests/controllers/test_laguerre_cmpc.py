"""Laguerre networks and the exact CMPC design against independent references."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.special import eval_laguerre, roots_laguerre

from controllers.cmpc import design
from controllers.cmpc_riemann import riemann_design
from controllers.errors import DesignError, ModelError
from controllers.laguerre import Laguerre, a_p, l0, laguerre_integral, laguerre_t
from controllers.models import LinearModel, augment

#: Gauss–Laguerre is exact here; this is rounding in expm and the weights
ORTHO_TOL = 1e-9
#: the printed appendix matrices have 5 significant digits
PUBLISHED_TOL = 3e-4
#: the rectangle rule has relative error O(h·|fastest rate|) ≈ 1e-3 with h = 1 ms and poles at −2, −3
RIEMANN_TOL = 2e-3


@settings(max_examples=40, deadline=None)
@given(p=st.floats(0.01, 50.0), N=st.integers(1, 12))
def test_laguerre_orthonormal_on_half_line(p, N):
    """∫₀^∞ l_i l_j dt = δ_ij (2.2): Gauss–Laguerre quadrature of our L(t) (exact for these degrees),
    and L(t) equal to the classical closed form √(2p)·e^{−pt}·L_k(2pt) (Laguerre polynomials)."""
    x, w = roots_laguerre(N + 2)  # exact for polynomials up to degree 2N + 3
    t = x / (2 * p)
    L = laguerre_t(p, N, t)  # (N, nodes)
    # ∫₀^∞ l_i l_j dt = (1/2p)∫₀^∞ e^{−x} [L e^{x/2}]_i [L e^{x/2}]_j dx
    G = (L * np.exp(x / 2)) * np.sqrt(w / (2 * p))
    assert np.allclose(G @ G.T, np.eye(N), atol=ORTHO_TOL)
    closed = np.array([np.sqrt(2 * p) * np.exp(-p * t) * eval_laguerre(k, 2 * p * t) for k in range(N)])
    assert np.allclose(L, closed, rtol=1e-9, atol=1e-12 * np.sqrt(2 * p))


@settings(max_examples=20, deadline=None)
@given(p=st.floats(0.05, 5.0), N=st.integers(1, 6), t=st.floats(0.0, 20.0))
def test_laguerre_laplace_form(p, N, t):
    """l_1(t) = √(2p)e^{−pt} and the integral is the antiderivative of L(t)."""
    L = laguerre_t(p, N, t)
    assert L.shape == (N,)
    assert np.isclose(L[0], np.sqrt(2 * p) * np.exp(-p * t), rtol=1e-10, atol=1e-14)
    I = laguerre_integral(p, N, t)
    # 60-point Gauss–Legendre on [0, t] of the closed form (a smooth integrand; error far below 1e-9)
    xg, wg = np.polynomial.legendre.leggauss(60)
    s_ = 0.5 * t * (xg + 1)
    closed = np.array([np.sqrt(2 * p) * np.exp(-p * s_) * eval_laguerre(k, 2 * p * s_) for k in range(N)])
    ref = closed @ (0.5 * t * wg)
    assert np.allclose(I, ref, atol=1e-9)


def test_laguerre_bad_input():
    with pytest.raises(DesignError, match="positive"):
        a_p(0.0, 3)
    with pytest.raises(DesignError, match="integer"):
        l0(0.1, 0)
    with pytest.raises(DesignError, match="one value per input"):
        Laguerre([0.1, 0.2, 0.3], 3, r=2)


def test_linear_model_shapes():
    with pytest.raises(ModelError, match="square"):
        LinearModel(np.zeros((2, 3)), np.zeros((2, 1)), np.zeros((1, 2)))
    with pytest.raises(ModelError, match="rows"):
        LinearModel(np.eye(2), np.zeros((3, 1)), np.zeros((1, 2)))
    with pytest.raises(ModelError, match="columns"):
        LinearModel(np.eye(2), np.zeros((2, 1)), np.zeros((1, 3)))
    with pytest.raises(ModelError, match="non-finite"):
        LinearModel(np.array([[np.nan]]), [[1.0]], [[1.0]])
    with pytest.raises(ModelError, match="numeric"):
        LinearModel("abc", [[1.0]], [[1.0]])


@pytest.mark.parametrize("p,N", [(0.01, 1), (0.1, 3), (1.0, 6), (5.0, 12)])
def test_exact_design_equals_riemann_sum(p, N):
    """Gramian design vs Wang's Riemann sum on a 2-state SISO plant (poles −2, −3), horizon 5/p."""
    m = LinearModel([[0.0, 1.0], [-6.0, -5.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    Tp = min(5.0 / p, 40.0)
    d = design(m, p, N, Tp)
    # Wang's step 0.001/p, capped at 0.001 s because this plant (poles −2, −3) is faster than 1/p
    om, ps = riemann_design(m, p, N, Tp, step=min(0.001 / p, 1e-3))
    assert np.max(np.abs(om - d.omega)) / np.max(np.abs(d.omega)) < RIEMANN_TOL
    assert np.max(np.abs(ps - d.psi)) / np.max(np.abs(d.psi)) < RIEMANN_TOL


def _ode_design(model, p, N, Tp, R):
    """Ω, Ψ by integrating the predictions with solve_ivp (independent of the Gramian and of Sylvester)."""
    aug = augment(model)
    lag = Laguerre(p, N, model.r)
    na, nL = aug.n, lag.size

    # state: S (na×nL), E = e^{Aτ} (na×na), Ω (nL×nL), Ψ (nL×na)
    def rhs(t, z):
        S = z[: na * nL].reshape(na, nL)
        E = z[na * nL : na * nL + na * na].reshape(na, na)
        Lam = lag.Lambda0 @ sla.expm(lag.Ap_bar.T * t)
        dS = aug.A @ S + aug.B @ Lam
        dE = aug.A @ E
        CS = aug.C @ S
        dOm = CS.T @ CS
        dPs = CS.T @ aug.C @ E
        return np.concatenate([dS.ravel(), dE.ravel(), dOm.ravel(), dPs.ravel()])

    z0 = np.concatenate([np.zeros(na * nL), np.eye(na).ravel(), np.zeros(nL * nL), np.zeros(nL * na)])
    sol = solve_ivp(rhs, (0, Tp), z0, rtol=1e-10, atol=1e-12, method="DOP853")
    z = sol.y[:, -1]
    o = na * nL + na * na
    return z[o : o + nL * nL].reshape(nL, nL) + R * np.eye(nL), z[o + nL * nL :].reshape(nL, na)


def test_exact_design_with_plant_pole_at_minus_p():
    """A plant pole at exactly −p breaks Wang's Sylvester route; the Gramian does not care."""
    p = 0.5
    m = LinearModel([[-p]], [[1.0]], [[1.0]])
    with pytest.raises(DesignError, match="singular"):
        riemann_design(m, p, 3, 10.0)
    d = design(m, p, 3, 10.0)
    om, ps = _ode_design(m, p, 3, 10.0, 1.0)
    assert np.allclose(d.omega, om, rtol=1e-7)
    assert np.allclose(d.psi, ps, rtol=1e-7, atol=1e-10)


def test_exponential_weighting_improves_conditioning():
    """α > 0 keeps Ω well conditioned for a triple integrator over Tp = 150."""
    m = LinearModel([[0, 1, 0], [0, 0, 1], [0, 0, 0]], [[0], [0], [1]], [[1, 0, 0]])
    c0 = np.linalg.cond(design(m, 1.0, 3, 150.0).omega)
    c1 = np.linalg.cond(design(m, 1.0, 3, 150.0, alpha=0.5).omega)
    assert c1 < c0 / 1e3


def test_cmpc_gain_approaches_lqr():
    """With growing N and Tp the CMPC gain tends to the continuous LQR gain of the augmented model."""
    m = LinearModel([[0.0, 1.0], [-1.0, -0.5]], [[0.0], [1.0]], [[1.0, 0.0]])
    aug = augment(m)
    Qx = aug.C.T @ aug.C
    R = 0.5
    P = sla.solve_continuous_are(aug.A, aug.B, Qx, R * np.eye(1))
    K_lqr = aug.B.T @ P / R
    gaps = []
    # measured: 0.249, 0.246, 0.107, 0.051, 0.016, 0.005 for N = 2 … 12 at Tp = 40
    for N in (2, 4, 6, 8, 10, 12):
        d = design(m, 1.0, N, 40.0, R=R)
        gaps.append(np.linalg.norm(d.Kx - K_lqr) / np.linalg.norm(K_lqr))
    assert all(b < a for a, b in itertools.pairwise(gaps)), gaps
    assert gaps[-1] < 1e-2, gaps


def test_unconstrained_optimum_matches_brute_force_cost():
    """η = Ω⁻¹(Ψ₁r − ΨX) minimises the simulated cost (2.17) (finite differences of J around it)."""
    m = LinearModel([[-0.5]], [[1.0]], [[1.0]])
    d = design(m, 0.5, 2, 8.0, R=0.3)
    X = np.array([0.2, 0.1])
    r = np.array([1.0])
    eta = d.eta(X, r)
    aug = augment(m)

    G = np.zeros((4, 4))
    G[:2, :2] = aug.A
    G[:2, 2:] = aug.B @ d.laguerre.Lambda0
    G[2:, 2:] = d.laguerre.Ap_bar.T
    h = 8.0 / 4000
    Eh = sla.expm(G * h)

    def J(e):
        # the prediction by time stepping ξ_{k+1} = e^{Gh} ξ_k, the cost by the trapezoid rule
        xi = np.concatenate([X, e])
        y = np.empty(4001)
        for k in range(4001):
            y[k] = xi[1]
            xi = Eh @ xi
        return np.trapezoid((r[0] - y) ** 2, dx=h) + 0.3 * e @ e

    j0 = J(eta)
    for k in range(2):
        for s in (1e-2, -1e-2):
            e = eta.copy()
            e[k] += s
            assert J(e) > j0
