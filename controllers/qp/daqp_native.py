"""DAQP through its own Python API, bypassing qpsolvers: the ``"daqp"`` method of :func:`controllers.qp.solve`.

``daqp.solve(H, f, A, bupper, blower, sense)`` is DAQP's dual active-set solver
called directly: no ``qpsolvers.Problem`` construction, no dense unpacking, no
``Solution`` object, and the previous working set can be passed as a warm start
(``sense = 1`` marks a constraint as initially active). Rows with γ = +inf are
dropped; the lower bounds are DAQP's −∞ (−1e30).

Exit flags (DAQP docs): 1 optimal, 2 optimal with soft constraints (a soft row's slack
above the primal tolerance; no row is soft here), −1 primal infeasible, −2 cycling,
−3 unbounded, −4 iteration limit, −5 nonconvex, −6 overdetermined initial active set.
Flags 1 and 2 are both claims of optimality: :func:`~controllers.qp.problem.finish`
certifies them (or polishes, or refuses), as on the fast path of
:class:`~controllers.qp.QPSolver`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from controllers.errors import SolverNotFound
from controllers.qp.problem import QP, QPResult, Status, check_options, check_warm_start, finish

__all__ = ["solve"]

METHOD = "daqp_native"

_DAQP_INF = 1e30


def solve(qp: QP, warm_start: QPResult | np.ndarray | None = None, **options: Any) -> QPResult:
    """Solve ``qp`` with DAQP's native API.

    Parameters
    ----------
    qp : QP
        ½xᵀEx + xᵀF subject to Mx ≤ γ.
    warm_start : QPResult or ndarray of shape (n,), optional
        A QPResult's ``active`` rows start as DAQP's working set; an array is passed as
        ``primal_start``.
    **options
        DAQP settings (``primal_tol``, ``dual_tol``, ``iter_limit``, ...).

    Returns
    -------
    QPResult
    """
    try:
        import daqp
    except ImportError:  # pragma: no cover - daqp is a hard dependency
        raise SolverNotFound("daqp_native needs the daqp package: `pip install daqp`") from None
    from controllers.qp.backends import valid_options

    check_options(METHOD, options, valid_options("daqp"))
    warm_start = check_warm_start(qp, warm_start, METHOD)
    t0 = time.perf_counter()
    m = qp.m
    lam_full = np.zeros(m)
    none = np.zeros(0, dtype=int)
    gamma = qp.gamma
    if np.any(gamma == -np.inf):
        return _result(qp, qp.fallback_x(), lam_full, Status.INFEASIBLE, 0, t0, none)
    finite = gamma < np.inf
    all_rows = bool(finite.all())
    keep = None if all_rows else np.flatnonzero(finite)
    A = qp.M if all_rows else qp.M[keep]
    bu = gamma if all_rows else gamma[keep]
    mk = A.shape[0]
    bl = np.full(mk, -_DAQP_INF)
    sense = np.zeros(mk, dtype=np.intc)
    kwargs = dict(options)
    if isinstance(warm_start, QPResult):
        act = np.asarray(warm_start.active, dtype=int)
        if act.size:
            if all_rows:
                act = act[(act >= 0) & (act < m)]
                sense[act] = 1
            else:
                pos = np.full(m, -1)
                pos[keep] = np.arange(mk)
                act = act[(act >= 0) & (act < m)]
                p = pos[act]
                sense[p[p >= 0]] = 1
    elif warm_start is not None:
        kwargs["primal_start"] = warm_start
    x, _fval, exitflag, info = daqp.solve(qp.E, qp.F, A, bu, bl, sense, **kwargs)
    it = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
    x = np.asarray(x, dtype=float)
    if exitflag in (1, 2):
        status = Status.OPTIMAL
    elif exitflag == -1:
        status = Status.INFEASIBLE
    elif exitflag == -4:
        status = Status.MAX_ITERATIONS
    else:
        status = Status.NUMERICAL_ERROR
    if status != Status.OPTIMAL or not np.all(np.isfinite(x)):
        return _result(qp, x, lam_full, status, it, t0, none)
    lam = np.maximum(np.asarray(info["lam"], dtype=float), 0.0)
    if all_rows:
        lam_full = lam
        active = np.flatnonzero(lam > 0.0)
    else:
        assert keep is not None
        lam_full[keep] = lam
        active = keep[lam > 0.0]
    return _result(qp, x, lam_full, status, it, t0, active)


def _result(qp: QP, x: np.ndarray, lam: np.ndarray, status: Status, it: int, t0: float, active: np.ndarray) -> QPResult:
    return finish(qp, x, lam, status, it, t0, METHOD, active)
