"""Every QP method (in-house and qpsolvers backends) against a shared problem bank.

What a method may answer:
- ``optimal``: then the KKT residuals are ≤ KKT_TOL and x equals the reference backend's
  (or the constructed solution, where the bank knows it): ‖x − x_ref‖₂ ≤ X_TOL·max(1, ‖x_ref‖₂);
- on a feasible problem, Hildreth and the r-algorithm may instead say ``max_iterations``
  (or ``numerical_error``), and so may the third-party qpsolvers backends (an honest failure:
  their "found" did not pass the certificate), never a false optimum; that they still solve
  most problems is checked separately (test_backends_mostly_certified);
- on an infeasible problem every method must say ``infeasible``, with a finite x.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import qp_bank
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from controllers.errors import ProblemError
from controllers.qp import QP, QPResult, Status, available_methods, daqp_native, kkt_residuals, shor, solve
from controllers.qp.backends import BACKENDS

#: the issue's bound on the KKT residuals of a claimed optimum (bank data are O(1..10))
KKT_TOL = 1e-6
#: agreement in x with the reference (or the constructed x*). Small KKT residuals alone do not
#: give it: with a weakly active row x can be off by ~√(complementarity / λ_min(E)), λ_min ≥ 0.5 here
X_TOL = 1e-6
#: methods allowed to report non-convergence on a feasible problem: the slow in-house ones (the issue:
#: "hard cases") and the third-party backends whose answer the certificate may refuse (DAQP, the
#: default, is held to converging)
MAY_NOT_CONVERGE = {"hildreth", "shor"} | (set(BACKENDS) - {"daqp"})
#: share of a fixed bank sample each backend must answer with a certified optimum (an honest failure is
#: allowed, but a backend that always failed would pass the contract vacuously)
MIN_CERTIFIED = 0.9
#: honest failures (not a false optimum) of a backend on a kind of problem it is known not to handle
ALLOWED_FAILURES = {
    ("quadprog", "degenerate"): "Goldfarb–Idnani needs linearly independent active rows (LICQ)",
}
IN_HOUSE = ["hildreth", "active_set", "pdip", "shor"]
#: every method solve() offers on this machine (in-house and installed backends) and DAQP's native API:
#: all of them are held to the same contract, with no expected failures
METHODS = [*available_methods(), "daqp_native"]

#: reference backends, in order (the bank's known x* is used instead where it exists)
REFERENCES = [name for name in ("quadprog", "daqp") if name in available_methods()]

#: derandomised and without an example database or patch files, so runs are repeatable and leave no files
SETTINGS = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    database=None,
    phases=[Phase.explicit, Phase.generate, Phase.shrink],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def run(method: str, qp: QP, warm_start: QPResult | None = None, **options) -> QPResult:
    if method == "daqp_native":
        return daqp_native.solve(qp, warm_start=warm_start, **options)
    return solve(qp, method=method, warm_start=warm_start, **options)


def check(method: str, item: qp_bank.BankQP, res: QPResult) -> None:
    """The contract of the module docstring."""
    qp = item.qp
    assert res.x.shape == (qp.n,)
    assert res.lam.shape == (qp.m,)
    assert np.all(np.isfinite(res.x)), f"{method}: NaN/inf in x"
    if not item.feasible:
        assert res.status == Status.INFEASIBLE, f"{method} on {item.kind}: {res.status}, expected infeasible"
        return
    if res.status != Status.OPTIMAL:
        if (method, item.kind) in ALLOWED_FAILURES:
            assert res.status != Status.INFEASIBLE
            return
        assert method in MAY_NOT_CONVERGE, f"{method} on {item.kind}: status {res.status}"
        assert res.status in (Status.MAX_ITERATIONS, Status.NUMERICAL_ERROR), res.status
        return
    pr, du, co = kkt_residuals(qp, res.x, res.lam)
    assert max(pr, du, co) <= KKT_TOL, f"{method} on {item.kind}: KKT residuals {pr:.1e} {du:.1e} {co:.1e}"
    x_ref, name = (item.x_star, "x*") if item.x_star is not None else (reference(qp).x, "x_ref")
    err = float(np.linalg.norm(res.x - x_ref))
    bound = X_TOL * max(1.0, float(np.linalg.norm(x_ref)))
    assert err <= bound, f"{method} on {item.kind}: claimed optimal with ‖x − {name}‖ = {err:.1e} > {bound:.1e}"


def reference(qp: QP) -> QPResult:
    """The first reference backend that solves ``qp`` (quadprog fails when LICQ fails)."""
    for name in REFERENCES:
        ref = run(name, qp)
        if ref.status == Status.OPTIMAL:
            return ref
    raise AssertionError(f"no reference backend ({REFERENCES}) solved the problem")


seeds = st.integers(0, 2**32 - 1)
sizes_n = st.integers(1, 8)
sizes_m = st.integers(1, 14)


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=seeds, n=sizes_n, m=sizes_m, active=st.booleans())
def test_random(method: str, seed: int, n: int, m: int, active: bool) -> None:
    item = qp_bank.random_qp(np.random.default_rng(seed), n, m, active)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=seeds, n=st.integers(2, 6), extra=st.integers(0, 4), weak=st.integers(0, 3), inactive=st.integers(0, 6))
def test_known_solution_and_degenerate(method: str, seed: int, n: int, extra: int, weak: int, inactive: int) -> None:
    """x* built first; up to n + 4 strictly active and 3 weakly active rows (LICQ fails)."""
    rng = np.random.default_rng(seed)
    m_active = int(rng.integers(1, n + 1)) if extra == 0 else n + extra
    # more strictly active rows than variables cannot all carry λ > 0 generically; they still pass
    # through x*, so the extras are weakly active
    m_act = min(m_active, n)
    item = qp_bank.kkt_built(rng, n, m_act, weak + (m_active - m_act), inactive)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=seeds, n=st.integers(1, 6), m=st.integers(1, 6))
def test_redundant(method: str, seed: int, n: int, m: int) -> None:
    item = qp_bank.redundant(np.random.default_rng(seed), n, m)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=seeds, n=st.integers(1, 6), m=st.integers(0, 6))
def test_equality_like(method: str, seed: int, n: int, m: int) -> None:
    item = qp_bank.equality_like(np.random.default_rng(seed), n, m)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=seeds, n=st.integers(1, 6), m=st.integers(1, 8))
def test_infeasible(method: str, seed: int, n: int, m: int) -> None:
    item = qp_bank.infeasible(np.random.default_rng(seed), n, m)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
def test_contradictory_bounds(method: str) -> None:
    item = qp_bank.contradictory_bounds(np.random.default_rng(3), 3)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=seeds, n=st.integers(1, 6), m=st.integers(2, 8))
def test_infinite_rows(method: str, seed: int, n: int, m: int) -> None:
    item = qp_bank.with_infinite_rows(np.random.default_rng(seed), n, m)
    check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("infeasible", [False, True])
def test_zero_rows(method: str, infeasible: bool) -> None:
    for seed in range(3):
        item = qp_bank.with_zero_rows(np.random.default_rng(seed), 4, 5, infeasible)
        check(method, item, run(method, item.qp))


@pytest.mark.parametrize("method", METHODS)
def test_unconstrained(method: str) -> None:
    rng = np.random.default_rng(7)
    E = qp_bank.hessian(rng, 4)
    F = rng.standard_normal(4)
    x_star = -np.linalg.solve(E, F)
    for qp in (QP(E, F), QP(E, F, np.ones((3, 4)), np.full(3, np.inf))):
        item = qp_bank.BankQP(qp, "unconstrained", x_star=x_star)
        check(method, item, run(method, qp))


@pytest.mark.parametrize("method", [m for m in METHODS if m not in ("hildreth", "shor")])
def test_backends_mostly_certified(method: str) -> None:
    """Honest failures are allowed, but each method certifies most of a fixed mixed sample."""
    items = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        items += [
            qp_bank.random_qp(rng, 5, 8, True),
            qp_bank.kkt_built(rng, 4, 2, 1, 3),
            qp_bank.with_infinite_rows(rng, 4, 6),
        ]
    ok = sum(run(method, it.qp).status == Status.OPTIMAL for it in items)
    assert ok >= MIN_CERTIFIED * len(items), f"{method}: {ok}/{len(items)} certified optima"


@pytest.mark.parametrize("method", IN_HOUSE)
def test_in_house_direct_call_without_rows(method: str) -> None:
    """The modules themselves (not only the front door) accept m = 0."""
    import importlib

    mod = importlib.import_module(f"controllers.qp.{method}")
    E = np.diag([1.0, 2.0])
    res = mod.solve(QP(E, np.array([1.0, 1.0])))
    assert res.status == Status.OPTIMAL and res.method == method
    assert np.allclose(res.x, [-1.0, -0.5], atol=1e-12)


@pytest.mark.parametrize("method", IN_HOUSE)
def test_singular_hessian_is_a_problem_error(method: str) -> None:
    """PSD but singular E: the QP is accepted, the in-house methods say they need it definite."""
    qp = QP(np.diag([1.0, 0.0]), np.zeros(2), np.eye(2), np.ones(2))
    with pytest.raises(ProblemError, match=f"singular.*{method} needs a positive definite E"):
        solve(qp, method=method)


@pytest.mark.parametrize("method", ["hildreth", "shor"])
def test_unfinished_is_never_optimal(method: str) -> None:
    """With the iteration budget cut to almost nothing the slow methods must say so."""
    item = qp_bank.kkt_built(np.random.default_rng(11), 6, 5, 3, 4)
    opts = {"max_sweeps": 1} if method == "hildreth" else {"max_iter": 3, "polish": False}
    res = run(method, item.qp, **opts)
    check(method, item, res)
    assert res.status != Status.OPTIMAL


def test_result_fields_in_house() -> None:
    item = qp_bank.random_qp(np.random.default_rng(5), 5, 7, active=True)
    for method in IN_HOUSE:
        res = solve(item.qp, method=method)
        assert res.method == method
        assert res.solve_time > 0.0
        assert res.active.dtype.kind == "i"
        if res.success:
            assert np.all(res.lam >= 0.0)
            inactive = np.setdiff1d(np.arange(item.qp.m), res.active)
            assert np.all(res.lam[inactive] <= 1e-9)


# --- warm starts -------------------------------------------------------------------------------------------


def test_active_set_warm_start_same_qp() -> None:
    for seed in range(20):
        item = qp_bank.random_qp(np.random.default_rng(seed), 6, 10, active=True)
        cold = solve(item.qp, method="active_set")
        warm = solve(item.qp, method="active_set", warm_start=cold)
        assert cold.success and warm.success
        assert np.max(np.abs(warm.x - cold.x)) <= 1e-10
        assert warm.iterations <= cold.iterations
        assert warm.iterations <= 1


def test_active_set_warm_start_mpc_sequence() -> None:
    """A slowly drifting F and γ with fixed E, M (what CMPC produces every sample)."""
    rng = np.random.default_rng(42)
    base = qp_bank.random_qp(rng, 6, 12, active=True).qp
    prev = None
    cold_total = warm_total = 0
    for k in range(40):
        F = base.F + 0.3 * np.sin(0.2 * k + np.arange(6))
        gamma = base.gamma + 0.1 * np.cos(0.15 * k + np.arange(12))
        qp = QP(base.E, F, base.M, gamma)
        cold = solve(qp, method="active_set")
        warm = solve(qp, method="active_set", warm_start=prev)
        assert cold.success and warm.success
        assert np.max(np.abs(warm.x - cold.x)) <= 1e-9
        cold_total += cold.iterations
        warm_total += warm.iterations
        prev = warm
    assert warm_total <= cold_total


@pytest.mark.parametrize("method", ["hildreth", "pdip", "shor", "daqp_native"])
def test_warm_start_same_answer(method: str) -> None:
    item = qp_bank.random_qp(np.random.default_rng(8), 5, 9, active=True)
    cold = run(method, item.qp)
    warm = run(method, item.qp, warm_start=cold)
    if cold.success:
        assert warm.success
        assert np.max(np.abs(warm.x - cold.x)) <= X_TOL


def test_warm_start_array_shape_is_checked() -> None:
    item = qp_bank.random_qp(np.random.default_rng(1), 3, 4, active=True)
    for method in ("active_set", "pdip", "shor"):
        with pytest.raises(ProblemError, match="shape"):
            solve(item.qp, method=method, warm_start=np.zeros(5))


# --- the generic r-algorithm ---------------------------------------------------------------------------


def test_r_algorithm_nonsmooth() -> None:
    """min |x₀| + 2|x₁ − 1| + ½‖x‖² + max(x₂, −x₂/2): minimiser (0, 1, 0)."""

    def fg(x: np.ndarray) -> tuple[float, np.ndarray]:
        g = x.copy()
        g[0] += np.sign(x[0])
        g[1] += 2.0 * np.sign(x[1] - 1.0)
        g[2] += 1.0 if x[2] >= -x[2] / 2 else -0.5
        return abs(x[0]) + 2 * abs(x[1] - 1) + 0.5 * float(x @ x) + max(x[2], -x[2] / 2), g

    out = shor.r_algorithm(fg, np.array([3.0, -2.0, 1.5]), alpha=3.0)
    assert out.converged, out.message
    assert np.max(np.abs(out.x - [0.0, 1.0, 0.0])) <= 1e-6


def test_r_algorithm_rejects_bad_alpha() -> None:
    with pytest.raises(ProblemError, match="alpha"):
        shor.r_algorithm(lambda x: (float(x @ x), 2 * x), np.ones(2), alpha=1.0)


#: a hang is the failure to catch: the solve runs in a child process, killed after this many seconds (it takes
#: 0.1 s when it works)
HANG_TIMEOUT_S = 60.0


@pytest.mark.skipif("quadprog" not in available_methods(), reason="quadprog is an optional backend ([qp] extra)")
def test_quadprog_does_not_hang_on_repeated_rows() -> None:
    """quadprog loops forever on an exactly repeated row (the bank's ``redundant`` kind drew one: a single row,
    repeated, scaled by 2 and loosened by 0.5); the backend keeps only the tightest row of each direction."""
    import subprocess
    import sys

    here = str(Path(__file__).resolve().parent)
    code = (
        f"import sys; sys.path.insert(0, {here!r})\n"
        "import numpy as np, qp_bank\n"
        "from controllers.qp import solve\n"
        "qp = qp_bank.quadprog_cycle().qp\n"
        "r = solve(qp, method='quadprog'); ref = solve(qp, method='daqp')\n"
        "print(r.status, float(np.max(np.abs(r.x - ref.x))), r.lam.tolist())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_TIMEOUT_S)
    status, err, lam = out.stdout.split(" ", 2)
    assert out.returncode == 0 and status == "optimal", out.stderr
    assert float(err) <= X_TOL
    assert sum(v > 0 for v in eval(lam)) == 1  # one copy carries the multiplier, the others λ = 0


def test_only_rows_of_one_direction_are_merged_for_quadprog() -> None:
    """Exact positive multiples merge to the tightest; a row 1e-8 rad away, or the opposite direction, stays."""
    from controllers.qp.backends import _not_parallel_duplicate

    a = np.array([1.0, 2.0, -0.5])
    tilt = a + 1e-8 * np.array([0.0, 0.5, 2.0])
    M = np.vstack([a, 2.0 * a, a, tilt, -a])
    g = np.array([1.0, 1.0, 0.7, 0.7, 1.0])  # 2a·x ≤ 1 is the tightest of the three copies
    assert _not_parallel_duplicate(M, g).tolist() == [False, True, False, True, True]


#: the textbook methods on degenerate vertices: seeds 3, 16 and 58 cycled the active set (max_iterations at
#: 650 working-set changes) and seeds 5 and 67 (of 1000 + seed) stopped PDIP with numerical_error before
VERTEX_SEEDS = (3, 16, 58, 1005, 1067)


@pytest.mark.parametrize("method", ["active_set", "pdip"])
@pytest.mark.parametrize("seed", sorted({*VERTEX_SEEDS, *range(20)}))
def test_textbook_methods_terminate_on_a_degenerate_vertex(method: str, seed: int) -> None:
    bank = qp_bank.degenerate_vertex(np.random.default_rng(seed), 15, 40)
    ref = solve(bank.qp, method="daqp")
    res = solve(bank.qp, method=method)
    assert ref.status == Status.OPTIMAL
    assert res.status == Status.OPTIMAL, f"{method} on seed {seed}: {res.status} after {res.iterations}"
    assert np.linalg.norm(res.x - ref.x) <= X_TOL * max(1.0, float(np.linalg.norm(ref.x)))
