"""Primal-dual interior point with Mehrotra's predictor-corrector (thesis §3.3, eqs. 3.6–3.17).

With slacks t ≥ 0 the KKT conditions (3.8) of ``min ½xᵀEx + xᵀF s.t. Mx ≤ γ`` are (3.9)::

    r_d = Ex + F + Mᵀλ = 0,   r_p = Mx − γ + t = 0,   TΛe = 0,   (t, λ) ≥ 0.

Each iteration solves the Newton system (3.10) twice with one Cholesky factor of
the reduced (normal) matrix ``K = E + Mᵀ(Λ/T)M`` (3.17): once for the affine
(predictor) direction, once for the centring-corrector direction with
σ = (μ_aff/μ)³ (3.13) and the second-order term ΔTΔΛe (3.14). The step goes to
a fraction 0.995 of the way to the boundary of (t, λ) ≥ 0 (3.11, 3.16).

One step length is used for primal and dual variables: in a QP the dual residual
``Ex + Mᵀλ + F`` couples x and λ, so the separate lengths of (3.16), exact for
LPs, would spoil the Newton decrease of r_d.

Rows with γ = +inf are dropped. Termination (the 1e-8 of §3.3): ‖r_d‖∞ ≤ tol·max(1+‖F‖∞, ‖Ex‖∞, ‖Mᵀλ‖∞),
‖r_p‖∞ ≤ tol·(1+‖γ‖∞), μ ≤ tol. Infeasibility: a Farkas certificate y = λ/‖λ‖₁ ≥ 0 with
Mᵀy ≈ 0 and γᵀy < 0 appears as λ diverges; when the iteration stalls or hits its
limit without one, a phase-1 LP decides between ``"infeasible"`` and
``"numerical_error"`` / ``"max_iterations"``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

from controllers.errors import ProblemError
from controllers.qp.problem import QP, QPResult, Status, check_warm_start, finish

__all__ = ["solve"]

METHOD = "pdip"

#: when polishing fails at ``tol`` the iteration goes on to ``tol·_REFINE`` and polishes again
_REFINE = 1e-4


def _result(qp: QP, x: np.ndarray, lam: np.ndarray, status: Status, it: int, t0: float, active: np.ndarray) -> QPResult:
    return finish(qp, x, lam, status, it, t0, METHOD, active)


def _max_step(v: np.ndarray, dv: np.ndarray) -> float:
    """Largest α ∈ (0, 1] with v + α·dv ≥ 0 (v > 0)."""
    neg = dv < 0.0
    if not neg.any():
        return 1.0
    return min(1.0, float(np.min(-v[neg] / dv[neg])))


def solve(
    qp: QP,
    warm_start: QPResult | np.ndarray | None = None,
    *,
    tol: float = 1e-8,
    max_iter: int = 100,
    step_fraction: float = 0.995,
    polish: bool = True,
) -> QPResult:
    """Solve ``qp`` with Mehrotra's predictor-corrector interior point method.

    Parameters
    ----------
    qp : QP
        ½xᵀEx + xᵀF subject to Mx ≤ γ.
    warm_start : QPResult or ndarray of shape (n,), optional
        Its x is used as the primal starting point (interior point methods gain
        little from warm starts; slacks and multipliers are re-centred).
    tol : float
        Relative tolerance on r_d, r_p and μ.
    max_iter : int
        Newton iteration limit.
    step_fraction : float
        Fraction of the step to the boundary, in (0, 1).
    polish : bool
        After convergence, re-solve the equality QP on the identified active rows (λᵢ > tᵢ)
        and keep it when it is feasible, dual feasible and has smaller KKT residuals: the
        1e-8 stopping test leaves x off by O(√μ) when a constraint is weakly active. When
        that fails (λᵢ > tᵢ not yet the active set) the iteration continues to tol·1e-4 and
        polishes once more.

    Returns
    -------
    QPResult
        ``active`` lists the rows with λᵢ > tᵢ at the end.
    """
    t0 = time.perf_counter()
    if not 0.0 < step_fraction < 1.0:
        raise ProblemError(f"pdip: step_fraction must be in (0, 1), got {step_fraction}")
    m = qp.m
    E, F = qp.E, qp.F
    Lc = qp.cholesky(METHOD)
    warm_start = check_warm_start(qp, warm_start, METHOD)
    lam_full = np.zeros(m)
    no_active = np.zeros(0, dtype=int)
    x_unc = -dpotrs(Lc, F, lower=1)[0]
    if np.any(qp.gamma == -np.inf):
        return _result(qp, x_unc, lam_full, Status.INFEASIBLE, 0, t0, no_active)
    keep = np.flatnonzero(qp.gamma < np.inf)
    # zero rows 0ᵀx ≤ γᵢ: infeasible when γᵢ < 0, otherwise dropped (their slack could never reach 0)
    rn = np.abs(qp.M[keep]).max(axis=1, initial=0.0)
    zero = rn <= 1e-14 * max(1.0, float(rn.max(initial=0.0)))
    if zero.any():
        if np.any(qp.gamma[keep[zero]] < -1e-9 * (1.0 + float(abs(qp.gamma[keep]).max()))):
            return _result(qp, x_unc, lam_full, Status.INFEASIBLE, 0, t0, no_active)
        keep = keep[~zero]
    G = qp.M[keep]
    h = qp.gamma[keep]
    mk = G.shape[0]
    if mk == 0:
        return _result(qp, x_unc, lam_full, Status.OPTIMAL, 0, t0, no_active)

    x = x_unc
    if isinstance(warm_start, QPResult):
        x = np.asarray(warm_start.x, dtype=float).copy()
    elif warm_start is not None:
        x = warm_start.copy()

    scale_d = 1.0 + float(abs(F).max())
    scale_p = 1.0 + float(abs(h).max())
    GT = G.T

    def newton(
        lam: np.ndarray, t: np.ndarray, rd: np.ndarray, rp: np.ndarray, rc: np.ndarray, Kc: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(3.17): solve the reduced system for (dx, dλ, dt) given the three right-hand sides."""
        v = (lam * rp - rc) / t
        dx = dpotrs(Kc, -rd - GT @ v, lower=1)[0]
        Gdx = G @ dx
        dlam = lam / t * Gdx + v
        dt = -rp - Gdx
        return dx, dlam, dt

    def factor(lam: np.ndarray, t: np.ndarray) -> np.ndarray | None:
        K = E + GT @ ((lam / t)[:, None] * G)
        Kc, inf = dpotrf(K, lower=1)
        return Kc if inf == 0 else None

    # starting point (Nocedal & Wright §16.6): one affine step from t = λ = 1, then push away from 0
    lam = np.ones(mk)
    t = np.ones(mk)
    rd = E @ x + F + GT @ lam
    rp = G @ x - h + t
    Kc = factor(lam, t)
    if Kc is None:
        return _result(qp, x_unc, lam_full, Status.NUMERICAL_ERROR, 0, t0, no_active)
    _, dlam, dt = newton(lam, t, rd, rp, lam * t, Kc)
    t = np.maximum(1.0, np.abs(t + dt))
    lam = np.maximum(1.0, np.abs(lam + dlam))

    status = Status.MAX_ITERATIONS
    best = (np.inf, x.copy(), lam.copy())
    # the smallest of each residual so far: an iteration that halves any of them makes progress (on a QP with
    # large multipliers μ can hold while the iteration closes r_d and r_p, and the largest alone would stall)
    least = np.full(3, np.inf)
    stall = 0
    it = 0
    tol_now = tol
    polished: tuple[np.ndarray, np.ndarray] | None = None
    # the iterate that met the stopping test at ``tol`` while the iteration refines past it for the polish
    converged: tuple[np.ndarray, np.ndarray, np.ndarray, int] | None = None
    for it in range(1, max_iter + 1):
        Ex, Glam = E @ x, GT @ lam
        rd = Ex + F + Glam
        rp = G @ x - h + t
        mu = float(t @ lam) / mk
        # relative to the largest term of r_d (as OSQP and Clarabel measure it): with large multipliers or
        # rows of very different scales Ex and Gᵀλ cancel to a rounding floor above tol·(1 + ‖F‖∞)
        nd = float(abs(rd).max()) / max(scale_d, float(abs(Ex).max()), float(abs(Glam).max()))
        npr = float(abs(rp).max()) / scale_p
        if nd <= tol_now and npr <= tol_now and mu <= tol_now:
            status = Status.OPTIMAL
            if not polish:
                break
            pol = _polish(E, F, G, h, Lc, x, lam, lam > t)
            if pol[0] is not x or tol_now < tol:
                polished = pol
                break
            # the rows with λ > t were not yet the active set: a few more Newton steps
            converged = (x.copy(), lam.copy(), t.copy(), it)
            tol_now = tol * _REFINE
            status = Status.MAX_ITERATIONS
        merit = max(nd, npr, mu)
        if merit < 0.5 * best[0]:
            best = (merit, x.copy(), lam.copy())
        now = np.array([nd, npr, mu])
        if np.any(now < 0.5 * least):
            stall = 0
        else:
            stall += 1
        np.minimum(least, now, out=least)
        # λ diverging along y = λ/‖λ‖₁ with γᵀy < 0 suggests a Farkas certificate (Gᵀy = 0, hᵀy < 0);
        # stop and let the phase-1 LP below decide
        lsum = float(lam.sum())
        if lsum > 1e8 * scale_d and float(h @ lam) < 0.0:
            status = Status.INFEASIBLE
            break
        if stall > 15:
            status = Status.NUMERICAL_ERROR
            break
        Kc = factor(lam, t)
        if Kc is None:
            status = Status.NUMERICAL_ERROR
            break
        # predictor
        _, dl_a, dt_a = newton(lam, t, rd, rp, t * lam, Kc)
        a_aff = min(_max_step(t, dt_a), _max_step(lam, dl_a))
        mu_aff = float((t + a_aff * dt_a) @ (lam + a_aff * dl_a)) / mk
        sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
        # corrector (3.14) combined with the predictor (3.15)
        rc = t * lam + dt_a * dl_a - sigma * mu
        dx, dl, dt = newton(lam, t, rd, rp, rc, Kc)
        alpha = min(1.0, step_fraction * min(_max_step(t, dt), _max_step(lam, dl)))
        x = x + alpha * dx
        t = t + alpha * dt
        lam = lam + alpha * dl
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(lam))):
            status = Status.NUMERICAL_ERROR
            break
        np.maximum(t, 1e-300, out=t)
        np.maximum(lam, 1e-300, out=lam)

    if status != Status.OPTIMAL and converged is not None:
        # refining past tol broke down (at a degenerate vertex or with rows of very different scales the
        # residuals have a rounding floor above tol·_REFINE, and λ/t then overflows K): the iterate that met
        # the stopping test at tol stands, and its answer is the one certified
        x, lam, t, it = converged
        status = Status.OPTIMAL
    if status != Status.OPTIMAL:
        if not np.all(np.isfinite(x)):
            x, lam = best[1], best[2]
        if status == Status.INFEASIBLE:
            # λ diverging only suggests infeasibility: finish's phase-1 LP decides
            status = Status.NUMERICAL_ERROR
    act = lam > t
    if polished is not None:
        x, lam = polished
    elif polish:
        x, lam = _polish(E, F, G, h, Lc, x, lam, act)
    lam_full[keep] = lam
    return _result(qp, x, lam_full, status, it, t0, keep[act])


def polish(
    Lc: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    rows: np.ndarray,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Solve the equality QP on candidate active rows; None unless primal and dual feasible.

    Parameters
    ----------
    Lc : ndarray, shape (n, n)
        Lower Cholesky factor of E (LAPACK ``dpotrf`` output).
    F : ndarray, shape (n,)
    G : ndarray, shape (mk, n)
    h : ndarray, shape (mk,)
    rows : ndarray of int
        Candidate active rows, most trusted first. A row (nearly) dependent on the rows
        before it is skipped (so of a pair a ≤ x ≤ a + ε only the first is kept), then rows
        with negative multipliers are dropped once and the EQP re-solved.

    Returns
    -------
    (x, lam) with x shape (n,), lam shape (mk,), or None
    """
    n = G.shape[1]
    Einv_F = dpotrs(Lc, F, lower=1)[0]
    scale = 1.0 + float(abs(h).max())
    sel = _independent_rows(G, rows)
    for _ in range(2):
        if sel.size:
            GA = G[sel]
            Einv_GAT = dpotrs(Lc, GA.T, lower=1)[0].reshape(n, sel.size)
            lamA = np.linalg.lstsq(GA @ Einv_GAT, -(GA @ Einv_F) - h[sel], rcond=1e-12)[0]
            x = -Einv_F - Einv_GAT @ lamA
        else:
            lamA = np.zeros(0)
            x = -Einv_F
        if not np.all(np.isfinite(x)):
            return None
        neg = lamA < -1e-9 * (1.0 + float(abs(lamA).max(initial=0.0)))
        if neg.any():
            sel = sel[~neg]
            continue
        if float((G @ x - h).max()) > 1e-10 * scale:
            return None
        lam = np.zeros(G.shape[0])
        lam[sel] = np.maximum(lamA, 0.0)
        return x, lam
    return None


def _independent_rows(G: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The rows (in the given order) whose normalised direction is not in the span of earlier ones."""
    rows = np.asarray(rows, dtype=int)
    if rows.size == 0:
        return rows
    U = G[rows]
    U = U / np.maximum(np.linalg.norm(U, axis=1), 1e-300)[:, None]
    keep: list[int] = []
    Q = np.zeros((G.shape[1], 0))
    for k in range(rows.size):
        v = U[k] - Q @ (Q.T @ U[k])
        v = v - Q @ (Q.T @ v)  # re-orthogonalise
        nv = float(np.linalg.norm(v))
        if nv > 1e-9:
            keep.append(k)
            Q = np.column_stack([Q, v / nv])
            if Q.shape[1] == G.shape[1]:
                break
    return rows[keep]


def _polish(
    E: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    Lc: np.ndarray,
    x: np.ndarray,
    lam: np.ndarray,
    act: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`polish` on the rows with λᵢ > tᵢ (largest λ first); keep it only if its KKT error is smaller.

    Returns
    -------
    x : ndarray, shape (n,)
    lam : ndarray, shape (mk,)
    """
    idx = np.flatnonzero(act)
    idx = idx[np.argsort(-lam[idx], kind="stable")]
    pol = polish(Lc, F, G, h, idx)
    if pol is None:
        return x, lam
    xp, lp = pol

    def err(xx: np.ndarray, ll: np.ndarray) -> float:
        s = G @ xx - h
        return max(float(abs(E @ xx + F + G.T @ ll).max()), float(np.maximum(s, 0.0).max()), float(abs(ll * s).max()))

    return (xp, lp) if err(xp, lp) <= err(x, lam) else (x, lam)
