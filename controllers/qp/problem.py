"""The QP the controllers solve, the result every method returns, and its certificate.

The problem is (3.6) of the thesis::

    minimise   ½ ηᵀ E η + ηᵀ F
    subject to M η ≤ γ

with E symmetric positive definite (E = 2Ω, Ω ⊇ R̄ > 0). :class:`QP` checks its data
once (shapes, finite entries, E symmetric and positive semidefinite); :func:`certify`
is the one test every method's "optimal" has to pass (:func:`finish` applies it).

The certificate has two stages. The fast one (:func:`gap_bound`) bounds the distance of the method's
own answer to the minimiser by weak duality and strong convexity, at the cost of a few products with
E and M; an answer it places within :data:`X_CERT` of the minimiser, with small KKT residuals, is
accepted as it is. Only an answer it cannot place (an interior-point x off by 1e-5, rough
multipliers, a singular E) is polished on its active set (the second stage).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, NamedTuple

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs, dtrtrs

from controllers.errors import ProblemError

__all__ = [
    "CERT_SHIFT_TOL",
    "CERT_TOL",
    "PD_TOL",
    "PSD_TOL",
    "QP",
    "SYM_TOL",
    "X_CERT",
    "GapBound",
    "GapCertifier",
    "QPResult",
    "Status",
    "certify",
    "check_options",
    "check_warm_start",
    "checked_hessian",
    "duality_gap",
    "finish",
    "gap_bound",
    "is_infeasible",
    "kkt_residuals",
    "phase1_lp",
]

#: symmetry of E: max|E − Eᵀ| ≤ SYM_TOL·max|E|. A Hessian assembled in floating point (ΦᵀQΦ + R̄)
#: is symmetric to ~1e-16 relative; a larger asymmetry is a different matrix to the methods that read
#: one triangle (Cholesky) and those that use all of E, so their answers would disagree.
SYM_TOL = 1e-10
#: E positive semidefinite: λ_min(E) ≥ −PSD_TOL·max|λ(E)| (eigvalsh is accurate to ~n·eps·‖E‖)
PSD_TOL = 1e-10
#: E positive definite (what the in-house methods need): λ_min(E) > PD_TOL·max|λ(E)| and a Cholesky
#: factor exists; below that E is numerically singular (condition number above 1e13)
PD_TOL = 1e-13
#: certificate: KKT residuals of the polished point ≤ CERT_TOL·(1 + max(|F|, |γ|, |Ex|)). The polished
#: point solves the EQP on its active set exactly up to rounding, so its residuals are ~1e-14; 1e-9 leaves
#: room for ill-conditioning and keeps x far inside the 1e-6 of the method contract.
CERT_TOL = 1e-9
#: certificate: a multiplier below −CERT_NEG_TOL·(1 + max λ) is negative (the row leaves the active set);
#: above it it is rounding and is set to 0
CERT_NEG_TOL = 1e-9
#: near-active rows taken as candidates for the active set: slack ≥ −tol·(1 + max|γ|), tried in turn
#: (tight for exact solvers, loose for interior-point answers whose x is off by up to ~1e-4)
CERT_SLACK_TOLS = (1e-9, 1e-6, 1e-4)
#: a multiplier above this (relative to 1 + max λ) marks its row as a candidate whatever its slack
CERT_LAM_TOL = 1e-7
#: iterative-refinement steps of the certificate's equality-QP solve
_REFINE_STEPS = 1
#: a row whose largest entry is below this (relative to the largest row) is treated as 0ᵀx ≤ γ
ZERO_ROW_TOL = 1e-14
#: fast certificate: an answer is accepted unpolished when the rigorous bound of :func:`gap_bound` gives
#: ‖x − x*‖₂ ≤ X_CERT·max(1, ‖x‖₂). The method contract (tests/controllers/test_qp_methods.py) is ‖x − x_ref‖₂ ≤
#: 1e-6·max(1, ‖x_ref‖₂) against a reference that is itself certified to this bound (or polished to
#: ~1e-14): two answers within 1e-7 of x* are within 2e-7·(1 + 1e-7) of each other, a factor 5 inside
#: the contract. Exact solvers (daqp, active_set, pdip) land at 1e-12..1e-9, far below it; the interior-
#: point backends' 1e-5 does not, and goes to the polish.
X_CERT = 1e-7
#: fast certificate: rows whose slack γᵢ − Mᵢx is ≤ τ = CERT_SHIFT_TOL·(‖γ‖₂ + maxᵢ‖Mᵢ‖₂·‖x‖₂) (tight
#: or violated) are taken as Mᵢx = γ''ᵢ exactly (see :func:`gap_bound`): a backward perturbation of γ at
#: ~4500 ulps of the terms of Mx − γ, the level of the rounding in γ itself (a controller assembles it
#: as a matrix-vector product); large enough for an exact solver's active rows (|s| ~ 1e-16..1e-14 of
#: them on the thesis QPs), and 1e4·u above the rounding of s, so unshifted slacks are known to 1e-3
CERT_SHIFT_TOL = 1e-12
#: unit roundoff of IEEE double precision (the rounding-error terms of :func:`gap_bound` are in it)
_U = float(np.finfo(float).eps) / 2.0


class Status(StrEnum):
    """Outcome of a QP solve; compares equal to its string value."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    NUMERICAL_ERROR = "numerical_error"


class _EInfo:
    """What the checks of one E found: exact symmetry, its eigenvalue range, its Cholesky factor.

    Nothing here refers to the caller's array: a :class:`~controllers.qp.solver.QPSolver` keeps one for
    its E and builds every QP on it (one eigendecomposition per E, not one per solve).
    """

    __slots__ = ("a_E", "chol", "eig_max", "eig_min", "mu", "symmetric")

    def __init__(self, symmetric: bool, eig_min: float, eig_max: float, chol: np.ndarray | None) -> None:
        self.symmetric = symmetric
        self.eig_min = eig_min
        self.eig_max = eig_max
        self.chol = chol
        n = 0 if chol is None else chol.shape[0]
        #: a safe lower bound of λ_min(E) for :func:`gap_bound` (0: no fast certificate). eigvalsh is
        #: backward stable: each computed eigenvalue is within p(n)·u·‖E‖₂ of an exact one; p(n) = 16n
        #: is a generous reading of LAPACK's bound
        self.mu = max(eig_min - 16.0 * n * _U * eig_max, 0.0) if n else 0.0
        #: ‖ |E| ‖₂ ≤ ‖E‖_F ≤ √n·‖E‖₂ (eig_max inflated by its backward error): bounds ‖ |E|·|x| ‖₂ in
        #: the rounding error of Ex
        self.a_E = float(np.sqrt(n)) * eig_max * (1.0 + 16.0 * n * _U)


def _check_E(E: np.ndarray) -> _EInfo:
    """Square, finite, symmetric to SYM_TOL, PSD to PSD_TOL."""
    if E.ndim != 2 or E.shape[0] != E.shape[1]:
        raise ProblemError(f"QP: E must be a square matrix, got shape {E.shape}")
    if not np.all(np.isfinite(E)):
        raise ProblemError("QP: E has non-finite entries")
    n = E.shape[0]
    emax = float(np.abs(E).max(initial=0.0))
    asym = float(np.abs(E - E.T).max(initial=0.0))
    if asym > SYM_TOL * emax:
        raise ProblemError(
            f"QP: E must be symmetric; max|E − Eᵀ| = {asym:.3g} exceeds {SYM_TOL:g}·max|E| = {SYM_TOL * emax:.3g}"
        )
    Es = E if asym == 0.0 else 0.5 * (E + E.T)
    if n == 0:
        info = _EInfo(True, 0.0, 0.0, np.zeros((0, 0)))
    else:
        eig = np.linalg.eigvalsh(Es)
        lo, hi = float(eig[0]), float(np.abs(eig).max())
        if lo < -PSD_TOL * hi:
            raise ProblemError(
                f"QP: E must be positive semidefinite; its smallest eigenvalue is {lo:.3g} "
                f"(largest |eigenvalue| {hi:.3g})"
            )
        chol = None
        if lo > PD_TOL * hi:
            c, fail = dpotrf(Es, lower=1)
            if fail == 0:
                chol = np.tril(c)
        info = _EInfo(asym == 0.0, lo, hi, chol)
    return info


def checked_hessian(E: object) -> tuple[np.ndarray, _EInfo]:
    """E as a float array (symmetrised when not exactly symmetric) and what its checks found.

    The pair is what :meth:`QP.on` takes: a solver checks its E once and builds every QP on it.

    Raises
    ------
    ProblemError
        E is not a real square matrix, has non-finite entries, is not symmetric to :data:`SYM_TOL`
        or not positive semidefinite to :data:`PSD_TOL`.
    """
    Ea = _as_float("E", E)
    info = _check_E(Ea)
    if not info.symmetric:
        Ea = 0.5 * (Ea + Ea.T)
    return Ea, info


def _as_float(name: str, a: Any) -> np.ndarray:
    if np.iscomplexobj(a):
        raise ProblemError(f"QP: {name} must be real, got a complex array")
    try:
        return np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"QP: {name} must be a real numeric array ({exc})") from None


@dataclass(frozen=True)
class QP:
    """A convex inequality-constrained QP, checked on construction.

    Parameters
    ----------
    E : array_like, shape (n, n)
        Hessian: symmetric (to :data:`SYM_TOL`, relative to max|E|) and positive semidefinite (to
        :data:`PSD_TOL`). The in-house methods also need it positive definite and say so.
    F : array_like, shape (n,)
        Linear term, finite.
    M : array_like, shape (m, n), optional
        Constraint matrix, finite; ``None`` or zero rows for an unconstrained problem.
    gamma : array_like, shape (m,), optional
        Constraint right-hand side; +inf marks an absent row, NaN is refused.

    Raises
    ------
    ProblemError
        Any of the above does not hold.
    """

    E: np.ndarray
    F: np.ndarray
    M: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    gamma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: what the checks of E found (set by the constructor or :meth:`on`)
    _info: _EInfo = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        E, info = checked_hessian(self.E)
        self._fill(E, info, self.F, self.M, self.gamma)

    @classmethod
    def on(cls, E: np.ndarray, info: _EInfo, F: object, M: object = None, gamma: object = None) -> QP:
        """The QP on an E already checked: ``(E, info)`` as :func:`checked_hessian` returned them.

        F, M and γ are checked as the constructor checks them; E is not checked again.
        """
        qp = cls.__new__(cls)
        qp._fill(E, info, F, M, gamma)
        return qp

    def _fill(self, E: np.ndarray, info: _EInfo, F_in: object, M_in: object, gamma_in: object) -> None:
        """Check F, M, γ against the checked E and set the fields."""
        n = E.shape[0]
        F = _as_float("F", F_in).reshape(-1)
        if F.shape != (n,):
            raise ProblemError(f"QP: F must have shape ({n},) to match E {E.shape}, got {F.shape}")
        M = _as_float("M", M_in if M_in is not None else np.zeros((0, n)))
        gamma = _as_float("gamma", gamma_in if gamma_in is not None else np.zeros(0)).reshape(-1)
        if M.size == 0:
            M = np.zeros((0, n))
        if M.ndim != 2 or M.shape[1] != n:
            raise ProblemError(f"QP: M must have shape (m, {n}), got {M.shape}")
        if gamma.shape != (M.shape[0],):
            raise ProblemError(f"QP: gamma must have shape ({M.shape[0]},) to match M {M.shape}, got {gamma.shape}")
        if not (np.isfinite(F).all() and np.isfinite(M).all()):
            raise ProblemError(f"QP: {'F' if not np.isfinite(F).all() else 'M'} has non-finite entries")
        if np.isnan(gamma).any():
            raise ProblemError("QP: gamma has NaN entries (use +inf for an absent upper limit)")
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "M", M)
        object.__setattr__(self, "gamma", gamma)
        object.__setattr__(self, "_info", info)

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return int(self.E.shape[0])

    @property
    def m(self) -> int:
        """Number of inequality constraints."""
        return int(self.M.shape[0])

    @property
    def positive_definite(self) -> bool:
        """True when E is numerically positive definite (:data:`PD_TOL`)."""
        return self._info.chol is not None

    @property
    def eig_min(self) -> float:
        """Smallest eigenvalue of E."""
        return float(self._info.eig_min)

    def cholesky(self, method: str = "QP") -> np.ndarray:
        """Lower Cholesky factor L of E = LLᵀ (cached with the checks of E).

        Parameters
        ----------
        method : str
            Named in the error.

        Raises
        ------
        ProblemError
            E is singular (positive semidefinite only).
        """
        L = self._info.chol
        if L is None:
            raise ProblemError(
                f"{method}: E ({self.n}x{self.n}) is singular (smallest eigenvalue "
                f"{self.eig_min:.3g}); {method} needs a positive definite E"
            )
        out: np.ndarray = L
        return out

    def objective(self, x: np.ndarray) -> float:
        """½ xᵀEx + xᵀF."""
        return float(0.5 * x @ self.E @ x + x @ self.F)

    def unconstrained(self) -> np.ndarray:
        """The unconstrained minimiser −E⁻¹F (:class:`ProblemError` when E is singular); ``[]`` when n = 0."""
        if self.n == 0:  # LAPACK refuses empty right-hand sides
            return np.zeros(0)
        L = self.cholesky("the unconstrained minimiser")
        x: np.ndarray = -dpotrs(L, self.F, lower=1)[0]
        return x

    def fallback_x(self) -> np.ndarray:
        """A finite x to report with a failure: −E⁻¹F, or its least-squares version when E is singular."""
        if self.positive_definite:
            return self.unconstrained()
        x: np.ndarray = -np.linalg.lstsq(self.E, self.F, rcond=None)[0]
        return x


@dataclass(slots=True)  # slotted: built on every solve of the hot path (≈ 0.3 µs less than a dict-backed one)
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


def _scale(qp: QP, x: np.ndarray) -> float:
    """1 + max(|F|, |γ| (finite rows), |Ex|): the size of the terms the KKT residuals compare."""
    fin = qp.gamma[np.isfinite(qp.gamma)]
    return 1.0 + max(
        float(np.abs(qp.F).max(initial=0.0)),
        float(np.abs(fin).max(initial=0.0)),
        float(np.abs(qp.E @ x).max(initial=0.0)),
    )


def _gamma_k(k: int) -> float:
    """γ_k = k·u/(1 − k·u), the classical bound on the relative rounding error of a k-term sum or dot."""
    return k * _U / (1.0 - k * _U)


def _shift_tol(gg: float, xx: float, rho_M: float) -> float:
    """τ = :data:`CERT_SHIFT_TOL`·(‖γ‖₂ + max_i‖M_i‖₂·‖x‖₂), an upper bound of every |γ_i| + |M_i||x|."""
    return float(CERT_SHIFT_TOL * (gg**0.5 + rho_M * xx**0.5) * (1.0 + _gamma_k(8)))


def _gap_core(
    n: int,
    m: int,
    mu: float,
    a_E: float,
    norm_M: float,
    rr: float,
    xx: float,
    ll: float,
    comp: float,
    smin: float,
    tau: float,
    cc: float,
) -> tuple[float, bool]:
    """The scalar part of the fast certificate, from inner products of the residuals.

    Parameters
    ----------
    n, m : int
        Variables and (finite) rows.
    mu : float
        Safe lower bound of λ_min(E).
    a_E, norm_M : float
        Upper bounds of ‖ |E| ‖₂ and ‖M‖₂ (finite rows).
    rr : float
        fl(r̃ᵀr̃), r̃ = fl(Ex + F + Mᵀλ), λ ≥ 0 on the finite rows.
    xx, ll : float
        fl(xᵀx), fl(λᵀλ).
    comp : float
        fl(Σ λᵢs̃ᵢ over the rows with s̃ᵢ > τ), s̃ = fl(γ − Mx) (all terms ≥ 0).
    smin : float
        min s̃ (+inf when m = 0).
    tau : float
        The shift tolerance of :func:`_shift_tol`.
    cc : float
        fl(FᵀF + γᵀγ).

    Returns
    -------
    bound : float
        B of :func:`gap_bound` (inf when μ ≤ 0; NaN propagates from non-finite input).
    accepted : bool
        min s̃ ≥ −τ (every shift within τ), B ≤ :data:`X_CERT`·max(1, ‖x‖₂), and upper bounds of the
        KKT residuals — primal (−min s̃)₊, dual ‖r̃‖₂ ≥ ‖r̃‖∞, complementarity max(comp, max(τ, −min s̃)
        ·‖λ‖₂) ≥ max|λᵢs̃ᵢ| — are ≤ :data:`CERT_TOL`·(1 + ‖[F; γ]‖₂/√(n+m)), a lower estimate of
        :func:`certify`'s scale 1 + max(|F|, |γ|, |Ex|): passing implies passing that test.
    """
    if not mu > 0.0:
        return float("inf"), False
    nx, nl = xx**0.5, ll**0.5
    nc = cc**0.5
    k = n + m + 16
    g = k * _U / (1.0 - k * _U)  # γ_k ≥ every γ used below (γ_{n+1}, γ_{m+1}, γ_{n+m+2}, γ₁₆)
    nr = rr**0.5 * (1.0 + g)  # ≥ ‖r̃‖₂ (rounding of the dot)
    e_r = g * (a_E * nx + nc + norm_M * nl)  # ≥ ‖r − r̃‖₂
    # unshifted rows have s̃ᵢ > τ ≥ (CERT_SHIFT_TOL/γ_{n+1})·|sᵢ − s̃ᵢ|: their rounding is relative
    comp_hi = comp * (1.0 + g) * (1.0 + 2.0 * g / CERT_SHIFT_TOL)
    q = nr + e_r
    bound = ((q * q / mu + 2.0 * comp_hi) / mu) ** 0.5 * (1.0 + g)
    viol = -smin if smin < 0.0 else 0.0
    co = max(comp_hi, max(tau, viol) * nl)
    accepted = (
        viol <= tau
        and bound <= X_CERT * max(1.0, nx)
        and max(viol, nr, co) <= CERT_TOL * (1.0 + nc / max(n + m, 1) ** 0.5)
    )
    return bound, bool(accepted)


class GapBound(NamedTuple):
    """What :func:`gap_bound` found.

    Attributes
    ----------
    bound : float
        B ≥ ‖x − x''‖₂, x'' the minimiser of the QP with right-hand side ``gamma``.
    accepted : bool
        The fast certificate accepts (x, λ₊) as the optimum (see :func:`certify`).
    gamma : ndarray, shape (m,)
        γ'': Mx on the rows with slack ≤ τ, γ elsewhere; |γ'' − γ| ≤ τ·(1 + 1e-3) when ``accepted``.
    """

    bound: float
    accepted: bool
    gamma: np.ndarray


def gap_bound(qp: QP, x: np.ndarray, lam: np.ndarray) -> GapBound:
    """Rigorous bound on ‖x − x*‖₂ by weak duality and strong convexity, without a solve.

    For the strictly convex QP min f(x) = ½xᵀEx + Fᵀx s.t. Mx ≤ γ with μ = λ_min(E) > 0, every λ ≥ 0
    gives the dual value g(λ) = −½(F + Mᵀλ)ᵀE⁻¹(F + Mᵀλ) − λᵀγ ≤ f(x*), and for a feasible x the
    optimality of x* and strong convexity give ½‖x − x*‖²_E ≤ f(x) − f(x*) ≤ f(x) − g(λ) =: Δ, so
    ‖x − x*‖₂ ≤ √(2Δ/μ). Δ is evaluated without cancellation (|f| may be 1e9 and Δ 1e-20) from

        Δ = ½ rᵀE⁻¹r + λᵀs,   r = Ex + F + Mᵀλ (dual residual),   s = γ − Mx (slack),

    and ½ rᵀE⁻¹r ≤ ½‖r‖₂²/μ (no solve; :func:`duality_gap` evaluates Δ itself).

    *The shifted problem.* Taken literally, the bound is useless for an exact answer: its active rows
    have slacks ±1e-16 from rounding, so λᵀs ~ 1e-14 and √(2λᵀs/μ) ~ 1e-6, and a violation of 1e-16
    breaks feasibility, for which no forward bound exists at all (the QP may be empty). The bound is
    therefore taken for γ'' = γ with every row of slack s̃ᵢ ≤ τ replaced by Mᵢx exactly, τ =
    :data:`CERT_SHIFT_TOL`·(‖γ‖₂ + maxᵢ‖Mᵢ‖₂‖x‖₂): x is feasible for it, those rows contribute
    λᵢ(γ''ᵢ − Mᵢx) = 0, and

        ‖x − x''‖₂ ≤ B = √((‖r‖₂²/μ + 2 Σ_{s̃ᵢ>τ} λᵢsᵢ)/μ),   x'' the minimiser for γ''.

    The certificate is thus mixed forward–backward: x is within B of the exact minimiser of a QP whose
    γ differs from the given one by at most τ (1e-12 relative to the terms of Mx − γ, the data's own
    rounding level; a violation beyond τ is not accepted). For a strictly feasible x (every s̃ᵢ > τ)
    γ'' = γ and B is a plain forward bound.

    *Rounding.* Negative multipliers count as 0 and rows with γ = +inf are dropped. The rounding of
    r̃ = fl(r) is bounded by γ_k(‖ |E| ‖₂‖x‖ + ‖F‖ + ‖M‖‖λ‖) (γ_k = ku/(1 − ku)), that of s̃ᵢ on an
    unshifted row by γ_{n+1}(|γᵢ| + |Mᵢ||x|) ≤ (γ_{n+1}/CERT_SHIFT_TOL)·s̃ᵢ, μ is λ_min(E) −
    16n·u·λ_max(E) (eigvalsh's backward error), and a factor 1 + γ₁₆ covers the scalar operations.

    *Second try.* When (x, λ₊) is not accepted and some unshifted row has λᵢs̃ᵢ > 0 (interior-point
    answers: λᵢsᵢ ~ 1e-12 costs √(2λᵀs/μ) ~ 1e-5), the bound is retried with λᵢ = 0 on those rows
    (a different, equally valid dual point); the accepted multipliers are then those.

    Parameters
    ----------
    qp : QP
    x : ndarray, shape (n,)
        Candidate minimiser.
    lam : ndarray, shape (m,)
        Candidate multipliers (negative entries count as 0).

    Returns
    -------
    GapBound
        ``bound`` is inf (and ``accepted`` False) when E is not safely positive definite, a row has
        γ = −inf, or x, λ are not finite or of the wrong shape.
    """
    x = np.asarray(x, dtype=float)
    lam = np.asarray(lam, dtype=float)
    out = _fast_parts(qp, x, lam)
    if out is None:
        return GapBound(float("inf"), False, qp.gamma.copy())
    b, ok, _, s, tau, _ = out
    g2 = qp.gamma.copy()
    if s is not None:
        fin = np.flatnonzero(np.isfinite(qp.gamma))
        near = fin[s <= tau]
        g2[near] = qp.M[near] @ x
    return GapBound(b, ok, g2)


def _fast_parts(
    qp: QP, x: np.ndarray, lam: np.ndarray
) -> tuple[float, bool, np.ndarray, np.ndarray | None, float, tuple[float, float, float] | None] | None:
    """(bound, accepted, λ₊ with zeros on absent rows, s̃ on the finite rows, τ, KKT residuals), None when
    the fast certificate cannot apply; the residuals (as :func:`kkt_residuals`) only when accepted."""
    info = qp._info
    m = qp.m
    if not (info.mu > 0.0 and x.shape == (qp.n,) and lam.shape == (m,)):
        return None
    lamc = np.maximum(lam, 0.0)
    gamma = qp.gamma
    xx = float(x @ x)
    if m == 0:
        r = qp.E @ x + qp.F
        b, ok = _gap_core(
            qp.n, 0, info.mu, info.a_E, 0.0, float(r @ r), xx, 0.0, 0.0, float("inf"), 0.0, float(qp.F @ qp.F)
        )
        res = (0.0, float(np.abs(r).max(initial=0.0)), 0.0) if ok else None
        return (b, ok, lamc, None, 0.0, res) if np.isfinite(b) else None
    if np.isfinite(float(gamma.sum())):  # every row finite (an overflowing sum only takes the long way)
        G, h, lr = qp.M, gamma, lamc
    else:
        if gamma.min() == -np.inf:
            return None
        fin = np.isfinite(gamma)
        lamc[~fin] = 0.0
        G, h, lr = qp.M[fin], gamma[fin], lamc[fin]
    y = qp.E @ x
    y += qp.F
    r = y + G.T @ lr
    s = h - G @ x
    sq = np.einsum("ij,ij->i", G, G)
    gg = float(h @ h)
    tau = _shift_tol(gg, xx, float(sq.max()) ** 0.5 if sq.size else 0.0)
    loose = s > tau
    comp = float(lr @ np.where(loose, s, 0.0))
    args = (qp.n, G.shape[0], info.mu, info.a_E, float(sq.sum()) ** 0.5)
    smin = float(s.min()) if s.size else float("inf")
    tail = (smin, tau, float(qp.F @ qp.F) + gg)
    b, ok = _gap_core(*args, float(r @ r), xx, float(lr @ lr), comp, *tail)
    if not np.isfinite(b):  # NaN/inf in x or λ
        return None
    if ok:
        return b, ok, lamc, s, tau, _residuals(r, s, lr, smin)
    if comp > 0.0:
        # second try: λ = 0 on the unshifted rows (an interior-point answer's λᵢsᵢ ~ 1e-12 there would
        # cost √(2λᵀs/μ) ~ 1e-5; dropping λᵢ adds only ‖Mᵢ‖λᵢ ~ 1e-13 to the dual residual)
        lr2 = np.where(loose, 0.0, lr)
        r2 = y + G.T @ lr2
        b2, ok2 = _gap_core(*args, float(r2 @ r2), xx, float(lr2 @ lr2), 0.0, *tail)
        if ok2:
            if lr is lamc:
                lamc = lr2
            else:
                lamc[np.flatnonzero(np.isfinite(gamma))] = lr2
            return b2, ok2, lamc, s, tau, _residuals(r2, s, lr2, smin)
    return b, ok, lamc, s, tau, None


def _residuals(r: np.ndarray, s: np.ndarray, lam: np.ndarray, smin: float) -> tuple[float, float, float]:
    """:func:`kkt_residuals` from r = Ex + F + Mᵀλ, s = γ − Mx and λ ≥ 0 on the finite rows."""
    return (
        max(-smin, 0.0) if s.size else 0.0,
        float(np.abs(r).max(initial=0.0)),
        float(np.abs(lam * s).max(initial=0.0)),
    )


def duality_gap(qp: QP, x: np.ndarray, lam: np.ndarray) -> float:
    """Δ = f(x) − g(λ) in the cancellation-free form ½ dᵀE d + λᵀs.

    d = E⁻¹r = x − x(λ) with r = Ex + F + Mᵀλ and x(λ) = −E⁻¹(F + Mᵀλ) the Lagrangian minimiser, s =
    γ − Mx; negative multipliers count as 0 and rows with γ = +inf are dropped. For a feasible x,
    Δ ≥ ½‖x − x*‖²_E (see :func:`gap_bound`, which bounds it rigorously without the solve here).

    Parameters
    ----------
    qp : QP
        With E positive definite.
    x : ndarray, shape (n,)
    lam : ndarray, shape (m,)

    Returns
    -------
    float
    """
    L = qp.cholesky("duality_gap")
    x = np.asarray(x, dtype=float)
    lamc = np.maximum(np.asarray(lam, dtype=float), 0.0)
    fin = np.isfinite(qp.gamma)
    G, lr = qp.M[fin], lamc[fin]
    r = qp.E @ x + qp.F + G.T @ lr
    w = _tri(L, r)  # ½ dᵀE d = ½ rᵀE⁻¹r = ½‖L⁻¹r‖²
    return float(0.5 * (w @ w) + lr @ (qp.gamma[fin] - G @ x))


class GapCertifier:
    """The fast certificate of :func:`certify` for a fixed E and M (a controller's hot path).

    With the stacked K = [[−M, 0, I, 0], [E, Mᵀ, 0, I], [I, 0, 0, 0], ..., [0, 0, 0, I]],
    w = K[x; λ; γ; F] = [s; r; x; λ; γ; F] in one product (the identity rows are exact, and s, r are
    the same sums as γ − Mx and Ex + Mᵀλ + F), and one more with a 0/1 matrix gives the squared norms
    of its six blocks; the constants of the bound
    (μ, ‖ |E| ‖₂, ‖M‖_F, maxᵢ‖Mᵢ‖₂) are computed once. :meth:`check` accepts exactly what
    :func:`gap_bound` accepts.

    Parameters
    ----------
    E : ndarray, shape (n, n)
        Symmetric positive definite (checked as :class:`QP` checks it).
    M : ndarray, shape (m, n)
        Finite constraint matrix; every row is present (γ finite) in :meth:`check`.
    hessian : (ndarray, info), optional
        E as :func:`checked_hessian` returned it (then E is not checked again).

    Attributes
    ----------
    residuals : (float, float, float)
        After a :meth:`check` that accepted: upper bounds of the KKT residuals of x and the accepted
        multipliers (as :func:`kkt_residuals` orders them: primal (−min s̃)₊, dual ‖r̃‖₂ ≥ ‖r̃‖∞,
        complementarity max(Σ over unshifted rows of λᵢs̃ᵢ, max(τ, −min s̃)·‖λ‖₂) ≥ max|λᵢs̃ᵢ|), the
        quantities the verdict bounds (no extra pass over the data on the fast path).
    """

    __slots__ = ("K", "S", "a_E", "m", "mu", "n", "norm_M", "residuals", "rho_M")

    def __init__(self, E: np.ndarray, M: np.ndarray, hessian: tuple[np.ndarray, _EInfo] | None = None) -> None:
        Ec, info = hessian if hessian is not None else checked_hessian(E)
        qp = QP.on(Ec, info, np.zeros(Ec.shape[0]), M, np.zeros(np.shape(M)[0]))
        self.residuals = (float("nan"),) * 3
        n, m = qp.n, qp.m
        self.n, self.m = n, m
        self.mu = qp._info.mu
        self.a_E = qp._info.a_E
        # Frobenius, as gap_bound uses (an upper bound of ‖M‖₂ in exact and in floating-point arithmetic)
        self.norm_M = float(np.sqrt(np.einsum("ij,ij->", qp.M, qp.M)))
        self.rho_M = float(np.sqrt(np.einsum("ij,ij->i", qp.M, qp.M).max(initial=0.0)))
        N = n + m
        K = np.zeros((m + n + 2 * N, 2 * N))
        K[:m, :n] = -qp.M
        K[:m, N : N + m] = np.eye(m)
        K[m:N, :n] = qp.E
        K[m:N, n:N] = qp.M.T
        K[m:N, N + m :] = np.eye(n)
        K[N:, :] = np.eye(2 * N)
        self.K = K
        # block sums of squares of w = [s; r; x; λ; γ; F]
        bounds = np.cumsum([0, m, n, n, m, m, n])
        S = np.zeros((6, K.shape[0]))
        for k in range(6):
            S[k, bounds[k] : bounds[k + 1]] = 1.0
        self.S = S

    def check(
        self, x: np.ndarray, lam: np.ndarray, gamma_F: np.ndarray, F: np.ndarray | None = None
    ) -> tuple[float, bool]:
        """Bound and verdict for (x, λ) on the QP with right-hand side γ and linear term F.

        Parameters
        ----------
        x : ndarray, shape (n,)
        lam : ndarray, shape (m,)
            Multipliers, already ≥ 0; overwritten with the certified ones when the second try (λ = 0
            on the unshifted rows, see :func:`gap_bound`) is the one that accepts.
        gamma_F : ndarray, shape (m + n,)
            [γ; F] (a non-finite γ is never accepted).
        F : ndarray, shape (n,), optional
            When given, ``gamma_F`` is γ alone, shape (m,), and this is F (saves a concatenation).

        Returns
        -------
        bound : float
            :func:`gap_bound`'s B (NaN for non-finite input).
        accepted : bool
            As ``gap_bound(...).accepted``.
        """
        m, n = self.m, self.n
        v = np.concatenate((x, lam, gamma_F) if F is None else (x, lam, gamma_F, F))
        w = self.K @ v
        _, rr, xx, ll, gg, ff = (self.S @ (w * w)).tolist()
        tau = _shift_tol(gg, xx, self.rho_M)
        # s = w[:m] and λ are a few entries: Python's min and sum over lists cost a third of numpy's
        # s.min() and λ @ (s·[s > τ]) there. The sum's order differs from numpy's; _gap_core's rounding
        # factor covers any order of a sum of m non-negative terms. A NaN that min() might pass over
        # is also in rr, xx or gg (x, λ, γ, F all enter them), and a NaN there refuses.
        sl = w[:m].tolist()
        comp = sum([li * si for li, si in zip(lam.tolist(), sl, strict=True) if si > tau], 0.0)
        args = (n, m, self.mu, self.a_E, self.norm_M)
        tail = (min(sl, default=float("inf")), tau, gg + ff)
        b, ok = _gap_core(*args, rr, xx, ll, comp, *tail)
        viol = max(-tail[0], 0.0)
        if ok:
            self.residuals = (viol, rr**0.5, max(comp, max(tau, viol) * ll**0.5))
        elif comp > 0.0:  # gap_bound's second try: λ = 0 on the unshifted rows
            lam2 = np.where(w[:m] > tau, 0.0, lam)
            v[n : n + m] = lam2
            r = self.K[m : m + n] @ v
            rr2, ll2 = float(r @ r), float(lam2 @ lam2)
            b2, ok2 = _gap_core(*args, rr2, xx, ll2, 0.0, *tail)
            if ok2:
                lam[:] = lam2
                self.residuals = (viol, rr2**0.5, max(tau, viol) * ll2**0.5)
                return b2, ok2
        return b, ok


def _independent(U: np.ndarray, order: list[int], dim: int) -> list[int]:
    """The entries of ``order`` whose (normalised) row of U is not in the span of the earlier ones."""
    keep: list[int] = []
    Q = np.zeros((U.shape[1], 0))
    for i in order:
        u = U[i] / max(float(np.linalg.norm(U[i])), 1e-300)
        v = u - Q @ (Q.T @ u)
        v = v - Q @ (Q.T @ v)  # re-orthogonalise
        nv = float(np.linalg.norm(v))
        if nv > 1e-9:
            keep.append(i)
            Q = np.column_stack([Q, v / nv])
            if len(keep) == dim:
                break
    return keep


def _tri(T: np.ndarray, b: np.ndarray, trans: int = 0, lower: int = 1) -> np.ndarray:
    """T⁻¹b (trans=0) or T⁻ᵀb (trans=1) for triangular T (LAPACK dtrtrs: scipy's wrapper costs ~30 µs)."""
    x: np.ndarray = dtrtrs(T, b, lower=lower, trans=trans)[0]
    return x


def _eqp(qp: QP, G: np.ndarray, h: np.ndarray, A: list[int]) -> tuple[np.ndarray, np.ndarray] | None:
    """x, λ_A of the equality QP on rows A: Ex + F + G_Aᵀλ_A = 0, G_A x = h_A (None if not solvable)."""
    L = qp._info.chol
    n = qp.n
    if L is not None:
        # z = Lᵀx: min ½‖z‖² + fᵀz s.t. B z = h_A with B = G_A L⁻ᵀ; Bᵀ = QR gives λ without squaring cond(B)
        f = _tri(L, qp.F)
        if not A:
            return -_tri(L, f, trans=1), np.zeros(0)
        GA = G[A]
        Bt = _tri(L, np.ascontiguousarray(GA.T))
        Q, R = np.linalg.qr(Bt)
        d = np.abs(np.diag(R))
        if float(d.min()) <= 1e-12 * float(d.max()):
            return None

        def eqp(fz: np.ndarray, hA: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            lamA = _tri(R, -(Q.T @ fz) - _tri(R, hA, trans=1, lower=0), lower=0)
            return _tri(L, -fz - Bt @ lamA, trans=1), lamA

        x, lamA = eqp(f, h[A])
        for _ in range(_REFINE_STEPS):
            # iterative refinement: with a large F (penalty terms) the cancellation in z = −f − Bᵀλ leaves
            # the active rows off by eps·|F|; one correction EQP on the residuals restores them
            r1 = qp.E @ x + qp.F + GA.T @ lamA
            dx, dlam = eqp(_tri(L, r1), h[A] - GA @ x)
            x, lamA = x + dx, lamA + dlam
    else:
        # E only semidefinite (backends may solve such a QP): the full KKT system, least squares
        k = len(A)
        K = np.zeros((n + k, n + k))
        K[:n, :n] = qp.E
        K[:n, n:] = G[A].T
        K[n:, :n] = G[A]
        rhs = np.concatenate([-qp.F, h[A]])
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        if float(np.abs(K @ sol - rhs).max()) > CERT_TOL * (1.0 + float(np.abs(rhs).max(initial=0.0))):
            return None
        x, lamA = sol[:n], sol[n:]
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(lamA))):
        return None
    return x, lamA


def certify(qp: QP, x: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Certify a claimed optimum, polishing it on its active set if need be; ``None`` when it cannot be.

    Fast path: when E is positive definite and :func:`gap_bound` places x within :data:`X_CERT`·max(1,
    ‖x‖₂) of the minimiser (of the QP with γ relaxed by x's primal residual, see there) and the KKT
    residuals of (x, λ₊) pass the test below, x is accepted as it is, with λ clipped to ≥ 0 (zero on
    absent rows) and the rows with λ > 0 as active set.

    Otherwise the answer is polished. The active set is read off the answer (rows with multiplier >
    :data:`CERT_LAM_TOL` or slack ≥ −tol for each tol of :data:`CERT_SLACK_TOLS` in turn), reduced to
    linearly independent rows (largest multipliers first, then the rows nearest to active), and the
    equality QP on it is solved exactly: Ex + F + M_Aᵀλ_A = 0, M_A x = γ_A. A negative λ_A removes its
    row, a violated row is added, and the EQP is solved again (a few times). The polished point is
    accepted only when it is primal feasible, λ ≥ 0 and every KKT residual is ≤ :data:`CERT_TOL`·(1 +
    max(|F|, |γ|, |Ex|)); it is then the minimiser up to rounding (KKT conditions are sufficient for a
    convex QP).

    Parameters
    ----------
    qp : QP
    x : ndarray, shape (n,)
        The method's claimed optimum.
    lam : ndarray, shape (m,)
        Its multipliers (may be rough or zero; they only order the candidate rows).

    Returns
    -------
    (x, lam, active) or None
        The accepted or polished x (n,), multipliers (m,) with zeros off the active set, and the active
        rows.
    """
    out = _certify(qp, x, lam)
    return None if out is None else out[:3]


def _certify(
    qp: QP, x: np.ndarray, lam: np.ndarray, checked: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float] | None] | None:
    """:func:`certify`, plus the KKT residuals when the fast path accepted (x, λ₊ as given), else None.

    ``checked``: x is already a finite float array of shape (n,) (:func:`finish`).
    """
    if not checked:
        x = np.asarray(x, dtype=float)
        lam = np.asarray(lam, dtype=float)
        if not (x.shape == (qp.n,) and np.all(np.isfinite(x))):
            return None
    fast = _fast_parts(qp, x, lam)
    if fast is not None and fast[1]:
        lamc = fast[2]
        return x, lamc, np.flatnonzero(lamc > 0.0), fast[5]
    out = _polish(qp, x, lam)
    return None if out is None else (*out, None)


def _polish(qp: QP, x: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The second stage of :func:`certify`: EQP on the detected active set, repaired, then checked."""
    m = qp.m
    gamma = qp.gamma
    if m == 0:
        out = _eqp(qp, np.zeros((0, qp.n)), np.zeros(0), [])
        if out is None:
            return None
        xs = out[0]
        _, du, _ = kkt_residuals(qp, xs, np.zeros(0))
        return (xs, np.zeros(0), np.zeros(0, dtype=int)) if du <= CERT_TOL * _scale(qp, xs) else None
    if np.any(gamma == -np.inf):
        return None
    rn = np.abs(qp.M).max(axis=1)
    zero = rn <= ZERO_ROW_TOL * max(1.0, float(rn.max()))
    finite = np.isfinite(gamma)
    pscale = 1.0 + float(np.abs(gamma[finite]).max(initial=0.0))
    if np.any(zero & finite & (gamma < -CERT_TOL * pscale)):
        return None  # 0ᵀx ≤ γ < 0: nothing is feasible
    rows = np.flatnonzero(finite & ~zero)
    G, h = qp.M[rows], gamma[rows]
    lam_r = (
        np.where(np.isfinite(lam[rows]), np.maximum(lam[rows], 0.0), 0.0) if lam.shape == (m,) else np.zeros(rows.size)
    )
    s = G @ x - h
    lmax = float(lam_r.max(initial=0.0))
    strong = lam_r > CERT_LAM_TOL * (1.0 + lmax)
    tried: set[tuple[int, ...]] = set()
    for stol in CERT_SLACK_TOLS:
        near = ~strong & (s >= -stol * pscale)
        order = [int(i) for i in np.flatnonzero(strong)[np.argsort(-lam_r[strong], kind="stable")]]
        order += [int(i) for i in np.flatnonzero(near)[np.argsort(-s[near], kind="stable")]]
        # the common case (an exact solver, LICQ holds) needs no Gram–Schmidt: R of the QR in _eqp shows it
        first = _eqp(qp, G, h, order) if len(order) <= qp.n else None
        A = order if first is not None else _independent(G, order, qp.n)
        if tuple(A) in tried:
            continue
        tried.add(tuple(A))
        pol = _polish_on(qp, G, h, A, pscale, first)
        if pol is not None:
            xs, lamA, A = pol
            lam_full = np.zeros(m)
            lam_full[rows[A]] = lamA
            pr, du, co = kkt_residuals(qp, xs, lam_full)
            if max(pr, du, co) <= CERT_TOL * _scale(qp, xs):
                return xs, lam_full, np.sort(rows[A])
    return None


def _polish_on(
    qp: QP,
    G: np.ndarray,
    h: np.ndarray,
    A: list[int],
    pscale: float,
    first: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, list[int]] | None:
    """EQP on A, repaired at most n + |A| + 2 times; (x, λ_C, C) or None.

    A violated row is added to A. When λ_A has a negative entry, the multipliers are first sought by NNLS
    over every row active at the EQP point (with more active rows than variables — LICQ failing — λ is
    not unique and an independent subset may need a negative one); failing that, the most negative row
    leaves A.
    """
    from scipy.optimize import nnls

    A = list(A)
    for _ in range(qp.n + len(A) + 2):
        out, first = (first if first is not None else _eqp(qp, G, h, A)), None
        if out is None:
            return None
        xs, lamA = out
        viol = G @ xs - h
        k = int(viol.argmax()) if viol.size else -1
        if k >= 0 and viol[k] > CERT_TOL * pscale:
            if k in A:
                return None
            A2 = _independent(G, [*A, k], qp.n)
            if k not in A2:
                return None  # the violated row is dependent on the active ones: not this set
            A = A2
            continue
        if lamA.size:
            j = int(lamA.argmin())
            if lamA[j] < -CERT_NEG_TOL * (1.0 + float(np.abs(lamA).max())):
                C = [int(i) for i in np.flatnonzero(viol >= -CERT_TOL * pscale)]
                g = qp.E @ xs + qp.F
                lamC, rnorm = nnls(G[C].T, -g)
                if rnorm <= CERT_TOL * (1.0 + float(np.abs(g).max())):
                    return xs, lamC, C
                del A[j]
                continue
        return xs, np.maximum(lamA, 0.0), A
    return None


def finish(
    qp: QP,
    x: np.ndarray,
    lam: np.ndarray,
    status: Status,
    iterations: int,
    t0: float,
    method: str,
    active: np.ndarray | None = None,
) -> QPResult:
    """The common end of every method: a finite x, a certified "optimal" or an honest failure.

    Parameters
    ----------
    x, lam : ndarray, shapes (n,), (m,)
        The method's answer; a non-finite x becomes :meth:`QP.fallback_x` with zero multipliers and the
        status ``numerical_error`` (unless the method found the problem infeasible).
    status : Status
        What the method claims. ``"optimal"`` is kept only when :func:`certify` accepts the answer
        (x and λ are then the method's own, λ clipped to ≥ 0, when the fast certificate accepts them,
        the polished ones otherwise); otherwise, as for any other non-infeasible status, a
        phase-1 LP decides between ``"infeasible"`` and the failure (``"numerical_error"`` for a
        refused optimum, the method's own status otherwise).
    iterations : int
    t0 : float
        ``time.perf_counter()`` at the start of the solve.
    method : str
    active : ndarray of int, optional
        Working set to report for a non-optimal answer (default: rows with λ > 0).

    Returns
    -------
    QPResult
    """
    x = np.asarray(x, dtype=float)
    lam = np.asarray(lam, dtype=float)
    if x.shape != (qp.n,) or not np.all(np.isfinite(x)):
        x = qp.fallback_x()
        lam = np.zeros(qp.m)
        if status != Status.INFEASIBLE:
            status = Status.NUMERICAL_ERROR
    lam = np.where(np.isfinite(lam), lam, 0.0) if lam.shape == (qp.m,) else np.zeros(qp.m)
    res = None
    if status == Status.OPTIMAL:
        cert = _certify(qp, x, lam, checked=True)
        if cert is None:
            status = Status.NUMERICAL_ERROR
        elif cert[3] is not None and active is not None:
            x, lam, res = cert[0], cert[1], cert[3]  # accepted unpolished: the method's working set stays
        else:
            x, lam, active, res = cert
    if status not in (Status.OPTIMAL, Status.INFEASIBLE) and _proved_infeasible(qp):
        status = Status.INFEASIBLE
    pr, du, co = res if res is not None else kkt_residuals(qp, x, lam)
    if active is None:
        active = np.flatnonzero(lam > 0.0)
    return QPResult(
        x, lam, status, iterations, time.perf_counter() - t0, method, pr, du, co, np.asarray(active, dtype=int)
    )


def phase1_lp(M: np.ndarray, gamma: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Minimise the largest violation of ``Mx ≤ γ`` (HiGHS LP).

    Parameters
    ----------
    M : ndarray, shape (m, n)
    gamma : ndarray, shape (m,)
        Finite right-hand sides.

    Returns
    -------
    x : ndarray, shape (n,) or None
        A minimiser of max(Mx − γ)₊ (``None`` when the LP solver failed).
    violation : float
        The minimal largest violation (0 when feasible, ``inf`` on failure).
    """
    from scipy.optimize import linprog

    m, n = M.shape
    if m == 0:
        return np.zeros(n), 0.0
    c = np.zeros(n + 1)
    c[-1] = 1.0
    A_ub = np.hstack([M, -np.ones((m, 1))])
    bounds = [(None, None)] * n + [(0, None)]
    res = linprog(c, A_ub=A_ub, b_ub=gamma, bounds=bounds, method="highs")
    if res.status != 0 or res.x is None:
        return None, float("inf")
    return np.asarray(res.x[:n]), float(res.fun)


def is_infeasible(M: np.ndarray, gamma: np.ndarray, scale: float) -> bool:
    """True when the phase-1 LP proves {x : Mx ≤ γ} empty: its least largest violation exceeds 1e-9·scale.

    A failed LP proves nothing (False), so callers then report a numerical error, not infeasibility.
    """
    _, viol = phase1_lp(M, gamma)
    return bool(np.isfinite(viol) and viol > 1e-9 * scale)


def _proved_infeasible(qp: QP) -> bool:
    """Phase-1 LP on the finite rows (HiGHS, independent of the method): is {x : Mx ≤ γ} empty?"""
    if np.any(qp.gamma == -np.inf):
        return True
    keep = np.isfinite(qp.gamma)
    G, h = qp.M[keep], qp.gamma[keep]
    if G.shape[0] == 0:
        return False
    return is_infeasible(G, h, 1.0 + float(np.max(np.abs(h))))


def check_warm_start(qp: QP, warm_start: object, method: str, size: str = "n") -> QPResult | np.ndarray | None:
    """Validate a warm start; :class:`ProblemError` naming ``warm_start`` when it is malformed.

    Parameters
    ----------
    qp : QP
    warm_start : QPResult, array_like or None
        A previous result (x of shape (n,), lam of shape (m,), active row indices, all finite) or an
        array.
    method : str
        Named in the error.
    size : {"n", "m"}
        Length of an array warm start: a primal guess (n) or multipliers (m).

    Returns
    -------
    QPResult, ndarray or None
        The warm start, an array as a float vector.
    """
    if warm_start is None:
        return None
    n, m = qp.n, qp.m
    if isinstance(warm_start, QPResult):
        for name, val, shape in (("x", warm_start.x, (n,)), ("lam", warm_start.lam, (m,))):
            arr = np.asarray(val) if val is not None else None
            if arr is None or arr.shape != shape or arr.dtype.kind not in "fiu" or not np.all(np.isfinite(arr)):
                raise ProblemError(
                    f"{method}: warm_start.{name} must be a finite array of shape {shape}, got "
                    f"{'None' if arr is None else f'shape {arr.shape}, dtype {arr.dtype}'}"
                )
        act = np.asarray(warm_start.active if warm_start.active is not None else np.zeros(0, dtype=int))
        if act.ndim != 1 or (act.size and (act.dtype.kind not in "iu" or act.min() < 0 or act.max() >= m)):
            raise ProblemError(f"{method}: warm_start.active must be integer row indices in [0, {m}), got {act!r}")
        return warm_start
    if isinstance(warm_start, str | bytes | dict | set) or not hasattr(warm_start, "__len__"):
        raise ProblemError(f"{method}: warm_start must be a QPResult or an array, got {type(warm_start).__name__}")
    try:
        arr = np.asarray(warm_start, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{method}: warm_start must be a QPResult or a numeric array") from None
    want = n if size == "n" else m
    if arr.ndim != 1 or arr.shape != (want,):
        raise ProblemError(f"{method}: warm_start array must have shape ({want},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"{method}: warm_start array has non-finite entries")
    return arr


def check_options(method: str, options: dict[str, Any], valid: frozenset[str] | set[str]) -> None:
    """:class:`ProblemError` naming the unknown option(s) of ``method`` and listing the valid ones."""
    bad = sorted(set(options) - set(valid))
    if bad:
        raise ProblemError(
            f"{method}: unknown option{'s' if len(bad) > 1 else ''} {', '.join(map(repr, bad))}; "
            f"valid options: {', '.join(sorted(valid)) or '(none)'}"
        )
