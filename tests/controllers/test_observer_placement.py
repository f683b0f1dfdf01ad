"""The observer's pole placement is well-posed: exact poles, one gain per model, smooth in the model.

A multi-output placement has many gains for the same poles; :func:`discrete_gain` picks one by a
closed-form rule (the left eigenvector for the i-th fastest pole is the achievable one nearest to
the i-th coordinate vector). These tests check the poles, the rule itself through an independent
route (the closed loop's own eigenvectors against an orthogonal projection computed with
``scipy.linalg.null_space``), the single-output case against Ackermann's formula, and that the gain
moves continuously and by little when the model moves by rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.errors import ObserverError
from controllers.models import LinearModel
from controllers.observer import discrete_gain, observer_diagnostics

#: placed sampled poles against asked ones, relative; the residual is rounding times the eigenvector
#: condition (≤ 1e4 for the models drawn here), so 1e-9 leaves a margin of 1e3 over what is measured
POLE_TOL = 1e-9
#: Ackermann's formula and the placement agree to rounding times the (small) controllability condition
ACKERMANN_RTOL = 1e-8
#: the chosen eigenvector against the projection computed independently (both are unit vectors)
EIGENVECTOR_TOL = 1e-8
#: a 1e-12 relative change of the model moves the gain by at most cond · 1e-12; these models have
#: an eigenvector condition below 1e3, so 1e-7 is a bound with a wide margin, not a measured fit
CONTINUITY_RTOL = 1e-7

DT = 0.1


def _model(seed: int, n: int, q: int) -> LinearModel:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) - 1.5 * np.eye(n)
    B = rng.normal(size=(n, 1))
    C = rng.normal(size=(q, n))
    return LinearModel(A, B, C)


def _poles(n: int, complex_pair: bool) -> np.ndarray:
    lam = -1.0 - 0.5 * np.arange(n).astype(complex)
    if complex_pair and n >= 3:
        lam[1], lam[2] = -2.0 + 1.0j, -2.0 - 1.0j
    return lam


def _residual(model: LinearModel, L: np.ndarray, lam: np.ndarray) -> float:
    Phi, _ = model.discretize(DT)
    got = np.sort_complex(np.linalg.eigvals(Phi - L @ model.C @ Phi))
    want = np.sort_complex(np.exp(lam * DT))
    return float(np.max(np.abs(got - want)))


@pytest.mark.parametrize("q", [1, 2, 3])
@pytest.mark.parametrize("complex_pair", [False, True])
def test_poles_are_placed(q: int, complex_pair: bool) -> None:
    model = _model(3, 6, q)
    lam = _poles(6, complex_pair)
    L = discrete_gain(model, DT, lam)
    assert L.shape == (6, q) and L.dtype == float
    assert _residual(model, L, lam) < POLE_TOL


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 8), q=st.integers(1, 3))
def test_poles_are_placed_on_random_models(seed: int, n: int, q: int) -> None:
    model = _model(seed, n, min(q, n))
    lam = _poles(n, complex_pair=seed % 2 == 0)
    try:
        L = discrete_gain(model, DT, lam)
    except ObserverError:
        return  # a drawn model may be (nearly) unobservable; refusing it is the right answer
    diag = observer_diagnostics(model, L, DT, lam)
    assert diag["pole_residual"] < 1e-13 * max(diag["eigenvector_condition"], 1.0) * n + POLE_TOL


def test_single_output_gain_is_ackermanns() -> None:
    """For q = 1 the placing gain is unique; Ackermann's formula is an independent way to it."""
    model = _model(5, 5, 1)
    lam = _poles(5, complex_pair=True)
    L = discrete_gain(model, DT, lam)
    Phi, _ = model.discretize(DT)
    A, b = Phi.T, (model.C @ Phi).T  # the dual pair: eig(A − b k) = z, L = kᵀ
    n = A.shape[0]
    ctrb = np.hstack([np.linalg.matrix_power(A, i) @ b for i in range(n)])
    coeffs = np.real(np.poly(np.exp(lam * DT)))
    pA = sum(c * np.linalg.matrix_power(A, n - i) for i, c in enumerate(coeffs))
    k = np.linalg.solve(ctrb.T, np.eye(n)[:, -1]) @ pA
    np.testing.assert_allclose(L[:, 0], k, rtol=ACKERMANN_RTOL, atol=ACKERMANN_RTOL * np.max(np.abs(k)))


def _reach(A: np.ndarray, B: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis of the achievable eigenvectors for z (the x-part of null([A − zI, −B])) and the reach
    of each coordinate vector (its projection's length), computed with scipy's null_space."""
    n = A.shape[0]
    Q, _ = np.linalg.qr(sla.null_space(np.hstack([A - z * np.eye(n), -B]))[:n])
    return Q, np.linalg.norm(Q, axis=1)


@pytest.mark.parametrize("seed", [7, 8])
def test_the_gain_follows_the_documented_rule(seed: int) -> None:
    """Each eigenvector of the dual closed loop is the projection of a coordinate vector (fastest pole first),
    by the permutation of largest reach product (here found by trying all 720)."""
    import itertools

    model = _model(seed, 6, 2)
    lam = _poles(6, complex_pair=False)
    L = discrete_gain(model, DT, lam)
    Phi, _ = model.discretize(DT)
    A, B = Phi.T, (model.C @ Phi).T
    zs = np.sort(np.exp(lam.real * DT))
    bases, reach = zip(*(_reach(A, B, zi) for zi in zs), strict=True)
    best = max(itertools.permutations(range(6)), key=lambda p: sum(np.log(reach[i][p[i]]) for i in range(6)))
    z, V = np.linalg.eig(A - B @ L.T)
    for i, zi in enumerate(zs):
        j = int(np.argmin(np.abs(z - zi)))
        v = np.real(V[:, j] / np.linalg.norm(V[:, j]))
        Q = bases[i]
        x = Q @ (Q.T @ np.eye(6)[:, best[i]])
        x /= np.linalg.norm(x)
        assert min(np.linalg.norm(v - x), np.linalg.norm(v + x)) < EIGENVECTOR_TOL


def test_a_decoupled_model_gives_each_block_its_poles() -> None:
    """Two independent channels (block-diagonal A, B, C): a pole set is placed with a well-conditioned gain (each
    block gets as many poles as it has states), where drawing pole i toward e_i alone gives a singular X."""
    from controllers.models import tf2ss

    model = tf2ss([[([1.0], [1.0, 1.0]), ([0.5], [2.0, 1.0])], [([0.3], [1.0, 2.0]), ([1.0], [3.0, 1.0])]])
    lam = -2.0 - 0.5 * np.arange(model.n)
    L = discrete_gain(model, DT, lam)
    d = observer_diagnostics(model, L, DT, lam)
    assert d["pole_residual"] < POLE_TOL
    assert d["eigenvector_condition"] < 1e4  # measured 1.1e3 here by scipy's YT after 1000 iterations


def test_the_gain_does_not_depend_on_the_order_of_the_poles() -> None:
    model = _model(11, 5, 2)
    lam = _poles(5, complex_pair=True)
    perm = np.array([4, 2, 0, 3, 1])
    np.testing.assert_array_equal(discrete_gain(model, DT, lam), discrete_gain(model, DT, lam[perm]))


def test_gain_is_continuous_in_the_model() -> None:
    """A relative 1e-12 change of A moves L by about cond · 1e-12, and twice the change twice as far."""
    model = _model(13, 6, 2)
    lam = _poles(6, complex_pair=True)
    L0 = discrete_gain(model, DT, lam)
    dA = np.random.default_rng(0).normal(size=model.A.shape) * model.A
    moves = []
    for eps in (1e-12, 1e-8, 2e-8):
        L = discrete_gain(LinearModel(model.A + eps * dA, model.B, model.C), DT, lam)
        moves.append(np.max(np.abs(L - L0)) / np.max(np.abs(L0)))
    assert moves[0] < CONTINUITY_RTOL
    assert moves[2] / moves[1] == pytest.approx(2.0, rel=1e-2)  # linear to first order: a smooth map


def test_a_pole_repeated_up_to_q_times_is_placed() -> None:
    model = _model(17, 5, 2)
    lam = np.array([-1.0, -1.0, -2.0, -2.0, -3.0])
    L = discrete_gain(model, DT, lam)
    assert _residual(model, L, lam) < 1e-6  # a double eigenvalue is sensitive as √eps: 1e-6, not POLE_TOL


def test_a_pole_repeated_more_than_q_times_is_refused() -> None:
    model = _model(17, 5, 1)
    with pytest.raises(ObserverError, match=r"repeated|dependent"):
        discrete_gain(model, DT, [-1.0, -1.0, -2.0, -3.0, -4.0])


def test_poles_not_in_conjugate_pairs_are_refused() -> None:
    model = _model(17, 4, 2)
    with pytest.raises(ObserverError, match="conjugate"):
        discrete_gain(model, DT, [-1.0 + 1j, -2.0, -3.0, -4.0])


def test_diagnostics_report_the_conditioning() -> None:
    model = _model(19, 4, 2)
    lam = _poles(4, complex_pair=False)
    L = discrete_gain(model, DT, lam)
    d = observer_diagnostics(model, L, DT, lam)
    assert d["gain_norm"] == pytest.approx(np.linalg.norm(L, 2))
    assert d["eigenvector_condition"] >= 1.0
    assert d["pole_residual"] < POLE_TOL
    assert "pole_residual" not in observer_diagnostics(model, L, DT)
