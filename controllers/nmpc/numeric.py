"""Numeric feedback linearisation from numpy callables (thesis §5.2, (5.2)–(5.4) without sympy).

:class:`NumericLinearization` takes f(x), G(x), h(x) and ∂h/∂x (optionally ∂f/∂x) as numpy callables
and offers the interface of :class:`controllers.nmpc.lie.Linearization`: L_f h = (∂h/∂x) f and
L_g h = (∂h/∂x) G are exact, each further Lie derivative differentiates the previous one by central
differences, so it is slower and less accurate than the symbolic path beyond relative degree 2.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.errors import DesignError, ModelError
from controllers.nmpc.lie import SingularityReport, brunovsky_model

__all__ = ["NumericLinearization"]


def _central(fun: Callable[[np.ndarray], np.ndarray | float], x: np.ndarray, eps: float) -> np.ndarray:
    """Central-difference Jacobian of ``fun`` at x: shape fun(x).shape + (n,); step eps·max(1, |x_k|).

    Written by hand rather than with :func:`scipy.differentiate.jacobian`: the Lie derivatives nest
    this difference once per order and the callables are not vectorised, and on a 3-state model with
    relative degrees (2, 1) scipy's fixed-step central difference (``order=2, maxiter=1``) gave the same
    numbers 8–16× slower (α, β 2.6 ms instead of 0.33 ms; ∂α/∂x … 51 ms instead of 3.2 ms), and its
    default adaptive rule, though more accurate (∂α/∂x to 3e-11 instead of 4e-7), 13× and 260× slower.
    """
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = eps * max(1.0, abs(x[k]))
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * e[k]))
    return np.stack(cols, axis=-1)


class NumericLinearization:
    """Feedback linearisation from callables: f(x), G(x), h(x) and the Jacobian ∂h/∂x.

    L_f h = (∂h/∂x) f and L_g h = (∂h/∂x) G are exact; each further Lie derivative
    differentiates the previous one by central differences (step ``eps``), so the error grows
    by about 1/eps per order: accurate to ~1e-7 for relative degree ≤ 2, usable for 3, and
    a sympy model (:func:`linearize`) is the better choice beyond. Relative degrees are
    decided at the probe states (a Lie derivative counts as zero when it is below ``tol``
    at all of them). The interface is that of :class:`Linearization`.

    Parameters
    ----------
    f, G, h : callable
        x (n,) -> f (n,), G (n, m), h (m,); with ``n_theta > 0`` they take (x, θ).
    jac_h : callable
        x -> ∂h/∂x, shape (m, n) (same signature as h).
    n : int
        Number of states.
    jac_f : callable, optional
        x -> ∂f/∂x (n, n); central differences otherwise.
    x_probe : array_like, shape (k, n), optional
        States at which relative degrees are decided (default: 5 random states in [−1, 1]ⁿ).
    eps, tol : float
        Difference step (relative) and zero threshold.
    n_theta : int
        Number of θ parameters.
    """

    def __init__(
        self,
        f: Callable[..., Any],
        G: Callable[..., Any],
        h: Callable[..., Any],
        jac_h: Callable[..., Any],
        n: int,
        *,
        jac_f: Callable[..., Any] | None = None,
        x_probe: Any = None,
        eps: float = 1e-5,
        tol: float = 1e-7,
        n_theta: int = 0,
    ) -> None:
        self.n = int(n)
        self.theta = tuple(range(n_theta))
        wrap = (lambda fn: fn) if n_theta else (lambda fn: lambda x, th: fn(x))
        self._f = wrap(f)
        self._Gf = wrap(G)
        self._h = wrap(h)
        self._jh = wrap(jac_h)
        self._jf = wrap(jac_f) if jac_f is not None else None
        self.eps = float(eps)
        x0 = np.zeros(self.n)
        th0 = np.zeros(n_theta)
        try:
            G0 = np.asarray(self._Gf(x0, th0), dtype=float).reshape(self.n, -1)
            h0 = np.asarray(self._h(x0, th0), dtype=float).reshape(-1)
        except Exception as exc:  # user code: say which callable failed
            raise ModelError(f"G(x) or h(x) failed at x = 0: {type(exc).__name__}: {exc}") from None
        self._m = G0.shape[1]
        if h0.size != self._m:
            raise ModelError(f"h must have as many outputs as G has inputs (m = {self._m}), got {h0.size}")
        probes = (
            np.random.default_rng(0).uniform(-1, 1, (5, self.n))
            if x_probe is None
            else np.atleast_2d(np.asarray(x_probe, dtype=float))
        )
        rdeg = []
        for i in range(self._m):
            for k in range(1, self.n + 1):
                vals = [np.abs(self._grad(i, k - 1, xp, th0) @ self._G(xp, th0)).max() for xp in probes]
                if max(vals) > tol:
                    rdeg.append(k)
                    break
            else:
                raise DesignError(f"output {i} has no relative degree ≤ n = {self.n} at the probe states")
        if sum(rdeg) > self.n:
            raise DesignError(f"relative degrees {rdeg} sum to more than n = {self.n}")
        self.relative_degrees = tuple(rdeg)
        self.brunovsky = brunovsky_model(rdeg)

    @property
    def m(self) -> int:
        """Number of inputs (= outputs)."""
        return self._m

    @property
    def zero_dynamics(self) -> int:
        """n − Σr_i."""
        return self.n - int(sum(self.relative_degrees))

    def _th(self, theta: np.ndarray | None) -> np.ndarray:
        return np.zeros(len(self.theta)) if theta is None else np.asarray(theta, dtype=float).reshape(-1)

    def _G(self, x: np.ndarray, th: np.ndarray) -> np.ndarray:
        return np.asarray(self._Gf(x, th), dtype=float).reshape(self.n, self._m)

    def _phi(self, i: int, k: int, x: np.ndarray, th: np.ndarray) -> float:
        """L_f^k h_i(x)."""
        if k == 0:
            return float(np.asarray(self._h(x, th), dtype=float).reshape(-1)[i])
        return float(self._grad(i, k - 1, x, th) @ np.asarray(self._f(x, th), dtype=float).reshape(-1))

    def _grad(self, i: int, k: int, x: np.ndarray, th: np.ndarray) -> np.ndarray:
        """∇L_f^k h_i(x), shape (n,)."""
        if k == 0:
            grad: np.ndarray = np.asarray(self._jh(x, th), dtype=float).reshape(self._m, self.n)[i]
            return grad
        return _central(lambda xx: self._phi(i, k, xx, th), x, self.eps)

    def z(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """z = T(x), shape (Σr,)."""
        th = self._th(theta)
        return np.array([self._phi(i, k, x, th) for i, r in enumerate(self.relative_degrees) for k in range(r)])

    def alpha_beta(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """α (m,), β (m, m)."""
        th = self._th(theta)
        Gx = self._G(x, th)
        a = np.array([self._phi(i, r, x, th) for i, r in enumerate(self.relative_degrees)])
        b = np.array([self._grad(i, r - 1, x, th) @ Gx for i, r in enumerate(self.relative_degrees)])
        return a, b

    def f_G(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """f (n,), G (n, m)."""
        th = self._th(theta)
        return np.asarray(self._f(x, th), dtype=float).reshape(-1), self._G(x, th)

    def rhs(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """f + G u, shape (n,)."""
        fx, Gx = self.f_G(x, theta)
        xdot: np.ndarray = fx + Gx @ u
        return xdot

    def output(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """h(x), shape (m,)."""
        return np.asarray(self._h(x, self._th(theta)), dtype=float).reshape(-1)

    def jacobians(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """∂α/∂x (m, n), ∂β/∂x (n, m, m), ∂f/∂x (n, n), ∂G/∂x (n, n, m), by central differences."""
        th = self._th(theta)
        eps = self.eps
        Ja = _central(lambda xx: self.alpha_beta(xx, th)[0], x, eps)
        Jb = np.moveaxis(_central(lambda xx: self.alpha_beta(xx, th)[1], x, eps), -1, 0)
        Jf = (
            np.asarray(self._jf(x, th), dtype=float).reshape(self.n, self.n)
            if self._jf is not None
            else _central(lambda xx: np.asarray(self._f(xx, th), dtype=float).reshape(-1), x, eps)
        )
        JG = np.moveaxis(_central(lambda xx: self._G(xx, th), x, eps), -1, 0)
        return Ja, Jb, Jf, JG

    def report(self, t: float, beta: np.ndarray, x: np.ndarray, theta: np.ndarray) -> SingularityReport:
        """Like :meth:`Linearization.report`; the states are those that move det β the most."""
        th = self._th(theta)
        with np.errstate(all="ignore"):
            U, sv, _ = np.linalg.svd(np.where(np.isfinite(beta), beta, 0.0))
            w = np.abs(U[:, -1])
            gd = np.abs(_central(lambda xx: np.linalg.det(self.alpha_beta(xx, th)[1]), x, self.eps))
        top = np.flatnonzero(gd >= 0.1 * gd.max()) if gd.max() > 0 else np.arange(self.n)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        return SingularityReport(
            float(t),
            cond,
            float(sv[-1]),
            [int(i) for i in np.flatnonzero(w >= 0.3 * w.max())],
            {f"x[{k}]": float(x[k]) for k in top},
            "",
        )
