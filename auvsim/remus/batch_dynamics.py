"""The reference ODE's right-hand side on a batch of states at once: the prediction model of a shooting NMPC.

:class:`BatchDynamics` evaluates Ẋ = f(X, δ) of :mod:`auvsim.remus.reference` (Prestero's table) or
:mod:`auvsim.remus.fossen_reference` (Fossen's remus100) in still water for B states and B fin pairs in one call,
each term an operation on arrays of shape (B,), so that a controller can roll out hundreds of candidate input
sequences in the time one scalar rollout takes per candidate. The equations are those of the reference ODE::

    (M_RB + M_A) ν̇ = f_hydro(ν, φ, θ, δ) − C_RB(ν) ν              (kinetics about the CB)
    ṗ_NED = R(φ, θ, ψ) [u v w]ᵀ,   [φ̇ θ̇ ψ̇]ᵀ = T(φ, θ) [p q r]ᵀ     (kinematics, ZYX Euler)

(in a constant current v_c: f_hydro of ν_r = ν − [Rᵀ v_c; 0], plus M_A ν̇_c with ν̇_c = [−ω × Rᵀ v_c; 0]), with
f_hydro the force model of the parameter set (the one ``wrench`` of :class:`~auvsim.remus.hydro.HydroModel` or
:class:`~auvsim.remus.fossen.FossenModel`, on arrays: :data:`~auvsim.remus.model.ARRAY`),
C_RB(ν) ν = [m(ω × v + ω × (ω × r_g)); ω × (I ω) + m r_g × (ω × v)] and M_A the added mass. The tests check
every row against the scalar reference ODE on random states, for both models.

:func:`rk4_step` advances a batch one classical Runge–Kutta step with the fins held.
"""

from __future__ import annotations

import numpy as np

from auvsim.errors import PlantError
from auvsim.remus.fossen import FossenParams
from auvsim.remus.hydro import hydro_model
from auvsim.remus.model import ARRAY, coriolis_rigid_body_terms
from auvsim.remus.params import RemusParams

__all__ = ["BatchDynamics", "rk4_step"]


class BatchDynamics:
    """Ẋ = f(X, δ) of the 12-state REMUS model in still water, for a batch of states (module docstring).

    Parameters
    ----------
    params : RemusParams or FossenParams
        The vehicle; the force model follows the type (Prestero's table or Fossen's remus100).

    Notes
    -----
    State rows are :data:`auvsim.remus.reference.STATE_NAMES` = (x, y, z, φ, θ, ψ, u, v, w, p, q, r) in NED m, rad,
    body m/s and rad/s. The batch axis comes first: X has shape (B, 12) and the fins (B, 2) = (δr, δs) in rad.
    """

    def __init__(self, params: RemusParams | FossenParams) -> None:
        if not isinstance(params, RemusParams | FossenParams):
            raise PlantError(f"BatchDynamics expects RemusParams or FossenParams, got {type(params).__name__}")
        self.params = params
        model = hydro_model(params)
        self._coef = type(model).stack([model])
        self._forces = model.wrench
        MA = model.added_mass_matrix()
        M = model.rigid_body_mass_matrix() + MA
        self.Minv = np.linalg.inv(M)
        self._MA = MA
        self.m = float(params.m)
        self.r_g = tuple(float(c) for c in params.r_g)
        self.inertia = (float(params.Ixx), float(params.Iyy), float(params.Izz))

    def __call__(self, X: np.ndarray, fins: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """Ẋ of shape (B, 12) for states X (B, 12) and fins (B, 2) rad (or (2,), the same for every state).

        With ``current``, a constant current (3,) NED m/s (or (3, B), one per state), as
        :class:`~auvsim.remus.reference.Dynamics` with a constant :class:`~auvsim.remus.current.OceanCurrent`: the
        hydrodynamics of ν_r = ν − Rᵀ v_c, plus M_A ν̇_c.
        """
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 12:
            raise PlantError(f"BatchDynamics: X must have shape (B, 12), got {X.shape}")
        f = np.broadcast_to(np.asarray(fins, dtype=float), (X.shape[0], 2))
        return self.rows(X.T, f[:, 0], f[:, 1], current).T

    def rows(self, S: np.ndarray, dr: np.ndarray, ds: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """The same on the transposed layout: S (12, B) → Ṡ (12, B), fins dr, ds of shape (B,) (no checks)."""
        _, _, _, phi, th, psi, u, v, w, p, q, r = S
        sth, cth, sph, cph = np.sin(th), np.cos(th), np.sin(phi), np.cos(phi)
        sps, cps = np.sin(psi), np.cos(psi)
        # the rotation body → NED, R(φ, θ, ψ) (ZYX), by entries
        r11, r12, r13 = cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph
        r21, r22, r23 = sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph
        r31, r32, r33 = -sth, cth * sph, cth * cph
        ur, vr, wr = u, v, w
        if current is not None:
            cn, ce, cd = current[0], current[1], current[2]
            uc, vc, wc = r11 * cn + r21 * ce + r31 * cd, r12 * cn + r22 * ce + r32 * cd, r13 * cn + r23 * ce + r33 * cd
            ur, vr, wr = u - uc, v - vc, w - wc
        X, Y, Z, K, M, N = self._forces(self._coef, ARRAY, ur, vr, wr, p, q, r, r31, r32, r33, dr, ds)
        if current is not None:
            # + M_A ν̇_c with ν̇_c = [−ω × ν_c; 0] for a constant v_c
            dc = np.stack([-(q * wc - r * vc), -(r * uc - p * wc), -(p * vc - q * uc)])
            MAc = self._MA[:, :3] @ dc
            X, Y, Z, K, M, N = X + MAc[0], Y + MAc[1], Z + MAc[2], K + MAc[3], M + MAc[4], N + MAc[5]
        c0, c1, c2, c3, c4, c5 = coriolis_rigid_body_terms(self.m, self.r_g, self.inertia, u, v, w, p, q, r)
        F = np.empty((6, S.shape[1]))
        F[0] = X - c0
        F[1] = Y - c1
        F[2] = Z - c2
        F[3] = K - c3
        F[4] = M - c4
        F[5] = N - c5
        out = np.empty_like(S)
        # R(φ, θ, ψ) [u v w]ᵀ (ZYX)
        out[0] = r11 * u + r12 * v + r13 * w
        out[1] = r21 * u + r22 * v + r23 * w
        out[2] = r31 * u + r32 * v + r33 * w
        turn = sph * q + cph * r
        out[3] = p + sth / cth * turn
        out[4] = cph * q - sph * r
        out[5] = turn / cth
        out[6:] = self.Minv @ F
        return out


def rk4_step(
    f: BatchDynamics, S: np.ndarray, dr: np.ndarray, ds: np.ndarray, h: float, current: np.ndarray | None = None
) -> np.ndarray:
    """One classical Runge–Kutta step of h s on the transposed layout S (12, B), the fins held over the step (and a
    constant current (3,) NED m/s, optional)."""
    k1 = f.rows(S, dr, ds, current)
    k2 = f.rows(S + 0.5 * h * k1, dr, ds, current)
    k3 = f.rows(S + 0.5 * h * k2, dr, ds, current)
    k4 = f.rows(S + h * k3, dr, ds, current)
    return S + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
