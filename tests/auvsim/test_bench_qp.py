"""``auvsim bench qp``'s per-QP timing (:func:`auvsim.bench.qp.bench_methods`): what it counts, not how fast."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.bench.qp import bench_methods
from controllers.errors import ProblemError, SolverNotFound
from controllers.qp import QP, solve

#: the bound on the KKT residuals of a claimed optimum (as tests/controllers/test_qp_methods.py)
KKT_TOL = 1e-6


def _qp(seed: int, n: int = 6, m: int = 8) -> QP:
    """A strictly convex QP whose unconstrained optimum violates row 0 (so a constraint is active)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    E = A @ A.T + n * np.eye(n)
    F = 3.0 * rng.standard_normal(n)
    M = rng.standard_normal((m, n))
    x_unc = -np.linalg.solve(E, F)
    x_in = x_unc - 2.0 * M[0] / float(M[0] @ M[0])
    gamma = M @ x_in + rng.uniform(0.0, 1.0, m)
    gamma[0] = float(M[0] @ x_unc) - 1.0
    return QP(E, F, M, gamma)


def test_bench_methods_rows() -> None:
    qps = [_qp(s) for s in range(3)]
    rows = bench_methods(qps, ["active_set", "daqp"], repeats=2)
    assert [r["method"] for r in rows] == ["active_set", "daqp"]
    for r in rows:
        assert r["n_qps"] == 3 and r["failures"] == 0 and r["statuses"] == {"optimal": 3}
        assert r["median_us"] > 0 and r["p99_us"] >= r["median_us"]
        assert r["max_kkt"] <= KKT_TOL
        # the iterations reported are the solver's own on these QPs (row 0 is active: at least one)
        its = [solve(q, method=r["method"]).iterations for q in qps]
        assert r["mean_iterations"] == pytest.approx(np.mean(its)) and r["mean_iterations"] >= 1


def test_bench_methods_counts_a_failure() -> None:
    infeasible = QP(np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]))
    (row,) = bench_methods([_qp(0), infeasible], ["daqp"], repeats=1)
    assert row["failures"] == 1 and row["statuses"].get("optimal") == 1 and sum(row["statuses"].values()) == 2


def test_bench_methods_refuses_bad_input() -> None:
    with pytest.raises(ProblemError, match="repeats"):
        bench_methods([_qp(0)], ["daqp"], repeats=0)
    with pytest.raises(SolverNotFound, match="no_such_method"):
        bench_methods([_qp(0)], ["no_such_method"])
