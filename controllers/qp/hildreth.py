"""Hildreth's quadratic programming procedure (thesis §3.4, eqs. 3.18–3.22; Wang's ``QPhild``).

Dual coordinate ascent. With x₀ = −E⁻¹F (the unconstrained optimum, returned at
once when feasible), P = ME⁻¹Mᵀ and K = γ + ME⁻¹F = γ − Mx₀, the dual of
``min ½xᵀEx + xᵀF s.t. Mx ≤ γ`` is ``min_{λ≥0} ½λᵀPλ + λᵀK`` (3.19–3.20); one
sweep updates every multiplier in turn (3.22)::

    λᵢ ← max(0, −(Kᵢ + Σ_{j≠i} P_ij λ_j) / P_ii)

and the primal is recovered by (3.21), x = x₀ − E⁻¹Mᵀλ. Wang stops after 38
sweeps or when ‖Δλ‖² < 1e-8 and returns whatever it has; here the sweep limit
and tolerance are options and the answer is called optimal only when its KKT
residuals are small and the duality gap certifies x (‖x − x*‖ ≤ √(2·gap/λ_min(E)),
since x(λ) minimises the Lagrangian exactly). Coordinate ascent converges linearly (slowly for
degenerate or strongly coupled constraints) and diverges for infeasible
problems; a phase-1 LP tells the two apart when the sweeps run out.
"""

from __future__ import annotations

import time

import numpy as np

from controllers.errors import ProblemError
from controllers.qp.problem import QP, QPResult, Status, check_warm_start, finish, kkt_residuals

__all__ = ["solve"]

METHOD = "hildreth"

#: scaled KKT residual above which a result is not called optimal. Stricter than the 1e-6 of the
#: other methods: the dual residual of (3.21) is zero by construction, so an unfinished sweep shows
#: only in the primal and complementarity residuals, and x is off by about their square root.
ACCEPT_TOL = 1e-9
#: up to this many constraints the sweep runs on Python floats (faster than numpy calls)
_PY_SWEEP_MAX = 64


def _result(qp: QP, x: np.ndarray, lam: np.ndarray, status: Status, it: int, t0: float) -> QPResult:
    return finish(qp, x, lam, status, it, t0, METHOD)


def _scale(qp: QP) -> float:
    fin = qp.gamma[np.isfinite(qp.gamma)]
    return 1.0 + max(float(abs(qp.F).max()), float(abs(fin).max()) if fin.size else 0.0)


def solve(
    qp: QP,
    warm_start: QPResult | np.ndarray | None = None,
    *,
    max_sweeps: int = 38,
    tol: float = 1e-14,
    accept_tol: float = ACCEPT_TOL,
    x_tol: float = 1e-7,
) -> QPResult:
    """Solve ``qp`` with Hildreth's procedure.

    Parameters
    ----------
    qp : QP
        ½xᵀEx + xᵀF subject to Mx ≤ γ (rows with γ = +inf are ignored).
    warm_start : QPResult or ndarray of shape (m,), optional
        Previous multipliers λ (a QPResult's ``lam`` or an array) to start the sweeps from.
    max_sweeps : int
        Sweep limit (Wang's QPhild uses 38).
    tol : float
        Stop when max|Δλ| over a sweep ≤ tol·(1 + max λ).
    accept_tol : float
        The result is called optimal only when every KKT residual ≤ accept_tol·(1 + max(|F|, |γ|))
    x_tol : float
        ... and when the duality-gap bound on ‖x − x*‖₂ is ≤ x_tol·(1 + ‖x‖∞): small residuals
        alone allow an x error of order √(complementarity) on slowly converging problems.

    Returns
    -------
    QPResult
        ``iterations`` counts sweeps; ``status`` is ``"max_iterations"`` when the sweeps ran
        out before the KKT residuals fell below 1e-6 (scaled).
    """
    t0 = time.perf_counter()
    if max_sweeps < 0:
        raise ProblemError(f"hildreth: max_sweeps must be >= 0, got {max_sweeps}")
    m = qp.m
    L = qp.cholesky(METHOD)
    warm_start = check_warm_start(qp, warm_start, METHOD, size="m")
    Linv = np.linalg.inv(L)
    x0 = -(Linv.T @ (Linv @ qp.F))
    lam_full = np.zeros(m)
    if np.any(qp.gamma == -np.inf):
        return _result(qp, x0, lam_full, Status.INFEASIBLE, 0, t0)
    keep = np.flatnonzero(qp.gamma < np.inf)
    G = qp.M[keep]
    h = qp.gamma[keep]
    K = h - G @ x0
    scale = _scale(qp)
    if keep.size == 0 or float(K.min()) >= 0.0:
        return _result(qp, x0, lam_full, Status.OPTIMAL, 0, t0)
    B = G @ Linv.T  # rows of G in the z = Lᵀx metric: P = B Bᵀ = G E⁻¹ Gᵀ
    P = B @ B.T
    d = P.diagonal().copy()
    zero = d <= 1e-14 * max(1.0, float(d.max()))
    if np.any(zero & (h < -1e-9 * scale)):
        return _result(qp, x0, lam_full, Status.INFEASIBLE, 0, t0)
    mk = keep.size

    lam = np.zeros(mk)
    if warm_start is not None:
        wl = warm_start.lam if isinstance(warm_start, QPResult) else warm_start
        lam = np.maximum(np.asarray(wl, dtype=float)[keep], 0.0)
    lam[zero] = 0.0
    rows = np.flatnonzero(~zero)

    sweeps = 0
    converged = False
    if mk <= _PY_SWEEP_MAX:
        Pl = P.tolist()
        Kl = K.tolist()
        dl = d.tolist()
        lm = lam.tolist()
        wl_ = (P @ lam).tolist()  # w = Pλ, updated only when a multiplier moves
        ri = rows.tolist()
        rng_m = range(mk)
        while sweeps < max_sweeps:
            sweeps += 1
            change = 0.0
            for i in ri:
                new = lm[i] - (wl_[i] + Kl[i]) / dl[i]
                if new < 0.0:
                    new = 0.0
                delta = new - lm[i]
                if delta != 0.0:
                    lm[i] = new
                    Pi = Pl[i]
                    for j in rng_m:
                        wl_[j] += delta * Pi[j]
                    if abs(delta) > change:
                        change = abs(delta)
            if change <= tol * (1.0 + max(lm)):
                converged = True
                break
        lam = np.array(lm)
    else:
        w = P @ lam
        while sweeps < max_sweeps:
            sweeps += 1
            change = 0.0
            for i in rows.tolist():
                new = max(0.0, lam[i] - (w[i] + K[i]) / d[i])
                delta = new - lam[i]
                if delta != 0.0:
                    lam[i] = new
                    w += delta * P[i]
                    change = max(change, abs(delta))
            if change <= tol * (1.0 + float(lam.max())):
                converged = True
                break
    if not np.all(np.isfinite(lam)):
        return _result(qp, x0, lam_full, Status.NUMERICAL_ERROR, sweeps, t0)
    x = x0 - Linv.T @ (B.T @ lam)
    lam_full[keep] = lam
    pr, du, co = kkt_residuals(qp, x, lam_full)
    done = False
    if max(pr, du, co) <= accept_tol * scale:
        # x = x(λ) is the exact minimiser of the Lagrangian, so with x feasible the duality gap
        # Σλᵢ(γᵢ − mᵢᵀx) bounds ½‖x − x*‖²_E; with 1/λ_min(E) ≤ ‖L⁻¹‖²_F this bounds the error of x
        gap = max(float(lam @ (h - G @ x)), 0.0)
        bound = float(np.sqrt(2.0 * gap)) * float(np.linalg.norm(Linv))
        done = bound <= x_tol * (1.0 + float(abs(x).max()))
    # claimed optimal only when converged by these tests (and then certified by finish); otherwise out of
    # sweeps or numerically stuck (finish's phase-1 LP tells an empty feasible set apart)
    status = Status.OPTIMAL if done else Status.NUMERICAL_ERROR if converged else Status.MAX_ITERATIONS
    return _result(qp, x, lam_full, status, sweeps, t0)
