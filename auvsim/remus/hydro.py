"""Body-frame hydrodynamic forces and moments of the REMUS 100, Prestero's form (pure numpy, no MuJoCo).

Body frame: origin at the CB, x forward, y starboard, z down; earth frame NED.
With ν = [u, v, w, p, q, r] (m/s, rad/s) and the attitude (φ, θ, ψ), the external force is::

    X = X_HS + X_uu u|u| + X_wq wq + X_qq qq + X_vr vr + X_rr rr + X_prop
    Y = Y_HS + Y_vv v|v| + Y_rr r|r| + Y_uv uv + Y_ur ur + Y_wp wp + Y_pq pq + Y_uuδr u²δr
    Z = Z_HS + Z_ww w|w| + Z_qq q|q| + Z_uw uw + Z_uq uq + Z_vp vp + Z_rp rp + Z_uuδs u²δs
    K = K_HS + K_pp p|p| + K_prop
    M = M_HS + M_ww w|w| + M_qq q|q| + M_uw uw + M_uq uq + M_vp vp + M_rp rp + M_uuδs u²δs
    N = N_HS + N_vv v|v| + N_rr r|r| + N_uv uv + N_ur ur + N_wp wp + N_pq pq + N_uuδr u²δr

(Prestero 2001, ch. 3; the thesis's (6.5)-(6.9) are how these coefficients were derived, not a second
force model). The hydrostatics are W at the CG (r_g) and B at the CB (r_b) in the body frame::

    F_HS = (W − B) g_b,   M_HS = (W r_g − B r_b) × g_b,   g_b = Rᵀ e_z = (−sθ, cθ sφ, cθ cφ)

which is (6.5) for the table's offsets (x_g = y_g = 0, r_b = 0); (6.5)'s signs of the y_g and x_g terms
of K and N differ from the cross product, which matters only for lateral CG offsets.

The acceleration terms (rigid body and added mass X_u̇ … N_ṙ) are not forces here: they enter
through :func:`rigid_body_mass_matrix` + :func:`added_mass_matrix`, as
(M_RB + M_A) ν̇ + C_RB(ν) ν = f_hydro(ν, η, δ).

Weight is part of these hydrostatics, so the MuJoCo model runs with gravity off (see ``assets/remus100.xml``).

The force function is written once, :meth:`HydroModel.wrench`, on floats or on arrays with a leading batch
axis (:mod:`auvsim.remus.model`): :class:`HydroModel` flattens the coefficients once, and the single vehicle
evaluates it in scalar Python arithmetic (about 3 µs per call, far below the small-array numpy overhead), the
batched plant and :mod:`auvsim.remus.batch_dynamics` on (B,) arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auvsim.errors import PlantError
from auvsim.remus.fossen import FossenModel, FossenParams
from auvsim.remus.model import Ops, VehicleModel, coriolis_rigid_body_terms, gravity_direction
from auvsim.remus.params import RemusParams

__all__ = [
    "HYDRODYNAMICS",
    "HydroModel",
    "added_mass_matrix",
    "coriolis_rigid_body",
    "gravity_direction",
    "hydro_forces",
    "hydro_model",
    "rigid_body_mass_matrix",
    "total_mass_matrix",
]


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_body_mass_matrix(params: RemusParams) -> np.ndarray:
    """M_RB about the CB (body origin): [[m I, −m S(r_g)], [m S(r_g), I_CB]], shape (6, 6).

    I_CB = diag(Ixx, Iyy, Izz) is Prestero's inertia about the CB. Units kg, kg·m, kg·m².
    """
    p = params
    rg = np.asarray(p.r_g)
    S = _skew(rg)
    M = np.zeros((6, 6))
    M[:3, :3] = p.m * np.eye(3)
    M[:3, 3:] = -p.m * S
    M[3:, :3] = p.m * S
    M[3:, 3:] = np.diag([p.Ixx, p.Iyy, p.Izz])
    return M


def added_mass_matrix(params: RemusParams) -> np.ndarray:
    """M_A (positive definite), shape (6, 6): minus the acceleration derivatives X_u̇ … N_ṙ.

    Rows/columns [u v w p q r]; nonzero: the diagonal, (v, r) = −Y_ṙ, (r, v) = −N_v̇, (w, q) = −Z_q̇,
    (q, w) = −M_ẇ. Units kg, kg·m, kg·m².
    """
    p = params
    M = np.zeros((6, 6))
    M[0, 0] = -p.X_udot
    M[1, 1] = -p.Y_vdot
    M[1, 5] = -p.Y_rdot
    M[2, 2] = -p.Z_wdot
    M[2, 4] = -p.Z_qdot
    M[3, 3] = -p.K_pdot
    M[4, 2] = -p.M_wdot
    M[4, 4] = -p.M_qdot
    M[5, 1] = -p.N_vdot
    M[5, 5] = -p.N_rdot
    return M


class HydroModel(VehicleModel):
    """Prestero's force model with the coefficients of one :class:`RemusParams` flattened for speed.

    A :class:`~auvsim.remus.model.VehicleModel`: :meth:`wrench` is the one source of the forces (floats or
    (B,) arrays), :meth:`scalar` and ``__call__`` its single-vehicle front ends.

    Parameters
    ----------
    params : RemusParams
    """

    __slots__ = ()
    _rigid_body = staticmethod(rigid_body_mass_matrix)
    _added_mass = staticmethod(added_mass_matrix)

    def __init__(self, params: RemusParams) -> None:
        if not isinstance(params, RemusParams):
            raise PlantError(f"HydroModel expects RemusParams, got {type(params).__name__}")
        self.params = params
        p = params
        xg, yg, zg = p.r_g
        xb, yb, zb = p.r_b
        self.coefficients = (
            p.X_uu,
            p.X_wq,
            p.X_qq,
            p.X_vr,
            p.X_rr,
            p.X_prop,
            p.Y_vv,
            p.Y_rr,
            p.Y_uv,
            p.Y_ur,
            p.Y_wp,
            p.Y_pq,
            p.Y_uudr,
            p.Z_ww,
            p.Z_qq,
            p.Z_uw,
            p.Z_uq,
            p.Z_vp,
            p.Z_rp,
            p.Z_uuds,
            p.K_pp,
            p.K_prop,
            p.M_ww,
            p.M_qq,
            p.M_uw,
            p.M_uq,
            p.M_vp,
            p.M_rp,
            p.M_uuds,
            p.N_vv,
            p.N_rr,
            p.N_uv,
            p.N_ur,
            p.N_wp,
            p.N_pq,
            p.N_uudr,
            p.W - p.B,
            p.W * xg - p.B * xb,
            p.W * yg - p.B * yb,
            p.W * zg - p.B * zb,
        )

    @staticmethod
    def wrench(
        c: tuple, xp: Ops, u: Any, v: Any, w: Any, p: Any, q: Any, r: Any, gx: Any, gy: Any, gz: Any, dr: Any, ds: Any
    ) -> tuple[Any, ...]:
        """Prestero's forces and moments (the module docstring), on floats or on (B,) arrays: the parameters and
        the result of :meth:`VehicleModel.wrench <auvsim.remus.model.VehicleModel.wrench>`. The namespace ``xp`` is
        not used: the model needs only ``+ − ×`` and ``abs``.
        """
        (
            X_uu,
            X_wq,
            X_qq,
            X_vr,
            X_rr,
            X_prop,
            Y_vv,
            Y_rr,
            Y_uv,
            Y_ur,
            Y_wp,
            Y_pq,
            Y_uudr,
            Z_ww,
            Z_qq,
            Z_uw,
            Z_uq,
            Z_vp,
            Z_rp,
            Z_uuds,
            K_pp,
            K_prop,
            M_ww,
            M_qq,
            M_uw,
            M_uq,
            M_vp,
            M_rp,
            M_uuds,
            N_vv,
            N_rr,
            N_uv,
            N_ur,
            N_wp,
            N_pq,
            N_uudr,
            WmB,
            mx,
            my,
            mz,
        ) = c
        uu = u * u
        X = WmB * gx + X_uu * u * abs(u) + X_wq * w * q + X_qq * q * q + X_vr * v * r + X_rr * r * r + X_prop
        Y = (
            WmB * gy
            + Y_vv * v * abs(v)
            + Y_rr * r * abs(r)
            + Y_uv * u * v
            + Y_ur * u * r
            + Y_wp * w * p
            + Y_pq * p * q
            + Y_uudr * uu * dr
        )
        Z = (
            WmB * gz
            + Z_ww * w * abs(w)
            + Z_qq * q * abs(q)
            + Z_uw * u * w
            + Z_uq * u * q
            + Z_vp * v * p
            + Z_rp * r * p
            + Z_uuds * uu * ds
        )
        # (W r_g − B r_b) × g_b
        K = (my * gz - mz * gy) + K_pp * p * abs(p) + K_prop
        M = (
            (mz * gx - mx * gz)
            + M_ww * w * abs(w)
            + M_qq * q * abs(q)
            + M_uw * u * w
            + M_uq * u * q
            + M_vp * v * p
            + M_rp * r * p
            + M_uuds * uu * ds
        )
        N = (
            (mx * gy - my * gx)
            + N_vv * v * abs(v)
            + N_rr * r * abs(r)
            + N_uv * u * v
            + N_ur * u * r
            + N_wp * w * p
            + N_pq * p * q
            + N_uudr * uu * dr
        )
        return (X, Y, Z, K, M, N)


#: the ``[plant] hydrodynamics`` choices: Prestero's table (:class:`HydroModel`) or Fossen's remus100
#: (:class:`~auvsim.remus.fossen.FossenModel`)
HYDRODYNAMICS = ("prestero", "fossen")


def hydro_model(params: RemusParams | FossenParams) -> HydroModel | FossenModel:
    """The force model of a parameter set: :class:`HydroModel` for RemusParams, FossenModel for FossenParams.

    Both are :class:`~auvsim.remus.model.VehicleModel`: ``wrench(c, xp, …)`` on floats or arrays,
    ``scalar(u, v, w, p, q, r, gx, gy, gz, δr, δs)``, ``rigid_body_mass_matrix()`` and ``added_mass_matrix()``.
    """
    if isinstance(params, FossenParams):
        return FossenModel(params)
    return HydroModel(params)


_last: list[Any] = [None, None]


def _model(params: RemusParams) -> HydroModel:
    if _last[0] is not params:
        _last[1] = HydroModel(params)
        _last[0] = params
    return _last[1]


def hydro_forces(
    nu: np.ndarray, eta_att: np.ndarray, fins: np.ndarray, params: RemusParams | None = None
) -> np.ndarray:
    """Body-frame external forces and moments (everything except the inertia terms).

    Parameters
    ----------
    nu : array_like, shape (6,)
        [u, v, w] m/s and [p, q, r] rad/s, body frame at the CB.
    eta_att : array_like, shape (3,) or (3, 3)
        (φ, θ, ψ) rad, or the rotation matrix body → NED.
    fins : array_like, shape (2,)
        (δr, δs) rad: rudder and stern plane.
    params : RemusParams, optional
        Defaults to the table's values.

    Returns
    -------
    ndarray, shape (6,)
        [X, Y, Z] N and [K, M, N] N·m about the CB, body frame.
    """
    return _model(params if params is not None else _DEFAULT)(nu, eta_att, fins)


_DEFAULT = RemusParams()


def total_mass_matrix(params: RemusParams) -> np.ndarray:
    """M_RB + M_A, shape (6, 6)."""
    return rigid_body_mass_matrix(params) + added_mass_matrix(params)


def coriolis_rigid_body(nu: np.ndarray, params: RemusParams) -> np.ndarray:
    """C_RB(ν) ν about the CB, shape (6,): Newton–Euler with the CG at r_g
    (:func:`~auvsim.remus.model.coriolis_rigid_body_terms`, the terms the batched prediction model uses).

    [m(ω × v + ω × (ω × r_g)); ω × (I_CB ω) + m r_g × (ω × v)].
    """
    p = params
    u, v, w, pr, q, r = np.asarray(nu, dtype=float).reshape(6).tolist()
    return np.array(coriolis_rigid_body_terms(p.m, p.r_g, (p.Ixx, p.Iyy, p.Izz), u, v, w, pr, q, r))
