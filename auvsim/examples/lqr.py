"""An LQR with integral action on a plant's own linear model, with the package's sampled observer.

The design is the infinite-horizon counterpart of the Laguerre CMPC (chapter 2): on the velocity-form
model X = [ẋ_m; y], Ẋ = A X + B u̇ (:func:`controllers.models.augment`) it minimises
∫ (y − r)ᵀQ(y − r) + u̇ᵀR u̇ dt, so u̇ = −K (X − [0; r]) with K = R⁻¹BᵀP from the continuous Riccati
equation of (A + αI, B) (α ≥ 0 a prescribed degree of stability; a small negative α regularises an
uncontrollable integrator, as with three outputs and two fins). X is estimated by the same current
estimator as CMPC (:class:`controllers.observer.Observer`, poles given or −2 … −(n + q + 1)/2 · 1/s).
u̇ and u are clipped to the ``[constraints]`` limits and the observer is fed the rate actually applied.
Used by ``scenarios/remus_python_lqr.toml``::

    [controller]
    type = "python"
    factory = "auvsim.examples.lqr:make"
    options = { Q = [50.0, 100.0, 1000.0], R = [1e-4, 1e-4] }
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from controllers.base import Measurement, Move
from controllers.models import LinearModel, augment
from controllers.observer import Observer, discrete_gain

__all__ = ["LQR", "make"]


def _diag(name: str, v: float | Sequence[float], n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim == 2:
        if a.shape != (n, n):
            raise ValueError(f"{name} must be {n}×{n}, got {a.shape}")
        return a
    a = np.atleast_1d(a).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,):
        raise ValueError(f"{name} needs 1 or {n} values, got {a.size}")
    return np.diag(a)


class LQR:
    """u̇ = −K (X̂ − [0; r]), clipped to the limits.

    Parameters
    ----------
    K : ndarray, shape (r, n + q)
        State-feedback gain on the velocity-form state.
    observer : Observer
        Estimator of X = [ẋ_m; y] (n + q states).
    dt : float
        Sampling interval, s.
    limits : dict, optional
        ``u_min``, ``u_max``, ``udot_min``, ``udot_max`` lists (None entries: no limit).
    """

    def __init__(self, K: np.ndarray, observer: Observer, dt: float, limits: dict | None = None) -> None:
        self.K = K
        self.observer = observer
        self.dt = float(dt)
        r = K.shape[0]
        lim = limits or {}

        def bound(key: str, default: float) -> np.ndarray:
            v = lim.get(key)
            return np.full(r, default) if v is None else np.array([default if x is None else float(x) for x in v])

        self.u_lo, self.u_hi = bound("u_min", -np.inf), bound("u_max", np.inf)
        self.du_lo, self.du_hi = bound("udot_min", -np.inf), bound("udot_max", np.inf)
        self.q = observer.model.q

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start at rest at the measured output: X̂ = [0; y0]."""
        self.observer.reset_at_rest(y0)
        self._udot = np.zeros(self.K.shape[0])

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: observer update with y(t_i), then the clipped u̇(t_i) (shape (r,))."""
        X = self.observer.update(self._udot, meas.y)
        ref = X.copy()
        ref[: -self.q] = 0.0
        ref[-self.q :] = r
        udot = -self.K @ (X - ref)
        lo = np.maximum(self.du_lo, (self.u_lo - meas.u_prev) / self.dt)
        hi = np.minimum(self.du_hi, (self.u_hi - meas.u_prev) / self.dt)
        clipped = np.minimum(np.maximum(udot, lo), hi)
        self._udot = clipped
        status = "unconstrained" if np.array_equal(clipped, udot) else "saturated"
        return Move(udot=clipped, xhat=X, status=status)


def design_gain(
    model: LinearModel, Q: float | Sequence[float], R: float | Sequence[float], alpha: float = 0.0
) -> np.ndarray:
    """K (r × (n + q)) of the continuous LQR on the velocity-form model of ``model``."""
    aug = augment(model)
    Qy = _diag("Q", Q, model.q)
    Rm = _diag("R", R, model.r)
    Qx = aug.C.T @ Qy @ aug.C
    P = sla.solve_continuous_are(aug.A + alpha * np.eye(aug.n), aug.B, Qx, Rm)
    return np.linalg.solve(Rm, aug.B.T @ P)


def make(
    model: LinearModel,
    *,
    dt: float,
    limits: dict | None = None,
    Q: float | Sequence[float] = 1.0,
    R: float | Sequence[float] = 1.0,
    alpha: float = 0.0,
    observer_poles: Sequence[float] | None = None,
) -> LQR:
    """The factory a scenario names (``factory = "auvsim.examples.lqr:make"``).

    Parameters
    ----------
    model : LinearModel
        The plant's design model (``plant.model()``: n states, r inputs, q outputs).
    dt : float
        ``[simulation] dt``, s (given by the build).
    limits : dict, optional
        The ``[constraints]`` limits (given by the build).
    Q : float, list (q,) or matrix (q, q)
        Output-error weight.
    R : float, list (r,) or matrix (r, r)
        Input-rate weight.
    alpha : float
        Shift of the Riccati equation, 1/s (closed-loop poles left of −α).
    observer_poles : list of float, optional
        n + q continuous observer poles, 1/s (default −1, −1.25, … spaced by 0.25).
    """
    if model is None:
        raise ValueError("the LQR needs a plant with a linear model (plant.model())")
    aug = augment(model)
    K = design_gain(model, Q, R, alpha)
    poles = np.asarray(observer_poles, dtype=float) if observer_poles is not None else -1.0 - 0.25 * np.arange(aug.n)
    L = discrete_gain(aug, dt, poles, plant_model=model)
    return LQR(K, Observer(aug, L, dt, plant_model=model), dt, limits)
