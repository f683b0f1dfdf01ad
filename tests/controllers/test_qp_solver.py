"""controllers.qp.QPSolver, the stateful QP seam, against the stateless controllers.qp.solve.

- on the QP bank the solver's answer is the stateless one, for every method;
- warm-starting (a sequence of QPs with the same E and M, as a controller solves them) changes the
  answer by no more than the method contract, and never the status;
- the observer hook sees every QP the solver solves, with its data;
- DAQP's exit flag 2 (optimal with soft constraints) is a claim like flag 1: certified when right,
  refused when not, on the fast path and through daqp_native alike;
- no module of controllers.qp keeps module-level containers that grow with the problems solved.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

import numpy as np
import pytest
import qp_bank

import controllers.qp
from controllers.errors import ProblemError, SolverNotFound
from controllers.qp import QP, QPResult, QPSolver, Status, available_methods, daqp_native, solve

#: every method the solver offers on this machine
METHODS = available_methods()
#: the method contract of test_qp_methods (‖x − x_ref‖₂ ≤ X_TOL·max(1, ‖x_ref‖₂))
X_TOL = 1e-6
#: the same method on the same QP from the same (cold) start runs the same arithmetic
SAME = 1e-12
#: iteration budgets large enough for the slow methods to converge from a cold start too (with Wang's 38
#: sweeps a warm-started Hildreth converges where the cold one runs out: a better answer, not the same)
CONVERGE = {"hildreth": {"max_sweeps": 5000}}
#: Hildreth's stopping rule (no multiplier moved by more than tol in a sweep) can stop a run, cold or
#: warm, on a plateau before its KKT/gap acceptance test passes: it then says numerical_error (as
#: controllers.qp.solve does from that start). An honest failure, never a false optimum; those steps are
#: counted, and most steps must agree.
PLATEAU = {"hildreth"}


def _bank(seed: int = 3) -> list[qp_bank.BankQP]:
    rng = np.random.default_rng(seed)
    return [
        qp_bank.random_qp(rng, 5, 8, active=True),
        qp_bank.random_qp(rng, 6, 4, active=False),
        qp_bank.kkt_built(rng, 6, 3, 1, 4),
        qp_bank.redundant(rng, 4, 6),
        qp_bank.with_infinite_rows(rng, 5, 6),
        qp_bank.with_zero_rows(rng, 5, 6),
        qp_bank.infeasible(rng, 4, 6),
    ]


def _assert_same(a: QPResult, b: QPResult, tol: float, what: str) -> None:
    assert a.status == b.status, f"{what}: {a.status} != {b.status}"
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=tol * max(1.0, float(np.linalg.norm(b.x))), err_msg=what)


@pytest.mark.parametrize("method", METHODS)
def test_solver_equals_stateless_solve_on_the_bank(method: str) -> None:
    for item in _bank():
        qp = item.qp
        ref = solve(qp, method=method)
        got = QPSolver(qp.E, qp.M, method=method).solve(qp.F, qp.gamma)
        _assert_same(got, ref, SAME, f"{method} on {item.kind}")
        assert got.lam.shape == (qp.m,) and got.method == ref.method


@pytest.mark.parametrize("method", METHODS)
def test_warm_start_changes_nothing_in_the_answer(method: str) -> None:
    """A controller's sequence: E and M fixed, F and γ drifting; warm answers are the cold ones."""
    rng = np.random.default_rng(21)
    n, m = 6, 5
    E = qp_bank.hessian(rng, n)
    M = rng.standard_normal((m, n))
    F0, g0 = rng.standard_normal(n), np.abs(rng.standard_normal(m)) * 0.3
    opts = CONVERGE.get(method, {})
    warm = QPSolver(E, M, method=method, options=opts)
    plateaus = 0
    for k in range(12):
        F = F0 + 0.4 * np.sin(0.5 * k) * np.ones(n) + 3.0 * np.cos(0.3 * k) * F0
        g = g0 + 0.05 * k
        cold = solve(QP(E, F, M, g), method=method, **opts)
        got = warm.solve(F, g)
        if method in PLATEAU and Status.NUMERICAL_ERROR in (got.status, cold.status):
            plateaus += 1
            continue
        assert cold.status == Status.OPTIMAL, (method, k, cold.status)
        _assert_same(got, cold, X_TOL, f"{method} at step {k}")
    assert plateaus <= 4, f"{method}: {plateaus} of 12 solves stopped on a plateau"


def test_observers_see_every_solve() -> None:
    rng = np.random.default_rng(4)
    item = qp_bank.random_qp(rng, 5, 7, active=True)
    qp = item.qp
    seen: list[tuple[QP, QPResult]] = []
    solver = QPSolver(qp.E, qp.M)
    solver.observers.append(lambda q, r: seen.append((q, r)))
    results = []
    for k in range(5):
        F = qp.F * (1.0 + 0.1 * k)
        results.append(solver.solve(F, qp.gamma))
    # a changed M (a controller whose rows change per solve) and a QP without rows are seen too
    results.append(solver.solve(qp.F, qp.gamma[:3], M=qp.M[:3]))
    assert len(seen) == len(results) == 6
    for k, (q, r) in enumerate(seen):
        assert r is results[k]
        np.testing.assert_array_equal(q.E, solver.E)
    np.testing.assert_array_equal(seen[2][0].F, qp.F * 1.2)
    assert seen[-1][0].m == 3
    _assert_same(seen[-1][1], solve(QP(qp.E, qp.F, qp.M[:3], qp.gamma[:3])), X_TOL, "changed M")


def test_changed_E_is_checked_and_used() -> None:
    """Taylor NMPC: E changes between solves; the solver re-checks and re-factorises it."""
    rng = np.random.default_rng(8)
    a = qp_bank.random_qp(rng, 4, 5, active=True).qp
    E2 = qp_bank.hessian(rng, 4)
    solver = QPSolver(a.E, a.M, method="active_set")
    solver.solve(a.F, a.gamma)
    _assert_same(solver.solve(a.F, a.gamma, E=E2), solve(QP(E2, a.F, a.M, a.gamma), "active_set"), X_TOL, "E2")
    with pytest.raises(ProblemError, match="semidefinite"):
        solver.solve(a.F, a.gamma, E=-np.eye(4))


def test_solver_checks_method_and_options_once() -> None:
    E, M = np.eye(2), np.eye(2)
    with pytest.raises(SolverNotFound, match="unknown QP method"):
        QPSolver(E, M, method="nope")
    with pytest.raises(ProblemError, match="unknown option 'bogus'"):
        QPSolver(E, M, method="hildreth", options={"bogus": 1})
    with pytest.raises(ProblemError, match="M must have shape"):
        QPSolver(E, np.ones((2, 3)))


def _flag2(monkeypatch: pytest.MonkeyPatch, shift: float = 0.0) -> None:
    """Make daqp.solve report exit flag 2 for its own answer (x shifted by ``shift``)."""
    import daqp

    orig = daqp.solve

    def solve2(*args: Any, **kwargs: Any) -> Any:
        x, f, flag, info = orig(*args, **kwargs)
        assert flag == 1
        return np.asarray(x) + shift, f, 2, info

    monkeypatch.setattr(daqp, "solve", solve2)


@pytest.mark.parametrize("path", ["fast", "daqp_native"])
def test_daqp_flag_2_is_certified_like_flag_1(monkeypatch: pytest.MonkeyPatch, path: str) -> None:
    item = qp_bank.kkt_built(np.random.default_rng(12), 6, 3, 1, 4)
    qp = item.qp
    ref = solve(qp, method="daqp")
    assert ref.status == Status.OPTIMAL
    _flag2(monkeypatch)
    got = QPSolver(qp.E, qp.M).solve(qp.F, qp.gamma) if path == "fast" else daqp_native.solve(qp)
    assert got.status == Status.OPTIMAL
    np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=SAME)


def test_daqp_flag_2_with_a_wrong_answer_is_not_optimal(monkeypatch: pytest.MonkeyPatch) -> None:
    """Flag 2 with x off the optimum by 1e-3: neither path calls it optimal on DAQP's word (the general
    path's polish may still find the true optimum; then it is that one)."""
    item = qp_bank.kkt_built(np.random.default_rng(12), 6, 3, 1, 4)
    qp = item.qp
    ref = solve(qp, method="daqp")
    _flag2(monkeypatch, shift=1e-3)
    for got in (QPSolver(qp.E, qp.M).solve(qp.F, qp.gamma), daqp_native.solve(qp)):
        if got.status == Status.OPTIMAL:
            np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-9)
        assert np.max(np.abs(got.x - (ref.x + 1e-3))) > 1e-4 or got.status != Status.OPTIMAL


def _containers(mod: object) -> dict[str, int]:
    """Sizes of the module-level mutable containers of ``mod``."""
    out = {}
    for name, val in vars(mod).items():
        if isinstance(val, dict | list | set) and not name.startswith("__"):
            out[name] = len(val)
    return out


def _qp_modules() -> list[Any]:
    mods = [controllers.qp]
    for info in pkgutil.iter_modules(controllers.qp.__path__):
        mods.append(importlib.import_module(f"controllers.qp.{info.name}"))
    return mods


def test_no_module_level_state_keyed_on_arrays() -> None:
    """Module-level containers of controllers.qp hold names only and do not grow with the QPs solved."""
    mods = _qp_modules()
    for mod in mods:
        for name, val in vars(mod).items():
            if name.startswith("__"):
                continue
            if isinstance(val, dict):
                assert all(isinstance(k, str) for k in val), f"{mod.__name__}.{name} has non-string keys"
            if isinstance(val, list | set):
                assert all(isinstance(k, str) for k in val), f"{mod.__name__}.{name} holds non-strings"
    before = {mod.__name__: _containers(mod) for mod in mods}
    rng = np.random.default_rng(30)
    for k in range(4):
        qp = qp_bank.random_qp(rng, 4 + k, 6, active=True).qp
        for method in METHODS:
            solve(qp, method=method)
            QPSolver(qp.E, qp.M, method=method).solve(qp.F, qp.gamma)
    after = {mod.__name__: _containers(mod) for mod in mods}
    assert after == before


@pytest.mark.parametrize("method", METHODS)
def test_a_qp_without_variables_is_solved_by_every_method(method: str) -> None:
    """QP(0×0, []) is optimal at x = [] (LAPACK refuses the empty solve, so the library must not call it)."""
    for res in (
        solve(QP(np.zeros((0, 0)), np.zeros(0)), method=method),
        QPSolver(np.zeros((0, 0)), method=method).solve(np.zeros(0), np.zeros(0)),
    ):
        assert res.status == Status.OPTIMAL
        assert res.x.shape == (0,) and res.lam.shape == (0,)
