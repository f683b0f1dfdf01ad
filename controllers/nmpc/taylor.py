"""Taylor-series prediction NMPC (thesis §5.4, (5.19)–(5.31)).

For ẋ = f(x) + G(x)u, y = h(x) the state at t_i + τ is predicted by the Taylor series
(5.23) to order ρ::

    x(t_i + τ) ≈ x(t_i) + Σ_{k=1}^{ρ} τ^k/k! x^{[k]},   x^{[k]} = f^{[k−1]} + g^{[k−1]} U      (5.20–5.22)
               = x(t_i) + Γ(τ)F(t_i) + Γ(τ)G(t_i) U,   Γ(τ) = [τI, τ²/2! I, …, τ^ρ/ρ! I]

with F = [f; ḟ; …; f^{[ρ−1]}] and G = [g; ġ; …; g^{[ρ−1]}] stacked. The decision U is the
input held over the prediction horizon, so the u̇, ü, … terms of (5.22) vanish. The cost
(5.29) over the Np instants τ_j = j·τ, j = 1 … Np, is a QP in U (r variables)::

    J = Σ_j ‖ŷ(τ_j) − w‖²_Q + (U − u(t_i − Δt))ᵀ R (U − u(t_i − Δt))

subject to the input limits (5.31) and the output limits (5.30) at every τ_j, solved by
:func:`controllers.qp.solve`.

Interpretations (garbled or ambiguous in the thesis)
----------------------------------------------------
* (5.20)–(5.22): ḟ, ġ, … are total time derivatives along the trajectory. They depend on u
  themselves, so the prediction is only linear in U when they are evaluated along a known
  input: we take u_lin = u(t_i − Δt) (the previous input) and then, with
  ``relinearize`` > 0, re-evaluate them along the U just found (a few Gauss–Newton passes),
  which converges to the exact order-ρ Taylor prediction for U held.
* (5.28) prints "+ ½ηᵀRη" without defining η; we weight the input move (U − u_prev) by R,
  which keeps E positive definite and damps chattering. R = 0 is allowed when Σ PᵀQP > 0.
* (5.30) sums Γ(jτ) over j inside one inequality and constrains x, not y; we read it as one
  pair of inequalities per instant τ_j on the predicted output ŷ(τ_j) = h(x) + C (x̂(τ_j) − x),
  C = ∂h/∂x at x(t_i) (exact for y = Cx, e.g. the CSTR where y = x).
* "Np = 6" is both the Taylor order and the number of prediction instants: ``order`` ρ and
  ``Np`` are separate parameters, both 6 by default; τ defaults to the sampling interval.
* The CSTR limits (5.33) print only upper bounds; flows are non-negative, so the scenarios use
  u_min = 0 (``u_min`` defaults to −inf here).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from controllers.base import Measurement, Move
from controllers.constraints import limit_vector
from controllers.errors import DesignError, ModelError
from controllers.qp import QP, solve

__all__ = ["TaylorNMPC", "taylor_derivatives"]


def taylor_derivatives(
    x: Sequence[sp.Symbol], f: sp.Matrix, G: sp.Matrix, order: int, u_lin: Sequence[sp.Symbol]
) -> tuple[list[sp.Matrix], list[sp.Matrix]]:
    """f^{[k]} and g^{[k]}, k = 0 … order − 1, along ẋ = f + G u_lin (u_lin held).

    Returns
    -------
    fd : list of sympy.Matrix (n, 1)
    gd : list of sympy.Matrix (n, r)
    """
    X = sp.Matrix(x)
    phi = f + G * sp.Matrix(u_lin)
    fd, gd = [f], [G]
    for _ in range(order - 1):
        fd.append(fd[-1].jacobian(X) * phi)
        gd.append(sp.Matrix.hstack(*[gd[-1][:, j].jacobian(X) * phi for j in range(G.shape[1])]))
    return fd, gd


def _weight(name: str, val: Any, m: int, default: float) -> np.ndarray:
    if val is None:
        return default * np.eye(m)
    w = np.asarray(val, dtype=float)
    if w.ndim == 0 or w.size == 1:
        return float(w.reshape(-1)[0]) * np.eye(m)
    if w.ndim == 1 and w.size == m:
        return np.diag(w)
    if w.shape != (m, m):
        raise DesignError(f"{name} must be a scalar, {m} values or {m}×{m}, got shape {w.shape}")
    sym: np.ndarray = 0.5 * (w + w.T)
    return sym


class TaylorNMPC:
    """Taylor-series prediction NMPC with input and output limits; a Controller.

    Parameters
    ----------
    model : object with x, f, G, h
        Symbolic model (e.g. ``auvsim.plants.nonlinear.SymbolicModel``); θ symbols, if any,
        are held at ``theta``.
    dt : float
        Sampling interval, s.
    order : int
        Taylor order ρ (6 in the thesis).
    Np : int
        Number of prediction instants τ_j = j·tau.
    tau : float, optional
        Spacing of the prediction instants, s (default dt).
    Q : array_like, optional
        Output weight (q×q, q values or scalar), default I.
    R : array_like, optional
        Input-move weight (r×r), default 1e-3·I.
    u_min, u_max, y_min, y_max : array_like, optional
        Limits (±inf for none).
    qp_method : str
        Method for :func:`controllers.qp.solve`.
    relinearize : int
        Extra passes re-evaluating ḟ, ġ, … along the U just found.
    theta : array_like, optional
        Values of the model's θ symbols.
    """

    def __init__(
        self,
        model: Any,
        *,
        dt: float,
        order: int = 6,
        Np: int = 6,
        tau: float | None = None,
        Q: Any = None,
        R: Any = None,
        u_min: Any = None,
        u_max: Any = None,
        y_min: Any = None,
        y_max: Any = None,
        qp_method: str = "daqp",
        relinearize: int = 2,
        theta: Any = None,
    ) -> None:
        try:
            xs = tuple(model.x)
            f, G, h = sp.Matrix(model.f), sp.Matrix(model.G), sp.Matrix(model.h)
        except (AttributeError, TypeError) as exc:
            raise ModelError(f"TaylorNMPC needs a model with sympy x, f, G, h: {exc}") from None
        n, r, q = len(xs), G.shape[1], h.shape[0]
        if f.shape != (n, 1) or G.shape[0] != n:
            raise ModelError(f"f must be ({n}, 1) and G ({n}, r); got {f.shape} and {G.shape}")
        for name, v in (("order", order), ("Np", Np)):
            if not (isinstance(v, int) and v >= 1):
                raise DesignError(f"{name} must be an integer ≥ 1, got {v!r}")
        if not (dt > 0 and np.isfinite(dt)):
            raise DesignError(f"dt must be positive, got {dt!r}")
        self.dt = float(dt)
        self.tau = float(dt if tau is None else tau)
        if not self.tau > 0:
            raise DesignError(f"tau must be positive, got {tau!r}")
        self.order, self.Np, self.n, self.r, self.q = order, Np, n, r, q
        ths = tuple(getattr(model, "theta", ()))
        th = np.zeros(len(ths)) if theta is None else np.asarray(theta, dtype=float).reshape(-1)
        if th.shape != (len(ths),):
            raise DesignError(f"theta must have {len(ths)} values, got {th.shape}")
        sub = dict(zip(ths, th, strict=True))
        f, G, h = f.subs(sub), G.subs(sub), h.subs(sub)
        ul = sp.symbols(f"_ulin0:{r}")
        fd, gd = taylor_derivatives(xs, f, G, order, ul)
        self._F = sp.lambdify((xs, ul), sp.Matrix.hstack(*fd), "numpy", cse=True)
        self._G = sp.lambdify((xs, ul), sp.Matrix.hstack(*gd), "numpy", cse=True)
        self._h = sp.lambdify((xs,), h, "numpy", cse=True)
        self._C = sp.lambdify((xs,), h.jacobian(sp.Matrix(xs)), "numpy", cse=True)
        # c[j, k] = τ_j^{k+1}/(k+1)!
        taus = self.tau * np.arange(1, Np + 1)
        self._c = np.array([[tj ** (k + 1) / math.factorial(k + 1) for k in range(order)] for tj in taus])
        self.Q = _weight("Q", Q, q, 1.0)
        self.R = _weight("R", R, r, 1e-3)
        self.u_min, self.u_max = limit_vector("u_min", u_min, r, -np.inf), limit_vector("u_max", u_max, r, np.inf)
        self.y_min, self.y_max = limit_vector("y_min", y_min, q, -np.inf), limit_vector("y_max", y_max, q, np.inf)
        if np.any(self.u_min > self.u_max) or np.any(self.y_min > self.y_max):
            raise DesignError("a lower limit exceeds its upper limit")
        self.qp_method = qp_method
        self.relinearize = int(relinearize)
        self.u = np.zeros(r)

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start a run at input u0 (r,)."""
        self.u = np.asarray(u0, dtype=float).reshape(-1).copy()

    def predict(self, x: np.ndarray, u_lin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Affine prediction x̂(τ_j) = a_j + B_j U along u_lin.

        Returns
        -------
        a : ndarray, shape (Np, n)
        B : ndarray, shape (Np, n, r)
        """
        n, r, rho = self.n, self.r, self.order
        Fs = np.asarray(self._F(x, u_lin), dtype=float).reshape(n, rho)
        Gs = np.asarray(self._G(x, u_lin), dtype=float).reshape(n, rho, r)
        a = x[None, :] + self._c @ Fs.T
        B = np.einsum("jk,ikl->jil", self._c, Gs)
        return a, B

    def _qp(self, x: np.ndarray, w: np.ndarray, u_lin: np.ndarray, with_outputs: bool) -> QP:
        a, B = self.predict(x, u_lin)
        hx = np.asarray(self._h(x), dtype=float).reshape(-1)
        C = np.asarray(self._C(x), dtype=float).reshape(self.q, self.n)
        y0 = hx[None, :] + (a - x[None, :]) @ C.T  # (Np, q): ŷ at U = 0
        P = np.einsum("qi,jil->jql", C, B)  # (Np, q, r)
        E = 2.0 * (np.einsum("jqa,qp,jpb->ab", P, self.Q, P) + self.R)
        F = 2.0 * (np.einsum("jqa,qp,jp->a", P, self.Q, y0 - w[None, :]) - self.R @ self.u)
        I = np.eye(self.r)
        Ms, gs = [I, -I], [self.u_max, -self.u_min]
        if with_outputs:
            Pm = P.reshape(-1, self.r)
            Ms += [Pm, -Pm]
            gs += [(self.y_max[None, :] - y0).ravel(), (y0 - self.y_min[None, :]).ravel()]
        M, g = np.vstack(Ms), np.concatenate(gs)
        keep = np.isfinite(g)
        return QP(E, F, M[keep], g[keep])

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: needs ``meas.x`` (n,); returns Move(u=(r,))."""
        t0 = time.perf_counter()
        if meas.x is None:
            raise DesignError("TaylorNMPC needs the plant state (Measurement.x)")
        x = np.asarray(meas.x, dtype=float).reshape(-1)
        if x.shape != (self.n,):
            raise DesignError(f"state must have shape ({self.n},), got {x.shape}")
        w = np.asarray(r, dtype=float).reshape(-1)
        if w.shape != (self.q,):
            raise DesignError(f"set-point must have shape ({self.q},), got {w.shape}")
        u_lin = np.clip(self.u, self.u_min, self.u_max)
        status, iters = "optimal", 0
        outputs = bool(np.any(np.isfinite(self.y_min)) or np.any(np.isfinite(self.y_max)))
        U = u_lin
        for _ in range(self.relinearize + 1):
            res = solve(self._qp(x, w, u_lin, outputs), method=self.qp_method)
            iters += int(res.iterations)
            if not res.success and outputs:
                res = solve(self._qp(x, w, u_lin, False), method=self.qp_method)
                status = "output_limits_dropped"
            else:
                status = str(res.status)
            U = np.clip(res.x, self.u_min, self.u_max)
            if np.max(np.abs(U - u_lin), initial=0.0) < 1e-9:
                break
            u_lin = U
        self.u = U
        return Move(
            u=U.copy(),
            solved=True,
            status=status,
            iterations=iters,
            solve_time=time.perf_counter() - t0,
            info={"violation": 0.0},
        )
