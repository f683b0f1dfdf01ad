"""The front door's contract on options and warm starts, for every method and installed backend.

- an unknown option is a ProblemError naming it and listing the valid ones (never a TypeError from
  deep inside a solver, never silently ignored);
- a malformed warm start (wrong type, wrong shape, NaN) is a ProblemError naming ``warm_start``;
- every "optimal" answer is certified: see tests/controllers/test_qp_methods.py for the bank.
"""

from __future__ import annotations

import numpy as np
import pytest
import qp_bank

from controllers.errors import ProblemError
from controllers.qp import QP, QPResult, Status, available_methods, daqp_native, method_options, solve
from controllers.qp.problem import certify

METHODS = [*available_methods(), "daqp_native"]
#: one valid option per method, with a harmless value, to show valid names pass
VALID = {
    "hildreth": {"max_sweeps": 200},
    "active_set": {"max_iter": 500},
    "pdip": {"tol": 1e-9},
    "shor": {"alpha": 2.5},
    "daqp": {"iter_limit": 1000},
    "daqp_native": {"iter_limit": 1000},
    "piqp": {"max_iter": 300},
    "osqp": {"max_iter": 200000},
    "proxqp": {"max_iter": 20000},
    "quadprog": {"verbose": False},
    "clarabel": {"max_iter": 300},
}


def _qp():
    return qp_bank.random_qp(np.random.default_rng(2), 4, 6, active=True).qp


def _run(method: str, qp, **kw):
    if method == "daqp_native":
        return daqp_native.solve(qp, **kw)
    return solve(qp, method=method, **kw)


@pytest.mark.parametrize("method", METHODS)
def test_unknown_option_is_named(method: str) -> None:
    with pytest.raises(ProblemError, match=r"unknown option 'no_such_option'.*valid options") as exc:
        _run(method, _qp(), no_such_option=1)
    if method != "quadprog" and method != "daqp_native":
        some = sorted(method_options(method))[0]
        assert some in str(exc.value)


@pytest.mark.parametrize("method", METHODS)
def test_valid_option_is_accepted(method: str) -> None:
    res = _run(method, _qp(), **VALID[method])
    assert res.status in set(Status)


def test_unknown_option_without_rows() -> None:
    """m = 0 takes the closed form, but the options are still checked."""
    with pytest.raises(ProblemError, match="bogus"):
        solve(QP(np.eye(2), np.ones(2)), method="daqp", bogus=True)


def _bad_warm_starts(qp) -> list:
    n, m = qp.n, qp.m
    good = solve(qp, method="daqp")
    return [
        "abc",
        {"x": np.zeros(n)},
        3.0,
        np.zeros(n + m + 3),
        np.zeros((n, 1)) if n > 1 else np.zeros((2, 2)),
        np.full(n, np.nan),
        np.full(m, np.nan),
        QPResult(np.zeros(n + 1), np.zeros(m), Status.OPTIMAL),
        QPResult(np.zeros(n), np.zeros(m + 2), Status.OPTIMAL),
        QPResult(np.full(n, np.nan), np.zeros(m), Status.OPTIMAL),
        QPResult(good.x, good.lam, Status.OPTIMAL, active=np.array([m + 5])),
        QPResult(good.x, good.lam, Status.OPTIMAL, active=np.array([0.5])),
    ]


@pytest.mark.parametrize("method", METHODS)
def test_malformed_warm_start_is_named(method: str) -> None:
    qp = _qp()
    for ws in _bad_warm_starts(qp):
        with pytest.raises(ProblemError, match="warm_start"):
            _run(method, qp, warm_start=ws)


@pytest.mark.parametrize("method", METHODS)
def test_good_warm_start_is_accepted(method: str) -> None:
    qp = _qp()
    cold = _run(method, qp)
    warm = _run(method, qp, warm_start=cold)
    if cold.status == Status.OPTIMAL:
        assert warm.status == Status.OPTIMAL
    arr = np.zeros(qp.m) if method == "hildreth" else cold.x
    _run(method, qp, warm_start=arr)


def test_certify_refuses_a_wrong_point() -> None:
    """The certificate polishes a near answer and refuses a far one (whatever multipliers come with it)."""
    item = qp_bank.kkt_built(np.random.default_rng(5), 4, 2, 1, 3)
    qp, x_star = item.qp, item.x_star
    near = certify(qp, x_star + 1e-7, np.zeros(qp.m))
    assert near is not None and np.linalg.norm(near[0] - x_star) <= 1e-9 * max(1.0, np.linalg.norm(x_star))
    far = certify(qp, x_star + 0.5, np.zeros(qp.m))
    assert far is None or np.linalg.norm(far[0] - x_star) <= 1e-9 * max(1.0, np.linalg.norm(x_star))
