"""Quadratic programming for the constrained controllers (thesis chapter 3).

One front door, :func:`solve`, over the in-house methods of chapter 3 and the
qpsolvers backends::

    from controllers.qp import QP, solve
    res = solve(QP(E, F, M, gamma), method="daqp")
    res.x, res.lam, res.status, res.iterations, res.solve_time

An unknown method raises :class:`~controllers.errors.SolverNotFound` listing
the available ones; an unknown option or a malformed warm start raises
:class:`~controllers.errors.ProblemError` naming it. Every "optimal" answer,
whichever method produced it, has passed :func:`~controllers.qp.problem.certify`.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable

import numpy as np

from controllers.errors import ProblemError, QPError, SolverNotFound
from controllers.qp.backends import BACKENDS, available_backends, make_backend, valid_options
from controllers.qp.problem import QP, QPResult, Status, check_options, check_warm_start, kkt_residuals

__all__ = [
    "DEFAULT_METHOD",
    "IN_HOUSE",
    "QP",
    "ProblemError",
    "QPError",
    "QPResult",
    "SolverNotFound",
    "Status",
    "available_methods",
    "kkt_residuals",
    "method_options",
    "solve",
]

#: in-house methods of chapter 3: name -> "module:function"
IN_HOUSE: dict[str, str] = {
    "hildreth": "controllers.qp.hildreth:solve",
    "active_set": "controllers.qp.active_set:solve",
    "pdip": "controllers.qp.pdip:solve",
    "shor": "controllers.qp.shor:solve",
}

#: the CMPC default (see README, "Choosing the QP method")
DEFAULT_METHOD = "daqp"

_cache: dict[str, Callable[..., QPResult]] = {}


def _in_house_available() -> list[str]:
    out = []
    for name, target in IN_HOUSE.items():
        mod = target.split(":")[0]
        if importlib.util.find_spec(mod) is not None:
            out.append(name)
    return out


def available_methods() -> list[str]:
    """Every method name :func:`solve` accepts on this machine."""
    return _in_house_available() + available_backends()


def method_options(method: str) -> frozenset[str]:
    """The option names ``solve(qp, method=method, **options)`` accepts.

    Parameters
    ----------
    method : str
        A name from :func:`available_methods` (or ``"daqp_qpsolvers"``).

    Returns
    -------
    frozenset of str
        The keyword-only parameters of an in-house method, or the backend's solver settings.
    """
    fn = _resolve(method)
    if method in IN_HOUSE:
        return frozenset(
            p.name for p in inspect.signature(fn).parameters.values() if p.kind == inspect.Parameter.KEYWORD_ONLY
        )
    return valid_options("daqp" if method == "daqp_qpsolvers" else method)


def _resolve(method: str) -> Callable[..., QPResult]:
    fn = _cache.get(method)
    if fn is not None:
        return fn
    if method in IN_HOUSE and method in _in_house_available():
        mod, attr = IN_HOUSE[method].split(":")
        fn = getattr(importlib.import_module(mod), attr)
    elif method == "daqp" and "daqp" in available_backends():
        # DAQP through its own API (≈ 2× faster than through qpsolvers; same solver, same answers)
        from controllers.qp.daqp_native import solve as daqp_solve

        def fn(qp, warm_start=None, **options):
            res = daqp_solve(qp, warm_start=warm_start, **options)
            res.method = "daqp"
            return res
    elif method == "daqp_qpsolvers":
        fn = make_backend("daqp")
    elif method in BACKENDS:
        fn = make_backend(method)
    else:
        missing = [f"{b} (pip install {pkg})" for b, pkg in BACKENDS.items() if b not in available_backends()]
        hint = f"; not installed: {', '.join(missing)}" if missing else ""
        raise SolverNotFound(f"unknown QP method {method!r}; available: {available_methods()}{hint}")
    _cache[method] = fn
    return fn


def solve(qp: QP, method: str = DEFAULT_METHOD, warm_start: QPResult | np.ndarray | None = None, **options) -> QPResult:
    """Solve ``qp`` with ``method``.

    Parameters
    ----------
    qp : QP
        ½xᵀEx + xᵀF subject to Mx ≤ γ.
    method : str
        ``"hildreth"``, ``"active_set"``, ``"pdip"``, ``"shor"`` or a qpsolvers backend
        (``"daqp"``, ``"piqp"``, ``"osqp"``, ``"proxqp"``, ``"quadprog"``, ``"clarabel"``).
    warm_start : QPResult or ndarray, optional
        The previous sample's result (active set / duals) or a primal guess.
    **options
        Passed to the method (tolerances, iteration limits); :func:`method_options` lists the valid
        names.

    Returns
    -------
    QPResult
        Always with a finite ``x``; check ``status`` before trusting it.

    Raises
    ------
    SolverNotFound
        Unknown or uninstalled method.
    ProblemError
        ``qp`` is not a QP, an option is unknown, the warm start is malformed, or the method needs a
        positive definite E and E is singular.
    """
    if not isinstance(qp, QP):
        raise ProblemError(f"solve() expects a controllers.qp.QP, got {type(qp).__name__}")
    fn = _resolve(method)
    if options:
        check_options(method, options, method_options(method))
    if qp.m == 0:
        check_warm_start(qp, warm_start, method, size="m" if method == "hildreth" else "n")
        import time

        t0 = time.perf_counter()
        x = qp.unconstrained()
        return QPResult(
            x,
            np.zeros(0),
            Status.OPTIMAL,
            0,
            time.perf_counter() - t0,
            method,
            0.0,
            *kkt_residuals(qp, x, np.zeros(0))[1:],
        )
    return fn(qp, warm_start=warm_start, **options)
