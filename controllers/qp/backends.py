"""qpsolvers backends behind the same :class:`QP` / :class:`QPResult` call.

qpsolvers solves ``min ½xᵀPx + qᵀx s.t. Gx ≤ h`` and returns the primal and the
dual; we map our QP onto it, time the call, and hand the answer to the same certificate
as the in-house methods (:func:`controllers.qp.problem.finish`). Rows of γ
that are +inf are dropped before the call (several backends reject inf).
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.errors import SolverNotFound
from controllers.qp.problem import QP, QPResult, Status, check_options, check_warm_start, finish

__all__ = ["BACKENDS", "available_backends", "make_backend", "valid_options"]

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

#: solver settings accepted by each backend, besides qpsolvers' own ``verbose`` (and ``backend`` for
#: piqp and proxqp). Read from the solver's settings object where it has one (see :func:`valid_options`);
#: these lists are the documented names, used when that introspection is not possible.
_OPTIONS: dict[str, frozenset[str]] = {
    "daqp": frozenset(
        {
            "primal_tol",
            "dual_tol",
            "zero_tol",
            "pivot_tol",
            "progress_tol",
            "cycle_tol",
            "iter_limit",
            "fval_bound",
            "eps_prox",
            "eta_prox",
            "rho_soft",
            "rel_subopt",
            "abs_subopt",
            "sing_tol",
            "refactor_tol",
            "time_limit",
        }
    ),
    "osqp": frozenset(
        {
            "rho",
            "sigma",
            "scaling",
            "adaptive_rho",
            "adaptive_rho_interval",
            "adaptive_rho_tolerance",
            "adaptive_rho_fraction",
            "max_iter",
            "eps_abs",
            "eps_rel",
            "eps_prim_inf",
            "eps_dual_inf",
            "alpha",
            "linsys_solver",
            "delta",
            "polish",
            "polishing",
            "polish_refine_iter",
            "warm_start",
            "warm_starting",
            "scaled_termination",
            "check_termination",
            "check_dualgap",
            "time_limit",
            "allocate_solution",
            "cg_max_iter",
            "cg_tol_reduction",
            "cg_tol_fraction",
            "cg_precond",
            "profiler_level",
            "device",
            "rho_is_vec",
        }
    ),
    "proxqp": frozenset(
        {
            "eps_abs",
            "eps_rel",
            "max_iter",
            "max_iter_in",
            "default_rho",
            "default_mu_eq",
            "default_mu_in",
            "check_duality_gap",
            "eps_duality_gap_abs",
            "eps_duality_gap_rel",
            "eps_primal_inf",
            "eps_dual_inf",
            "initial_guess",
            "compute_preconditioner",
            "preconditioner_max_iter",
            "preconditioner_accuracy",
            "nb_iterative_refinement",
            "primal_infeasibility_solving",
            "compute_timings",
        }
    ),
    "piqp": frozenset(
        {
            "eps_abs",
            "eps_rel",
            "eps_duality_gap_abs",
            "eps_duality_gap_rel",
            "check_duality_gap",
            "eps_primal_inf",
            "eps_dual_inf",
            "max_iter",
            "rho_init",
            "delta_init",
            "tau",
            "preconditioner_iter",
            "preconditioner_scale_cost",
            "reg_lower_limit",
            "iterative_refinement_max_iter",
            "iterative_refinement_eps_abs",
            "iterative_refinement_eps_rel",
            "compute_timings",
        }
    ),
    "quadprog": frozenset(),
    "clarabel": frozenset(
        {
            "max_iter",
            "time_limit",
            "max_step_fraction",
            "tol_gap_abs",
            "tol_gap_rel",
            "tol_feas",
            "tol_infeas_abs",
            "tol_infeas_rel",
            "tol_ktratio",
            "reduced_tol_gap_abs",
            "reduced_tol_gap_rel",
            "reduced_tol_feas",
            "reduced_tol_infeas_abs",
            "reduced_tol_infeas_rel",
            "reduced_tol_ktratio",
            "equilibrate_enable",
            "equilibrate_max_iter",
            "equilibrate_min_scaling",
            "equilibrate_max_scaling",
            "linesearch_backtrack_step",
            "min_switch_step_length",
            "min_terminate_step_length",
            "direct_kkt_solver",
            "direct_solve_method",
            "static_regularization_enable",
            "static_regularization_constant",
            "static_regularization_proportional",
            "dynamic_regularization_enable",
            "dynamic_regularization_eps",
            "dynamic_regularization_delta",
            "iterative_refinement_enable",
            "iterative_refinement_reltol",
            "iterative_refinement_abstol",
            "iterative_refinement_max_iter",
            "iterative_refinement_stop_ratio",
            "presolve_enable",
            "max_threads",
        }
    ),
}


def available_backends() -> list[str]:
    """The wrapped backends that are installed, in :data:`BACKENDS` order."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a hard dependency
        return []
    installed = set(qpsolvers.available_solvers)
    return [name for name in BACKENDS if name in installed]


def _introspect(name: str) -> set[str]:
    """Setting names the installed solver itself exposes (empty when it cannot tell)."""
    try:
        if name == "clarabel":
            import clarabel  # type: ignore[import-untyped]  # clarabel ships no stubs or py.typed

            obj = clarabel.DefaultSettings()
        elif name == "piqp":
            import piqp  # type: ignore[import-untyped]  # piqp ships no stubs or py.typed

            obj = piqp.DenseSolver().settings
        elif name == "proxqp":
            import proxsuite  # type: ignore[import-untyped]  # proxsuite ships no stubs or py.typed

            obj = proxsuite.proxqp.dense.QP(1, 0, 0).settings
        elif name == "daqp":
            import inspect

            import daqp

            skip = {"H", "f", "A", "bupper", "blower", "sense", "break_points", "is_avi", "primal_start", "dual_start"}
            return {p for p in inspect.signature(daqp.solve).parameters if p not in skip}
        else:
            return set()
    except Exception:
        return set()
    return {a for a in dir(obj) if not a.startswith("_") and not callable(getattr(obj, a))}


@functools.cache  # one introspection per backend name (the installed solvers do not change)
def valid_options(name: str) -> frozenset[str]:
    """The option names ``solve(qp, method=name, **options)`` accepts for backend ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`BACKENDS`.

    Returns
    -------
    frozenset of str
        The solver's settings (introspected, else :data:`_OPTIONS`) plus ``verbose``.
    """
    extra = {"verbose"} | ({"backend"} if name in ("piqp", "proxqp") else set())
    return frozenset(_introspect(name) | _OPTIONS.get(name, frozenset()) | extra)


def _default_options(name: str) -> dict[str, Any]:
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


#: two rows are the same half-space direction when their unit normals agree to this (a row scaled by 2 differs from
#: the original by rounding, ~1e-16)
_PARALLEL_TOL = 1e-12


def _not_parallel_duplicate(M: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """Rows to keep, shape (m,) bool: of rows that are positive multiples of each other, only the tightest.

    quadprog (Goldfarb–Idnani) assumes linearly independent active rows and loops forever, in C and beyond Ctrl-C,
    on a row repeated exactly (measured: a QP with one row, repeated, scaled by 2 and loosened, hangs quadprog
    0.1.13 and 0.1.14). Dropping the looser copies of a direction gives the same feasible set and optimum; the
    dropped rows get λ = 0, so the certificate of the full problem still holds.
    """
    m = M.shape[0]
    keep = np.ones(m, dtype=bool)
    if m < 2:
        return keep
    norms = np.linalg.norm(M, axis=1)
    live = np.flatnonzero((norms > 0) & np.isfinite(gamma))
    if live.size < 2:
        return keep
    U = M[live] / norms[live, None]
    b = gamma[live] / norms[live]
    # cos θ ≥ 1 − 1e-12 pre-selects (it admits angles up to 1.4e-6 rad); the unit normals themselves must agree
    # to _PARALLEL_TOL, so only rows that are the same direction up to rounding are merged
    near = U @ U.T >= 1.0 - _PARALLEL_TOL
    for a in range(live.size):
        if not keep[live[a]]:
            continue
        cand = np.flatnonzero(near[a])
        group = cand[np.max(np.abs(U[cand] - U[a]), axis=1) <= _PARALLEL_TOL]
        if group.size > 1:
            tight = group[np.argmin(b[group])]  # the first of the tightest: argmin takes the lowest index
            keep[live[group]] = False
            keep[live[tight]] = True
    return keep


def make_backend(name: str) -> Callable[..., QPResult]:
    """A solve function ``f(qp, warm_start=None, **options) -> QPResult`` for backend ``name``.

    The backend's answer is never taken on trust: a "found" solution goes through
    :func:`~controllers.qp.problem.certify` (polished on its active set and checked), anything else
    through the phase-1 LP (infeasible or a numerical error).
    """
    if name not in BACKENDS:
        raise SolverNotFound(f"unknown qpsolvers backend {name!r}; wrapped: {sorted(BACKENDS)}")

    def solve(qp: QP, warm_start: QPResult | np.ndarray | None = None, **options: Any) -> QPResult:
        import qpsolvers

        if name not in qpsolvers.available_solvers:
            raise SolverNotFound(
                f"QP backend {name!r} is not installed; install it with `pip install {BACKENDS[name]}` "
                f"(or `pip install auvsim[qp]`). Installed backends: {available_backends()}"
            )
        check_options(name, options, valid_options(name))
        warm_start = check_warm_start(qp, warm_start, name)
        t0 = time.perf_counter()
        keep = np.isfinite(qp.gamma)
        if name == "quadprog":
            keep &= _not_parallel_duplicate(qp.M, qp.gamma)
        G = qp.M[keep]
        h = qp.gamma[keep]
        opts = _default_options(name)
        opts.update(options)
        initvals = warm_start.x if isinstance(warm_start, QPResult) else warm_start
        P = qp.E
        if name in _SPARSE:
            import scipy.sparse as sp

            P = sp.csc_matrix(qp.E)
            if G.shape[0]:
                G = sp.csc_matrix(G)
        problem = qpsolvers.Problem(P, qp.F, G if G.shape[0] else None, h if G.shape[0] else None)
        lam = np.zeros(qp.m)
        try:
            with warnings.catch_warnings():
                # qpsolvers re-announces the solver's own status ("OSQP exited with status 'primal infeasible'",
                # "Clarabel.rs terminated with status AlmostSolved", "QP is unconstrained: solving with LSQR"):
                # the answer's status and certificate below say it, so the warning is noise in every log
                warnings.filterwarnings("ignore", category=UserWarning, module=r"qpsolvers\.")
                sol = qpsolvers.solve_problem(problem, solver=name, initvals=initvals, **opts)
        except Exception:
            return finish(qp, qp.fallback_x(), lam, Status.NUMERICAL_ERROR, 0, t0, name)
        iters = int(getattr(sol, "extras", {}).get("iter", 0) or 0)
        if sol.x is None or not np.all(np.isfinite(sol.x)):
            return finish(qp, qp.fallback_x(), lam, Status.NUMERICAL_ERROR, iters, t0, name)
        x = np.asarray(sol.x, dtype=float)
        if sol.z is not None and G.shape[0]:
            lam[keep] = np.maximum(np.asarray(sol.z, dtype=float), 0.0)
        found = bool(getattr(sol, "found", True))
        return finish(qp, x, lam, Status.OPTIMAL if found else Status.NUMERICAL_ERROR, iters, t0, name)

    solve.__name__ = f"solve_{name}"
    solve.__doc__ = f"Solve a QP with qpsolvers' {name!r} backend (answer certified, options checked)."
    return solve
