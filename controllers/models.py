"""Linear models: ``LinearModel(A, B, C)``, the velocity-form augmentation and MIMO tf → ss.

The plant model of (2.9) is ẋ_m = A_m x_m + B_m u, y = C_m x_m with n states,
r inputs and q outputs. The velocity form (2.11) used by the Laguerre MPC is::

    X = [ż; y],  z = ẋ_m,   Ẋ = A X + B u̇,   y = C X
    A = [[A_m, 0], [C_m, 0]],  B = [[B_m], [0]],  C = [0, I]

which gives the controller its integral action.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.signal as sig

from controllers.errors import ModelError

__all__ = ["LinearModel", "augment", "element_response", "sampled_augmented", "tf2ss"]


def _as_matrix(name: str, a: object, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    try:
        m = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be a numeric matrix, got {type(a).__name__}: {exc}") from None
    if m.ndim == 0:
        m = m.reshape(1, 1)
    if m.ndim != 2:
        raise ModelError(f"{name} must be a 2-D matrix, got an array of shape {m.shape}")
    if rows is not None and m.shape[0] != rows:
        raise ModelError(f"{name} must have {rows} rows, got shape {m.shape}")
    if cols is not None and m.shape[1] != cols:
        raise ModelError(f"{name} must have {cols} columns, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ModelError(f"{name} has non-finite entries")
    return m


@dataclass(frozen=True)
class LinearModel:
    """A continuous-time LTI model ẋ = Ax + Bu, y = Cx (strictly proper).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, r)
    C : array_like, shape (q, n)

    Raises
    ------
    ModelError
        When the shapes are inconsistent or an entry is not finite.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    def __post_init__(self) -> None:
        A = _as_matrix("A", self.A)
        if A.shape[0] != A.shape[1]:
            raise ModelError(f"A must be square (n×n), got shape {A.shape}")
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float)
        if B.ndim == 1 and B.shape[0] == n:
            B = B.reshape(n, 1)
        B = _as_matrix("B", B, rows=n)
        C = np.asarray(self.C, dtype=float)
        if C.ndim == 1 and C.shape[0] == n:
            C = C.reshape(1, n)
        C = _as_matrix("C", C, cols=n)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)

    @property
    def n(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    @property
    def r(self) -> int:
        """Number of inputs."""
        return int(self.B.shape[1])

    @property
    def q(self) -> int:
        """Number of outputs."""
        return int(self.C.shape[0])

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        """G(jω) = C (jωI − A)⁻¹ B, shape (q, r, len(omega))."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        out = np.empty((self.q, self.r, omega.size), dtype=complex)
        eye = np.eye(self.n)
        for k, w in enumerate(omega):
            out[:, :, k] = self.C @ np.linalg.solve(1j * w * eye - self.A, self.B)
        return out

    def dc_gain(self) -> np.ndarray:
        """G(0) = −C A⁻¹ B, shape (q, r); raises ModelError when A is singular."""
        try:
            g: np.ndarray = -self.C @ np.linalg.solve(self.A, self.B)
        except np.linalg.LinAlgError:
            raise ModelError("dc_gain: A is singular (the model has an integrator)") from None
        return g

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation (Φ, Γ) at ``dt`` seconds."""
        if not (dt > 0 and np.isfinite(dt)):
            raise ModelError(f"discretize: dt must be positive, got {dt!r}")
        n, r = self.n, self.r
        blk = np.zeros((n + r, n + r))
        blk[:n, :n] = self.A * dt
        blk[:n, n:] = self.B * dt
        e = sla.expm(blk)
        return e[:n, :n], e[:n, n:]


def augment(model: LinearModel) -> LinearModel:
    """The velocity-form model (2.11): state [ẋ_m; y], input u̇, output y.

    Parameters
    ----------
    model : LinearModel
        The plant model (A_m, B_m, C_m), n states, r inputs, q outputs.

    Returns
    -------
    LinearModel
        (A, B, C) of size n + q with A = [[A_m, 0], [C_m, 0]], B = [[B_m], [0]], C = [0, I].
    """
    n, r, q = model.n, model.r, model.q
    A = np.zeros((n + q, n + q))
    A[:n, :n] = model.A
    A[n:, :n] = model.C
    B = np.zeros((n + q, r))
    B[:n, :] = model.B
    C = np.zeros((q, n + q))
    C[:, n:] = np.eye(q)
    return LinearModel(A, B, C)


def sampled_augmented(model: LinearModel, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact sampled velocity-form model for the runner's staircase input.

    The runner applies u(t_i) = u(t_i − Δt) + Δt·u̇(t_i), held over [t_i, t_i + Δt). With
    (Φ, Γ) the ZOH pair of the plant model, Δx_{i+1} = Φ Δx_i + Γ Δu_i, so the state
    X_i = [Δx_i/Δt; y_i] (≈ [ẋ_m; y]) obeys exactly::

        X_{i+1} = [[Φ, 0], [Δt·C Φ, I]] X_i + [[Γ], [Δt·C Γ]] u̇_i,   y_i = [0, I] X_i

    Returns
    -------
    Phi_a : ndarray, shape (n + q, n + q)
    Gamma_a : ndarray, shape (n + q, r)
    """
    Phi, Gam = model.discretize(dt)
    n, q = model.n, model.q
    Pa = np.zeros((n + q, n + q))
    Pa[:n, :n] = Phi
    Pa[n:, :n] = dt * model.C @ Phi
    Pa[n:, n:] = np.eye(q)
    Ga = np.vstack([Gam, dt * model.C @ Gam])
    return Pa, Ga


Element = tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray] | None


def _poly(name: str, p: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.atleast_1d(np.asarray(p, dtype=float))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ModelError(f"{name}: polynomial coefficients must be a non-empty list of finite numbers, got {p!r}")
    nz = np.flatnonzero(a)
    return a[nz[0] :] if nz.size else np.zeros(1)


def element_response(element: Element, s: np.ndarray) -> np.ndarray:
    """Evaluate one transfer-function element num(s)/den(s) at complex ``s`` (0 for ``None``)."""
    s = np.asarray(s, dtype=complex)
    if element is None:
        return np.zeros_like(s)
    num, den = element
    return np.polyval(_poly("num", num), s) / np.polyval(_poly("den", den), s)


def tf2ss(G: Sequence[Sequence[Element]], tol: float = 1e-9) -> LinearModel:
    """Minimal state-space realisation of a strictly proper MIMO transfer matrix.

    Each nonzero element g_ij = num/den is realised on its own (controllable canonical
    form, so n_ij = deg den_ij), the realisations are stacked (B picks input j, C output i)
    and the result is reduced to a minimal one by removing uncontrollable and
    unobservable modes (orthogonal staircase), then balanced for conditioning.

    Parameters
    ----------
    G : sequence of q rows of r elements
        Element ``(num, den)`` with coefficients in descending powers of s, or ``None``/``0`` for zero.
    tol : float
        Relative rank tolerance of the reduction.

    Returns
    -------
    LinearModel
        With q outputs and r inputs; the number of states is the McMillan degree when
        the elements' poles are distinct (18 for the copolymer reactor, 9 for the extruder).
    """
    rows = list(G)
    if not rows:
        raise ModelError("tf2ss: empty transfer matrix")
    q = len(rows)
    r = len(rows[0])
    blocks_A, blocks_B, blocks_C = [], [], []
    for i, row in enumerate(rows):
        if len(row) != r:
            raise ModelError(f"tf2ss: row {i} has {len(row)} elements, row 0 has {r}")
        for j, el in enumerate(row):
            if el is None or (np.isscalar(el) and el == 0):
                continue
            try:
                num_c, den_c = el
            except (TypeError, ValueError):
                raise ModelError(f"tf2ss: element ({i},{j}) must be (num, den) or None, got {el!r}") from None
            num = _poly(f"G[{i}][{j}] numerator", num_c)
            den = _poly(f"G[{i}][{j}] denominator", den_c)
            if not np.any(num):
                continue
            if num.size >= den.size:
                raise ModelError(
                    f"tf2ss: element ({i},{j}) is not strictly proper (numerator degree {num.size - 1}"
                    f" ≥ denominator degree {den.size - 1})"
                )
            a, b, c, _d = sig.tf2ss(num, den)
            blocks_A.append(a)
            bb = np.zeros((a.shape[0], r))
            bb[:, j] = b[:, 0]
            cc = np.zeros((q, a.shape[0]))
            cc[i, :] = c[0, :]
            blocks_B.append(bb)
            blocks_C.append(cc)
    if not blocks_A:
        raise ModelError("tf2ss: every element is zero")
    A = sla.block_diag(*blocks_A)
    B = np.vstack(blocks_B)
    C = np.hstack(blocks_C)
    A, B, C = _minreal(A, B, C, tol)
    A, B, C = _balance(A, B, C)
    return LinearModel(A, B, C)


def _controllable_part(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthogonal staircase: keep the controllable subspace of (A, B)."""
    n = A.shape[0]
    scale = max(float(np.linalg.norm(A)), float(np.linalg.norm(B)), 1.0)
    # orthonormal basis of the Krylov space span[B, AB, ...] by repeated QR
    basis = np.zeros((n, 0))
    block = B.copy()
    for _ in range(n):
        if basis.shape[1]:
            block = block - basis @ (basis.T @ block)
            block = block - basis @ (basis.T @ block)
        if block.size == 0:
            break
        u, s, _vt = np.linalg.svd(block, full_matrices=False)
        k = int(np.sum(s > tol * scale * max(1.0, float(s[0]) if s.size else 1.0)))
        if k == 0:
            break
        new = u[:, :k]
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A @ new
    T = basis
    return T.T @ A @ T, T.T @ B, C @ T


def _minreal(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A1, B1, C1 = _controllable_part(A, B, C, tol)
    A2t, C2t, B2t = _controllable_part(A1.T, C1.T, B1.T, tol)
    return A2t.T, B2t.T, C2t.T


def _balance(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonal similarity balancing of A (scipy's matrix balancing); keeps the transfer function."""
    _, (perm_scale) = sla.matrix_balance(A, permute=False, separate=True)
    d = perm_scale[0]
    Dinv = 1.0 / d
    return (A * Dinv[:, None]) * d[None, :], B * Dinv[:, None], C * d[None, :]
