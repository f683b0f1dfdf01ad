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
k = 0 … n+q−1, :func:`default_poles`, as the thesis's case studies use; with several outputs the
gain is not fixed by its poles, and :func:`discrete_gain` picks one by a closed-form rule, not an
iteration, so the same model gives the same gain on every machine) or from the steady-state
Kalman filter of the sampled model (:func:`discrete_kalman_gain`, the continuous noise intensities
sampled exactly). Both refuse an unobservable (A, C) (:func:`unobservable_modes`, the PBH test).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from controllers.errors import ObserverError
from controllers.models import LinearModel

__all__ = [
    "Observer",
    "default_poles",
    "discrete_gain",
    "discrete_kalman_gain",
    "observer_diagnostics",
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


#: a coordinate vector whose projection on the achievable eigenvectors is shorter than this is taken as
#: unreachable: structural zeros of the augmented model give ~1e-17, while a badly scaled state is reachable by
#: genuinely small amounts (the extruder's slowest states: 1e-7 with poles at −1 … −2)
_REACH = 1e-12
#: the assignment's cost of an unreachable coordinate (−log _REACH is 27.6)
_UNREACHABLE = 1e6
#: a cost of TIE_BREAK·|slot − coordinate| prefers the natural order among assignments whose reaches are equal (a
#: symmetric plant): ties are resolved by this rule, never by rounding; 1e-6 is far above rounding (1e-14) and
#: far below the cost differences of distinct assignments of the shipped scenarios
_TIE_BREAK = 1e-6


def _pole_order(z: np.ndarray) -> np.ndarray:
    """Indices that sort sampled poles fastest first (ascending real part, then |imag|, then imag)."""
    return np.lexsort((np.imag(z), np.abs(np.imag(z)), np.real(z)))


def _eigenvector_subspace(A: np.ndarray, B: np.ndarray, z: complex) -> tuple[np.ndarray, np.ndarray]:
    """A basis of the pairs (x, g) with (A − zI) x = B g: returns (N_x (n×q), N_g (q×q)).

    Normally the resolvent N_x = (A − zI)⁻¹B, N_g = I (measured the most accurate: the gains of the
    shipped scenarios agree to ≤ 1e-11 across BLAS kernels, against 1e-7 through an SVD); when z is
    (nearly) an eigenvalue of A, an orthonormal basis of the null space of [A − zI, −B]. Both span the
    same subspace, so the least-squares eigenvector chosen in it does not depend on which is used.
    """
    n, q = B.shape
    M = A - z * np.eye(n)
    if np.linalg.cond(M) < 1e10:
        return np.linalg.solve(M, B.astype(complex)), np.eye(q)
    _, s, vh = np.linalg.svd(np.hstack([M, -B]))
    if s[-1] <= 1e-12 * max(s[0], 1e-300):
        raise ObserverError(
            f"observer pole placement failed: the sampled model loses observability at the pole z = {z:.6g}"
        )
    N = vh[n:].conj().T  # (n+q, q): the null space of [A − zI, −B]
    return N[:n], N[n:]


def discrete_gain(
    model: LinearModel, dt: float, poles: Sequence[float] | np.ndarray, plant_model: LinearModel | None = None
) -> np.ndarray:
    """Current-estimator gain L (n × q) whose error dynamics (I − LC)Φ have the eigenvalues e^{λΔt}.

    This is the exact sampled counterpart of a continuous observer with poles λ: the
    error of the sampled estimator decays as e^{λ t_i}. With ``plant_model`` (A_m, B_m, C_m),
    Φ is the sampled velocity form for the runner's staircase input
    (:func:`controllers.models.sampled_augmented`), else the ZOH of ``model``.

    With q > 1 outputs many gains give the same poles; this one is defined without iteration, so it
    is unique, and smooth in (Φ, C, poles) wherever the assignment below is strict (it can only
    switch where two permutations' costs cross; across three BLAS kernels every shipped design keeps
    its assignment, its gain agreeing to ≤ 4e-10). It is parametric eigenstructure assignment on the
    dual pair (Φᵀ, (CΦ)ᵀ): the sampled poles z_i = e^{λ_i Δt} are taken fastest first; each is given
    one coordinate vector e_k, by the assignment (a permutation) that maximises the product of the
    lengths of the projections of e_k on the achievable eigenvectors of its pole (ties broken toward
    k = i), and the left eigenvector of the error dynamics for z_i is the achievable one nearest (in
    least squares) to its e_k (e_a + j e_b for a complex pair). The eigenvectors are so as near to a
    permutation of the identity as the structure allows: a decoupled block of the model gets as many
    poles as it has states.
    The gain then follows from one linear solve. For q = 1 it is the unique placing gain.

    Parameters
    ----------
    model : LinearModel
        The observed (augmented) model, n states and q outputs.
    dt : float
        Sampling interval Δt, s.
    poles : sequence of float or complex, shape (n,)
        Continuous-equivalent poles λ (negative real parts; complex ones in conjugate pairs).
    plant_model : LinearModel, optional
        The plant model behind an augmented ``model`` (see above).

    Returns
    -------
    ndarray, shape (n, q)

    Raises
    ------
    ObserverError
        Wrong number of poles, a pole not in the left half-plane or not in a conjugate pair, an
        unobservable (A, C), a pole repeated more often than the outputs allow, or a placement
        whose poles miss the request by more than 1e-6 (relative).

    See Also
    --------
    observer_diagnostics : gain norm, eigenvector condition and pole residual of a gain.
    """
    lam = np.asarray(poles).reshape(-1)
    if lam.size != model.n:
        raise ObserverError(f"observer needs {model.n} poles (n + q), got {lam.size}")
    if np.any(np.real(lam) >= 0):
        raise ObserverError(f"observer poles must have negative real parts, got {lam.tolist()}")
    if np.iscomplexobj(lam):
        if not np.allclose(np.sort_complex(lam), np.sort_complex(np.conj(lam)), rtol=1e-12, atol=0.0):
            raise ObserverError(f"complex observer poles must come in conjugate pairs, got {lam.tolist()}")
    _check_observable(model)
    Phi, _ = _sampled(model, dt, plant_model)
    n, q = model.n, model.q
    A = Phi.T  # the dual (state-feedback) problem: eig(A − B K) = z with K = Lᵀ
    B = (model.C @ Phi).T
    z = np.exp(lam.astype(complex) * dt)
    z = z[_pole_order(z)]
    # the pole slots: a complex pair is two slots sharing one subspace (the upper half-plane member's)
    slots, i = [], 0
    while i < n:
        pair = abs(z[i].imag) > 1e-12 * max(abs(z[i]), 1.0)
        zi = complex(z[i].real, abs(z[i].imag)) if pair else complex(z[i].real, 0.0)
        sub = _eigenvector_subspace(A, B, zi)
        slots += [(zi, pair, sub)] * (2 if pair else 1)
        i += 2 if pair else 1
    # which coordinate vector each slot's eigenvector is drawn toward: the assignment that maximises the product
    # of the reaches (‖projection of e_k on the slot's achievable eigenvectors‖), i.e. eigenvectors as near to a
    # permutation of the identity as the structure allows (a decoupled block gets as many poles as it has states)
    reach = np.empty((n, n))
    for k, (_, _, (Nx, _)) in enumerate(slots):
        Q, _ = np.linalg.qr(Nx)
        reach[k] = np.linalg.norm(Q, axis=1)
    cost = np.where(reach >= _REACH, -np.log(np.maximum(reach, _REACH)), _UNREACHABLE)
    cost += _TIE_BREAK * np.abs(np.arange(n)[:, None] - np.arange(n)[None, :])
    _, coord = linear_sum_assignment(cost)
    if np.any(reach[np.arange(n), coord] < _REACH):
        raise ObserverError(
            "observer pole placement failed: the model's structure leaves no eigenvector for some of these poles"
        )
    X = np.zeros((n, n))
    G = np.zeros((q, n))
    eye = np.eye(n)
    i = 0
    while i < n:
        zi, pair, (Nx, Ng) = slots[i]
        a, b = sorted((coord[i], coord[i + 1])) if pair else (coord[i], coord[i])
        target = eye[:, a] + (1j * eye[:, b] if pair else 0.0)
        c, *_ = np.linalg.lstsq(Nx, target, rcond=None)
        x, g = Nx @ c, Ng @ c
        scale = np.linalg.norm(x)
        x, g = x / scale, g / scale
        if pair:
            X[:, i], X[:, i + 1] = x.real, x.imag
            G[:, i], G[:, i + 1] = g.real, g.imag
            i += 2
        else:
            X[:, i], G[:, i] = x.real, g.real
            i += 1
    if np.linalg.cond(X) > 1e-3 / np.finfo(float).eps:
        raise ObserverError(
            "observer pole placement failed: the eigenvectors for these poles are (nearly) dependent; "
            f"a pole may be repeated more than q = {q} times"
        )
    K = np.linalg.solve(X.T, G.T).T
    L: np.ndarray = K.T
    residual = _pole_residual(Phi, model.C, L, lam, dt)
    if residual > 1e-6:
        got = np.linalg.eigvals(Phi - L @ model.C @ Phi)
        raise ObserverError(
            f"observer pole placement is inaccurate (relative pole error {residual:.2e}): "
            f"asked {np.sort_complex(np.exp(lam * dt)).tolist()}, got {np.sort_complex(got).tolist()}"
        )
    return L


def _pole_residual(Phi: np.ndarray, C: np.ndarray, L: np.ndarray, lam: np.ndarray, dt: float) -> float:
    """max_i |z_i − ẑ_i| / max(1, |z_i|) between asked and placed sampled poles, matched by sorting."""
    got = np.sort_complex(np.linalg.eigvals(Phi - L @ C @ Phi).astype(complex))
    want = np.sort_complex(np.exp(np.asarray(lam).reshape(-1).astype(complex) * dt))
    return float(np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))))


def observer_diagnostics(
    model: LinearModel,
    L: np.ndarray,
    dt: float,
    poles: Sequence[float] | np.ndarray | None = None,
    plant_model: LinearModel | None = None,
) -> dict[str, float]:
    """How well-conditioned an observer gain is.

    Parameters
    ----------
    model, dt, plant_model
        As for :func:`discrete_gain`.
    L : ndarray, shape (n, q)
        The gain.
    poles : sequence, shape (n,), optional
        The asked continuous poles; with them the pole residual is reported too.

    Returns
    -------
    dict
        ``gain_norm`` (the spectral norm ‖L‖₂), ``eigenvector_condition`` (the 2-norm condition of the
        unit-column eigenvector matrix of (I − LC)Φ: the bound on how much rounding in the model is
        amplified in the poles, and a measure of the transient peak of the estimation error) and,
        with ``poles``, ``pole_residual`` (largest relative error of the placed sampled poles).
    """
    Phi, _ = _sampled(model, dt, plant_model)
    L = np.asarray(L, dtype=float)
    _, V = np.linalg.eig(Phi - L @ model.C @ Phi)
    V = V / np.linalg.norm(V, axis=0)
    out = {"gain_norm": float(np.linalg.norm(L, 2)), "eigenvector_condition": float(np.linalg.cond(V))}
    if poles is not None:
        out["pole_residual"] = _pole_residual(Phi, model.C, L, np.asarray(poles), dt)
    return out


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
