"""An independent 6-DOF ODE of Fossen's remus100 equations: the yardstick for the MuJoCo vehicle on that model.

This module is an independent re-derivation of Fossen's model, kept apart from the model on purpose, for
validation: it is not a second copy to be merged with :meth:`~auvsim.remus.fossen.FossenModel.wrench` (the tests
compare the two). Written in the matrix form of Fossen's Handbook (2nd ed., 2021, eqs. (6.1)-(6.2), ch. 8),
without MuJoCo and without the force function of :mod:`auvsim.remus.fossen` (it shares only
:class:`~auvsim.remus.fossen.FossenParams`, i.e. the parameters and the mass properties derived from the hull, and
the kinematics of :mod:`auvsim.remus.kinematics`)::

    M_RB ν̇ + C_RB(ν) ν + M_A ν̇_r + C_A*(ν_r) ν_r + D(ν_r) ν_r + g(η) = τ_fin + τ_prop + τ_liftdrag + τ_crossflow

with M_RB = Hᵀ(r_g) diag(m, m, m, I_x, I_y, I_z) H(r_g), C_RB and C_A from the mass matrices by the
velocity-independent parametrisation (Fossen's Theorem 3.2, C(ν) = [[0, −S(M₁₁ν₁ + M₁₂ν₂)],
[−S(M₁₁ν₁ + M₁₂ν₂), −S(M₂₁ν₁ + M₂₂ν₂)]]), C_A* = C_A with the Munk entries zeroed (see :mod:`auvsim.remus.fossen`),
D a diagonal matrix, g(η) the restoring vector of W at the CG and B at the CB, the cross-flow integrals by the
midpoint rule on the same strips (vectorised here), the lift and drag rotated from flow axes by a rotation
matrix. ν_r = ν − [R(Θ)ᵀ v_c; 0] and ν̇_r = ν̇ − ν̇_c, ν̇_c = [R(Θ)ᵀ v̇_c − ω × R(Θ)ᵀ v_c; 0], in an ocean current.

State X = [x, y, z, φ, θ, ψ, u, v, w, p, q, r]; integration by :func:`auvsim.remus.reference.simulate` (scipy
``solve_ivp``, DOP853), which takes this right-hand side through its ``dynamics`` argument.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from auvsim.remus.current import OceanCurrent
from auvsim.remus.fossen import FossenParams
from auvsim.remus.kinematics import euler_rates, rotation_ned

__all__ = ["FossenDynamics", "coriolis_matrix", "skew"]


def skew(a: np.ndarray) -> np.ndarray:
    """S(a), shape (3, 3), with S(a) b = a × b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def coriolis_matrix(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(ν), shape (6, 6), of a symmetric mass matrix M (6, 6), the velocity-independent parametrisation."""
    M = 0.5 * (M + M.T)
    a1 = M[:3, :3] @ nu[:3] + M[:3, 3:] @ nu[3:]
    a2 = M[3:, :3] @ nu[:3] + M[3:, 3:] @ nu[3:]
    C = np.zeros((6, 6))
    C[:3, 3:] = -skew(a1)
    C[3:, :3] = -skew(a1)
    C[3:, 3:] = -skew(a2)
    return C


#: the C_A entries (row, column) of Fossen's remus100 set to zero: Munk moments and their force partners
_MUNK = ((4, 0), (0, 4), (4, 2), (2, 4), (5, 0), (0, 5), (5, 1), (1, 5))


class FossenDynamics:
    """Right-hand side Ẋ = f(X, δ, t) of Fossen's remus100 (module docstring); δr in the project's sign.

    Parameters
    ----------
    params : FossenParams
    current : OceanCurrent, optional
        Still water when None.
    """

    def __init__(self, params: FossenParams, current: OceanCurrent | None = None) -> None:
        p = self.params = params
        self.current = current
        m, zg = p.m, p.z_g
        a, b = p.length / 2, p.diameter / 2
        Ix, Iy = 0.4 * m * b * b, 0.2 * m * (a * a + b * b)
        H = np.eye(6)
        H[:3, 3:] = skew(np.array([0.0, 0.0, zg])).T
        self.MRB = H.T @ np.diag([m, m, m, Ix, Iy, Iy]) @ H
        # Lamb's k-factors (from the parameters, the one shared derivation)
        k1, k2, kp = p.lamb_k
        self.MA = np.diag([m * k1, m * k2, m * k2, p.r44 * Ix, kp * Iy, kp * Iy])
        self.Minv = np.linalg.inv(self.MRB + self.MA)
        Mt = self.MRB + self.MA
        W = B = m * p.g
        self.W, self.B = W, B
        self.rg = np.array([0.0, 0.0, zg])
        self.rb = np.zeros(3)
        wr = math.sqrt(W * zg / Mt[3, 3])
        wp = math.sqrt(W * zg / Mt[4, 4])
        self.D0 = np.diag(
            [
                Mt[0, 0] / p.T_surge,
                Mt[1, 1] / p.T_sway,
                Mt[2, 2] / p.T_heave,
                2 * p.zeta_roll * wr * Mt[3, 3],
                2 * p.zeta_pitch * wp * Mt[4, 4],
                Mt[5, 5] / p.T_yaw,
            ]
        )
        self.S = 0.7 * p.length * p.diameter
        AR = p.diameter**2 / self.S
        self.AR = AR
        self.CLa = math.pi * AR / (1 + math.sqrt(1 + AR * AR / 4))
        self.CD0 = p.Cd_axial * math.pi * b * b / self.S
        dx = p.length / p.crossflow_strips
        self.xs = -a + dx * (np.arange(p.crossflow_strips) + 0.5)
        self.dx = dx
        self.x_fin = -a
        self.A_fin = 2 * p.S_fin

    def tau(self, nur: np.ndarray, phi: float, theta: float, fins: Sequence[float] | np.ndarray) -> np.ndarray:
        """Right-hand side forces minus the velocity and restoring terms, all but M ν̇ and C_RB(ν)ν, shape (6,)."""
        p = self.params
        u, v, w, _, _, r = nur
        rho = p.rho
        Ur = float(np.linalg.norm(nur[:3]))
        # damping matrix, surge and sway fading with the speed
        D = self.D0.copy()
        D[0, 0] *= math.exp(-p.damping_fade * Ur)
        D[1, 1] *= math.exp(-p.damping_fade * Ur)
        CA = coriolis_matrix(self.MA, nur)
        for i, j in _MUNK:
            CA[i, j] = 0.0
        # restoring forces g(η) (Fossen's (4.6) for a submerged body)
        sth, cth, sph, cph = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
        W, B, rg, rb = self.W, self.B, self.rg, self.rb
        g = np.array(
            [
                (W - B) * sth,
                -(W - B) * cth * sph,
                -(W - B) * cth * cph,
                -(rg[1] * W - rb[1] * B) * cth * cph + (rg[2] * W - rb[2] * B) * cth * sph,
                (rg[2] * W - rb[2] * B) * sth + (rg[0] * W - rb[0] * B) * cth * cph,
                -(rg[0] * W - rb[0] * B) * cth * sph - (rg[1] * W - rb[1] * B) * sth,
            ]
        )
        # lift and drag: flow axes → body axes by the rotation about y through α
        alpha = math.atan2(w, u)
        CL = self.CLa * alpha
        CD = self.CD0 + CL * CL / (math.pi * p.oswald * self.AR)
        qS = 0.5 * rho * Ur * Ur * self.S
        Ry = np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])
        xz = Ry @ np.array([-qS * CD, -qS * CL])
        tau_ld = np.array([xz[0], 0.0, xz[1], 0.0, 0.0, 0.0])
        # cross-flow drag, strip theory
        s = v + self.xs * r
        c = -0.5 * rho * p.diameter * p.Cd_crossflow * self.dx
        tau_cf = np.array([0.0, c * np.sum(np.abs(s) * s), 0.0, 0.0, 0.0, c * np.sum(self.xs * np.abs(s) * s)])
        # fins (δr_Fossen = −δr) and their drag
        dr_f, ds = -float(fins[0]), float(fins[1])
        Uh2, Uv2 = u * u + v * v, u * u + w * w
        Yr = -0.5 * rho * Uh2 * self.A_fin * p.CL_delta_r * dr_f
        Zs = -0.5 * rho * Uv2 * self.A_fin * p.CL_delta_s * ds
        Xr = -0.5 * rho * Uh2 * self.A_fin * p.CL_delta_r * dr_f**2
        Xs = -0.5 * rho * Uv2 * self.A_fin * p.CL_delta_s * ds**2
        # propeller at constant shaft speed (linear K_T(J), K_Q(J)), advance speed through the water
        n = p.rpm / 60.0
        Xp = Kp = 0.0
        if n > 0:
            Va = p.wake * Ur
            Xp = rho * p.D_prop**4 * (p.KT_0 * n * n + (p.KT_max - p.KT_0) / p.Ja_max * (Va / p.D_prop) * n)
            Kp = rho * p.D_prop**5 * (p.KQ_0 * n * n + (p.KQ_max - p.KQ_0) / p.Ja_max * (Va / p.D_prop) * n)
        tau_act = np.array(
            [(1 - p.t_prop) * Xp + Xr + Xs, Yr, Zs, p.roll_torque_factor * Kp, -self.x_fin * Zs, self.x_fin * Yr]
        )
        return tau_act + tau_ld + tau_cf - CA @ nur - D @ nur - g

    def __call__(
        self, X: np.ndarray, fins: Sequence[float] | np.ndarray, t: float = 0.0, t_seg: float | None = None
    ) -> np.ndarray:
        """Ẋ (12,) at state X (12,), fins (δr, δs) rad, time t s (``t_seg``: as :class:`reference.Dynamics`)."""
        phi, theta, psi = float(X[3]), float(X[4]), float(X[5])
        nu = np.asarray(X[6:12], dtype=float)
        R = rotation_ned(phi, theta, psi)
        nu_c = np.zeros(6)
        nu_c_dot = np.zeros(6)
        if self.current is not None:
            nu_c[:3] = R.T @ self.current.velocity(t, t_seg)
            nu_c_dot[:3] = R.T @ self.current.acceleration(t if t_seg is None else t_seg) - np.cross(nu[3:], nu_c[:3])
        nur = nu - nu_c
        # (M_RB + M_A) ν̇ = τ(ν_r) − C_RB(ν) ν + M_A ν̇_c
        rhs = self.tau(nur, phi, theta, fins) - coriolis_matrix(self.MRB, nu) @ nu + self.MA @ nu_c_dot
        out = np.empty(12)
        out[:3] = R @ nu[:3]
        out[3:6] = euler_rates(phi, theta, nu[3], nu[4], nu[5])
        out[6:] = self.Minv @ rhs
        return out
