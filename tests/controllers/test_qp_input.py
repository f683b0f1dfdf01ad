"""controllers.qp.QP checks its data: any malformed E, F, M or γ is a ProblemError, never numpy's LinAlgError."""

from __future__ import annotations

import numpy as np
import pytest
import qp_bank
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controllers.errors import ProblemError
from controllers.qp import QP, Status, available_methods, daqp_native, kkt_residuals, solve
from controllers.qp.problem import PSD_TOL, SYM_TOL

#: derandomised and without an example database, so runs are repeatable and leave no files
SETTINGS = settings(
    max_examples=40, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
METHODS = [*available_methods(), "daqp_native"]
IN_HOUSE = ["hildreth", "active_set", "pdip", "shor"]

seeds = st.integers(0, 2**32 - 1)
sizes = st.integers(1, 7)


def _valid(rng: np.random.Generator, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    item = qp_bank.random_qp(rng, n, m, active=True)
    return item.qp.E, item.qp.F, item.qp.M, item.qp.gamma


def _run(method: str, qp: QP):
    if method == "daqp_native":
        return daqp_native.solve(qp)
    return solve(qp, method=method)


@SETTINGS
@given(seed=seeds, n=st.integers(2, 7), rel=st.floats(1e-8, 1.0))
def test_non_symmetric_E(seed: int, n: int, rel: float) -> None:
    rng = np.random.default_rng(seed)
    E, F, M, g = _valid(rng, n, 3)
    K = rng.standard_normal((n, n))
    K = K - K.T  # skew: E + K is as positive as E but not symmetric
    K *= rel * np.abs(E).max() / max(np.abs(K).max(), 1e-300)
    with pytest.raises(ProblemError, match="symmetric"):
        QP(E + K, F, M, g)


def test_tiny_asymmetry_is_rounding_and_symmetrised() -> None:
    E, F, M, g = _valid(np.random.default_rng(0), 4, 3)
    Ea = E.copy()
    Ea[0, 1] += 0.1 * SYM_TOL * np.abs(E).max()
    qp = QP(Ea, F, M, g)
    assert np.array_equal(qp.E, qp.E.T)


@SETTINGS
@given(seed=seeds, n=sizes, neg=st.floats(1e-6, 10.0), m=st.integers(0, 4))
def test_indefinite_E(seed: int, n: int, neg: float, m: int) -> None:
    """An eigenvalue below −PSD_TOL·max|λ| is refused, with rows or without (no saddle-point 'optimal')."""
    rng = np.random.default_rng(seed)
    E, F, M, g = _valid(rng, n, max(m, 1))
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    eig = np.linalg.eigvalsh(E)
    eig[0] = -neg * max(eig.max(), 1.0)
    Ei = (Q * eig) @ Q.T
    Ei = 0.5 * (Ei + Ei.T)
    with pytest.raises(ProblemError, match="semidefinite"):
        QP(Ei, F, M[:m], g[:m])


def test_psd_tolerance_admits_rounding() -> None:
    E = np.diag([1.0, 0.0])
    E[1, 1] = -0.1 * PSD_TOL
    QP(E, np.zeros(2))  # semidefinite up to rounding: accepted


@SETTINGS
@given(
    seed=seeds, n=sizes, which=st.sampled_from(["E", "F", "M", "gamma"]), bad=st.sampled_from([np.nan, np.inf, -np.inf])
)
def test_non_finite_entries(seed: int, n: int, which: str, bad: float) -> None:
    rng = np.random.default_rng(seed)
    data = dict(zip(("E", "F", "M", "gamma"), _valid(rng, n, 3), strict=True))
    a = data[which].copy()
    k = int(rng.integers(a.size))
    a.flat[k] = bad
    if which == "E":  # both (i, j) and (j, i): the finiteness check, not the symmetry check, must fire
        i, j = divmod(k, n)
        a[j, i] = bad
    data[which] = a
    if which == "gamma" and not np.isnan(bad):
        QP(**data)  # ±inf in γ: an absent row (+inf) or an empty set (−inf), both meaningful
        return
    with pytest.raises(ProblemError):
        QP(**data)


@SETTINGS
@given(
    seed=seeds,
    n=sizes,
    m=st.integers(1, 5),
    which=st.sampled_from(["E_rect", "E_1d", "E_3d", "F", "M_cols", "M_1d", "gamma"]),
)
def test_mis_shaped(seed: int, n: int, m: int, which: str) -> None:
    rng = np.random.default_rng(seed)
    E, F, M, g = _valid(rng, n, m)
    if which == "E_rect":
        E = np.hstack([E, np.ones((n, 1))])
    elif which == "E_1d":
        E = np.diag(E)
    elif which == "E_3d":
        E = E[None]
    elif which == "F":
        F = np.append(F, 1.0)
    elif which == "M_cols":
        M = np.hstack([M, np.ones((m, 1))])
    elif which == "M_1d":
        M = np.ones(n + 1)
    else:
        g = np.append(g, 1.0)
    with pytest.raises(ProblemError, match=r"shape|square"):
        QP(E, F, M, g)


@pytest.mark.parametrize("bad", ["abc", [[1.0, "x"], [0.0, 1.0]], np.array([[1 + 1j, 0], [0, 1]])])
def test_non_numeric_E(bad) -> None:
    with pytest.raises(ProblemError):
        QP(bad, np.zeros(2))


@pytest.mark.parametrize("method", METHODS)
def test_singular_E_never_linalg_error(method: str) -> None:
    """PSD, singular E: a ProblemError saying so, or an answer whose "optimal" is certified."""
    rng = np.random.default_rng(4)
    B = rng.standard_normal((4, 2))
    E = B @ B.T  # rank 2
    F = E @ rng.standard_normal(4)  # in the range of E: bounded below
    M = np.vstack([np.eye(4), -np.eye(4)])
    qp = QP(E, F, M, np.ones(8))
    try:
        res = _run(method, qp)
    except ProblemError as exc:
        assert "singular" in str(exc)
        return
    assert np.all(np.isfinite(res.x))
    if res.status == Status.OPTIMAL:
        assert max(kkt_residuals(qp, res.x, res.lam)) <= 1e-6


@pytest.mark.parametrize("method", ["daqp", *IN_HOUSE])
def test_singular_E_without_rows(method: str) -> None:
    with pytest.raises(ProblemError, match="singular"):
        solve(QP(np.diag([1.0, 0.0]), np.ones(2)), method=method)


def test_a_changed_E_is_checked_again() -> None:
    """Nothing of a QP's checks outlives it: the same array with new values is checked again."""
    E, F, M, g = _valid(np.random.default_rng(9), 5, 4)
    E = E.copy()
    QP(E, F, M, g)
    E[0, 0] = -1e3  # now indefinite
    with pytest.raises(ProblemError, match="semidefinite"):
        QP(E, F, M, g)
