"""qpsolvers backends behind the same :class:`QP` / :class:`QPResult` call.

qpsolvers solves ``min ½xᵀPx + qᵀx s.t. Gx ≤ h`` and returns the primal and the
dual; we map our QP onto it, time the call and classify the outcome. Rows of γ
that are +inf are dropped before the call (several backends reject inf).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from controllers.errors import SolverNotFound
from controllers.qp.problem import QP, QPResult, Status, kkt_residuals

__all__ = ["BACKENDS", "available_backends", "make_backend"]

#: qpsolvers names wrapped here, with the pip package that provides each.
BACKENDS: dict[str, str] = {
    "daqp": "daqp",
    "piqp": "piqp",
    "osqp": "osqp",
    "proxqp": "proxsuite",
    "quadprog": "quadprog",
    "clarabel": "clarabel",
}

#: backends that want scipy.sparse matrices (they warn and convert otherwise)
_SPARSE = {"osqp", "clarabel"}

#: residual above which a backend's "found" answer is not called optimal
_ACCEPT_TOL = 1e-6


def available_backends() -> list[str]:
    """The wrapped backends that are installed, in :data:`BACKENDS` order."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a hard dependency
        return []
    installed = set(qpsolvers.available_solvers)
    return [name for name in BACKENDS if name in installed]


def _default_options(name: str) -> dict:
    if name == "osqp":
        from importlib.metadata import version

        polish = "polishing" if int(version("osqp").split(".")[0]) >= 1 else "polish"  # renamed in osqp 1.0
        return {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 100000, polish: True, "verbose": False}
    if name == "proxqp":
        return {"eps_abs": 1e-9, "eps_rel": 0.0}
    if name == "clarabel":
        return {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
    if name == "piqp":
        return {"eps_abs": 1e-10, "eps_rel": 1e-10}
    return {}


def make_backend(name: str) -> Callable[..., QPResult]:
    """A solve function ``f(qp, warm_start=None, **options) -> QPResult`` for backend ``name``."""
    if name not in BACKENDS:
        raise SolverNotFound(f"unknown qpsolvers backend {name!r}; wrapped: {sorted(BACKENDS)}")

    def solve(qp: QP, warm_start: QPResult | np.ndarray | None = None, **options) -> QPResult:
        import qpsolvers

        if name not in qpsolvers.available_solvers:
            raise SolverNotFound(
                f"QP backend {name!r} is not installed; install it with `pip install {BACKENDS[name]}` "
                f"(or `pip install auvsim[qp]`). Installed backends: {available_backends()}"
            )
        keep = np.isfinite(qp.gamma)
        G = qp.M[keep]
        h = qp.gamma[keep]
        opts = _default_options(name)
        opts.update(options)
        initvals = None
        if isinstance(warm_start, QPResult):
            initvals = warm_start.x
        elif warm_start is not None:
            initvals = np.asarray(warm_start, dtype=float)
        P = qp.E
        if name in _SPARSE:
            import scipy.sparse as sp

            P = sp.csc_matrix(qp.E)
            if G.shape[0]:
                G = sp.csc_matrix(G)
        problem = qpsolvers.Problem(P, qp.F, G if G.shape[0] else None, h if G.shape[0] else None)
        t0 = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(problem, solver=name, initvals=initvals, **opts)
        except Exception:  # backends raise many kinds of errors; report, never propagate NaN
            return _failed(qp, name, time.perf_counter() - t0)
        elapsed = time.perf_counter() - t0
        if sol.x is None or not np.all(np.isfinite(sol.x)):
            status = Status.INFEASIBLE if _is_infeasible(qp) else Status.NUMERICAL_ERROR
            res = _failed(qp, name, elapsed)
            res.status = status
            return res
        x = np.asarray(sol.x, dtype=float)
        lam = np.zeros(qp.m)
        if sol.z is not None and G.shape[0]:
            lam[keep] = np.maximum(np.asarray(sol.z, dtype=float), 0.0)
        pr, du, co = kkt_residuals(qp, x, lam)
        scale = 1.0 + float(np.max(np.abs(qp.gamma[keep]), initial=0.0))
        # dual and complementarity scaled by the size of the gradient terms: a backend's "solved"
        # is not taken on trust (proxqp, piqp and clarabel claim optimal with x off by 1e-5 at times)
        gscale = 1.0 + float(np.max(np.abs(qp.F))) + float(np.max(np.abs(qp.E @ x)))
        if pr > _ACCEPT_TOL * scale:
            status = Status.INFEASIBLE if _is_infeasible(qp) else Status.NUMERICAL_ERROR
        elif du > _ACCEPT_TOL * gscale or co > _ACCEPT_TOL * gscale * scale:
            status = Status.NUMERICAL_ERROR
        else:
            status = Status.OPTIMAL
        active = np.flatnonzero(lam > 1e-12)
        return QPResult(x, lam, status, getattr(sol, "extras", {}).get("iter", 0) or 0, elapsed, name, pr, du, co,
                        active)

    solve.__name__ = f"solve_{name}"
    solve.__doc__ = f"Solve a QP with qpsolvers' {name!r} backend."
    return solve


def _failed(qp: QP, name: str, elapsed: float) -> QPResult:
    x0 = qp.unconstrained()
    return QPResult(x=np.where(np.isfinite(x0), x0, 0.0), lam=np.zeros(qp.m), status=Status.NUMERICAL_ERROR,
                    solve_time=elapsed, method=name)


def _is_infeasible(qp: QP) -> bool:
    """Phase-1 LP on the finite rows: is {x : Mx ≤ γ} empty? (HiGHS, independent of the QP backend)."""
    from controllers.qp.active_set import is_infeasible

    keep = np.isfinite(qp.gamma)
    G, h = qp.M[keep], qp.gamma[keep]
    if G.shape[0] == 0:
        return False
    return is_infeasible(G, h, 1.0 + float(np.max(np.abs(h))))
