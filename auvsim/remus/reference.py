"""An independent 6-DOF ODE of Prestero's REMUS equations: the yardstick for the MuJoCo vehicle.

This module is an independent re-derivation of the vehicle's equations of motion, kept apart from the model on
purpose, for validation: it is not a second copy to be merged with :mod:`auvsim.remus.vehicle` or
:mod:`auvsim.remus.batch_dynamics`. It is written without MuJoCo and without the vehicle's rigid-body,
added-mass and current algebra (its own matrix form below, integrated by scipy); it shares only
:mod:`auvsim.remus.params`, Prestero's force terms (:meth:`HydroModel.scalar <auvsim.remus.hydro.HydroModel.scalar>`)
and the kinematics of :mod:`auvsim.remus.kinematics`. The equations::

    (M_RB + M_A) ν̇ + C_RB(ν) ν = f_hydro(ν, φ, θ, δ)          (kinetics, body frame at the CB)
    ṗ_NED = R(φ, θ, ψ) [u v w]ᵀ,   [φ̇ θ̇ ψ̇]ᵀ = T(φ, θ) [p q r]ᵀ    (kinematics (6.3)-(6.4), ZYX Euler)

In an ocean current v_c(t) (NED, :class:`~auvsim.remus.current.OceanCurrent`) the kinetics are, with
ν_c = [R(Θ)ᵀ v_c; 0] and ν_r = ν − ν_c (written out here, not shared with the MuJoCo plant)::

    M_RB ν̇ + C_RB(ν) ν + M_A ν̇_r = f_hydro(ν_r, φ, θ, δ),    ν̇_c = [R(Θ)ᵀ v̇_c − ω × (R(Θ)ᵀ v_c); 0]

i.e. (M_RB + M_A) ν̇ = f_hydro(ν_r) − C_RB(ν) ν + M_A ν̇_c: damping, lift, fin and added-mass Coriolis forces of
the relative velocity, rigid-body inertia and hydrostatics of ν; the kinematics use ν (motion over the ground).

State X = [x, y, z, φ, θ, ψ, u, v, w, p, q, r] (NED m, rad, body m/s, rad/s); ψ is continuous (not wrapped).
Integration: scipy ``solve_ivp`` (DOP853, rtol 1e-9 by default), restarted at the fin schedule's
breakpoints so that steps of the fins do not spoil the error control.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from auvsim.errors import PlantError, SimulationError
from auvsim.remus.current import OceanCurrent
from auvsim.remus.fossen import FossenParams
from auvsim.remus.fossen_reference import FossenDynamics
from auvsim.remus.hydro import HydroModel, added_mass_matrix, total_mass_matrix
from auvsim.remus.kinematics import euler_rates, rotation_ned
from auvsim.remus.params import RemusParams

__all__ = ["STATE_NAMES", "Dynamics", "dynamics", "simulate"]

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")


class Dynamics:
    """Right-hand side Ẋ = f(X, δ) of the 12-state model.

    Parameters
    ----------
    params : RemusParams
    current : OceanCurrent, optional
        Still water when None.
    """

    def __init__(self, params: RemusParams, current: OceanCurrent | None = None) -> None:
        self.params = params
        self.current = current
        self.hydro = HydroModel(params)
        self.MA = added_mass_matrix(params)
        self.Minv = np.linalg.inv(total_mass_matrix(params))
        self.m = params.m
        self.rg = np.asarray(params.r_g, dtype=float)
        self.I = np.array([params.Ixx, params.Iyy, params.Izz])

    def __call__(
        self, X: np.ndarray, fins: Sequence[float] | np.ndarray, t: float = 0.0, t_seg: float | None = None
    ) -> np.ndarray:
        """Ẋ, shape (12,), for state X (12,), fins (δr, δs) in rad, at time t (s; only a varying current reads it).

        ``t_seg`` (s), a time inside the current's sample interval that t belongs to: the integrator may ask at
        the interval's ends, where the (piecewise constant) acceleration of the current jumps.
        """
        phi, theta, psi = float(X[3]), float(X[4]), float(X[5])
        u, v, w, p, q, r = (float(c) for c in X[6:12])
        cth = math.cos(theta)
        g = (-math.sin(theta), cth * math.sin(phi), cth * math.cos(phi))
        vel = np.array([u, v, w])
        om = np.array([p, q, r])
        if self.current is None:
            f = np.array(self.hydro.scalar(u, v, w, p, q, r, g[0], g[1], g[2], float(fins[0]), float(fins[1])))
        else:
            Rt = rotation_ned(phi, theta, psi).T
            nu_c = Rt @ self.current.velocity(t, t_seg)
            ur, vr, wr = vel - nu_c
            f = np.array(self.hydro.scalar(ur, vr, wr, p, q, r, g[0], g[1], g[2], float(fins[0]), float(fins[1])))
            nu_c_dot = np.zeros(6)
            nu_c_dot[:3] = Rt @ self.current.acceleration(t if t_seg is None else t_seg) - np.cross(om, nu_c)
            f += self.MA @ nu_c_dot
        wxv = np.cross(om, vel)
        f[:3] -= self.m * (wxv + np.cross(om, np.cross(om, self.rg)))
        f[3:] -= np.cross(om, self.I * om) + self.m * np.cross(self.rg, wxv)
        nudot = self.Minv @ f
        out = np.empty(12)
        out[:3] = rotation_ned(phi, theta, psi) @ vel
        out[3:6] = euler_rates(phi, theta, p, q, r)
        out[6:] = nudot
        return out


def dynamics(params: RemusParams | FossenParams, current: OceanCurrent | None = None) -> Dynamics | FossenDynamics:
    """The reference right-hand side of a parameter set: Prestero's :class:`Dynamics` or Fossen's
    :class:`~auvsim.remus.fossen_reference.FossenDynamics` (its own matrix-form ODE)."""
    if isinstance(params, FossenParams):
        return FossenDynamics(params, current)
    return Dynamics(params, current)


def simulate(
    params: RemusParams | FossenParams,
    fins_of_t: Callable[[float], Sequence[float] | np.ndarray],
    t_final: float,
    x0: Sequence[float] | np.ndarray,
    *,
    t_eval: np.ndarray | None = None,
    breakpoints: Sequence[float] | np.ndarray | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-10,
    method: str = "DOP853",
    current: OceanCurrent | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the reference ODE.

    Parameters
    ----------
    params : RemusParams or FossenParams
        The model (:func:`dynamics`): Prestero's equations or Fossen's remus100.
    fins_of_t : callable
        t (s) → (δr, δs) in rad. Should be smooth between ``breakpoints``.
    t_final : float
        End time, s.
    x0 : array_like, shape (12,)
        Initial state [x y z φ θ ψ u v w p q r].
    t_eval : ndarray, shape (N,), optional
        Output times (default: 0.1 s grid including t_final).
    breakpoints : sequence of float, optional
        Times where the fins jump; integration restarts there (the fins are evaluated just after).
    rtol, atol : float
        Tolerances of ``solve_ivp``.
    current : OceanCurrent, optional
        Ocean current (default still water). A varying one adds its sample times to the breakpoints (its
        acceleration is piecewise constant between them).

    Returns
    -------
    t : ndarray, shape (N,)
    X : ndarray, shape (12, N)
        Time last.

    Raises
    ------
    PlantError
        For a bad x0 or t_final.
    SimulationError
        When the integrator fails (names the time).
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise PlantError(f"reference.simulate: x0 must be 12 finite numbers {STATE_NAMES}, got shape {x0.shape}")
    if not (t_final > 0 and math.isfinite(t_final)):
        raise PlantError(f"reference.simulate: t_final must be positive, got {t_final!r}")
    dyn = dynamics(params, current)
    if t_eval is None:
        n = round(t_final / 0.1)
        t_eval = np.linspace(0.0, t_final, n + 1)
    t_eval = np.asarray(t_eval, dtype=float)
    extra = current.breakpoints(t_final) if current is not None else []
    bps = sorted({float(b) for b in (*(breakpoints or ()), *extra) if 0.0 < b < t_final})
    if extra:  # the current's grid and the fin schedule's may differ by rounding: merge breakpoints closer than 1 ns
        bps = [b for i, b in enumerate(bps) if i == 0 or b - bps[i - 1] > 1e-9]
    edges = [0.0, *bps, float(t_final)]
    ts: list[np.ndarray] = []
    xs: list[np.ndarray] = []
    x = x0
    for k in range(len(edges) - 1):
        a, b = edges[k], edges[k + 1]
        mid = 0.5 * (a + b)
        # fins are piecewise smooth: evaluate strictly inside the segment
        last = k == len(edges) - 2
        sel = t_eval[(t_eval >= a) & ((t_eval <= b) if last else (t_eval < b))]
        fins_const = None
        try:
            f_mid = np.asarray(fins_of_t(mid), dtype=float)
            f_a = np.asarray(fins_of_t(a + 1e-12 * max(1.0, b)), dtype=float)
            f_b = np.asarray(fins_of_t(b - 1e-9), dtype=float)
            if np.array_equal(f_mid, f_a) and np.array_equal(f_mid, f_b):
                fins_const = f_mid
        except Exception as exc:
            raise PlantError(f"reference.simulate: fins_of_t failed at t = {mid:.6g} s: {exc}") from exc

        rhs: Callable[..., np.ndarray]
        if fins_const is not None:

            def rhs_const(t: float, X: np.ndarray, _f: np.ndarray = fins_const, _m: float = mid) -> np.ndarray:
                return dyn(X, _f, t, _m)

            rhs = rhs_const
        else:

            def rhs_of_t(t: float, X: np.ndarray, _m: float = mid) -> np.ndarray:
                return dyn(X, fins_of_t(t), t, _m)

            rhs = rhs_of_t

        t_seg = np.union1d(sel, [b])
        sol = solve_ivp(rhs, (a, b), x, method=method, rtol=rtol, atol=atol, t_eval=t_seg)
        if not sol.success:
            raise SimulationError(
                f"reference.simulate: integration failed near t = {sol.t[-1]:.6g} s: {sol.message}",
                time=float(sol.t[-1]),
                quantity="ode",
            )
        keep = np.isin(sol.t, sel)
        if np.any(keep):
            ts.append(sol.t[keep])
            xs.append(sol.y[:, keep])
        x = sol.y[:, -1]
    t_out = np.concatenate(ts) if ts else np.array([float(t_final)])
    X_out = np.concatenate(xs, axis=1) if xs else x.reshape(12, 1)
    return t_out, X_out
