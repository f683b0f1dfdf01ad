"""The QP the controllers solve and the result every method returns.

The problem is (3.6) of the thesis::

    minimise   ½ ηᵀ E η + ηᵀ F
    subject to M η ≤ γ

with E symmetric positive definite (E = 2Ω, Ω ⊇ R̄ > 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from controllers.errors import ProblemError

__all__ = ["QP", "QPResult", "Status", "finish", "kkt_residuals"]


class Status(StrEnum):
    """Outcome of a QP solve; compares equal to its string value."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    NUMERICAL_ERROR = "numerical_error"


@dataclass(frozen=True)
class QP:
    """A strictly convex inequality-constrained QP.

    Parameters
    ----------
    E : array_like, shape (n, n)
        Hessian, symmetric positive definite.
    F : array_like, shape (n,)
        Linear term.
    M : array_like, shape (m, n), optional
        Constraint matrix; ``None`` or zero rows for an unconstrained problem.
    gamma : array_like, shape (m,), optional
        Constraint right-hand side.
    """

    E: np.ndarray
    F: np.ndarray
    M: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    gamma: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        E = np.asarray(self.E, dtype=float)
        F = np.asarray(self.F, dtype=float).reshape(-1)
        if E.ndim != 2 or E.shape[0] != E.shape[1]:
            raise ProblemError(f"QP: E must be a square matrix, got shape {E.shape}")
        n = E.shape[0]
        if F.shape != (n,):
            raise ProblemError(f"QP: F must have shape ({n},) to match E {E.shape}, got {F.shape}")
        M = np.asarray(self.M if self.M is not None else np.zeros((0, n)), dtype=float)
        gamma = np.asarray(self.gamma if self.gamma is not None else np.zeros(0), dtype=float).reshape(-1)
        if M.size == 0:
            M = np.zeros((0, n))
        if M.ndim != 2 or M.shape[1] != n:
            raise ProblemError(f"QP: M must have shape (m, {n}), got {M.shape}")
        if gamma.shape != (M.shape[0],):
            raise ProblemError(f"QP: gamma must have shape ({M.shape[0]},) to match M {M.shape}, got {gamma.shape}")
        for name, a in (("E", E), ("F", F), ("M", M)):
            if not np.all(np.isfinite(a)):
                raise ProblemError(f"QP: {name} has non-finite entries")
        if np.any(np.isnan(gamma)):
            raise ProblemError("QP: gamma has NaN entries (use +inf for an absent upper limit)")
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "M", M)
        object.__setattr__(self, "gamma", gamma)

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return self.E.shape[0]

    @property
    def m(self) -> int:
        """Number of inequality constraints."""
        return self.M.shape[0]

    def objective(self, x: np.ndarray) -> float:
        """½ xᵀEx + xᵀF."""
        return float(0.5 * x @ self.E @ x + x @ self.F)

    def unconstrained(self) -> np.ndarray:
        """The unconstrained minimiser −E⁻¹F."""
        return -np.linalg.solve(self.E, self.F)


@dataclass
class QPResult:
    """What every QP method returns.

    Attributes
    ----------
    x : ndarray, shape (n,)
        The solution (or the best iterate when ``status`` is not optimal); always finite.
    lam : ndarray, shape (m,)
        Multipliers of ``M x ≤ γ`` (≥ 0).
    status : Status
        ``"optimal"``, ``"infeasible"``, ``"max_iterations"`` or ``"numerical_error"``.
    iterations : int
        Iterations (sweeps, active-set changes, Newton steps) the method took.
    solve_time : float
        Wall time of the solve, seconds.
    method : str
        The method that produced it.
    primal_residual, dual_residual, complementarity : float
        KKT residuals at (x, lam): max(Mx − γ)₊, ‖Ex + F + Mᵀλ‖∞, max|λᵢ (Mx − γ)ᵢ|.
    active : ndarray of int
        Indices of the constraints the method treats as active (used to warm start).
    """

    x: np.ndarray
    lam: np.ndarray
    status: Status
    iterations: int = 0
    solve_time: float = 0.0
    method: str = ""
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    complementarity: float = float("nan")
    active: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def success(self) -> bool:
        """True when ``status`` is optimal."""
        return self.status == Status.OPTIMAL


def kkt_residuals(qp: QP, x: np.ndarray, lam: np.ndarray) -> tuple[float, float, float]:
    """KKT residuals of (x, λ) for ``qp``.

    Returns
    -------
    primal, dual, complementarity : float
        max(Mx − γ)₊ (0 when unconstrained), ‖Ex + F + Mᵀλ‖∞ and max|λᵢ·(Mx − γ)ᵢ| over
        finite rows; a negative multiplier counts into ``dual`` as its magnitude.
    """
    x = np.asarray(x, dtype=float)
    lam = np.asarray(lam, dtype=float)
    grad = qp.E @ x + qp.F
    if qp.m == 0:
        return 0.0, float(np.abs(grad).max()) if grad.size else 0.0, 0.0
    slack = qp.M @ x - qp.gamma
    if np.isfinite(qp.gamma).all():  # the usual case: no masking
        primal = max(float(slack.max()), 0.0)
        comp = float(np.abs(lam * slack).max())
    else:
        finite = np.isfinite(slack)
        primal = float(np.max(np.maximum(slack[finite], 0.0), initial=0.0))
        comp = float(np.max(np.abs(lam[finite] * slack[finite]), initial=0.0))
    dual = max(float(np.abs(grad + qp.M.T @ lam).max()), -float(lam.min()))
    return primal, dual, comp


def finish(qp: QP, x: np.ndarray, lam: np.ndarray, status: Status, iterations: int, t0: float, method: str,
           active: np.ndarray | None = None, accept_tol: float | None = None) -> QPResult:
    """The common end of every in-house method: a finite x, KKT residuals, and no unearned "optimal".

    Parameters
    ----------
    x, lam : ndarray, shapes (n,), (m,)
        The method's answer; a non-finite x becomes the unconstrained optimum with status
        ``numerical_error`` and zero multipliers.
    t0 : float
        ``time.perf_counter()`` at the start of the solve.
    active : ndarray of int, optional
        Working set to report (default: rows with λ > 0).
    accept_tol : float, optional
        When given, an "optimal" whose largest KKT residual exceeds accept_tol·(1 + max(|F|, |γ|))
        is reported as ``numerical_error``.
    """
    import time

    if not np.all(np.isfinite(x)):
        x = qp.unconstrained()
        lam = np.zeros(qp.m)
        status = Status.NUMERICAL_ERROR
    lam = np.where(np.isfinite(lam), lam, 0.0)
    pr, du, co = kkt_residuals(qp, x, lam)
    if accept_tol is not None and status == Status.OPTIMAL:
        fin = qp.gamma[np.isfinite(qp.gamma)]
        scale = 1.0 + max(float(abs(qp.F).max()), float(abs(fin).max()) if fin.size else 0.0)
        if max(pr, du, co) > accept_tol * scale:
            status = Status.NUMERICAL_ERROR
    if active is None:
        active = np.flatnonzero(lam > 0.0)
    return QPResult(x, lam, status, iterations, time.perf_counter() - t0, method, pr, du, co, active)
