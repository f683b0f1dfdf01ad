"""Quadratic programming for the constrained controllers (thesis chapter 3).

One front door, :func:`solve`, over the in-house methods of chapter 3 and the
qpsolvers backends::

    from controllers.qp import QP, solve
    res = solve(QP(E, F, M, gamma), method="daqp")
    res.x, res.lam, res.status, res.iterations, res.solve_time

and its stateful form for a controller, built once with E and M (factorisations, warm start, the DAQP
fast path; :class:`QPSolver`)::

    solver = QPSolver(E, M, method="daqp")
    res = solver.solve(F, gamma)          # every sample
    solver.observers.append(lambda qp, res: ...)   # sees every QP it solves

An unknown method raises :class:`~controllers.errors.SolverNotFound` listing
the available ones; an unknown option or a malformed warm start raises
:class:`~controllers.errors.ProblemError` naming it. Every "optimal" answer,
whichever method produced it, has passed :func:`~controllers.qp.problem.certify`.
"""

from __future__ import annotations

from controllers.errors import ProblemError, QPError, SolverNotFound
from controllers.qp.problem import QP, QPResult, Status, kkt_residuals
from controllers.qp.solver import (
    DEFAULT_METHOD,
    IN_HOUSE,
    Observer,
    QPSolver,
    available_methods,
    method_options,
    solve,
)

__all__ = [
    "DEFAULT_METHOD",
    "IN_HOUSE",
    "QP",
    "Observer",
    "ProblemError",
    "QPError",
    "QPResult",
    "QPSolver",
    "SolverNotFound",
    "Status",
    "available_methods",
    "kkt_residuals",
    "method_options",
    "solve",
]
