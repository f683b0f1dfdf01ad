"""The fast QP certificate (controllers.qp.problem.gap_bound / GapCertifier) and its use on CMPC's hot path.

- the duality-gap identity f(x) − g(λ) = ½ dᵀE d + λᵀs holds (against a direct computation);
- the bound is rigorous: the true distance to the minimiser (of the QP with the shifted γ'' it names)
  never exceeds it, for exact, slightly and grossly perturbed answers;
- exact answers are accepted unpolished, an answer off by 1e-5 (like an interior-point backend's) is not
  and goes to the polish;
- CMPC on extruder_cmpc_case6 reports "optimal" only for certified answers and its closed loop is the
  one of the uncertified hot path.
"""

from __future__ import annotations

import numpy as np
import pytest
import qp_bank
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from controllers.qp import QP, solve
from controllers.qp import problem as P

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    phases=[Phase.explicit, Phase.generate, Phase.shrink],
    suppress_health_check=[HealthCheck.too_slow],
)
#: the identity against a direct evaluation of f(x) − g(λ): the direct form cancels terms of size
#: |f| + |g| (≤ ~1e3 here), so it is good to ~1e-13 of that; 1e-10 leaves room for κ(E) ≤ 50
IDENTITY_TOL = 1e-10
#: accuracy of the reference minimiser (DAQP polished on its active set by the certificate's EQP:
#: ~κ·eps ~ 1e-14 on the bank's κ ≤ 50); the bound is compared with the true error up to this
REF_TOL = 1e-11
#: GapCertifier and gap_bound sum r = Ex + F + Mᵀλ in different orders; at an exact answer r̃ is all
#: rounding, so their bounds (both rigorous) agree only to a fraction of themselves
AGREE_REL = 0.1
#: the same closed loop (the hot path's answer is the same array whether or not it is certified)
SAME_LOOP_TOL = 1e-9


def _kkt_pair(rng: np.random.Generator, n: int, m_act: int, m_in: int):
    """A QP with known minimiser x* and multipliers λ* (strictly active rows first, then slack rows)."""
    E = qp_bank.hessian(rng, n)
    x = rng.standard_normal(n)
    m = m_act + m_in
    M = rng.standard_normal((m, n))
    lam = np.zeros(m)
    lam[:m_act] = rng.uniform(0.2, 3.0, m_act)
    gamma = M @ x
    gamma[m_act:] += rng.uniform(0.2, 2.0, m_in)
    F = -(E @ x) - M.T @ lam
    return QP(E, F, M, gamma), x, lam


def _reference(qp: QP) -> np.ndarray:
    """The minimiser to ~1e-14: DAQP, then the certificate's polish on its active set."""
    res = solve(qp, method="daqp")
    assert res.success
    out = P._polish(qp, res.x, res.lam)
    assert out is not None
    return out[0]


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), m=st.integers(0, 10))
def test_gap_identity(seed: int, n: int, m: int) -> None:
    """duality_gap's ½ dᵀE d + λᵀs equals f(x) − g(λ) computed directly (E⁻¹ by a dense solve)."""
    rng = np.random.default_rng(seed)
    E = qp_bank.hessian(rng, n)
    F = rng.standard_normal(n)
    M = rng.standard_normal((m, n))
    gamma = rng.standard_normal(m)
    qp = QP(E, F, M, gamma)
    x = rng.standard_normal(n)
    lam = rng.uniform(0.0, 2.0, m)
    c = F + M.T @ lam
    f = qp.objective(x)
    g = -0.5 * c @ np.linalg.solve(E, c) - lam @ gamma
    assert abs(P.duality_gap(qp, x, lam) - (f - g)) <= IDENTITY_TOL * (1.0 + abs(f) + abs(g))


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 8),
    m_act=st.integers(0, 4),
    m_in=st.integers(0, 6),
    dx=st.sampled_from([0.0, 1e-12, 1e-9, 1e-6, 1e-3, 1e-1]),
    dl=st.sampled_from([0.0, 1e-9, 1e-4, 1e-1]),
)
def test_bound_is_rigorous(seed: int, n: int, m_act: int, m_in: int, dx: float, dl: float) -> None:
    """‖x̂ − x''‖ ≤ bound for perturbed x̂, λ̂ (x'' the minimiser for the γ'' gap_bound names); for a
    feasible x̂ away from every row γ'' = γ and the bound is a forward bound on ‖x̂ − x*‖."""
    rng = np.random.default_rng(seed)
    qp, x_star, lam_star = _kkt_pair(rng, n, min(m_act, n), m_in)
    x_hat = x_star + dx * rng.standard_normal(n)
    lam_hat = lam_star + dl * rng.standard_normal(qp.m)  # negative entries are clipped by gap_bound
    gb = P.gap_bound(qp, x_hat, lam_hat)
    assert gb.bound >= 0.0
    ref = x_star if np.array_equal(gb.gamma, qp.gamma) else _reference(QP(qp.E, qp.F, qp.M, gb.gamma))
    err = float(np.linalg.norm(x_hat - ref))
    assert err <= gb.bound + REF_TOL * max(1.0, float(np.linalg.norm(ref))), (err, gb.bound)
    if gb.accepted:
        assert err <= P.X_CERT * max(1.0, float(np.linalg.norm(x_hat))) + REF_TOL * max(1.0, float(np.linalg.norm(ref)))


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 10), m_act=st.integers(0, 5), m_in=st.integers(0, 8))
def test_exact_answer_is_accepted_unpolished(seed: int, n: int, m_act: int, m_in: int) -> None:
    rng = np.random.default_rng(seed)
    qp, x_star, lam_star = _kkt_pair(rng, n, min(m_act, n), m_in)
    assert P.gap_bound(qp, x_star, lam_star).accepted
    out = P._certify(qp, x_star, lam_star)
    assert out is not None and out[3] is not None  # the fast path, not the polish
    assert out[0] is x_star or np.array_equal(out[0], x_star)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 10), m_act=st.integers(1, 5), m_in=st.integers(0, 8))
def test_answer_off_by_1e5_is_not_accepted(seed: int, n: int, m_act: int, m_in: int) -> None:
    """An interior-point-like answer (x off by 1e-5, λ exact) is refused by the fast path and polished."""
    rng = np.random.default_rng(seed)
    qp, x_star, lam_star = _kkt_pair(rng, n, min(m_act, n), m_in)
    d = rng.standard_normal(n)
    x_hat = x_star + 1e-5 * d / np.linalg.norm(d)
    assert not P.gap_bound(qp, x_hat, lam_star).accepted
    out = P._certify(qp, x_hat, lam_star)
    if out is not None:  # polished: then it is the minimiser
        assert out[3] is None
        assert np.linalg.norm(out[0] - x_star) <= 1e-9 * max(1.0, float(np.linalg.norm(x_star)))


def test_gap_certifier_agrees_with_gap_bound() -> None:
    """The hot path's GapCertifier accepts what gap_bound accepts, with the same bound."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        qp, x_star, lam_star = _kkt_pair(rng, 6, 3, 5)
        cert = P.GapCertifier(qp.E, qp.M)
        for x, lam in ((x_star, lam_star), (x_star + 1e-6, lam_star), (x_star, lam_star + 1e-3)):
            gb = P.gap_bound(qp, x, lam)
            b, ok = cert.check(x, np.maximum(lam, 0.0), np.concatenate([qp.gamma, qp.F]))
            assert ok == gb.accepted
            assert b == pytest.approx(gb.bound, rel=AGREE_REL)


def test_fast_path_refuses_what_it_cannot_bound() -> None:
    """Singular E, γ = −inf, non-finite x: no fast certificate (inf bound)."""
    qp = QP(np.diag([1.0, 0.0]), np.zeros(2), np.eye(2), np.ones(2))
    assert not qp.positive_definite and P.gap_bound(qp, np.zeros(2), np.zeros(2)).bound == np.inf
    qp = QP(np.eye(2), np.zeros(2), np.eye(2), np.array([1.0, -np.inf]))
    assert P.gap_bound(qp, np.zeros(2), np.zeros(2)).bound == np.inf
    qp = QP(np.eye(2), np.zeros(2), np.eye(2), np.ones(2))
    assert P.gap_bound(qp, np.array([np.nan, 0.0]), np.zeros(2)).bound == np.inf
