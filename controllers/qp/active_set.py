"""Primal active-set method for the Laguerre MPC QP (thesis §3.2, eqs. 3.1–3.5).

The QP ``min ½xᵀEx + xᵀF  s.t.  Mx ≤ γ`` is first turned into a least-distance
problem: with the Cholesky factor E = LLᵀ and z = Lᵀx it reads::

    min ½‖z‖² + fᵀz   s.t.   Â z ≤ b,      f = L⁻¹F,  Â = M L⁻ᵀ (rows normalised)

so the Hessian is the identity and the equality-constrained sub-problem on a
working set W is a range-space solve with the Gram matrix ``P_WW = Â_W Â_Wᵀ``
(``P = ÂÂᵀ`` is formed once per (E, M) pair: :class:`Factor`, which a
:class:`~controllers.qp.QPSolver` keeps, since MPC re-solves with the same E and M
and a new F, γ every sample).  Each iteration

1. solves the EQP on W: λ_W = −P_WW⁻¹ Â_W g, p = −g − Â_Wᵀλ_W  (g = z + f; this
   p equals the null-space step −ZZᵀ∇f of (3.1) in the z metric);
2. if p ≠ 0 takes the longest feasible step ᾱ (3.2) capped at 1 and adds the
   blocking constraint (3.4–3.5);
3. if p = 0 tests the multiplier signs (3.3): all λ_W ≥ 0 is optimal, otherwise
   the constraint with the most negative multiplier leaves W.

Degeneracy: ties in the ratio test go to the smallest index, and after a few
consecutive zero-length steps the dropping rule switches to Bland's
smallest-index rule, which rules out cycling.

Feasible start, in this order: the warm start's working set (the EQP point of
the previous active set, when feasible); the unconstrained optimum when feasible,
else a greedy start (add the most violated row to W and move to the EQP point of
W, at most n times, counted as iterations); the warm start's x when feasible;
otherwise an elastic phase 1 that runs the
same iteration on ``min ½‖z + f‖² + ρs + ½s²  s.t.  Âz − s ≤ b, s ≥ 0`` from the
trivially feasible (z₀, s₀ = max violation) and stops as soon as s reaches 0.
If it ends with s > 0 for a huge ρ the problem is declared infeasible (checked
against a HiGHS phase-1 LP before saying so).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg.lapack import dposv as _dposv
from scipy.linalg.lapack import dpotrf as _dpotrf

from controllers.qp.problem import QP, QPResult, Status, check_warm_start, finish, is_infeasible, phase1_lp

__all__ = ["Factor", "is_infeasible", "phase1_lp", "solve", "solve_factored"]

METHOD = "active_set"

#: a row whose norm in the z metric is below this (relative) is treated as 0ᵀx ≤ γ
_ZERO_ROW = 1e-13
#: relative independence threshold for rows of a warm-start working set
_DEP_TOL = 1e-9
#: consecutive zero-length steps after which the dropping rule becomes Bland's
_BLAND_AFTER = 3
#: elastic phase-1 penalty growth and number of increases before declaring infeasible
_RHO_GROWTH = 1e3
_RHO_TRIES = 3
_EMPTY = np.zeros(0)


class Factor:
    """What depends only on (E, M): computed once per solve, or once per :class:`~controllers.qp.QPSolver`.

    Parameters
    ----------
    qp : QP
        Its E (positive definite) and M; F and γ are not read.
    """

    __slots__ = ("A", "LT", "Linv", "LinvT", "P", "all_nonzero", "elastic", "nonzero", "rnorm")

    def __init__(self, qp: QP) -> None:
        M = qp.M
        L = qp.cholesky(METHOD)
        Linv = np.linalg.inv(L)
        A = M @ Linv.T
        rnorm = np.sqrt(np.einsum("ij,ij->i", A, A))
        big = float(np.max(rnorm, initial=0.0))
        nonzero = rnorm > _ZERO_ROW * max(big, 1.0)
        safe = np.where(nonzero, rnorm, 1.0)
        A = A / safe[:, None]
        A[~nonzero] = 0.0
        self.Linv = Linv
        self.LT = np.ascontiguousarray(L.T)
        self.LinvT = np.ascontiguousarray(Linv.T)
        self.A = A
        self.rnorm = safe
        self.nonzero = nonzero
        self.all_nonzero = bool(nonzero.all())
        self.P = A @ A.T
        self.elastic: tuple[np.ndarray, np.ndarray] | None = None


def _core(
    A: np.ndarray,
    P: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    w: np.ndarray,
    W: list[int],
    max_iter: int,
    stop_row: int = -1,
) -> tuple[np.ndarray, list[int], np.ndarray, str, int]:
    """Primal active set for ``min ½‖w‖² + cᵀw s.t. Aw ≤ b`` from a feasible ``w``.

    Parameters
    ----------
    A : ndarray, shape (m, d)
        Constraint rows.
    P : ndarray, shape (m, m)
        Gram matrix ``A Aᵀ``.
    b : ndarray, shape (m,)
    c : ndarray, shape (d,)
    w : ndarray, shape (d,)
        Feasible start (a modified copy is returned).
    W : list of int
        Initial working set: linearly independent rows active at ``w``.
    max_iter : int
    stop_row : int
        Return ``"stopped"`` as soon as this row becomes active (phase 1).

    Returns
    -------
    w, W, lam_W, outcome, iterations
        ``outcome`` is ``"optimal"``, ``"stopped"``, ``"max_iterations"`` or ``"singular"``.
    """
    m = A.shape[0]
    inW = np.zeros(m, dtype=bool)
    inW[W] = True
    w = w.copy()
    r = b - A @ w  # slacks, kept up to date along the steps
    zero_steps = 0
    lam = _EMPTY
    it = 0
    inf_row = np.full(m, np.inf)
    while it < max_iter:
        it += 1
        g = w + c
        gmax = float(abs(g).max())
        if W:
            Wa = np.array(W)
            AW = A.take(Wa, 0)
            _, lam, info = _dposv(P.take(Wa, 0).take(Wa, 1), -(AW @ g))
            if info != 0:
                # rounding made W dependent: keep an independent subset and carry on
                Wi = _independent(A, P, W)
                if len(Wi) == len(W):
                    return w, W, lam, "singular", it
                inW[:] = False
                W = Wi
                inW[W] = True
                continue
            p = -g - AW.T @ lam
        else:
            lam = _EMPTY
            p = -g
        pmax = float(abs(p).max())
        # with as many independent rows in W as dimensions p is 0 exactly, whatever rounding leaves in it: a
        # step along it would add a row that makes W dependent (at a degenerate vertex the method then drops
        # that row and adds it again forever)
        if len(W) < A.shape[1] and pmax > 1e-11 * (1.0 + gmax):
            Ap = A @ p
            cand = Ap > 1e-12 * pmax
            cand[inW] = False
            block = -1
            alpha = 1.0
            if cand.any():
                ratios = np.divide(np.maximum(r, 0.0), Ap, out=inf_row.copy(), where=cand)
                k = int(ratios.argmin())
                amin = float(ratios[k])
                if amin < 1.0:
                    # Bland's tie break: the smallest index among (near) ties; argmin already
                    # returns the first minimum, widen it to near ties
                    block = int(np.flatnonzero(ratios <= amin + 1e-14 * (1.0 + amin))[0])
                    alpha = amin
            if block >= 0:
                w += alpha * p
                r -= alpha * Ap
                r[block] = 0.0
                W.append(block)
                inW[block] = True
                zero_steps = zero_steps + 1 if alpha <= 1e-14 else 0
                if block == stop_row:
                    return w, W, lam, "stopped", it
                continue
            w += p
            r -= Ap
            zero_steps = 0
        # here w minimises the objective on W (either p = 0 or a full step was taken);
        # lam is also the multiplier at the new w because g + p = −A_Wᵀ lam
        if not W:
            return w, W, lam, "optimal", it
        neg = lam < -1e-10 * (1.0 + gmax)
        if not neg.any():
            return w, W, lam, "optimal", it
        if zero_steps >= _BLAND_AFTER:
            cand_drop = np.flatnonzero(neg)
            j = int(cand_drop[np.argmin(np.asarray(W)[cand_drop])])
        else:
            j = int(lam.argmin())
        inW[W[j]] = False
        del W[j]
    return w, W, lam, "max_iterations", it


def _eqp_point(
    A: np.ndarray,
    P: np.ndarray,
    b: np.ndarray,
    f: np.ndarray,
    W: list[int],
) -> tuple[np.ndarray, np.ndarray] | None:
    """argmin ½‖z‖² + fᵀz subject to A_W z = b_W and its multipliers (None if P_WW is singular)."""
    Wa = np.array(W)
    AW = A.take(Wa, 0)
    _, lam, info = _dposv(P.take(Wa, 0).take(Wa, 1), -(AW @ f) - b.take(Wa))
    if info != 0:
        return None
    return -f - AW.T @ lam, lam


def _greedy_start(
    A: np.ndarray,
    P: np.ndarray,
    b: np.ndarray,
    f: np.ndarray,
    z0: np.ndarray,
    ftol: float,
) -> tuple[np.ndarray, list[int], int] | None:
    """A feasible (z, W, steps) from z₀ by adding the most violated row to W, at most d times.

    Each z is the EQP point of W, so W is active at the returned z. None when that does
    not reach feasibility (then the elastic phase 1 takes over).
    """
    d = A.shape[1]
    W: list[int] = []
    z = z0
    for _ in range(d + 1):
        viol = A @ z - b
        j = int(viol.argmax())
        if viol[j] <= ftol:
            return z, W, len(W)
        if len(W) == d or j in W:
            return None
        W.append(j)
        eqp = _eqp_point(A, P, b, f, W)
        if eqp is None:
            return None
        z = eqp[0]
    return None


def _independent(A: np.ndarray, P: np.ndarray, W: list[int]) -> list[int]:
    """The rows of W (in order) that are linearly independent of the earlier ones.

    The Cholesky pivots of the Gram matrix P_WW are the distances of each (unit) row from
    the span of the rows before it, the same numbers as the diagonal of R in A_Wᵀ = QR;
    the QR is only done when some pivot is small.
    """
    if not W:
        return []
    Wa = np.array(W)
    c, info = _dpotrf(P.take(Wa, 0).take(Wa, 1), lower=1)
    if info == 0 and float(np.abs(c.diagonal()).min()) > _DEP_TOL:
        return list(W)
    R: np.ndarray = np.linalg.qr(A.take(Wa, 0).T, mode="r")  # type: ignore[assignment]  # mode="r": R only
    k = min(R.shape)
    diag = np.abs(np.diag(R)[:k])
    return [W[i] for i in range(k) if diag[i] > _DEP_TOL]


def _result(qp: QP, x: np.ndarray, lam: np.ndarray, status: Status, it: int, t0: float, active: np.ndarray) -> QPResult:
    return finish(qp, x, lam, status, it, t0, METHOD, active)


def solve(
    qp: QP, warm_start: QPResult | np.ndarray | None = None, *, max_iter: int | None = None, feas_tol: float = 1e-9
) -> QPResult:
    """Solve ``qp`` with the primal active-set method.

    Parameters
    ----------
    qp : QP
        ½xᵀEx + xᵀF subject to Mx ≤ γ (rows with γ = +inf are ignored).
    warm_start : QPResult or ndarray of shape (n,), optional
        The previous result: its working set ``active`` (and ``x``) seed the start.
        An array is taken as a primal guess, used when feasible.
    max_iter : int, optional
        Iteration limit (working-set changes); default ``10(m + n) + 100``.
    feas_tol : float
        Relative feasibility tolerance used to accept a starting point.

    Returns
    -------
    QPResult
        ``active`` is the final working set (original row indices).
    """
    t0 = time.perf_counter()
    return solve_factored(qp, Factor(qp), warm_start, max_iter=max_iter, feas_tol=feas_tol, t0=t0)


def solve_factored(
    qp: QP,
    fac: Factor,
    warm_start: QPResult | np.ndarray | None = None,
    *,
    max_iter: int | None = None,
    feas_tol: float = 1e-9,
    t0: float | None = None,
) -> QPResult:
    """:func:`solve` with the factorisation of (E, M) given (a :class:`~controllers.qp.QPSolver` keeps it).

    Parameters
    ----------
    qp : QP
    fac : Factor
        ``Factor(qp')`` of a QP with the same E and M.
    warm_start, max_iter, feas_tol
        As :func:`solve`.
    t0 : float, optional
        ``time.perf_counter()`` at the start of the solve (default: now).

    Returns
    -------
    QPResult
    """
    if t0 is None:
        t0 = time.perf_counter()
    n, m = qp.n, qp.m
    f = fac.Linv @ qp.F
    z0 = -f
    lam_full = np.zeros(m)
    if max_iter is None:
        max_iter = 10 * (m + n) + 100

    ws_x: np.ndarray | None = None
    ws_active: np.ndarray | None = None
    warm_start = check_warm_start(qp, warm_start, METHOD)
    if isinstance(warm_start, QPResult):
        ws_x = np.asarray(warm_start.x, dtype=float)
        if warm_start.active is not None and len(warm_start.active):
            ws_active = np.asarray(warm_start.active, dtype=int)
    elif warm_start is not None:
        ws_x = warm_start

    gamma = qp.gamma
    gmax, gmin = float(gamma.max(initial=-np.inf)), float(gamma.min(initial=np.inf))
    if gmin == -np.inf:
        return _result(qp, qp.unconstrained(), lam_full, Status.INFEASIBLE, 0, t0, np.zeros(0, dtype=int))
    if gmax < np.inf and fac.all_nonzero:
        rows_idx = None
        A, P, b = fac.A, fac.P, gamma / fac.rnorm
    else:
        finite = gamma < np.inf
        # zero rows: 0 ≤ γ must hold, then they are dropped
        zero_rows = finite & ~fac.nonzero
        if zero_rows.any() and np.any(gamma[zero_rows] < -feas_tol * (1.0 + np.max(np.abs(gamma[finite])))):
            return _result(qp, qp.unconstrained(), lam_full, Status.INFEASIBLE, 0, t0, np.zeros(0, dtype=int))
        rows_idx = np.flatnonzero(finite & fac.nonzero)
        A = fac.A[rows_idx]
        P = fac.P[np.ix_(rows_idx, rows_idx)]
        b = gamma[rows_idx] / fac.rnorm[rows_idx]
    mr = A.shape[0]
    if mr == 0:
        x = fac.LinvT @ z0
        return _result(qp, x, lam_full, Status.OPTIMAL, 0, t0, np.zeros(0, dtype=int))
    ftol = feas_tol * (1.0 + float(abs(b).max()))

    def to_reduced(idx: np.ndarray) -> list[int]:
        if rows_idx is None:
            return [int(i) for i in idx[(idx >= 0) & (idx < m)]]
        pos = np.full(m, -1)
        pos[rows_idx] = np.arange(mr)
        return [int(pos[i]) for i in idx if 0 <= i < m and pos[i] >= 0]

    z: np.ndarray | None = None
    W: list[int] = []
    it_total = 0
    # 1. the previous working set
    if ws_active is not None:
        Wc = _independent(A, P, to_reduced(ws_active))[: A.shape[1]]
        if Wc:
            eqp = _eqp_point(A, P, b, f, Wc)
            if eqp is not None and float((A @ eqp[0] - b).max()) <= ftol:
                z, W = eqp[0], Wc
                if float(eqp[1].min()) >= -1e-10 * (1.0 + float(abs(f).max())):
                    # the previous active set is still optimal: done (the MPC common case)
                    return _finish(qp, fac, rows_idx, z, W, eqp[1], "optimal", 1, t0)
    # 2. the unconstrained optimum, or a greedy start: add the most violated row and move to
    #    the EQP point of the rows so far, until feasible (often already the optimum)
    if z is None:
        g = _greedy_start(A, P, b, f, z0, ftol)
        if g is not None:
            z, W, it_total = g
    # 3. the previous x (a feasible point, though maybe far from the new optimum)
    if z is None and ws_x is not None:
        zc = fac.LT @ ws_x
        viol = A @ zc - b
        if np.all(viol <= ftol):
            z = zc
            act = np.flatnonzero(viol >= -ftol)
            pref = to_reduced(ws_active) if ws_active is not None else []
            order = [i for i in pref if i in set(act.tolist())] + [i for i in act.tolist() if i not in pref]
            W = _independent(A, P, order)[: A.shape[1]]
    # 4. elastic phase 1
    if z is None:
        if rows_idx is None:
            if fac.elastic is None:
                fac.elastic = _elastic(A, P)
            elastic = fac.elastic
        else:
            elastic = None
        z, W, it1, infeasible = _phase1(A, P, b, f, z0, ftol, max_iter, elastic)
        it_total += it1
        if infeasible:
            # confirm with an independent LP before declaring infeasibility
            keep = np.flatnonzero(gamma < np.inf)
            xf, v = phase1_lp(qp.M[keep], gamma[keep])
            scale = 1.0 + float(np.max(np.abs(gamma[keep])))
            if xf is None or v > 1e-9 * scale:
                x = fac.LinvT @ z
                return _result(qp, x, lam_full, Status.INFEASIBLE, it_total, t0, np.zeros(0, dtype=int))
            z = fac.LT @ xf
            W = []
        elif z is None:
            x = fac.LinvT @ z0
            return _result(qp, x, lam_full, Status.MAX_ITERATIONS, it_total, t0, np.zeros(0, dtype=int))

    w, W, lamW, outcome, it2 = _core(A, P, b, f, z, W, max_iter - it_total)
    return _finish(qp, fac, rows_idx, w, W, lamW, outcome, it_total + it2, t0)


def _finish(
    qp: QP,
    fac: Factor,
    rows_idx: np.ndarray | None,
    w: np.ndarray,
    W: list[int],
    lamW: np.ndarray,
    outcome: str,
    it: int,
    t0: float,
) -> QPResult:
    """Map the z-space answer back to x, multipliers to the original rows."""
    x = fac.LinvT @ w
    lam_full = np.zeros(qp.m)
    Warr = np.array(W, dtype=int)
    orig = Warr if rows_idx is None else rows_idx[Warr]
    if outcome == "optimal":
        if Warr.size:
            lam_full[orig] = np.maximum(lamW, 0.0) / fac.rnorm[orig]
        status = Status.OPTIMAL
    elif outcome == "max_iterations":
        status = Status.MAX_ITERATIONS
    else:
        status = Status.NUMERICAL_ERROR
    orig.sort()
    return _result(qp, x, lam_full, status, it, t0, orig)


def _elastic(A: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and Gram matrix of the elastic phase-1 problem in (z, s)."""
    mr, d = A.shape
    A1 = np.zeros((mr + 1, d + 1))
    A1[:mr, :d] = A
    A1[:mr, d] = -1.0
    A1[mr, d] = -1.0
    P1 = np.ones((mr + 1, mr + 1))
    P1[:mr, :mr] += P
    return A1, P1


def _phase1(
    A: np.ndarray,
    P: np.ndarray,
    b: np.ndarray,
    f: np.ndarray,
    z0: np.ndarray,
    ftol: float,
    max_iter: int,
    elastic: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray | None, list[int], int, bool]:
    """Elastic phase 1: a feasible z and working set, or evidence of infeasibility.

    Returns
    -------
    z : ndarray, shape (d,) or None
        Feasible point (``None`` when the iteration limit was hit); on infeasibility
        the elastic minimiser (finite).
    W : list of int
        Working set valid at z for the original problem.
    iterations : int
    infeasible : bool
    """
    mr, d = A.shape
    A1, P1 = elastic if elastic is not None else _elastic(A, P)
    b1 = np.zeros(mr + 1)
    b1[:mr] = b
    viol = A @ z0 - b
    k = int(np.argmax(viol))
    w = np.empty(d + 1)
    w[:d] = z0
    w[d] = viol[k]
    rho = 10.0 * (1.0 + float(abs(f).max()) + float(abs(b).max()))
    c1 = np.zeros(d + 1)
    c1[:d] = f
    W = [k]
    it = 0
    for _ in range(_RHO_TRIES):
        c1[d] = rho
        w, W, _lam, outcome, it1 = _core(A1, P1, b1, c1, w, W, max_iter - it, stop_row=mr)
        it += it1
        if outcome == "stopped":
            # with the s ≥ 0 row in W, the other rows of W stay independent without the s column
            return w[:d].copy(), [i for i in W if i != mr], it, False
        if outcome == "optimal" and w[d] <= ftol:
            # without it they need not be: [aᵢ, −1] independent does not make the aᵢ independent
            return w[:d].copy(), _independent(A, P, [i for i in W if i != mr])[:d], it, False
        if outcome != "optimal":
            return None, [], it, False
        rho *= _RHO_GROWTH
    return w[:d].copy(), [], it, True
