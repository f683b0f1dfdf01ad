"""The sampled observer (current estimator) of the augmented state X = [ẋ_m; y] (thesis §2.3, appendix A.1).

The runner holds the input over each sampling interval Δt, so the estimate is propagated by the exact
sampled model and corrected with the newest measurement::

    X̄(t_i) = Φ X̂(t_{i−1}) + Γ u̇(t_{i−1}),   X̂(t_i) = X̄(t_i) + L (y(t_i) − C X̄(t_i))

(:class:`Observer`), so the controller at t_i sees y(t_i); with u̇ = 0 and X = [0; y] the update is
stationary, so the estimate has no offset. [Φ, Γ] is the zero-order-hold discretisation of the
observed model, or with the plant model (A_m, B_m, C_m) the exact sampled velocity form for the
staircase input (:func:`controllers.models.sampled_augmented`).

The gain L comes from pole placement on the sampled model (:func:`discrete_gain`: the error dynamics
(I − LC)Φ get the eigenvalues e^{λΔt} of continuous poles λ, by default −2·max(p) − 0.5k,
k = 0 … n+q−1, :func:`default_poles`, as the thesis's case studies use) or from the steady-state
Kalman filter of the sampled model (:func:`discrete_kalman_gain`, the continuous noise intensities
sampled exactly). Both refuse an unobservable (A, C) (:func:`unobservable_modes`, the PBH test).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
import scipy.signal as sig

from controllers.errors import ObserverError
from controllers.models import LinearModel

__all__ = [
    "Observer",
    "default_poles",
    "discrete_gain",
    "discrete_kalman_gain",
    "unobservable_modes",
]


def default_poles(p: float | Sequence[float], n: int) -> np.ndarray:
    """−2·max(p) − 0.5k for k = 0 … n−1 (the thesis's choice), shape (n,)."""
    pmax = float(np.max(np.atleast_1d(np.asarray(p, dtype=float))))
    return -2.0 * pmax - 0.5 * np.arange(n)


def unobservable_modes(model: LinearModel, tol: float = 1e-9) -> list[complex]:
    """Eigenvalues λ of A for which [A − λI; C] loses rank (the PBH test), relative tolerance ``tol``."""
    A, C = model.A, model.C
    n = model.n
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(C, 2), 1e-300)
    bad = []
    for lam in np.linalg.eigvals(A):
        M = np.vstack([A - lam * np.eye(n), C]) / scale
        smin = np.linalg.svd(M, compute_uv=False)[-1]
        if smin < tol:
            bad.append(complex(lam))
    return bad


def _check_observable(model: LinearModel) -> None:
    bad = unobservable_modes(model)
    if bad:
        raise ObserverError(
            f"(A, C) is not observable: {len(bad)} of {model.n} modes cannot be seen from the outputs; "
            f"unobservable eigenvalues {np.round(bad, 6).tolist()}"
        )


def _noise_weights(
    model: LinearModel, process_noise: np.ndarray | float, measurement_noise: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """W (n×n) and V (q×q) from scalars, diagonals or matrices; V must be positive definite."""
    n, q = model.n, model.q
    W = np.asarray(process_noise, dtype=float)
    V = np.asarray(measurement_noise, dtype=float)
    W = W * np.eye(n) if W.ndim == 0 else (np.diag(W) if W.ndim == 1 else W)
    V = V * np.eye(q) if V.ndim == 0 else (np.diag(V) if V.ndim == 1 else V)
    if W.shape != (n, n) or V.shape != (q, q):
        raise ObserverError(f"Kalman weights must be {n}×{n} and {q}×{q}, got {W.shape} and {V.shape}")
    if np.any(np.linalg.eigvalsh(0.5 * (V + V.T)) <= 0):
        raise ObserverError("Kalman measurement-noise intensity must be positive definite")
    return W, V


def _sampled(model: LinearModel, dt: float, plant_model: LinearModel | None) -> tuple[np.ndarray, np.ndarray]:
    if plant_model is not None:
        from controllers.models import sampled_augmented

        if plant_model.n + plant_model.q != model.n:
            raise ObserverError(
                f"plant model has n + q = {plant_model.n + plant_model.q}, the observed model {model.n} states"
            )
        return sampled_augmented(plant_model, dt)
    return model.discretize(dt)


def discrete_gain(
    model: LinearModel, dt: float, poles: Sequence[float] | np.ndarray, plant_model: LinearModel | None = None
) -> np.ndarray:
    """Current-estimator gain L (n × q) whose error dynamics (I − LC)Φ have the eigenvalues e^{λΔt}.

    This is the exact sampled counterpart of a continuous observer with poles λ: the
    error of the sampled estimator decays as e^{λ t_i}. With ``plant_model`` (A_m, B_m, C_m),
    Φ is the sampled velocity form for the runner's staircase input
    (:func:`controllers.models.sampled_augmented`), else the ZOH of ``model``.
    """
    lam = np.asarray(poles).reshape(-1)
    if lam.size != model.n:
        raise ObserverError(f"observer needs {model.n} poles (n + q), got {lam.size}")
    if np.any(np.real(lam) >= 0):
        raise ObserverError(f"observer poles must have negative real parts, got {lam.tolist()}")
    _check_observable(model)
    Phi, _ = _sampled(model, dt, plant_model)
    zp = np.exp(lam * dt)
    CPhi = model.C @ Phi
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            res = sig.place_poles(Phi.T, CPhi.T, zp, method="YT", maxiter=50)
    except ValueError as exc:
        raise ObserverError(f"observer pole placement failed: {exc}") from None
    L: np.ndarray = res.gain_matrix.T
    got = np.sort_complex(np.linalg.eigvals(Phi - L @ CPhi))
    want = np.sort_complex(zp.astype(complex))
    if np.max(np.abs(got - want)) > 1e-6:
        raise ObserverError(f"observer pole placement is inaccurate: asked {want.tolist()}, got {got.tolist()}")
    return L


def discrete_kalman_gain(
    model: LinearModel,
    dt: float,
    process_noise: np.ndarray | float = 1.0,
    measurement_noise: np.ndarray | float = 1.0,
    plant_model: LinearModel | None = None,
) -> np.ndarray:
    """Steady-state current-estimator Kalman gain for the sampled model.

    The continuous intensities W (state) and V (measurement) are sampled exactly:
    Q_d = ∫₀^Δt e^{Aτ} W e^{Aᵀτ} dτ (Van Loan), R_d = V/Δt.
    """
    _check_observable(model)
    n = model.n
    W, V = _noise_weights(model, process_noise, measurement_noise)
    A = model.A
    blk = np.zeros((2 * n, 2 * n))
    blk[:n, :n] = -A * dt
    blk[:n, n:] = W * dt
    blk[n:, n:] = A.T * dt
    E = sla.expm(blk)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    Phi, _ = _sampled(model, dt, plant_model)
    Qd = 0.5 * (Qd + Qd.T)
    Rd = V / dt
    try:
        P: np.ndarray = sla.solve_discrete_are(Phi.T, model.C.T, Qd, Rd)  # a-priori covariance
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ObserverError(f"Kalman Riccati equation has no stabilising solution: {exc}") from None
    C = model.C
    gain: np.ndarray = P @ C.T @ np.linalg.inv(C @ P @ C.T + Rd)
    return gain


class Observer:
    """The sampled observer (current estimator) of an augmented model.

    Prediction with the exact zero-order-hold model, then correction with the newest
    measurement::

        X̄(t_i) = Φ X̂(t_{i−1}) + Γ u̇(t_{i−1}),   X̂(t_i) = X̄(t_i) + L (y(t_i) − C X̄(t_i))

    so the controller at t_i sees y(t_i). With u̇ = 0 and X = [0; y] the update is
    stationary: no estimation offset.

    Parameters
    ----------
    model : LinearModel
        The augmented model (2.11) (or any model whose state is estimated).
    L : ndarray, shape (n, q)
        Current-estimator gain (:func:`discrete_gain`, :func:`discrete_kalman_gain`).
    dt : float
        Sampling interval, s.
    plant_model : LinearModel, optional
        The plant model (A_m, B_m, C_m) behind an augmented ``model``: the prediction then uses
        the exact sampled velocity form for the runner's staircase input
        (:func:`controllers.models.sampled_augmented`) instead of the ZOH of ``model`` (which
        would assume u ramps over the interval).
    """

    def __init__(self, model: LinearModel, L: np.ndarray, dt: float, plant_model: LinearModel | None = None) -> None:
        L = np.asarray(L, dtype=float)
        if L.shape != (model.n, model.q):
            raise ObserverError(f"observer gain must be {model.n}×{model.q}, got {L.shape}")
        if not (dt > 0 and np.isfinite(dt)):
            raise ObserverError(f"observer dt must be positive, got {dt!r}")
        self.model = model
        self.L = L
        self.dt = float(dt)
        self.Phi, self.Gamma = _sampled(model, dt, plant_model)
        n = model.n
        IminusLC = np.eye(n) - L @ model.C
        # X̂_i = (I − LC)(Φ X̂ + Γ u̇) + L y, precomputed
        self._A = IminusLC @ self.Phi
        self._B = IminusLC @ self.Gamma
        self.xhat: np.ndarray = np.zeros(n)

    @property
    def poles(self) -> np.ndarray:
        """Continuous-equivalent poles log(eig((I − LC)Φ))/Δt."""
        z = np.linalg.eigvals(self._A).astype(complex)
        lam: np.ndarray = np.log(z) / self.dt
        return lam

    def reset(self, xhat0: np.ndarray) -> None:
        """Set the estimate, shape (n,)."""
        self.xhat = np.asarray(xhat0, dtype=float).reshape(self.model.n).copy()

    def reset_at_rest(self, y0: np.ndarray) -> None:
        """Start an augmented-model estimate at rest at the measured output: X̂ = [0; y0] (y0 shape (q,))."""
        x0 = np.zeros(self.model.n)
        x0[self.model.n - self.model.q :] = np.asarray(y0, dtype=float).reshape(-1)
        self.xhat = x0

    def update(self, udot_prev: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Advance one interval with the previous input rate (r,) and the new measurement (q,); returns X̂."""
        xhat: np.ndarray = self._A @ self.xhat + self._B @ udot_prev + self.L @ y
        self.xhat = xhat
        return xhat
