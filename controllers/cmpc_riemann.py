"""Wang's Riemann-sum CMPC design: the independent yardstick of :func:`controllers.cmpc.design`.

I_int(τ) of (2.14) from the Sylvester equation (2.15) solved column by column
(2.16), e^{Aτ} advanced step by step, and the integrals of (2.19) as rectangle
sums with step Δτ (default 0.001/max p, as in Wang's code). It is slow and
breaks when a plant pole equals −p (A + pI singular); it exists to check the
exact design, not to be used.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from controllers.cmpc import weight_matrix
from controllers.errors import DesignError
from controllers.laguerre import Laguerre
from controllers.models import LinearModel, augment

__all__ = ["riemann_design"]


def riemann_design(
    model: LinearModel,
    p: float | Sequence[float],
    N: int | Sequence[int],
    Tp: float,
    Q: np.ndarray | float | None = None,
    R: np.ndarray | float | None = None,
    step: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(Ω, Ψ) by Wang's Riemann sum.

    Parameters
    ----------
    model, p, N, Tp, Q, R
        As :func:`controllers.cmpc.design` (``rbar="thesis"``).
    step : float, optional
        Δτ, s (default 0.001/max p).

    Returns
    -------
    omega : ndarray, shape (ΣN, ΣN)
    psi : ndarray, shape (ΣN, n + q)
    """
    aug = augment(model)
    lag = Laguerre(p, N, model.r)
    Qm = weight_matrix("Q", Q, model.q)
    Rm = weight_matrix("R", R, model.r)
    A, B, C = aug.A, aug.B, aug.C
    na = aug.n
    h = step if step is not None else 0.001 / float(np.max(lag.p))
    K = round(Tp / h)
    lus = []
    for i in range(model.r):
        M = A + lag.p[i] * np.eye(na)
        if np.linalg.cond(M) > 1e12:
            raise DesignError(f"Riemann design: A + p I is singular for input {i} (a plant pole at -p)")
        lus.append(sla.lu_factor(M))
    Eh = sla.expm(A * h)
    E = np.eye(na)
    # L_i(τ) advanced by e^{A_p h}
    Ti = [sla.expm(lag.Ap_bar[lag.block(i), lag.block(i)] * h) for i in range(model.r)]
    Ls = [lag.Lambda0[i, lag.block(i)].copy() for i in range(model.r)]
    L0 = [v.copy() for v in Ls]
    omega = np.zeros((lag.size, lag.size))
    psi = np.zeros((lag.size, na))
    CtQ = Qm
    for _ in range(K):
        E = E @ Eh
        I_all = np.zeros((na, lag.size))
        for i in range(model.r):
            Ls[i] = Ti[i] @ Ls[i]
            b = B[:, i]
            J = -np.outer(b, Ls[i]) + np.outer(E @ b, L0[i])
            acc = np.zeros(na)
            cols = []
            for k in range(lag.N[i]):
                col = sla.lu_solve(lus[i], J[:, k] - 2 * lag.p[i] * acc)
                cols.append(col)
                acc = acc + col
            I_all[:, lag.block(i)] = np.column_stack(cols)
        Phi = (C @ I_all).T  # (ΣN, q)
        omega += Phi @ CtQ @ Phi.T * h
        psi += Phi @ CtQ @ C @ E * h
    omega += np.diag(np.repeat(np.diag(Rm), lag.N))
    return 0.5 * (omega + omega.T), psi
