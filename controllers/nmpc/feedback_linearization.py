"""Feedback-linearisation NMPC with Laguerre functions (thesis §5.2, (5.5)–(5.14)).

:class:`FeedbackLinearizationNMPC` takes a linearisation of ẋ = f(x, θ) + G(x, θ) u, y = h(x, θ) —
symbolic (:func:`controllers.nmpc.lie.linearize`) or numeric
(:class:`controllers.nmpc.numeric.NumericLinearization`) — designs the Laguerre CMPC of chapter 2 on
its Brunovsky model (:func:`controllers.cmpc.design`) and applies u = β⁻¹(x)(v − α(x)) (5.5).
The linearisation names are re-exported here (``from controllers.nmpc.feedback_linearization import
linearize_model`` keeps working).

Interpretations (the thesis is terse or garbled here)
-----------------------------------------------------
* **Velocity form.** ``cmpc.design`` works in the augmented coordinates X = [ż; y] (2.11),
  so the Laguerre network gives v̇ and v is integrated as the thesis integrates u:
  v(t_i) = v(t_i − Δt) + Δt Λ(0)η. (5.8)–(5.9) are written in z without augmentation;
  the velocity form adds integral action, which the disturbance cases (5.2–5.5) need.
  The "Lᵀη" of (5.10)–(5.12) is read as v(t_i) = v(t_i − Δt) + Δt Λ(0)η.
* **Where the peaks come from.** The MPC is solved every ``solve_every`` samples; between
  solves v follows the Laguerre prediction and the linearising law (5.5) runs at every
  sample at the measured state. The linear QP (5.10) constrains u only at the solve instant
  (τ_i = 0, "we only impose constraints at the current time"), so u can leave its limits as x
  moves before the next solve. The nonlinear constraints (5.11)–(5.12) predict x over the hold
  by Euler steps of the closed loop, x_{j+1} = x_j + Δt[f + Gβ⁻¹(v_j − α)](x_j), and constrain
  u_j at every predicted x_j, j = 0 … ``solve_every`` (with ``solve_every = 1`` this is exactly
  (5.11)–(5.12): the current instant and the next one).
* **What is applied.** The law's u, or the singularity policy's, is saturated to ``u_min``/``u_max``
  at every sample before it is returned: whatever the constraint method, the plant never receives an
  input outside the limits. The linear QP may thus be violated by the law between solves (its
  constraint holds at the solve instant only); that excess is clipped, reported per sample
  (``Move.u_unsaturated``, ``Move.info["saturation"]``) and counted (:attr:`saturation`).
* **Anti-windup.** After the law, the singularity policy and the saturation, the integrated v is
  reset to the realised one, v = α(x) + β(x)u.
* **Disturbances θ (5.13)–(5.14).** The controller uses θ(t) when given a function, a nominal
  constant otherwise (the "unknown" case).

Per-step ``Move.info``: ``"v"`` (the v the law inverted), ``"saturation"`` (max limit excess of
the law's u that was clipped off, 0 inside; the applied u is always inside), ``"u_law"`` (the law's u
before the saturation, (m,)), ``"singular"`` (a :class:`~controllers.nmpc.lie.SingularityReport`, only when β was
singular), ``"nonlinear"`` (``"linear_qp_feasible"`` when the linear-QP optimum already met (5.12)).

Singular β. β is checked at every sample (its condition number). Near singularity the law
never divides: the event is recorded in ``Move.info["singular"]`` and the policy applies:
``"hold"`` keeps the last u, ``"saturate"`` uses the damped pseudo-inverse
βᵀ(ββᵀ + λ²I)⁻¹(v − α) clipped to the limits, ``"raise"`` raises :class:`SingularDecouplingError`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.optimize as so

from controllers.base import Measurement, Move, MoveStatus
from controllers.cmpc import CMPCDesign, design
from controllers.constraints import limit_vector
from controllers.errors import DesignError
from controllers.nmpc.lie import (
    Linearization,
    SingularityReport,
    brunovsky_model,
    linearize,
    linearize_callables,
    linearize_model,
)
from controllers.nmpc.numeric import NumericLinearization
from controllers.qp import QPSolver
from controllers.qp.shor import r_algorithm

__all__ = [
    "FeedbackLinearizationNMPC",
    "Linearization",
    "NumericLinearization",
    "SingularDecouplingError",
    "SingularityReport",
    "brunovsky_model",
    "linearize",
    "linearize_callables",
    "linearize_model",
]

CONSTRAINT_METHODS = ("linear_qp", "nonlinear_slsqp", "nonlinear_shor")
POLICIES = ("hold", "saturate", "raise")


class SingularDecouplingError(DesignError):
    """β(x) is (numerically) singular and the policy is ``"raise"``.

    Attributes
    ----------
    report : SingularityReport
    """

    def __init__(self, message: str, report: SingularityReport) -> None:
        super().__init__(message)
        self.report = report


class FeedbackLinearizationNMPC:
    """Laguerre CMPC on the Brunovsky model plus the linearising law (5.5); a Controller.

    Parameters
    ----------
    system : Linearization, NumericLinearization or model with x, f, G, h (theta)
        The design model; a SymbolicModel is linearised here.
    p, N, Tp, Q, R, alpha
        Laguerre CMPC tuning, passed to :func:`controllers.cmpc.design` (p 1/s, Tp s); Q weights
        the m outputs, R the m rates v̇.
    dt : float
        Sampling interval, s: the law runs every dt.
    u_min, u_max : array_like (m,), optional
        Input limits (±inf for none). The constraint method keeps the predicted inputs inside them; the
        u returned is always saturated to them (module docstring, "What is applied").
    constraint_method : {"linear_qp", "nonlinear_slsqp", "nonlinear_shor"}
        (5.10) as a QP at the current state, or (5.11)–(5.12) by SLSQP or the r-algorithm.
    qp_method : str
        Method of the controller's :class:`controllers.qp.QPSolver` (the linear QP (5.10), whose
        optimum also starts SLSQP and the r-algorithm).
    solve_every : int
        Solve the MPC every this many samples (the law runs at every sample).
    singular_policy : {"hold", "saturate", "raise"}
    cond_max : float
        β is treated as singular above this condition number (or at σ_min < ``sigma_min``).
    sigma_min : float
        Absolute smallest singular value of β below which it is singular.
    damping : float
        λ of the damped pseudo-inverse, relative to max(σ_max, 1).
    theta : callable t -> (p,), array_like (p,) or None
        θ the controller uses: a known θ(t), a nominal constant (unknown disturbance), or
        None for zeros.
    zdot : {"model", "difference"}
        ż in X = [ż; y]: A z + B(α + βu_prev) or (z_i − z_{i−1})/Δt (offset-free under
        unmeasured input disturbances).
    optimizer_options : dict, optional
        Passed to SLSQP (``maxiter``, ``ftol``) or the r-algorithm.
    """

    def __init__(
        self,
        system: Any,
        p: float | Sequence[float],
        N: int | Sequence[int],
        Tp: float,
        Q: Any = None,
        R: Any = None,
        *,
        dt: float,
        alpha: float = 0.0,
        u_min: Any = None,
        u_max: Any = None,
        constraint_method: str = "linear_qp",
        qp_method: str = "daqp",
        solve_every: int = 1,
        singular_policy: str = "saturate",
        cond_max: float = 1e8,
        sigma_min: float = 1e-9,
        damping: float = 1e-3,
        theta: Callable[[float], Any] | Any = None,
        zdot: str = "difference",
        optimizer_options: dict[str, Any] | None = None,
    ) -> None:
        self.lin = system if isinstance(system, Linearization | NumericLinearization) else linearize_model(system)
        m = self.lin.m
        if not (isinstance(dt, int | float) and dt > 0 and np.isfinite(dt)):
            raise DesignError(f"dt must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        if constraint_method not in CONSTRAINT_METHODS:
            raise DesignError(f"constraint_method must be one of {CONSTRAINT_METHODS}, got {constraint_method!r}")
        if singular_policy not in POLICIES:
            raise DesignError(f"singular_policy must be one of {POLICIES}, got {singular_policy!r}")
        if zdot not in ("model", "difference"):
            raise DesignError(f'zdot must be "model" or "difference", got {zdot!r}')
        if not (isinstance(solve_every, int) and solve_every >= 1):
            raise DesignError(f"solve_every must be an integer ≥ 1, got {solve_every!r}")
        self.u_min = limit_vector("u_min", u_min, m, -np.inf)
        self.u_max = limit_vector("u_max", u_max, m, np.inf)
        if np.any(self.u_min > self.u_max):
            raise DesignError(f"u_min {self.u_min} exceeds u_max {self.u_max}")
        self.constrained = bool(np.any(np.isfinite(self.u_min)) or np.any(np.isfinite(self.u_max)))
        self.constraint_method = constraint_method
        self.qp_method = qp_method
        self.solve_every = solve_every
        self.policy = singular_policy
        self.cond_max, self.sigma_min, self.damping = float(cond_max), float(sigma_min), float(damping)
        self.zdot_mode = zdot
        self.options: dict[str, Any] = dict(optimizer_options or {})
        if callable(theta):
            self._theta = theta
        else:
            th0 = self.lin._th(theta)
            if th0.shape != (len(self.lin.theta),):
                raise DesignError(f"theta must have {len(self.lin.theta)} values, got {th0.shape}")
            self._theta = lambda t: th0
        self.design: CMPCDesign = design(self.lin.brunovsky, p, N, Tp, Q, R, alpha=alpha)
        # whitening η = L⁻ᵀξ with E = LLᵀ: the QPs are solved in ξ (Hessian I), because E is
        # ill-conditioned for integrator chains over long horizons (cond ≈ 1e12 for (5.15), Tp = 150)
        Lc = np.linalg.cholesky(self.design.hessian)
        self._Linv_T = np.linalg.inv(Lc).T
        #: the QP seam of (5.10): E = I in ξ for every solve; M = β⁻¹ΔtΛ(0)L⁻ᵀ moves with x, given per solve.
        #: Cold starts: a warm start cuts DAQP's iterations (0.040 → 0.025 per sample on mimo515) but
        #: changes the logged iteration counts and, through SLSQP's start, the trajectories (4e-8).
        self.qp = QPSolver(np.eye(self.design.n_eta), method=qp_method, warm_start=False)
        lag = self.design.laguerre
        # Δt·Λ(jΔt) for j = 0 … solve_every (the v increments over the hold and one beyond)
        self._steps = np.stack([self.dt * lag.Lambda(j * self.dt) for j in range(solve_every + 1)])
        if constraint_method != "linear_qp" and isinstance(self.lin, Linearization):
            with np.errstate(all="ignore"):
                self.lin.jacobians(np.full(self.lin.n, 0.5), self.lin._th(None))  # lambdify now, not mid-run
        self.events: list[SingularityReport] = []
        #: saturations since the reset: ``samples`` (how many clipped), ``max`` (largest excess clipped off)
        self.saturation: dict[str, float] = {"samples": 0, "max": 0.0}
        self.reset(np.zeros(m), np.zeros(m))

    # -- Controller protocol -------------------------------------------------------------
    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start a run at input u0 (m,); v is initialised from the first state measured."""
        self.u = np.asarray(u0, dtype=float).reshape(-1).copy()
        self.v: np.ndarray | None = None
        self.eta = np.zeros(self.design.n_eta)
        self._j = 0
        self._z_prev: np.ndarray | None = None
        self.events = []
        self.saturation = {"samples": 0, "max": 0.0}
        self.qp.reset()

    def _beta_ok(self, beta: np.ndarray) -> bool:
        if not np.all(np.isfinite(beta)):
            return False
        s = np.linalg.svd(beta, compute_uv=False)
        return bool(s[-1] > self.sigma_min and s[0] <= self.cond_max * s[-1])

    def _damped(self, a: np.ndarray, b: np.ndarray, v: np.ndarray) -> np.ndarray:
        bb = np.where(np.isfinite(b), b, 0.0)
        lam = self.damping * max(float(np.linalg.norm(bb, 2)), 1.0)
        rhs = np.where(np.isfinite(a), v - a, 0.0)
        u: np.ndarray = bb.T @ np.linalg.solve(bb @ bb.T + lam**2 * np.eye(len(v)), rhs)
        return u

    def law(self, x: np.ndarray, v: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """u = β⁻¹(x)(v − α(x)) (5.5) for a regular β; damped pseudo-inverse otherwise, shape (m,)."""
        with np.errstate(all="ignore"):
            a, b = self.lin.alpha_beta(x, theta)
        if self._beta_ok(b) and np.all(np.isfinite(a)):
            return np.linalg.solve(b, v - a)
        return self._damped(a, b, v)

    def _inverse(self, b: np.ndarray) -> np.ndarray:
        """β⁻¹, or the damped pseudo-inverse when β is singular (never divides by zero)."""
        if self._beta_ok(b):
            return np.linalg.inv(b)
        bb = np.where(np.isfinite(b), b, 0.0)
        lam = self.damping * max(float(np.linalg.norm(bb, 2)), 1.0)
        inv: np.ndarray = bb.T @ np.linalg.inv(bb @ bb.T + lam**2 * np.eye(bb.shape[0]))
        return inv

    def _predict_u(self, eta: np.ndarray, x: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """u_j along the Euler-predicted closed loop (5.11) and ∂u_j/∂η, j = 0 … solve_every.

        Returns
        -------
        U : ndarray, shape (k+1, m)
        dU : ndarray, shape (k+1, m, ΣN)
        """
        n, m = self.lin.n, self.lin.m
        k = self.solve_every
        ne = eta.size
        U = np.empty((k + 1, m))
        dU = np.empty((k + 1, m, ne))
        v = self.v.copy()  # type: ignore[union-attr]
        S = np.zeros((m, ne))
        xj = x.copy()
        dx = np.zeros((n, ne))
        lin = self.lin
        with np.errstate(all="ignore"):
            for j in range(k + 1):
                th = np.asarray(self._theta(t + j * self.dt), dtype=float).reshape(-1)
                S = S + self._steps[j]
                v = v + self._steps[j] @ eta
                a, b = lin.alpha_beta(xj, th)
                Binv = self._inverse(b)
                uj = Binv @ (v - a)
                Ja, Jb, Jf, JG = lin.jacobians(xj, th)
                D = np.einsum("kij,j->ik", Jb, uj)
                du = Binv @ (S - (Ja + D) @ dx)
                U[j], dU[j] = uj, du
                if j < k:
                    fx, G = lin.f_G(xj, th)
                    H = np.einsum("kij,j->ik", JG, uj)
                    xj = xj + self.dt * (fx + G @ uj)
                    dx = dx + self.dt * ((Jf + H) @ dx + G @ du)
        if not (np.all(np.isfinite(U)) and np.all(np.isfinite(dU))):
            U = np.where(np.isfinite(U), U, 1e12)
            dU = np.where(np.isfinite(dU), dU, 0.0)
        return U, dU

    def _solve(
        self, X: np.ndarray, r: np.ndarray, x: np.ndarray, t: float, a: np.ndarray, b: np.ndarray, b_ok: bool
    ) -> tuple[np.ndarray, dict[str, Any]]:
        d = self.design
        F = d.linear_term(X, r)
        if not self.constrained:
            return d.eta(X, r), {"status": MoveStatus.UNCONSTRAINED, "iterations": 0}
        info: dict[str, Any] = {}
        if b_ok:
            # (5.10) at τ = 0: u = β⁻¹(v_prev + ΔtΛ(0)η − α)
            W = np.linalg.solve(b, self._steps[0])
            assert self.v is not None  # set by step() before the first solve
            c = np.linalg.solve(b, self.v - a)
            M = np.vstack([W, -W])
            g = np.concatenate([self.u_max - c, -self.u_min + c])
            keep = np.isfinite(g)
            eta_u = d.eta(X, r)
            if np.all(M[keep] @ eta_u <= g[keep]):
                # the unconstrained optimum is feasible: it is the QP's solution, exactly
                eta_lin, info = eta_u, {"status": MoveStatus.OPTIMAL, "iterations": 0, "active": 0}
            else:
                Li = self._Linv_T
                res = self.qp.solve(Li.T @ F, g[keep], M=M[keep] @ Li)
                eta_lin = Li @ res.x
                info = {
                    "status": str(res.status),
                    "iterations": int(res.iterations),
                    "active": int(np.sum(M[keep] @ eta_lin >= g[keep] - 1e-9)),
                }
        else:
            eta_lin = d.eta(X, r)
            info = {"status": MoveStatus.SINGULAR_BETA, "iterations": 0}
        if self.constraint_method == "linear_qp":
            return eta_lin, info
        lo, hi = self.u_min, self.u_max
        fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
        Li = self._Linv_T
        Fw = Li.T @ F
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def cons_both(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = xi.tobytes()
            if key not in cache:
                cache.clear()
                U, dU = self._predict_u(Li @ xi, x, t)
                g = np.concatenate([(hi - U)[:, fin_hi].ravel(), (U - lo)[:, fin_lo].ravel()])
                J = (
                    np.concatenate(
                        [-dU[:, fin_hi, :].reshape(-1, dU.shape[2]), dU[:, fin_lo, :].reshape(-1, dU.shape[2])]
                    )
                    @ Li
                )
                cache[key] = (g, J)
            return cache[key]

        if np.all(cons_both(np.linalg.solve(Li, eta_lin))[0] >= 0):
            # the linear-QP optimum already satisfies (5.12) along the whole hold: it is optimal for
            # the nonlinear problem too (same cost, same j = 0 constraints, a smaller feasible set)
            return eta_lin, info | {"nonlinear": "linear_qp_feasible"}
        xi0 = np.linalg.solve(Li, eta_lin)
        if self.constraint_method == "nonlinear_slsqp":
            opts = {"maxiter": 50, "ftol": 1e-12} | self.options
            sol = so.minimize(
                lambda e: (0.5 * e @ e + Fw @ e, e + Fw),
                xi0,
                jac=True,
                method="SLSQP",
                constraints=[{"type": "ineq", "fun": lambda e: cons_both(e)[0], "jac": lambda e: cons_both(e)[1]}],
                options=opts,
            )
            eta = Li @ sol.x if np.all(np.isfinite(sol.x)) else eta_lin
            return eta, {
                "status": MoveStatus.OPTIMAL if sol.success else f"slsqp: {sol.message}",
                "iterations": int(sol.nit),
            }
        # r-algorithm on the exact penalty ½ξᵀξ + F'ᵀξ + μ Σ max(0, −g(ξ))
        mu = float(self.options.get("penalty", 1e3 * max(1.0, float(np.abs(Fw).max()))))
        # the r-algorithm's own keywords (the SLSQP branch's ``opts`` above holds scipy's, of another type)
        ral_opts: dict[str, Any] = {k: v for k, v in self.options.items() if k != "penalty"}

        def f_and_subgrad(xi: np.ndarray) -> tuple[float, np.ndarray]:
            g0, J = cons_both(np.asarray(xi, dtype=float))
            viol = g0 < 0
            val = 0.5 * xi @ xi + Fw @ xi - mu * float(np.sum(g0[viol]))
            grad = xi + Fw - mu * J[viol].sum(axis=0)
            return float(val), grad

        ral = r_algorithm(f_and_subgrad, xi0, **ral_opts)
        xi = np.asarray(ral.x, dtype=float).reshape(-1)
        eta = Li @ xi if np.all(np.isfinite(xi)) else eta_lin
        return eta, {
            "status": MoveStatus.OPTIMAL if ral.converged else f"r_algorithm: {ral.message}",
            "iterations": int(ral.iterations),
        }

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: the measured state ``meas.x`` (n,) is required; returns Move(u=(m,))."""
        t0 = time.perf_counter()
        if meas.x is None:
            raise DesignError(
                "FeedbackLinearizationNMPC needs the plant state (Measurement.x); this plant does not expose it"
            )
        x = np.asarray(meas.x, dtype=float).reshape(-1)
        if x.shape != (self.lin.n,):
            raise DesignError(f"state must have shape ({self.lin.n},), got {x.shape}")
        m = self.lin.m
        r = np.asarray(r, dtype=float).reshape(-1)
        if r.shape != (m,):
            raise DesignError(f"set-point must have shape ({m},), got {r.shape}")
        t = float(meas.t)
        th = np.asarray(self._theta(t), dtype=float).reshape(-1)
        with np.errstate(all="ignore"):
            z = self.lin.z(x, th)
            a, b = self.lin.alpha_beta(x, th)
        b_ok = self._beta_ok(b) and bool(np.all(np.isfinite(a)))
        if self.v is None:
            self.v = np.where(np.isfinite(a), a + np.where(np.isfinite(b), b, 0.0) @ self.u, 0.0)
        info: dict[str, Any] = {}
        solved = False
        if self._j % self.solve_every == 0:
            A, B = self.lin.brunovsky.A, self.lin.brunovsky.B
            if self.zdot_mode == "difference" and self._z_prev is not None:
                zd = (z - self._z_prev) / self.dt
            else:
                zd = A @ z + B @ self.v
            y = np.asarray(meas.y, dtype=float).reshape(-1) if meas.y is not None else self.lin.brunovsky.C @ z
            X = np.concatenate([zd, y])
            self.eta, info = self._solve(X, r, x, t, a, b, b_ok)
            self._j = 0
            solved = True
        self._z_prev = z
        v_cmd = self.v + self._steps[min(self._j, self.solve_every)] @ self.eta
        self._j += 1
        if b_ok:
            u = np.linalg.solve(b, v_cmd - a)
        else:
            rep = self.lin.report(t, b, x, th)
            self.events.append(rep)
            info["singular"] = rep
            if self.policy == "raise":
                raise SingularDecouplingError(str(rep), rep)
            if self.policy == "hold":
                u = self.u.copy()
            else:
                u = np.clip(self._damped(a, b, v_cmd), self.u_min, self.u_max)
        # what is applied never leaves the limits (the law's excess is reported, not sent)
        u_law = u
        u = np.minimum(np.maximum(u_law, self.u_min), self.u_max)
        excess = float(np.max(np.abs(u - u_law), initial=0.0))
        if excess > 0:
            self.saturation["samples"] += 1
            self.saturation["max"] = max(self.saturation["max"], excess)
        info["saturation"] = excess
        info["u_law"] = u_law.copy()
        info["v"] = v_cmd
        self.u = u
        with np.errstate(all="ignore"):
            v_real = a + b @ u
        self.v = np.where(np.isfinite(v_real), v_real, v_cmd) if b_ok else v_cmd
        return Move(
            u=u.copy(),
            solved=solved,
            status=str(info.get("status", "law")),
            iterations=int(info.get("iterations", 0)),
            solve_time=time.perf_counter() - t0,
            active=int(info.get("active", 0)),
            info=info,
            u_unsaturated=u_law.copy() if excess > 0 else None,
        )
