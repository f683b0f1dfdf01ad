"""The thesis's 6-state linear dive/turn model of the REMUS (6.11)-(6.15) with its appendix A.2.2 values.

State x = [q, r, y, z, ψ, θ] (rad/s, rad/s, m, m, rad, rad), input u = [δr, δs] (rad), output [y, z] (m)
(the thesis's case studies track the turn y and the dive z). From (6.14)-(6.15), M ẋ = N x + K u::

    (I_y − M_q̇) q̇ = (M_q + m x_g U − m z_g w) q + m z_g V r + M_θ θ + M_uuδs U² δs
    (I_z − N_ṙ) ṙ = −m x_g w q + (N_r − m x_g U − m y_g V) r + N_θ θ + N_uuδr U² δr
    ẏ = U ψ,  ż = −U θ,  ψ̇ = φ q + r,  θ̇ = q − φ r

and A = M⁻¹N, B = M⁻¹K. Notes on the printed values and equations:

* ``z_g = 0.00196`` m as printed; Prestero's table has 0.0196 m (a dropped digit, probably). Kept as printed
  because the thesis's case studies use it; it only enters through m z_g V and m z_g w.
* ``W = 309`` N as printed; Prestero has 299 N. W does not enter (6.15) except through M_θ, which the
  appendix gives directly (−5.77 kg·m²/s², close to −z_g W = −5.86 with Prestero's z_g and W).
* The mass m is not in the appendix; Prestero's 30.48 kg is used.
* (6.15) prints the θ̇ row as [1, φ, …] while (6.12) says θ̇ = q − φ r; the equation is used (φ = 0 by
  default, so the two agree). (6.15) prints +m x_q U in the q row where the derivation gives −m x_g U;
  x_g = 0, so it does not matter; the derivation's sign is used.
* The appendix prints I_x, I_y, I_z in "kg/m²" and several coefficients in kg·m²/s²; the SI units are
  kg·m² and N·m·s/rad (M_q, N_r), N·m/rad (M_θ).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsim.errors import PlantError
from auvsim.plants.base import PlantBase
from controllers.models import LinearModel

__all__ = ["STATE_NAMES", "RemusLinear", "ThesisCoefficients", "thesis_model"]

STATE_NAMES = ("q", "r", "y", "z", "psi", "theta")
_UNITS = {"q": "rad/s", "r": "rad/s", "y": "m", "z": "m", "psi": "rad", "theta": "rad"}


@dataclass(frozen=True)
class ThesisCoefficients:
    """Appendix A.2.2 values (as printed, SI units)."""

    M_theta: float = -5.77  # N·m/rad       hydrostatic pitch stiffness −(z_g W − z_b B)
    M_q: float = -6.87  # N·m·s/rad         pitch damping (M_qc + M_qa + M_qf = −2.16 + 2.97 − 7.68)
    M_qdot: float = -4.88  # kg·m²/rad      added pitch inertia
    M_uuds: float = -6.15  # kg/rad         stern-plane moment
    N_r: float = -9.4  # N·m·s/rad          yaw damping
    N_rdot: float = -4.88  # kg·m²/rad      added yaw inertia
    N_uudr: float = -6.15  # kg/rad         rudder moment
    N_theta: float = 0.0  # N·m/rad         −(y_g W − y_b B)
    Z_qdot: float = -1.93  # kg·m/rad       (listed; enters M_q through M_qa = −Z_q̇ U)
    x_g: float = 0.0  # m
    y_g: float = 0.0  # m
    z_g: float = 0.00196  # m   as printed (Prestero: 0.0196 — likely a typo in the thesis)
    U: float = 1.54  # m/s                  surge speed
    V: float = 0.5  # m/s                   sway speed
    w: float = 1.54  # m/s                  heave speed (as printed)
    W: float = 309.0  # N   as printed (Prestero: 299); not used by (6.15)
    B: float = 306.0  # N                   not used by (6.15)
    m: float = 30.48  # kg  (Prestero; not in the appendix)
    Iy: float = 3.45  # kg·m²
    Iz: float = 3.45  # kg·m²
    phi: float = 0.0  # rad                 constant roll angle of (6.12)

    def replace(self, **overrides: Any) -> ThesisCoefficients:
        """A copy with some values changed; PlantError for an unknown name (listing the valid ones)."""
        valid = [f.name for f in dataclasses.fields(self)]
        bad = [k for k in overrides if k not in valid]
        if bad:
            raise PlantError(f"unknown thesis coefficient(s) {bad}; valid: {', '.join(valid)}")
        return dataclasses.replace(self, **overrides)


def thesis_model(
    coeffs: ThesisCoefficients | Mapping[str, float] | None = None, outputs: tuple[str, ...] = ("y", "z")
) -> LinearModel:
    """The continuous model (6.14)-(6.15) as a LinearModel.

    Parameters
    ----------
    coeffs : ThesisCoefficients or mapping, optional
        Values (default: appendix A.2.2 as printed); a mapping overrides single values.
    outputs : tuple of str
        Which states are outputs (default the thesis's (y, z)).

    Returns
    -------
    LinearModel
        A (6, 6), B (6, 2), C (len(outputs), 6); states [q, r, y, z, ψ, θ], inputs [δr, δs].
    """
    if coeffs is None:
        c = ThesisCoefficients()
    elif isinstance(coeffs, ThesisCoefficients):
        c = coeffs
    elif isinstance(coeffs, Mapping):
        c = ThesisCoefficients().replace(**dict(coeffs))
    else:
        raise PlantError(f"thesis_model: coeffs must be ThesisCoefficients or a mapping, got {type(coeffs).__name__}")
    Mq = c.Iy - c.M_qdot
    Mr = c.Iz - c.N_rdot
    if not (Mq > 0 and Mr > 0):
        raise PlantError(f"thesis_model: I_y − M_q̇ = {Mq} and I_z − N_ṙ = {Mr} must be positive")
    Mmat = np.diag([Mq, Mr, 1.0, 1.0, 1.0, 1.0])
    N = np.zeros((6, 6))
    # q row
    N[0, 0] = c.M_q - c.m * c.x_g * c.U - c.m * c.z_g * c.w
    N[0, 1] = c.m * c.z_g * c.V
    N[0, 5] = c.M_theta
    # r row
    N[1, 0] = -c.m * c.y_g * c.w  # (6.15) prints −m x_g w; (6.11) gives −m y_g w; both zero here
    N[1, 1] = c.N_r - c.m * c.x_g * c.U - c.m * c.y_g * c.V
    N[1, 5] = c.N_theta
    # kinematics
    N[2, 4] = c.U  # ẏ = U ψ
    N[3, 5] = -c.U  # ż = −U θ
    N[4, 0], N[4, 1] = c.phi, 1.0  # ψ̇ = φ q + r
    N[5, 0], N[5, 1] = 1.0, -c.phi  # θ̇ = q − φ r
    K = np.zeros((6, 2))
    K[0, 1] = c.M_uuds * c.U**2
    K[1, 0] = c.N_uudr * c.U**2
    A = np.linalg.solve(Mmat, N)
    B = np.linalg.solve(Mmat, K)
    bad = [o for o in outputs if o not in STATE_NAMES]
    if bad or not outputs:
        raise PlantError(f"thesis_model: unknown output(s) {bad}; choose from {STATE_NAMES}")
    C = np.zeros((len(outputs), 6))
    for i, o in enumerate(outputs):
        C[i, STATE_NAMES.index(o)] = 1.0
    return LinearModel(A, B, C)


class RemusLinear(PlantBase):
    """The thesis's linear dive/turn model as a Plant (exact zero-order-hold steps).

    ========  ===================  =====
    input     meaning              unit
    ========  ===================  =====
    delta_r   rudder angle         rad
    delta_s   stern-plane angle    rad
    ========  ===================  =====

    Outputs (default) y (m, lateral offset) and z (m, depth); state [q, r, y, z, ψ, θ].
    ``u0`` = (0, 0); the model is linear about straight-level flight, so the state starts at 0.

    Parameters
    ----------
    coeffs : ThesisCoefficients or mapping, optional
    outputs : tuple of str
    x0 : array_like, shape (6,), optional
    """

    name = "remus_linear"
    input_names = ("delta_r [rad]", "delta_s [rad]")
    state_names = tuple(f"{s} [{_UNITS[s]}]" for s in STATE_NAMES)

    def __init__(
        self,
        coeffs: ThesisCoefficients | Mapping[str, float] | None = None,
        outputs: tuple[str, ...] = ("y", "z"),
        x0: np.ndarray | None = None,
    ) -> None:
        self._model = thesis_model(coeffs, tuple(outputs))
        self.output_names = tuple(f"{o} [{_UNITS[o]}]" for o in outputs)
        self.u0 = np.zeros(2)
        x0 = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (6,) or not np.all(np.isfinite(x0)):
            raise PlantError(f"RemusLinear: x0 must be 6 finite numbers {STATE_NAMES}, got {x0}")
        self.x0 = x0
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.reset()

    def reset(self) -> np.ndarray:
        """Back to x0; returns y(0), shape (q,)."""
        self._x = self.x0.copy()
        return self._model.C @ self._x

    @property
    def state(self) -> np.ndarray:
        """[q, r, y, z, ψ, θ], shape (6,)."""
        return self._x.copy()

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold u = (δr, δs) rad for dt s: x ← Φ x + Γ u (exact ZOH); returns y, shape (q,)."""
        u = self._check_input(u, dt)
        key = float(dt)
        if key not in self._cache:
            self._cache[key] = self._model.discretize(key)
        Phi, Gam = self._cache[key]
        self._x = Phi @ self._x + Gam @ u
        return self._model.C @ self._x

    def model(self) -> LinearModel:
        """The model itself (A, B, C)."""
        return self._model
