"""Continuous-time Laguerre networks (thesis 2.5–2.8).

For a scale factor p > 0 and N terms, L(t) = [l_1(t) … l_N(t)]ᵀ satisfies
L̇ = A_p L with L(0) = √(2p)·[1 … 1]ᵀ and A_p lower triangular with −p on the
diagonal and −2p below it. The functions are orthonormal on [0, ∞).

For several inputs the networks are stacked block-diagonally: with
Ā_p = blockdiag(A_p,i) and Λ0 = blockdiag(L_i(0)ᵀ) (shape r × ΣN), the
input-rate trajectory is u̇(t) = Λ(t) η with Λ(t) = Λ0 e^{Ā_pᵀ t}.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from controllers.errors import DesignError

__all__ = ["Laguerre", "a_p", "l0", "laguerre_integral", "laguerre_t"]


def _check(p: float, N: int) -> tuple[float, int]:
    try:
        pf = float(p)
    except (TypeError, ValueError):
        raise DesignError(f"Laguerre pole p must be a number, got {p!r}") from None
    if not (pf > 0 and np.isfinite(pf)):
        raise DesignError(f"Laguerre pole p must be positive and finite, got {p!r}")
    if isinstance(N, bool) or int(N) != N or int(N) < 1:
        raise DesignError(f"Laguerre order N must be an integer ≥ 1, got {N!r}")
    return pf, int(N)


def a_p(p: float, N: int) -> np.ndarray:
    """A_p of (2.7), shape (N, N)."""
    p, N = _check(p, N)
    return -p * np.eye(N) - 2.0 * p * np.tril(np.ones((N, N)), -1)


def l0(p: float, N: int) -> np.ndarray:
    """L(0) = √(2p)·1, shape (N,)."""
    p, N = _check(p, N)
    return np.full(N, np.sqrt(2.0 * p))


def laguerre_t(p: float, N: int, t: float | np.ndarray) -> np.ndarray:
    """L(t) = e^{A_p t} L(0) (2.8); shape (N, len(t)) (time last), (N,) for scalar t."""
    Ap, L0 = a_p(p, N), l0(p, N)
    ts = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.column_stack([sla.expm(Ap * tk) @ L0 for tk in ts]) if ts.size else np.zeros((N, 0))
    return out[:, 0] if np.ndim(t) == 0 else out


def laguerre_integral(p: float, N: int, tau: float | np.ndarray) -> np.ndarray:
    """∫₀^τ L(γ) dγ = A_p⁻¹ (e^{A_p τ} − I) L(0); shape (N, len(tau)), (N,) for scalar τ."""
    Ap, L0 = a_p(p, N), l0(p, N)
    taus = np.atleast_1d(np.asarray(tau, dtype=float))
    out = (
        np.column_stack([np.linalg.solve(Ap, (sla.expm(Ap * tk) - np.eye(N)) @ L0) for tk in taus])
        if taus.size
        else np.zeros((N, 0))
    )
    return out[:, 0] if np.ndim(tau) == 0 else out


class Laguerre:
    """Stacked Laguerre networks for r inputs.

    Parameters
    ----------
    p : float or sequence of float
        Scale factor per input (a scalar is shared), 1/s.
    N : int or sequence of int
        Number of terms per input.
    r : int
        Number of inputs (needed when both p and N are scalars).

    Attributes
    ----------
    p : ndarray, shape (r,)
    N : ndarray of int, shape (r,)
    Ap_bar : ndarray, shape (ΣN, ΣN)
        blockdiag(A_p,i).
    Lambda0 : ndarray, shape (r, ΣN)
        blockdiag(L_i(0)ᵀ): u̇(0) = Λ0 η.
    """

    def __init__(self, p: float | Sequence[float], N: int | Sequence[int], r: int) -> None:
        ps = np.atleast_1d(np.asarray(p, dtype=object))
        Ns = np.atleast_1d(np.asarray(N, dtype=object))
        if ps.size == 1:
            ps = np.repeat(ps, r)
        if Ns.size == 1:
            Ns = np.repeat(Ns, r)
        if ps.size != r:
            raise DesignError(f"p must be a scalar or one value per input ({r}), got {ps.size} values")
        if Ns.size != r:
            raise DesignError(f"N must be a scalar or one value per input ({r}), got {Ns.size} values")
        checked = [_check(pi, Ni) for pi, Ni in zip(ps, Ns, strict=True)]
        self.p = np.array([c[0] for c in checked])
        self.N = np.array([c[1] for c in checked], dtype=int)
        self.r = r
        self.size = int(self.N.sum())
        self.offsets = np.concatenate([[0], np.cumsum(self.N)])
        self.Ap_bar = sla.block_diag(*[a_p(pi, Ni) for pi, Ni in zip(self.p, self.N, strict=True)])
        self.Lambda0 = np.zeros((r, self.size))
        for i in range(r):
            self.Lambda0[i, self.offsets[i] : self.offsets[i + 1]] = l0(self.p[i], self.N[i])

    def block(self, i: int) -> slice:
        """The slice of η that belongs to input ``i``."""
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    def Lambda(self, tau: float) -> np.ndarray:
        """Λ(τ) = Λ0 e^{Ā_pᵀ τ}, shape (r, ΣN): u̇(t_i + τ) = Λ(τ) η."""
        lam: np.ndarray = self.Lambda0 @ sla.expm(self.Ap_bar.T * float(tau))
        return lam

    def Lambda_integral(self, tau: float) -> np.ndarray:
        """∫₀^τ Λ(γ) dγ, shape (r, ΣN): u(t_i + τ) − u(t_i) = (∫₀^τ Λ) η."""
        tau = float(tau)
        out = np.zeros((self.r, self.size))
        for i in range(self.r):
            out[i, self.block(i)] = laguerre_integral(self.p[i], self.N[i], tau)
        return out

    def transition(self, dt: float) -> np.ndarray:
        """e^{Ā_pᵀ dt}, shape (ΣN, ΣN): Λ((k+1)dt) = Λ(k dt) · transition(dt)."""
        e: np.ndarray = sla.expm(self.Ap_bar.T * float(dt))
        return e
