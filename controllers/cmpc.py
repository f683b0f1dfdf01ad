"""Continuous-time MPC with Laguerre functions (CMPC, thesis chapter 2).

``design(model, p, N, Tp, Q, R)`` computes the cost matrices of (2.19)::

    J = ηᵀΩη − 2ηᵀ(Ψ₁ r − Ψ X) + const,   Ω = ∫₀^Tp Φ Q Φᵀ dτ + R̄,   Ψ = ∫₀^Tp Φ Q C e^{Aτ} dτ

in the augmented coordinates X = [ẋ_m; y] (2.11), so the unconstrained optimum is
η = Ω⁻¹(Ψ₁ r − Ψ X) (2.20) and the receding-horizon move is u̇(t_i) = Λ(0)η.

Exact matrices from one Gramian
-------------------------------
With G = [[A, BΛ0], [0, Ā_pᵀ]] the extended state ξ = [X; e^{Ā_pᵀτ}η] obeys ξ̇ = Gξ,
so e^{Gτ} = [[e^{Aτ}, S(τ)], [0, e^{Ā_pᵀτ}]] with S(τ) the I_int of (2.14). With
Q̂ = blockdiag(CᵀQC, 0) the Gramian W = ∫₀^Tp e^{Gᵀτ} Q̂ e^{Gτ} dτ holds Ω − R̄ in its
lower-right block and Ψ in its lower-left block. W is computed by Van Loan's block
exponential over a short first segment h = Tp/2^k with ‖G‖h ≤ 1 and k doublings
W(2h) = W(h) + e^{Gᵀh} W(h) e^{Gh}; no quadrature and no Sylvester equation (which is
singular when a plant pole equals −p).

Exponential data weighting (α ≥ 0) weights the tracking term by e^{−2ατ}: the
Gramian of G − αI. It keeps Ω well conditioned for integrating or unstable models
over long horizons.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from controllers.base import Measurement, Move, MoveStatus
from controllers.constraints import ConstraintMatrices
from controllers.errors import DesignError, QPFailure
from controllers.laguerre import Laguerre
from controllers.models import LinearModel, augment
from controllers.observer import Observer
from controllers.qp import DEFAULT_METHOD, QPSolver, Status

__all__ = ["CMPCController", "CMPCDesign", "design", "gramian", "weight_matrix"]


def gramian(G: np.ndarray, Qhat: np.ndarray, T: float) -> np.ndarray:
    """W = ∫₀^T e^{Gᵀτ} Q̂ e^{Gτ} dτ by Van Loan's block exponential and doubling.

    Parameters
    ----------
    G : ndarray, shape (m, m)
    Qhat : ndarray, shape (m, m), symmetric
    T : float
        Horizon, s (> 0).

    Returns
    -------
    ndarray, shape (m, m)
        Symmetric.
    """
    m = G.shape[0]
    norm = float(np.linalg.norm(G, 1))
    k = max(0, int(np.ceil(np.log2(max(norm * T, 1e-300))))) if norm > 0 else 0
    h = T / 2.0**k
    H = np.zeros((2 * m, 2 * m))
    H[:m, :m] = -G.T * h
    H[:m, m:] = Qhat * h
    H[m:, m:] = G * h
    F = sla.expm(H)
    E = F[m:, m:]
    W = E.T @ F[:m, m:]
    W = 0.5 * (W + W.T)
    for _ in range(k):
        W = W + E.T @ W @ E
        E = E @ E
    out: np.ndarray = 0.5 * (W + W.T)
    return out


def weight_matrix(name: str, value: object, size: int) -> np.ndarray:
    """A symmetric weight matrix (Q or R of (2.19)) from a scalar, diagonal values or a matrix.

    Parameters
    ----------
    name : str
        Named in the error.
    value : None, float, array_like of ``size`` values or (size, size)
        ``None`` is the identity; a scalar s is s·I; a vector its diagonal.
    size : int
        Its dimension.

    Returns
    -------
    ndarray, shape (size, size)
        Symmetric.

    Raises
    ------
    DesignError
        Not numeric, wrong shape, non-finite or not symmetric.
    """
    if value is None:
        return np.eye(size)
    try:
        w = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DesignError(f"{name} must be numeric, got {value!r}") from None
    if w.ndim == 0:
        w = w * np.eye(size)
    elif w.ndim == 1:
        if w.size == 1:
            w = float(w[0]) * np.eye(size)
        elif w.size == size:
            w = np.diag(w)
        else:
            raise DesignError(
                f"{name} must be a scalar, {size} diagonal values or a {size}×{size} matrix, got {w.size} values"
            )
    if w.shape != (size, size):
        raise DesignError(f"{name} must be {size}×{size}, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise DesignError(f"{name} has non-finite entries")
    if not np.allclose(w, w.T, rtol=1e-12, atol=1e-14):
        raise DesignError(f"{name} must be symmetric")
    out: np.ndarray = 0.5 * (w + w.T)
    return out


@dataclass
class CMPCDesign:
    """The result of :func:`design`.

    Attributes
    ----------
    model : LinearModel
        The plant model (A_m, B_m, C_m): n states, r inputs, q outputs.
    augmented : LinearModel
        The velocity-form model (2.11), n + q states, input u̇.
    laguerre : Laguerre
        The stacked networks (p, N per input).
    Tp : float
        Prediction horizon, s.
    Q : ndarray, shape (q, q)
        Output weight.
    R : ndarray, shape (r, r)
        Input-rate weight.
    alpha : float
        Exponential data weighting, 1/s.
    omega : ndarray, shape (ΣN, ΣN)
        Π of (2.19), R̄ included; symmetric positive definite.
    psi : ndarray, shape (ΣN, n + q)
        Ψ (Ψ₂ of the thesis) in the augmented coordinates.
    psi1 : ndarray, shape (ΣN, q)
        Ψ₁ = the last q columns of Ψ (C e^{Aτ} maps [0; y] to y).
    rbar : ndarray, shape (ΣN, ΣN)
        The input-rate weight in η.
    """

    model: LinearModel
    augmented: LinearModel
    laguerre: Laguerre
    Tp: float
    Q: np.ndarray
    R: np.ndarray
    alpha: float
    omega: np.ndarray
    psi: np.ndarray
    psi1: np.ndarray
    rbar: np.ndarray
    _chol: tuple[np.ndarray, bool] = field(init=False, repr=False)
    Kx: np.ndarray = field(init=False, repr=False)
    Kr: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            self._chol = sla.cho_factor(self.omega)
        except np.linalg.LinAlgError:
            raise DesignError(
                "Ω is not positive definite; increase R, shorten Tp or add exponential weighting alpha"
            ) from None
        #: η = Ω⁻¹(Ψ₁ r − Ψ X) = Hr r − Hx X
        self.Hx = sla.cho_solve(self._chol, self.psi)
        self.Hr = sla.cho_solve(self._chol, self.psi1)
        L0 = self.laguerre.Lambda0
        self.Kx = L0 @ self.Hx
        self.Kr = L0 @ self.Hr

    @property
    def n_eta(self) -> int:
        """ΣN, the number of decision variables."""
        return self.laguerre.size

    def check_state(self, X: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalise X (n+q,) and r (q,) and check their shapes."""
        X = np.asarray(X, dtype=float).reshape(-1)
        r = np.asarray(r, dtype=float).reshape(-1)
        na, q = self.augmented.n, self.model.q
        if X.shape != (na,):
            raise DesignError(f"augmented state must have shape ({na},), got {X.shape}")
        if r.shape != (q,):
            raise DesignError(f"set-point must have shape ({q},), got {r.shape}")
        return X, r

    def eta(self, X: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Unconstrained optimum η = Ω⁻¹(Ψ₁ r − Ψ X) (2.20), shape (ΣN,)."""
        X, r = self.check_state(X, r)
        eta: np.ndarray = self.Hr @ r - self.Hx @ X
        return eta

    def udot(self, X: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Unconstrained receding-horizon move u̇(t_i) = Λ(0)η, shape (r,)."""
        X, r = self.check_state(X, r)
        udot: np.ndarray = self.Kr @ r - self.Kx @ X
        return udot

    def linear_term(self, X: np.ndarray, r: np.ndarray) -> np.ndarray:
        """F of the QP ½ηᵀEη + ηᵀF with E = 2Ω: F = −2(Ψ₁ r − Ψ X)."""
        F: np.ndarray = -2.0 * (self.psi1 @ r - self.psi @ X)
        return F

    @property
    def hessian(self) -> np.ndarray:
        """E = 2Ω of the QP form (3.6)."""
        E: np.ndarray = 2.0 * self.omega
        return E

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A − B K_x, the nominal unconstrained closed loop in the augmented coordinates."""
        A, B = self.augmented.A, self.augmented.B
        eig: np.ndarray = np.linalg.eigvals(A - B @ self.Kx)
        return eig

    def is_stable(self) -> bool:
        """True when every unconstrained closed-loop eigenvalue has a negative real part."""
        return bool(np.all(self.closed_loop_eigenvalues().real < 0))


def _positive(name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DesignError(f"{name} must be a number, got {value!r}") from None
    if not (v > 0 and np.isfinite(v)):
        raise DesignError(f"{name} must be positive and finite, got {value!r}")
    return v


def design(
    model: LinearModel,
    p: float | Sequence[float],
    N: int | Sequence[int],
    Tp: float,
    Q: np.ndarray | float | None = None,
    R: np.ndarray | float | None = None,
    *,
    alpha: float = 0.0,
    rbar: str = "thesis",
) -> CMPCDesign:
    """Design a Laguerre CMPC for ``model``.

    Parameters
    ----------
    model : LinearModel
        Plant model (A_m, B_m, C_m), n states, r inputs, q outputs.
    p : float or sequence of r floats
        Laguerre scale factor per input, 1/s (> 0).
    N : int or sequence of r ints
        Number of Laguerre terms per input (≥ 1).
    Tp : float
        Prediction horizon, s (> 0).
    Q : array_like, optional
        Output weight, q×q (or a scalar or q diagonal values); default I.
    R : array_like, optional
        Input-rate weight, r×r (or a scalar or r diagonal values); default I.
    alpha : float, keyword-only
        Exponential data weighting e^{−2ατ} on the tracking term, 1/s (≥ 0).
    rbar : {"thesis", "horizon"}, keyword-only
        ``"thesis"``: R̄ = blockdiag(R_ii·I_Ni), from orthonormality on [0, ∞) (2.18; R must be
        diagonal). ``"horizon"``: R̄ = ∫₀^Tp Λᵀ R Λ dτ exactly, any symmetric R.

    Returns
    -------
    CMPCDesign

    Raises
    ------
    DesignError
        On p ≤ 0, N < 1, Tp ≤ 0, α < 0, weights of the wrong shape or not positive definite.
    """
    if not isinstance(model, LinearModel):
        raise DesignError(f"design() expects a controllers.models.LinearModel, got {type(model).__name__}")
    Tp = _positive("Tp", Tp)
    try:
        alpha = float(alpha)
    except (TypeError, ValueError):
        raise DesignError(f"alpha must be a number ≥ 0, got {alpha!r}") from None
    if not (alpha >= 0 and np.isfinite(alpha)):
        raise DesignError(f"alpha must be ≥ 0, got {alpha!r}")
    lag = Laguerre(p, N, model.r)
    Qm = weight_matrix("Q", Q, model.q)
    Rm = weight_matrix("R", R, model.r)
    if np.any(np.linalg.eigvalsh(Qm) < -1e-12):
        raise DesignError("Q must be positive semidefinite")
    if np.any(np.linalg.eigvalsh(Rm) <= 0):
        raise DesignError("R must be positive definite (the input-rate weight keeps Ω invertible)")
    aug = augment(model)
    na = aug.n
    nL = lag.size
    G = np.zeros((na + nL, na + nL))
    G[:na, :na] = aug.A
    G[:na, na:] = aug.B @ lag.Lambda0
    G[na:, na:] = lag.Ap_bar.T
    Qhat = np.zeros_like(G)
    Qhat[:na, :na] = aug.C.T @ Qm @ aug.C
    W = gramian(G - alpha * np.eye(G.shape[0]), Qhat, Tp)
    if rbar == "thesis":
        if not np.allclose(Rm, np.diag(np.diag(Rm))):
            raise DesignError('rbar="thesis" needs a diagonal R; use rbar="horizon" for a coupled R')
        Rbar = np.diag(np.repeat(np.diag(Rm), lag.N))
    elif rbar == "horizon":
        Gl = lag.Ap_bar.T
        Rbar = gramian(Gl, lag.Lambda0.T @ Rm @ lag.Lambda0, Tp)
    else:
        raise DesignError(f'rbar must be "thesis" or "horizon", got {rbar!r}')
    omega = W[na:, na:] + Rbar
    omega = 0.5 * (omega + omega.T)
    psi = W[na:, :na].copy()
    psi1 = psi[:, model.n :].copy()
    if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(psi))):
        raise DesignError(f"design overflowed for Tp={Tp}; use exponential weighting alpha > 0")
    return CMPCDesign(model, aug, lag, Tp, Qm, Rm, alpha, omega, psi, psi1, Rbar)


# ---------------------------------------------------------------------------
# The receding-horizon controller
# ---------------------------------------------------------------------------

POLICIES = ("hold", "soft", "raise")

#: penalties of the soft policy: linear (exact-penalty) and quadratic weight per unit violation,
#: relative to the largest diagonal entry of E
_SOFT_LINEAR = 1e4
_SOFT_QUAD = 1e2


class CMPCController:
    """Laguerre CMPC in closed loop: observer, unconstrained or constrained η, u̇ = Λ(0)η.

    Parameters
    ----------
    design : CMPCDesign
    dt : float
        Sampling interval Δt, s.
    observer_gain : ndarray, shape (n + q, q)
        Current-estimator gain L of the sampled observer (:func:`controllers.observer.discrete_gain`).
    constraints : ConstraintMatrices, optional
        M η ≤ γ(u_prev, X̂); ``None`` or zero rows for unconstrained control.
    method : str
        QP method for :func:`controllers.qp.solve`.
    policy : {"hold", "soft", "raise"}
        What to do when the QP is infeasible or fails: keep playing the last feasible
        Laguerre trajectory, re-solve with penalised slacks on every limit, or raise
        :class:`~controllers.errors.QPFailure`. Never a NaN into the plant.
    qp_options : dict, optional
        Passed to the QP method.
    shortcut : bool
        Skip the QP when the unconstrained optimum satisfies every row (it is then the
        constrained optimum). Off, the QP is solved at every sample (for benchmarks of the
        methods, as the thesis timed them).
    """

    def __init__(
        self,
        design: CMPCDesign,
        dt: float,
        observer_gain: np.ndarray,
        constraints: ConstraintMatrices | None = None,
        method: str | None = None,
        policy: str = "hold",
        qp_options: dict[str, Any] | None = None,
        shortcut: bool = True,
    ) -> None:
        if policy not in POLICIES:
            raise DesignError(f"QP failure policy must be one of {POLICIES}, got {policy!r}")
        self.design = design
        self.dt = float(dt)
        self.observer = Observer(design.augmented, observer_gain, dt, plant_model=design.model)
        self.constraints = constraints if constraints is not None and constraints.m > 0 else None
        self.method = method or DEFAULT_METHOD
        self.policy = policy
        self.qp_options = dict(qp_options or {})
        self.shortcut = bool(shortcut)
        self._T = design.laguerre.transition(dt)
        self._E = design.hessian
        self._udot = np.zeros(design.model.r)
        self._zeta: np.ndarray | None = None  # the last feasible η advanced to now ("hold")
        #: the QP seam: E = 2Ω and M fixed, F and γ per sample (factorisations, warm start, DAQP fast path)
        self.qp: QPSolver | None = None
        self._soft: QPSolver | None = None  # the soft-constrained fallback QP (built on first use)
        if self.constraints is not None:
            c = self.constraints
            q, r_ = design.model.q, design.model.r
            # rows: η_unc, slack = γ − Mη_unc, γ, F = −2(Ψ₁r − ΨX); columns: X, r, u_prev, 1
            Weta = np.hstack([-design.Hx, design.Hr, np.zeros((design.n_eta, r_)), np.zeros((design.n_eta, 1))])
            Wgam = np.hstack([c.Gx, np.zeros((c.m, q)), c.Gu, c.g0[:, None]])
            WF = np.hstack([2.0 * design.psi, -2.0 * design.psi1, np.zeros((design.n_eta, r_ + 1))])
            self._W = np.ascontiguousarray(np.vstack([Weta, Wgam - c.M @ Weta, Wgam, WF]))
            self._one = np.ones(1)
            self._cuts = (design.n_eta, design.n_eta + c.m, design.n_eta + 2 * c.m)  # η | slack | γ | F in _W's rows
            self.qp = QPSolver(self._E, c.M, method=self.method, options=self.qp_options)

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start from rest at the measured output y0: X̂ = [0; y0]."""
        self.observer.reset_at_rest(y0)
        self._udot = np.zeros(self.design.model.r)
        self._zeta = None
        if self.qp is not None:
            self.qp.reset()

    def optimise(self, X: np.ndarray, r: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """η at the estimate X (n+q,), set-point r (q,), previous input u_prev (r,).

        Returns
        -------
        eta : ndarray, shape (ΣN,)
        stats : dict
            ``status`` (a :class:`~controllers.base.MoveStatus`), ``qp_status`` (the failed QP's status
            when held or softened, else None), ``iterations``, ``solve_time``, ``active``, ``solved``.
        """
        d = self.design
        if self.constraints is None or self.qp is None:
            eta = d.Hr @ r - d.Hx @ X
            return eta, _stats(MoveStatus.UNCONSTRAINED, solved=False)
        c = self.constraints
        # η_unc, the slack γ − Mη_unc, γ and F are all linear in v = [X; r; u_prev; 1]: one product
        v = np.concatenate((X, r, u_prev, self._one))
        out = self._W @ v
        nL, a, b = self._cuts
        m = a - nL
        eta = out[:nL]
        slack = out[nL:a]
        gamma = out[a:b]
        F = out[b:]
        if self.shortcut and np.minimum.reduce(slack) >= 0.0:  # (ndarray.min adds a 0.5 µs Python wrapper)
            # the unconstrained optimum is feasible, hence the constrained one
            self._zeta = eta
            return eta, _stats(MoveStatus.OPTIMAL, solved=True)
        res = self.qp.solve(F, gamma)
        stats: dict[str, Any] = {  # _stats' dict, written out: this is the hot path (a keyword call costs 0.3 µs)
            "status": MoveStatus.OPTIMAL,
            "qp_status": None,
            "iterations": int(res.iterations),
            "solve_time": res.solve_time,
            "active": len(res.active),
            "solved": True,
        }
        if res.status == Status.OPTIMAL:  # an optimal x is finite: certified, by finish or the fast certificate
            self._zeta = res.x
            return res.x, stats
        # the QP failed
        if self.policy == "raise":
            # named at the unconstrained optimum (slack = γ − Mη_unc), a continuous function of the state: the
            # iterate a failed solver stops at depends on rounding (measured: a B = 1 batch and the single run
            # of the same extruder step named udot_min[0] and udot_max[1])
            worst = int(np.argmin(slack)) if m else -1
            raise QPFailure(
                f"QP {res.status} with method {self.method!r} "
                f"(row most violated by the unconstrained move: {c.labels[worst] if worst >= 0 else '-'})",
                res,
            )
        stats["qp_status"] = str(res.status)
        if self.policy == "soft":
            if self._soft is None:
                scale = float(np.max(np.diag(self._E)))
                Es = np.zeros((nL + m, nL + m))
                Es[:nL, :nL] = self._E
                Es[nL:, nL:] = _SOFT_QUAD * scale * np.eye(m)
                Ms = np.block([[c.M, -np.eye(m)], [np.zeros((m, nL)), -np.eye(m)]])
                self._soft = QPSolver(Es, Ms, method=self.method, options=self.qp_options, warm_start=False)
                self._soft.observers = self.qp.observers  # one hook sees both QPs
                self._soft_F = np.full(m, _SOFT_LINEAR * scale)
                self._soft_g = np.zeros(m)
            soft = self._soft.solve(np.concatenate([F, self._soft_F]), np.concatenate([gamma, self._soft_g]))
            stats["iterations"] += int(soft.iterations)
            stats["solve_time"] += soft.solve_time
            if soft.status == Status.OPTIMAL and np.all(np.isfinite(soft.x)):
                stats["status"] = MoveStatus.SOFT
                self._zeta = soft.x[:nL]
                return soft.x[:nL], stats
        # hold: keep playing the last feasible Laguerre trajectory (or nothing)
        stats["status"] = MoveStatus.HOLD
        if self._zeta is None:
            return np.zeros(nL), stats
        return self._zeta, stats

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: observer update with y(t_i), then u̇(t_i) = Λ(0)η."""
        X = self.observer.update(self._udot, meas.y)
        if self.constraints is None:
            # unconstrained: u̇ = K_r r − K_x X̂ directly (no η needed, no hold trajectory)
            udot = self.design.Kr @ r - self.design.Kx @ X
            self._udot = udot
            return Move(udot=udot, xhat=X)
        if self._zeta is not None:
            self._zeta = self._T @ self._zeta  # the held trajectory moves on by Δt
        eta, stats = self.optimise(X, r, meas.u_prev)
        udot = self.design.laguerre.Lambda0 @ eta
        self._udot = udot
        return Move(udot=udot, xhat=X, **stats)


def _stats(
    status: MoveStatus, *, solved: bool, iterations: int = 0, solve_time: float = 0.0, active: int = 0
) -> dict[str, Any]:
    """The QP statistics of one optimisation, as :class:`~controllers.base.Move` fields."""
    return {
        "status": status,
        "qp_status": None,
        "iterations": iterations,
        "solve_time": solve_time,
        "active": active,
        "solved": solved,
    }
