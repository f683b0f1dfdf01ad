"""The one QP seam: the method registry, the stateless :func:`solve` and the stateful :class:`QPSolver`.

A controller builds one :class:`QPSolver` with its Hessian E and constraint matrix M of (3.6) and calls
``solver.solve(F, gamma)`` every sample. The solver keeps what depends only on (E, M) — the checks and
Cholesky factor of E, the active-set method's factorisation, DAQP's workspace arrays and the fast
certificate's constants — and the warm start. Every answer called ``"optimal"`` has passed the one
certificate of :mod:`controllers.qp.problem` (:func:`~controllers.qp.problem.finish`, or on the DAQP
fast path :class:`~controllers.qp.problem.GapCertifier`, which accepts exactly what the fast stage of
:func:`~controllers.qp.problem.certify` accepts; what it refuses goes to ``finish``).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from controllers.errors import ProblemError, SolverNotFound
from controllers.qp.backends import BACKENDS, available_backends, make_backend, valid_options
from controllers.qp.problem import (
    QP,
    GapCertifier,
    QPResult,
    Status,
    check_options,
    check_warm_start,
    checked_hessian,
    kkt_residuals,
)

__all__ = [
    "DEFAULT_METHOD",
    "IN_HOUSE",
    "Observer",
    "QPSolver",
    "available_methods",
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

#: DAQP's +inf for the absent lower bounds
_DAQP_INF = 1e30

#: what :attr:`QPSolver.observers` are called with after every solve: the QP and its result
Observer = Callable[[QP, QPResult], None]


def available_methods() -> list[str]:
    """Every method name :func:`solve` accepts on this machine."""
    return list(IN_HOUSE) + available_backends()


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
    fn = resolve(method)
    if method in IN_HOUSE:
        return frozenset(
            p.name for p in inspect.signature(fn).parameters.values() if p.kind == inspect.Parameter.KEYWORD_ONLY
        )
    return valid_options("daqp" if method == "daqp_qpsolvers" else method)


def _daqp_native(qp: QP, warm_start: QPResult | np.ndarray | None = None, **options: Any) -> QPResult:
    # DAQP through its own API (≈ 2× faster than through qpsolvers; same solver, same answers)
    from controllers.qp.daqp_native import solve as daqp_solve

    res = daqp_solve(qp, warm_start=warm_start, **options)
    res.method = "daqp"
    return res


@functools.cache  # one lookup per method name (the installed solvers do not change during a run)
def resolve(method: str) -> Callable[..., QPResult]:
    """The function ``f(qp, warm_start=None, **options) -> QPResult`` of ``method``.

    Raises
    ------
    SolverNotFound
        Unknown or uninstalled method (the message lists the available ones).
    """
    if method in IN_HOUSE:
        mod, attr = IN_HOUSE[method].split(":")
        fn: Callable[..., QPResult] = getattr(importlib.import_module(mod), attr)
        return fn
    if method == "daqp" and "daqp" in available_backends():
        return _daqp_native
    if method == "daqp_qpsolvers":
        return make_backend("daqp")
    if method in BACKENDS:
        return make_backend(method)
    missing = [f"{b} (pip install {pkg})" for b, pkg in BACKENDS.items() if b not in available_backends()]
    hint = f"; not installed: {', '.join(missing)}" if missing else ""
    raise SolverNotFound(f"unknown QP method {method!r}; available: {available_methods()}{hint}")


def _unconstrained(qp: QP, method: str, warm_start: object) -> QPResult:
    """The answer of a QP without rows: −E⁻¹F (every method agrees on it)."""
    check_warm_start(qp, warm_start, method, size="m" if method == "hildreth" else "n")
    t0 = time.perf_counter()
    x = qp.unconstrained()
    lam = np.zeros(0)
    return QPResult(x, lam, Status.OPTIMAL, 0, time.perf_counter() - t0, method, 0.0, *kkt_residuals(qp, x, lam)[1:])


def solve(
    qp: QP, method: str = DEFAULT_METHOD, warm_start: QPResult | np.ndarray | None = None, **options: Any
) -> QPResult:
    """Solve ``qp`` with ``method`` (stateless: nothing is kept between calls).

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
    fn = resolve(method)
    if options:
        check_options(method, options, method_options(method))
    if qp.m == 0:
        return _unconstrained(qp, method, warm_start)
    return fn(qp, warm_start=warm_start, **options)


class QPSolver:
    """The QPs ½ηᵀEη + ηᵀF s.t. Mη ≤ γ (3.6) of one controller: E and M fixed, F and γ per solve.

    Parameters
    ----------
    E : array_like, shape (n, n)
        Hessian, symmetric positive semidefinite (checked once, as :class:`~controllers.qp.QP` checks it).
    M : array_like, shape (m, n), optional
        Constraint matrix (``None``: no rows).
    method : str, keyword-only
        A name of :func:`available_methods`.
    options : dict, optional, keyword-only
        Method options (checked once).
    warm_start : bool, keyword-only
        Start each solve from the previous one's answer (DAQP's working set, the active set, the
        multipliers). Off, every solve is a cold start, as the stateless :func:`solve`.

    Attributes
    ----------
    observers : list of callable
        Each is called as ``fn(qp, result)`` after every :meth:`solve` (e.g. a benchmark's
        ``solver.observers.append(lambda qp, res: captured.append(qp))``).

    Raises
    ------
    SolverNotFound, ProblemError
        As :func:`solve` (unknown method or option, malformed E or M).

    Notes
    -----
    With ``method="daqp"`` and no options, a solve on the constructor's E and M first calls DAQP's
    own API on arrays kept between solves, warm-started from the previous working set, and accepts
    its "optimal" (exit flag 1, or 2: optimal with soft constraints, which no row here is) only when
    :class:`~controllers.qp.problem.GapCertifier` certifies it; otherwise, and for every other method,
    the QP goes through the method and :func:`~controllers.qp.problem.finish` (certified, polished or
    refused), warm-started from the last answer of that path that was optimal.
    """

    def __init__(
        self,
        E: npt.ArrayLike,
        M: npt.ArrayLike | None = None,
        *,
        method: str = DEFAULT_METHOD,
        options: dict[str, Any] | None = None,
        warm_start: bool = True,
    ) -> None:
        self.method = method
        self.options = dict(options or {})
        self._fn = resolve(method)
        if self.options:
            check_options(method, self.options, method_options(method))
        self.warm_start = bool(warm_start)
        self.observers: list[Observer] = []
        self._E, self._info = checked_hessian(E)
        self._M = self._as_M(M)
        self._warm: QPResult | None = None
        self._factor: Any = None  # active_set.Factor of (E, M)
        self._cert: GapCertifier | None = None
        self._cert_EM: tuple[np.ndarray, np.ndarray] | None = None
        self._daqp: Any = None
        if method == "daqp" and not self.options and self._M.shape[0] > 0 and self._info.chol is not None:
            try:
                import daqp
            except ImportError:  # pragma: no cover - daqp is a dependency
                daqp = None
            if daqp is not None:
                m = self._M.shape[0]
                self._daqp = daqp
                self._blower = np.full(m, -_DAQP_INF)
                self._sense = np.zeros(m, dtype=np.intc)
                self._mask = np.zeros(m, dtype=bool)
                self._cert = GapCertifier(self._E, self._M, hessian=(self._E, self._info))
                self._cert_EM = (self._E, self._M)
                self._shape_F, self._shape_g = (self._E.shape[0],), (m,)

    def _as_M(self, M: npt.ArrayLike | None) -> np.ndarray:
        n = self._E.shape[0]
        Ma = np.zeros((0, n)) if M is None else np.asarray(M, dtype=float)
        if Ma.size == 0:
            Ma = np.zeros((0, n))
        if Ma.ndim != 2 or Ma.shape[1] != n:
            raise ProblemError(f"QPSolver: M must have shape (m, {n}), got {Ma.shape}")
        if not np.isfinite(Ma).all():
            raise ProblemError("QPSolver: M has non-finite entries")
        return np.ascontiguousarray(Ma)

    @property
    def E(self) -> np.ndarray:
        """The Hessian of the last solve, shape (n, n)."""
        return self._E

    @property
    def M(self) -> np.ndarray:
        """The constraint matrix of the last solve, shape (m, n)."""
        return self._M

    def reset(self) -> None:
        """Forget the warm start (the next solve is a cold start)."""
        self._warm = None
        if self._daqp is not None:
            self._sense[:] = 0

    def solve(
        self, F: npt.ArrayLike, gamma: npt.ArrayLike, *, M: npt.ArrayLike | None = None, E: npt.ArrayLike | None = None
    ) -> QPResult:
        """Solve the QP with linear term F and right-hand side γ.

        Parameters
        ----------
        F : array_like, shape (n,)
        gamma : array_like, shape (m,)
            +inf marks an absent row.
        M : array_like, shape (m', n), optional, keyword-only
            A new constraint matrix, kept for the next solves (for controllers whose rows change per
            solve); E's factorisation is kept. The DAQP fast path stays on the constructor's M.
        E : array_like, shape (n, n), optional, keyword-only
            A new Hessian (checked and factorised again, kept for the next solves).

        Returns
        -------
        QPResult
            As :func:`solve`.
        """
        if E is not None and E is not self._E and not np.array_equal(E, self._E):
            self._E, self._info = checked_hessian(E)
            self._factor = None
        if M is not None and M is not self._M and not np.array_equal(M, self._M):
            M = self._as_M(M)
            if M.shape != self._M.shape:
                self._warm = None
            self._M = M
            self._factor = None
        Fa = F if type(F) is np.ndarray and F.dtype == np.float64 else np.asarray(F, dtype=float)
        ga = gamma if type(gamma) is np.ndarray and gamma.dtype == np.float64 else np.asarray(gamma, dtype=float)
        res: QPResult | None = None
        qp: QP | None = None
        cEM = self._cert_EM
        if (
            cEM is not None
            and cEM[0] is self._E
            and cEM[1] is self._M
            and Fa.shape == self._shape_F
            and ga.shape == self._shape_g
            and math.isfinite(ga.dot(ga))
        ):  # a non-finite γ (a row switched off by +inf, an empty one by −inf) cannot be certified there (the
            # certificate's inf − inf would be NaN, with numpy's warning): it takes the general path. γᵀγ is
            # finite exactly when every entry is, short of an overflow (|γᵢ| > 1e154), which also goes there;
            # ndarray.dot costs a third of np.isfinite(γ).all()
            res = self._daqp_fast(Fa, ga)
        if res is None:
            qp = QP.on(self._E, self._info, Fa, self._M, ga)
            res = self._general(qp)
        if self.observers:
            if qp is None:
                qp = QP.on(self._E, self._info, Fa, self._M, ga)
            for fn in self.observers:
                fn(qp, res)
        return res

    def _daqp_fast(self, F: np.ndarray, gamma: np.ndarray) -> QPResult | None:
        """DAQP's own API on the kept arrays, its optimum certified by :class:`GapCertifier`; None when
        DAQP does not claim optimal or the claim is not certified (the general path then decides)."""
        assert self._cert is not None
        if not self.warm_start:
            self._sense[:] = 0
        t0 = time.perf_counter()
        x, _f, flag, info = self._daqp.solve(self._E, F, self._M, gamma, self._blower, self._sense)
        if flag not in (1, 2):  # 1 optimal, 2 optimal with soft constraints: both are claims to certify
            self._sense[:] = 0
            return None
        lam_raw = info["lam"]
        lam = np.maximum(lam_raw, 0.0)
        _, certified = self._cert.check(x, lam, gamma, F)
        dt = time.perf_counter() - t0
        if not certified:
            self._sense[:] = 0
            return None
        # warm start: this working set (a bool mask copied into DAQP's int sense costs half of one
        # not_equal straight into it, which casts through a buffer)
        np.copyto(self._sense, np.not_equal(lam_raw, 0.0, out=self._mask))
        pr, du, co = self._cert.residuals  # upper bounds of the KKT residuals (see GapCertifier)
        return QPResult(x, lam, Status.OPTIMAL, int(info["iterations"]), dt, "daqp", pr, du, co, lam_raw.nonzero()[0])

    def _general(self, qp: QP) -> QPResult:
        """The method on the QP, through :func:`~controllers.qp.problem.finish`, warm-started."""
        warm = self._warm if self.warm_start else None
        if qp.m == 0:
            res = _unconstrained(qp, self.method, warm)
        elif self.method == "active_set":
            from controllers.qp import active_set

            if self._factor is None:
                self._factor = active_set.Factor(qp)
            res = active_set.solve_factored(qp, self._factor, warm, **self.options)
        else:
            res = self._fn(qp, warm_start=warm, **self.options)
        self._warm = res if res.status == Status.OPTIMAL else None
        return res
