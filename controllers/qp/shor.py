"""Shor's r-algorithm (thesis §3.5, eqs. 3.23–3.29) and its use on the MPC QP.

:func:`r_algorithm` minimises a convex, possibly nonsmooth function given a
subgradient oracle. Each iteration steps against the subgradient in a
transformed space (3.28), ``x ← x − h·Bδ, δ = Bᵀg/‖Bᵀg‖``, with the step h found by
an approximate line minimum along Bδ (the adaptive forward search of Shor and
Stetsyuk's ``ralgb5``: move while the directional derivative stays positive,
enlarge h by ``q2`` every ``nh`` steps, shrink it by ``q1`` when one step sufficed),
then dilates the space along the difference of successive subgradients
(3.24–3.27): ``r = Bᵀ(g_{k+1} − g_k)``, ``ξ = r/‖r‖``, ``B ← B(I + (1/α − 1)ξξᵀ)``.
It stops on the tests (3.29), ``|x_{k+1} − x_k| ≤ δ_x|x_{k+1}|`` (componentwise, with
the scale floored at ``δ_x‖x‖∞`` so that zero components do not block the test) and
``|f_{k+1} − f_k| ≤ δ_f|f_{k+1}|``, or on a vanishing (transformed) subgradient, or on
``max_iter``.

:func:`solve` applies it to the exact-penalty form of the QP (3.23)::

    f(η) = ½ηᵀEη + ηᵀF + c·Σᵢ max(0, mᵢᵀη − γᵢ)

which has the QP's minimiser whenever c exceeds every multiplier. c starts from
an estimate (the multipliers that would hold the violated rows of the
unconstrained optimum active) and grows tenfold while the minimiser stays
infeasible. The r-algorithm gives x to about 1e-7; the rows then found active
are used to recover the multipliers (an NNLS on those rows) and, with
``polish=True``, to re-solve the equality QP on them exactly. The result is called
optimal only when the KKT residuals of the returned (x, λ) are small.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpotrs
from scipy.optimize import nnls

from controllers.errors import ProblemError
from controllers.qp.pdip import polish as polish_eqp
from controllers.qp.problem import QP, QPResult, Status, check_warm_start, finish, kkt_residuals

__all__ = ["RAlgResult", "r_algorithm", "solve"]

METHOD = "shor"

#: scaled KKT residual above which a result is not called optimal (stricter than 1e-6: an
#: unpolished r-algorithm point is accurate to ~1e-7, and x errors go like √(complementarity))
ACCEPT_TOL = 1e-9
#: penalty growth factor and number of increases while the penalised minimiser is infeasible
_C_GROWTH = 10.0
_C_TRIES = 5


@dataclass
class RAlgResult:
    """Outcome of :func:`r_algorithm`.

    Attributes
    ----------
    x : ndarray, shape (n,)
        The best point found (lowest f).
    f : float
        f(x).
    iterations : int
        Space-dilation iterations.
    evaluations : int
        Calls of the oracle.
    converged : bool
        True when a stopping test (3.29) or the subgradient test fired, False on ``max_iter``.
    message : str
        Which test stopped the iteration.
    """

    x: np.ndarray
    f: float
    iterations: int
    evaluations: int
    converged: bool
    message: str


def r_algorithm(
    f_and_subgrad: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    *,
    alpha: float = 3.0,
    h0: float = 1.0,
    q1: float = 0.9,
    q2: float = 1.1,
    nh: int = 3,
    max_iter: int = 5000,
    xtol: float = 1e-8,
    ftol: float = 1e-8,
    gtol: float = 1e-14,
    max_line_steps: int = 500,
) -> RAlgResult:
    """Minimise a convex (nonsmooth) function with Shor's r-algorithm.

    Parameters
    ----------
    f_and_subgrad : callable
        ``x -> (f(x), g)`` with g, shape (n,), a subgradient at x.
    x0 : array_like, shape (n,)
        Starting point.
    alpha : float
        Space-dilation coefficient α > 1 (3.26); 2–4 is usual.
    h0 : float
        Initial step length (in the original space at the first iteration).
    q1, q2 : float
        Step shrink factor when one line step sufficed (≤ 1) and growth factor every ``nh``
        line steps (≥ 1).
    nh : int
        Line steps between step enlargements.
    max_iter : int
        Iteration limit.
    xtol, ftol : float
        δ_x and δ_f of the stopping tests (3.29).
    gtol : float
        Stop when the transformed subgradient norm falls below this.
    max_line_steps : int
        Cap on the forward steps of one line search.

    Returns
    -------
    RAlgResult
    """
    if not alpha > 1.0:
        raise ProblemError(f"r_algorithm: the dilation coefficient alpha must be > 1, got {alpha}")
    if not h0 > 0.0:
        raise ProblemError(f"r_algorithm: the initial step h0 must be > 0, got {h0}")
    x = np.array(x0, dtype=float).reshape(-1)
    n = x.size
    B = np.eye(n)
    f, g0 = f_and_subgrad(x)
    evals = 1
    fbest, xbest = float(f), x.copy()
    beta_m1 = 1.0 / alpha - 1.0
    hs = float(h0)
    it = 0
    g0 = np.asarray(g0, dtype=float)
    if not np.all(np.isfinite(g0)) or not np.isfinite(f):
        return RAlgResult(xbest, fbest, 0, evals, False, "non-finite value or subgradient at x0")
    for it in range(1, max_iter + 1):
        gt = B.T @ g0
        ng = float(np.sqrt(gt @ gt))
        if ng <= gtol:
            return RAlgResult(xbest, fbest, it, evals, True, "transformed subgradient vanished")
        dx = B @ (gt / ng)
        x_prev, f_prev = x.copy(), float(f)
        ls = 0
        while True:
            x = x - hs * dx
            f, g1 = f_and_subgrad(x)
            evals += 1
            f = float(f)
            if not np.isfinite(f):
                return RAlgResult(xbest, fbest, it, evals, False, "non-finite function value")
            if f < fbest:
                fbest, xbest = f, x.copy()
            ls += 1
            if ls % nh == 0:
                hs *= q2
            if ls >= max_line_steps or float(dx @ g1) <= 0.0:
                break
        if ls == 1:
            hs *= q1
        g1 = np.asarray(g1, dtype=float)
        # stopping tests (3.29)
        ax = np.abs(x)
        floor = xtol * float(ax.max())
        if (
            np.all(np.abs(x - x_prev) <= xtol * np.maximum(ax, floor) + 1e-300)
            and abs(f - f_prev) <= ftol * abs(f) + 1e-300
        ):
            return RAlgResult(xbest, fbest, it, evals, True, "step and function change below tolerance")
        r = B.T @ (g1 - g0)
        nr = float(np.sqrt(r @ r))
        if nr > 1e-300:
            xi = r / nr
            B += beta_m1 * np.outer(B @ xi, xi)
        g0 = g1
    return RAlgResult(xbest, fbest, it, evals, False, "iteration limit")


def _result(qp: QP, x: np.ndarray, lam: np.ndarray, status: Status, it: int, t0: float, active: np.ndarray) -> QPResult:
    return finish(qp, x, lam, status, it, t0, METHOD, active)


def _multipliers(E: np.ndarray, F: np.ndarray, G: np.ndarray, x: np.ndarray, act: np.ndarray) -> np.ndarray:
    """λ ≥ 0 on the rows ``act`` minimising ‖Ex + F + G_actᵀλ‖ (NNLS)."""
    lam = np.zeros(G.shape[0])
    if act.size:
        lam[act] = nnls(G[act].T, -(E @ x + F))[0]
    return lam


def solve(
    qp: QP,
    warm_start: QPResult | np.ndarray | None = None,
    *,
    alpha: float = 3.0,
    penalty: float | None = None,
    max_iter: int = 5000,
    xtol: float = 1e-8,
    ftol: float = 1e-8,
    polish: bool = True,
    accept_tol: float = ACCEPT_TOL,
) -> QPResult:
    """Solve ``qp`` with Shor's r-algorithm on the exact-penalty function.

    Parameters
    ----------
    qp : QP
        ½xᵀEx + xᵀF subject to Mx ≤ γ (rows with γ = +inf are ignored).
    warm_start : QPResult or ndarray of shape (n,), optional
        Starting point (the previous x); its multipliers, if any, raise the penalty estimate.
    alpha : float
        Space-dilation coefficient (3.26).
    penalty : float, optional
        Penalty weight c; default: estimated, then increased while the minimiser is infeasible.
    max_iter : int
        r-algorithm iteration limit per penalty value.
    xtol, ftol : float
        δ_x, δ_f of (3.29).
    polish : bool
        Re-solve the equality QP on the rows found active (kept only when feasible with λ ≥ 0).
    accept_tol : float
        Optimal only when every KKT residual ≤ accept_tol·(1 + max(|F|, |γ|)).

    Returns
    -------
    QPResult
        ``iterations`` sums the r-algorithm iterations over the penalty values tried.
    """
    t0 = time.perf_counter()
    n, m = qp.n, qp.m
    E, F = qp.E, qp.F
    Lc = qp.cholesky(METHOD)
    warm_start = check_warm_start(qp, warm_start, METHOD)
    x_unc = -dpotrs(Lc, F, lower=1)[0]
    lam_full = np.zeros(m)
    none = np.zeros(0, dtype=int)
    if np.any(qp.gamma == -np.inf):
        return _result(qp, x_unc, lam_full, Status.INFEASIBLE, 0, t0, none)
    keep = np.flatnonzero(qp.gamma < np.inf)
    G, h = qp.M[keep], qp.gamma[keep]
    if keep.size == 0 or float((G @ x_unc - h).max()) <= 0.0:
        return _result(qp, x_unc, lam_full, Status.OPTIMAL, 0, t0, none)
    fin_scale = 1.0 + max(float(abs(F).max()), float(abs(h).max()))
    hscale = 1.0 + float(abs(h).max())

    x = x_unc
    lam_hint = 0.0
    if isinstance(warm_start, QPResult):
        x = np.asarray(warm_start.x, dtype=float).copy()
        lam_hint = float(np.max(warm_start.lam[keep], initial=0.0))
    elif warm_start is not None:
        x = warm_start.copy()

    # penalty estimate: multipliers holding the violated rows of the unconstrained optimum active
    viol = G @ x_unc - h
    V = np.flatnonzero(viol > 0.0)
    GV = G[V]
    Einv_GVT = dpotrs(Lc, GV.T, lower=1)[0].reshape(n, V.size)
    lamV = np.linalg.lstsq(GV @ Einv_GVT, viol[V], rcond=1e-12)[0]
    est = max(float(np.max(np.abs(lamV), initial=0.0)), lam_hint)
    c = float(penalty) if penalty is not None else 10.0 * (1.0 + est)
    h0 = max(float(np.sqrt(np.sum((Einv_GVT @ lamV) ** 2))), 1e-8 * (1.0 + float(abs(x_unc).max())))

    total_it = 0
    converged = False
    tries = 1 if penalty is not None else _C_TRIES
    for _ in range(tries):
        cc = c

        def fg(eta: np.ndarray, cc: float = cc) -> tuple[float, np.ndarray]:
            Ee = E @ eta
            s = G @ eta - h
            pos = s > 0.0
            val = 0.5 * float(eta @ Ee) + float(eta @ F) + cc * float(s[pos].sum())
            return val, Ee + F + cc * (G[pos].sum(axis=0))

        out = r_algorithm(fg, x, alpha=alpha, h0=h0, max_iter=max_iter, xtol=xtol, ftol=ftol)
        total_it += out.iterations
        x = out.x
        converged = out.converged
        if float((G @ x - h).max()) <= 1e-7 * hscale:
            break
        c *= _C_GROWTH
        h0 = max(h0, 1e-8 * (1.0 + float(abs(x).max())))

    s = G @ x - h
    act_tol = 1e-6 * hscale
    act = np.flatnonzero(s >= -act_tol)
    lam = _multipliers(E, F, G, x, act)
    if polish:
        # candidates: rows carrying NNLS multipliers (largest first), then the other near-active rows
        order = act[np.argsort(-lam[act], kind="stable")]
        pol = polish_eqp(Lc, F, G, h, order)
        if pol is not None:
            x, lam = pol
    lam_full[keep] = lam
    active = keep[lam > 0.0]
    # claimed optimal only when the (polished) point passes this test; finish certifies the claim and
    # lets a phase-1 LP tell an empty feasible set from a non-converged run
    ok = max(kkt_residuals(qp, x, lam_full)) <= accept_tol * fin_scale
    status = Status.OPTIMAL if ok else Status.NUMERICAL_ERROR if converged else Status.MAX_ITERATIONS
    return _result(qp, x, lam_full, status, total_it, t0, active)
