"""The REMUS 100 dive/turn model (6.16) as a symbolic ODE plant, for the chapter 6 feedback-linearisation NMPC.

:class:`RemusDiveTurnNonlinear` is the design model; :class:`auvsim.remus.diveturn_vehicle.RemusVehicleDiveTurn`
runs the same interface on the MuJoCo vehicle (a model-mismatch experiment).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from auvsim.errors import PlantError
from auvsim.plants.nonlinear import SymbolicModel, SymbolicPlant

__all__ = ["DIVETURN_OUTPUTS", "RemusDiveTurnNonlinear"]

#: the output choices of (6.16): (y, z) as the thesis (relative degrees 3, 3; det β ∝ cos ψ cos θ, singular
#: flying east or west), or (ψ, z) for heading guidance (relative degrees 2, 3; det β = −U·b_r·b_s, constant)
DIVETURN_OUTPUTS = (("y", "z"), ("psi", "z"))
_OUTPUT_NAMES = {"y": "y [m]", "z": "z [m]", "psi": "psi [rad]"}


class RemusDiveTurnNonlinear(SymbolicPlant):
    """REMUS 100 dive/turn model (6.16) with the appendix A.2.2 coefficients.

    State (y [m], z [m], θ [rad], ψ [rad], r [rad/s], q [rad/s]), input (δr, δs) [rad],
    output (y, z). Surge speed U = 1.54 m/s, roll φ = 0.

    (6.16) as printed divides by added-mass coefficients (Y_ṙ⁻¹, Z_q̇⁻¹) and uses a fin
    constant X1 and drag term ½ρCSX_fin that the appendix does not define, so it is
    dimensionally inconsistent. This class keeps its structure, with the (6.14–6.15)
    coefficient set and exact kinematics::

        ẏ = U cos θ sin ψ,  ż = −U sin θ,  θ̇ = q,  ψ̇ = r / cos θ
        (I_z − N_ṙ) ṙ = N_r r − m y_g r² + m z_g q r + N_uuδr U² δr
        (I_y − M_q̇) q̇ = M_q q + M_θ sin θ − m z_g q² + m y_g r q + M_uuδs U² δs

    which reduces to (6.14–6.15) for small angles. z follows the thesis sign (ż = −Uθ).
    Both outputs have relative degree 3 (total 6 = n, no zero dynamics).

    ``outputs = ("psi", "z")`` (for heading guidance) instead: ψ has relative degree 2 (ψ̈ = ṙ/cos θ + r q
    sin θ/cos²θ, δr through ṙ), z relative degree 3 (δs through q̇), and β = diag(b_r/cos θ, −U cos θ b_s)
    with b_r = N_uuδr U²/(I_z − N_ṙ), b_s = M_uuδs U²/(I_y − M_q̇): det β = −U b_r b_s ≠ 0 for |θ| < 90°,
    whatever the heading. The east position y is then the one-dimensional zero dynamics, ẏ = U cos θ sin ψ:
    an integrator driven by the outputs, not an unstable mode.

    Parameters
    ----------
    x0 : array_like (6,), optional
    U : float
        Surge speed, m/s.
    outputs : sequence of str
        ``("y", "z")`` (default) or ``("psi", "z")`` (:data:`DIVETURN_OUTPUTS`).
    """

    name = "remus_diveturn_nl"
    input_names = ("delta_r [rad]", "delta_s [rad]")
    output_names: tuple[str, ...] = ("y [m]", "z [m]")
    state_names = ("y [m]", "z [m]", "theta [rad]", "psi [rad]", "r [rad/s]", "q [rad/s]")

    def __init__(self, x0: np.ndarray | None = None, U: float = 1.54, outputs: tuple[str, ...] = ("y", "z")) -> None:
        outputs = tuple(outputs)
        if outputs not in DIVETURN_OUTPUTS:
            raise PlantError(
                f"remus_diveturn_nl: outputs must be one of {[list(o) for o in DIVETURN_OUTPUTS]}, got {list(outputs)}"
            )
        self.outputs = outputs
        self.output_names = tuple(_OUTPUT_NAMES[o] for o in outputs)
        y, z, th, psi, r, q = sp.symbols("y z theta psi r q", real=True)
        m = 309.0 / 9.81
        Iy = Iz = 3.45
        Mqd = Nrd = -4.88
        Mq, Mth, Nr = -6.87, -5.77, -9.4
        Mds = Ndr = -6.15
        yg, zg = 0.0, 0.00196
        f = sp.Matrix(
            [
                U * sp.cos(th) * sp.sin(psi),
                -U * sp.sin(th),
                q,
                r / sp.cos(th),
                (Nr * r - m * yg * r**2 + m * zg * q * r) / (Iz - Nrd),
                (Mq * q + Mth * sp.sin(th) - m * zg * q**2 + m * yg * r * q) / (Iy - Mqd),
            ]
        )
        G = sp.Matrix([[0, 0], [0, 0], [0, 0], [0, 0], [Ndr * U**2 / (Iz - Nrd), 0], [0, Mds * U**2 / (Iy - Mqd)]])
        sym = {"y": y, "z": z, "psi": psi}
        self._model = SymbolicModel((y, z, th, psi, r, q), f, G, sp.Matrix([sym[o] for o in outputs]))
        self.U = float(U)
        self.x0 = self._initial_state(x0, np.zeros(6))
        self.u0 = np.zeros(2)
        self.max_step = 5e-3
        self._compile()

    def _guard(self, x: np.ndarray) -> None:
        if abs(x[2]) >= 0.5 * math.pi - 1e-6:
            raise PlantError(f"remus_diveturn_nl: pitch θ = {x[2]:.4g} rad reached ±π/2 (ψ̇ = r/cos θ is singular)")
