"""The REMUS 100 as a MuJoCo body with Prestero's hydrodynamics applied every physics step.

Frames and the NED mapping
--------------------------
The MJCF world is z-up with (x, y, z)_MuJoCo = (north, −east, −depth) and the MJCF body frame sits at the
CB with x forward, y port, z up. Both differ from the SNAME frames (earth NED, body forward-starboard-down)
by the same rotation T = diag(1, −1, −1) (180° about x), so::

    p_NED = T p_mj,   R_NED = T R_mj T,   ν_FSD = T₆ ν_mj  (T₆ = blockdiag(T, T)).

Gravity is off in the MJCF: weight and buoyancy are part of :mod:`auvsim.remus.hydro`.

Added mass, implicitly
----------------------
Between ``mj_step1`` and ``mj_step2`` of every physics step, with the free joint's qvel = [world-frame
linear velocity of the CB, body-frame angular velocity] and J = blockdiag(Rᵀ, I) so that ν = J q̇
(MJCF body axes), J̇ q̇ = [−ω × v; 0], M = ``mj_fullM`` and f_h = Jᵀ f_body:

    solve (M + Jᵀ M_A J) q̈ = f_h − qfrc_bias − Jᵀ M_A J̇ q̇,   set qfrc_applied = f_h − Jᵀ M_A (J q̈ + J̇ q̇).

MuJoCo's own acceleration is then exactly the solution of (M_RB + M_A) ν̇ + C_RB ν = f_hydro. For a free
body M = Jᵀ M_b J with a constant body-frame M_b, and J is orthogonal, so the solve is done as
J q̈ = (M_b + M_A)⁻¹ J(rhs) with the inverse computed once at load; M_b is taken from ``mj_fullM``
(and checked against Prestero's M_RB, so the MJCF and the parameters cannot drift apart).
The fins are held over a physics step; the hydro forces use the state at the start of the step
(semi-implicit Euler), the added-mass inertia enters implicitly (no "last step's acceleration").

Written out with a = [−ω × v; 0] (the linear part of J̇q̇), f_b the hydro wrench in MJCF body axes and
K = M_b + M_A, one physics step is::

    rhs = f_b − J bias − M_A a;   ν̇ = K⁻¹ rhs + a;   g = f_b − M_A ν̇;   qfrc_applied = Jᵀ g = [R g_lin; g_ang]

:func:`added_mass_algebra` evaluates exactly this (written once: the batched plant runs it on (B,) arrays), in
scalar arithmetic with K⁻¹ (dense) and M_A (its ten entries: the diagonal and the v–r, w–q couplings) bound once:
a numpy matrix-vector product costs more than the whole scalar evaluation at this size, and the closed loops are
sensitive enough to the last bit of the linearisation (a 1e-14 relative change of A moves the IMPC dive's IAE by a
factor 2) that the order of the operations is kept as it was.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from auvsim.errors import PlantError, SimulationError
from auvsim.plants.base import PlantBase
from auvsim.remus.current import OceanCurrent, make_current, moving_with_water
from auvsim.remus.fins import FinActuator
from auvsim.remus.fossen import FossenParams
from auvsim.remus.hydro import HYDRODYNAMICS, hydro_model
from auvsim.remus.kinematics import euler_from_rotation, euler_rates, rotation_ned
from auvsim.remus.model import SCALAR, Ops
from auvsim.remus.params import RemusParams, scale_hydro
from controllers.base import integer_ratio
from controllers.models import LinearModel

__all__ = [
    "ASSETS",
    "STATE_NAMES",
    "STATE_UNITS",
    "HydroApplier",
    "RemusVehicle",
    "Trim",
    "added_mass_algebra",
    "added_mass_entries",
    "added_mass_kernel",
    "apply_params",
    "diverged_message",
    "load_model",
    "output_selection",
    "physics_substeps",
    "vehicle_params",
]

ASSETS = Path(__file__).resolve().parents[2] / "assets"
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_T6 = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
BODY = "remus"


def diverged_message(who: str, t: float, detail: str) -> str:
    """The words of a vehicle's divergence, ``"<who>: diverged at t = … s: <detail>"`` (t in s): the single
    vehicle's SimulationError and the batch path's stops say it alike."""
    return f"{who}: diverged at t = {t:.4f} s: {detail}"


def physics_substeps(who: str, dt: float, physics_dt: float) -> int:
    """Physics steps in a control step ``dt`` (s), an integer multiple of ``physics_dt`` (s); PlantError naming
    ``who`` otherwise."""
    n = integer_ratio(dt, physics_dt, 1e-9 * max(dt, physics_dt))
    if n is None:
        raise PlantError(
            f"{who}: control step {dt!r} s must be an integer multiple of the physics step {physics_dt!r} s"
        )
    return n


def output_selection(who: str, outputs: Sequence[str]) -> tuple[tuple[str, ...], list[int], tuple[str, ...]]:
    """The outputs of a vehicle plant: the names, their indices in :data:`STATE_NAMES` and their labels with units
    (``"z [m]"``); PlantError naming ``who`` for an unknown name or none at all."""
    outs = tuple(outputs)
    bad = [o for o in outs if o not in STATE_NAMES]
    if bad or not outs:
        raise PlantError(f"{who}: unknown output(s) {bad}; choose from {STATE_NAMES}")
    idx = [STATE_NAMES.index(o) for o in outs]
    return outs, idx, tuple(f"{o} [{STATE_UNITS[i]}]" for o, i in zip(outs, idx, strict=True))


@dataclass(frozen=True)
class Trim:
    """An operating point: NED state (12,) and fin angles (δr, δs) in rad."""

    state: np.ndarray
    fins: np.ndarray

    def __post_init__(self) -> None:
        x = np.asarray(self.state, dtype=float).reshape(-1)
        f = np.asarray(self.fins, dtype=float).reshape(-1)
        if x.shape != (12,) or not np.all(np.isfinite(x)):
            raise PlantError(f"Trim.state must be 12 finite numbers {STATE_NAMES}, got shape {x.shape}")
        if f.shape != (2,) or not np.all(np.isfinite(f)):
            raise PlantError(f"Trim.fins must be 2 finite numbers (delta_r, delta_s) rad, got {f.shape}")
        object.__setattr__(self, "state", x)
        object.__setattr__(self, "fins", f)


def load_model(xml: str | Path | None = None) -> mujoco.MjModel:
    """Load ``assets/remus100.xml`` (or the given file) as an MjModel; PlantError when it fails."""
    path = Path(xml) if xml is not None else ASSETS / "remus100.xml"
    if not path.is_file():
        raise PlantError(f"REMUS model file not found: {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise PlantError(f"could not load {path}: {exc}") from exc


def apply_params(model: mujoco.MjModel, params: RemusParams | FossenParams, body: str = BODY) -> None:
    """Write mass, COM and inertia (about the COM) of ``params`` into ``model`` (MJCF axes)."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise PlantError(f"REMUS model has no body named {body!r}")
    T = np.diag([1.0, -1.0, -1.0])
    I_com = T @ np.array(params.inertia_com_full()) @ T
    evals, evecs = np.linalg.eigh(I_com)
    if np.linalg.det(evecs) < 0:
        evecs[:, 0] = -evecs[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, evecs.reshape(-1))
    model.body_mass[bid] = params.m
    model.body_ipos[bid] = T @ np.asarray(params.r_g)
    model.body_inertia[bid] = evals
    model.body_iquat[bid] = quat
    # the compiler flagged the inertial frame as sharing the body's rotation (iquat = identity); the
    # parameters may rotate it, so clear that shortcut (mjSAMEFRAME_NONE) or MuJoCo would ignore iquat
    model.body_sameframe[bid] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
    # fin travel as the actuators' ctrlrange
    for name in ("rudder", "stern_plane"):
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if aid >= 0:
            model.actuator_ctrlrange[aid] = (-params.fin_max, params.fin_max)


#: the entries of M_A (rows/columns u v w p q r) that :func:`added_mass_matrix` can fill (in any axes T₆)
_MA_PATTERN = ((0, 0), (1, 1), (1, 5), (2, 2), (2, 4), (3, 3), (4, 2), (4, 4), (5, 1), (5, 5))

_Kernel = Callable[..., tuple[Any, ...]]


def added_mass_entries(MA: np.ndarray, who: str = "added_mass_kernel") -> list[float]:
    """The ten entries of M_A on :data:`_MA_PATTERN`, in its order; PlantError when M_A has others."""
    MA = np.asarray(MA, dtype=float)
    off = np.ones((6, 6), dtype=bool)
    for i, j in _MA_PATTERN:
        off[i, j] = False
    if np.any(MA[off] != 0.0):
        raise PlantError(f"{who}: M_A has entries outside {_MA_PATTERN}")
    return [float(MA[i, j]) for i, j in _MA_PATTERN]


def added_mass_algebra(kinv: Sequence[Any], ma: Sequence[Any]) -> _Kernel:
    """The per-step added-mass algebra of the module docstring, written once on floats or on (B,) arrays.

    Parameters
    ----------
    kinv : sequence of 36
        (M_b + M_A)⁻¹ row-major (MJCF body axes): floats, or per entry a float or a (B,) array.
    ma : sequence of 10
        M_A on :data:`_MA_PATTERN` (:func:`added_mass_entries`), floats or (B,) arrays.

    Returns
    -------
    callable
        ``kernel(R00, …, R22, bx, by, bz, wx, wy, wz, f, bias, nd=None)`` → qfrc_applied, a 6-tuple (q
        coordinates): R row-major (MJCF world ← body), b the body-axes linear velocity (m/s), w the angular
        velocity (rad/s), f the hydro wrench in FSD axes ((X, Y, Z) N, (K, M, N) N·m) and bias = qfrc_bias (q
        coordinates); each a float, or a (B,) array for B bodies at once. With ``nd`` (a (6, B) array) ν̇ (MJCF
        body axes, m/s², rad/s²) is also written into its rows.
    """
    (
        k00, k01, k02, k03, k04, k05,
        k10, k11, k12, k13, k14, k15,
        k20, k21, k22, k23, k24, k25,
        k30, k31, k32, k33, k34, k35,
        k40, k41, k42, k43, k44, k45,
        k50, k51, k52, k53, k54, k55,
    ) = kinv  # fmt: skip
    m00, m11, m15, m22, m24, m33, m42, m44, m51, m55 = ma

    def kernel(R00, R01, R02, R10, R11, R12, R20, R21, R22, bx, by, bz, wx, wy, wz, f, bias, nd=None):
        b0, b1, b2, b3, b4, b5 = bias
        # FSD → MJCF body axes
        f0, f1, f2, f3, f4, f5 = f[0], -f[1], -f[2], f[3], -f[4], -f[5]
        # a = −ω × v
        a0 = wz * by - wy * bz
        a1 = wx * bz - wz * bx
        a2 = wy * bx - wx * by
        # rhs = f_b − J bias − M_A a
        r0 = f0 - (R00 * b0 + R10 * b1 + R20 * b2) - m00 * a0
        r1 = f1 - (R01 * b0 + R11 * b1 + R21 * b2) - m11 * a1
        r2 = f2 - (R02 * b0 + R12 * b1 + R22 * b2) - m22 * a2
        r3 = f3 - b3
        r4 = f4 - b4 - m42 * a2
        r5 = f5 - b5 - m51 * a1
        # ν̇ = K⁻¹ rhs + a
        n0 = k00 * r0 + k01 * r1 + k02 * r2 + k03 * r3 + k04 * r4 + k05 * r5 + a0
        n1 = k10 * r0 + k11 * r1 + k12 * r2 + k13 * r3 + k14 * r4 + k15 * r5 + a1
        n2 = k20 * r0 + k21 * r1 + k22 * r2 + k23 * r3 + k24 * r4 + k25 * r5 + a2
        n3 = k30 * r0 + k31 * r1 + k32 * r2 + k33 * r3 + k34 * r4 + k35 * r5
        n4 = k40 * r0 + k41 * r1 + k42 * r2 + k43 * r3 + k44 * r4 + k45 * r5
        n5 = k50 * r0 + k51 * r1 + k52 * r2 + k53 * r3 + k54 * r4 + k55 * r5
        # g = f_b − M_A ν̇, returned as Jᵀ g
        g0 = f0 - m00 * n0
        g1 = f1 - (m11 * n1 + m15 * n5)
        g2 = f2 - (m22 * n2 + m24 * n4)
        if nd is not None:
            nd[0], nd[1], nd[2], nd[3], nd[4], nd[5] = n0, n1, n2, n3, n4, n5
        return (
            R00 * g0 + R01 * g1 + R02 * g2,
            R10 * g0 + R11 * g1 + R12 * g2,
            R20 * g0 + R21 * g1 + R22 * g2,
            f3 - m33 * n3,
            f4 - (m42 * n2 + m44 * n4),
            f5 - (m51 * n1 + m55 * n5),
        )

    return kernel


def added_mass_kernel(Kinv: np.ndarray, MA: np.ndarray) -> _Kernel:
    """:func:`added_mass_algebra` of one body with K⁻¹ and M_A bound as floats (MJCF body axes).

    Parameters
    ----------
    Kinv : ndarray, shape (6, 6)
        (M_b + M_A)⁻¹, any pattern.
    MA : ndarray, shape (6, 6)
        M_A; nonzero only on :data:`_MA_PATTERN` (PlantError otherwise).

    Returns
    -------
    callable
        ``kernel(R00, …, R22, bx, by, bz, wx, wy, wz, f, bias)`` → qfrc_applied, a 6-tuple of floats
        (:func:`added_mass_algebra`).
    """
    ma = added_mass_entries(MA)
    return added_mass_algebra(np.asarray(Kinv, dtype=float).reshape(-1).tolist(), ma)


def wrench_in_current(
    wrench: Callable[..., tuple[Any, ...]],
    c: tuple[Any, ...],
    xp: Ops,
    R: Sequence[Any] | np.ndarray,
    b: Sequence[Any],
    om: Sequence[Any],
    fins: Sequence[Any] | np.ndarray,
    mac: Sequence[Any],
    c0: Sequence[Any] | np.ndarray,
    c1: Sequence[Any] | np.ndarray | None,
    h: float,
) -> tuple[Any, ...]:
    """The wrench handed to the added-mass algebra in a current, f(ν_r) + M_A ν̇_c (FSD axes), on floats or (B,)
    arrays (:meth:`HydroApplier.apply`'s Notes).

    Parameters
    ----------
    wrench, c, xp
        The force model's ``wrench``, its coefficients and the namespace (:mod:`auvsim.remus.model`).
    R : sequence of 9
        R00 … R22, MJCF world ← body, row-major.
    b, om : sequence of 3
        Body-axes (MJCF) linear velocity over the ground (bx, by, bz), m/s, and angular velocity (wx, wy, wz),
        rad/s.
    fins : sequence of 2
        (δr, δs), rad.
    mac : sequence of 5
        M_A's (0, 0), (1, 1), (2, 2), (4, 2), (5, 1) in FSD axes.
    c0, c1 : sequence of 3
        The current (N, E, D) m/s at the start and the end of the step; ``c1`` None: constant.
    h : float
        The physics step, s.
    """
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
    bx, by, bz = b
    wx, wy, wz = om
    cN, cE, cD = c0
    # the current in MJCF world axes (N, −E, −D), then body axes: c_b = Rᵀ c_w
    cx, cy, cz = cN, -cE, -cD
    ux = R00 * cx + R10 * cy + R20 * cz
    uy = R01 * cx + R11 * cy + R21 * cz
    uz = R02 * cx + R12 * cy + R22 * cz
    # ν̇_c = Rᵀ v̇_c − ω × c_b (MJCF body axes)
    dx = -(wy * uz - wz * uy)
    dy = -(wz * ux - wx * uz)
    dz = -(wx * uy - wy * ux)
    if c1 is not None:
        nN, nE, nD = c1
        ax, ay, az = (nN - cN) / h, (cE - nE) / h, (cD - nD) / h
        dx += R00 * ax + R10 * ay + R20 * az
        dy += R01 * ax + R11 * ay + R21 * az
        dz += R02 * ax + R12 * ay + R22 * az
    X, Y, Z, K, M, N = wrench(c, xp, bx - ux, uy - by, uz - bz, wx, -wy, -wz, -R20, R21, R22, fins[0], fins[1])
    # + M_A ν̇_c in FSD axes (ν̇_c,FSD = (dx, −dy, −dz, 0, 0, 0))
    m00, m11, m22, m42, m51 = mac
    return (X + m00 * dx, Y - m11 * dy, Z - m22 * dz, K, M - m42 * dz, N - m51 * dy)


class HydroApplier:
    """Hydrodynamics plus implicit added mass for one MuJoCo free body, between mj_step1 and mj_step2.

    Usable from any loop over the same MJCF (the plant here, a dm_control Physics): call
    :meth:`apply` after ``mj_step1`` and before ``mj_step2``.

    Parameters
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
    params : RemusParams or FossenParams
        Must agree with the model's mass and inertia (see :func:`apply_params`). Its type picks the force model
        (:func:`~auvsim.remus.hydro.hydro_model`: Prestero's or Fossen's) and with it M_RB and M_A.
    body : str
        Name of the vehicle body (its frame at the CB, the free joint at its origin).

    Attributes
    ----------
    MA, Kinv : ndarray, shape (6, 6)
        M_A and (M_b + M_A)⁻¹ in MJCF body axes.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        params: RemusParams | FossenParams,
        body: str = BODY,
        current: OceanCurrent | None = None,
    ) -> None:
        self.model = model
        self.data = data
        self.params = params
        self.hydro = hydro_model(params)  # Prestero's HydroModel or Fossen's FossenModel, by the params' type
        self._wrench = self.hydro.wrench  # the model's one force function, here on floats (SCALAR)
        self._hc = self.hydro.coefficients
        self.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if self.body_id < 0:
            raise PlantError(f"REMUS model has no body named {body!r}")
        jid = model.body_jntadr[self.body_id]
        if model.body_jntnum[self.body_id] != 1 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
            raise PlantError(f"body {body!r} must have exactly one free joint")
        if model.nv != 6:
            raise PlantError(f"the REMUS model must have 6 DOFs (one free body), got nv = {model.nv}")
        self.qadr = int(model.jnt_qposadr[jid])
        self.vadr = int(model.jnt_dofadr[jid])
        # body-frame mass matrix from MuJoCo: M_b = J M Jᵀ at the current pose
        mujoco.mj_forward(model, data)
        M = np.zeros((6, 6))
        mujoco.mj_fullM(model, data, M)
        R = data.xmat[self.body_id].reshape(3, 3)
        J = np.zeros((6, 6))
        J[:3, :3] = R.T
        J[3:, 3:] = np.eye(3)
        M_b = J @ M @ J.T
        M_rb = _T6[:, None] * self.hydro.rigid_body_mass_matrix() * _T6[None, :]
        err = np.max(np.abs(M_b - M_rb))
        if err > 1e-8 * max(1.0, np.max(np.abs(M_rb))):
            raise PlantError(
                f"MJCF mass matrix differs from the parameters' M_RB by {err:.3g} (mass/inertia not applied?)"
            )
        self.M_b = M_b
        self.MA = _T6[:, None] * self.hydro.added_mass_matrix() * _T6[None, :]  # MJCF body axes (the model's M_A)
        self.Kinv = np.linalg.inv(M_b + self.MA)
        self._kernel = added_mass_kernel(self.Kinv, self.MA)
        # views into the MjData buffers (fixed for its lifetime); nv = 6, so qvel etc. are the free joint's
        self._xmat = data.xmat[self.body_id]
        self._qvel = data.qvel
        self._qfrc_bias = data.qfrc_bias
        self._qfrc_applied = data.qfrc_applied
        ma = self.hydro.added_mass_matrix()  # FSD axes: M_A ν̇_c for a current (ν̇_c has no angular part)
        self._ma_c = (float(ma[0, 0]), float(ma[1, 1]), float(ma[2, 2]), float(ma[4, 2]), float(ma[5, 1]))
        self.current: OceanCurrent | None = None
        self.set_current(current)

    def set_current(self, current: OceanCurrent | None) -> None:
        """Use ``current`` (None: still water) from the next :meth:`apply` on; a varying one is resampled at the
        model's timestep. The current's sample index is ``round(data.time / timestep)``, so a reset of the data
        (time 0) replays the same current."""
        self.current = None if current is None else current.with_dt(float(self.model.opt.timestep))
        self._h = float(self.model.opt.timestep)

    def nu_fsd(self) -> tuple[list[float], tuple[float, float, float], np.ndarray]:
        """Body velocity in FSD axes, gravity direction in FSD, and R (MJCF world ← body)."""
        d = self.data
        R = d.xmat[self.body_id].reshape(3, 3)
        qv = d.qvel
        va = self.vadr
        vw = qv[va : va + 3]
        vb = R.T @ vw
        om = qv[va + 3 : va + 6]
        nu = [vb[0], -vb[1], -vb[2], om[0], -om[1], -om[2]]
        g = (-R[2, 0], R[2, 1], R[2, 2])
        return nu, g, R

    def apply(self, fins: Sequence[float] | np.ndarray) -> None:
        """Compute the hydro forces and the implicit added mass and write ``qfrc_applied``.

        Parameters
        ----------
        fins : sequence of 2 floats
            (δr, δs), rad, held over this physics step.

        Notes
        -----
        In a current (:meth:`set_current`) the hydrodynamic forces are those of the velocity relative to the water,
        ν_r = ν − ν_c with ν_c = [Rᵀ v_c; 0], and the wrench handed to the added-mass algebra is
        f(ν_r) + M_A ν̇_c with ν̇_c = [Rᵀ v̇_c − ω × ν_c; 0]: then MuJoCo's acceleration solves
        M_RB ν̇ + C_RB(ν) ν + M_A ν̇_r = f(ν_r, Θ, δ) (rigid-body inertia and hydrostatics on ν, not ν_r).
        v_c is the current at the start of the step, v̇_c its change over the step divided by the step.
        """
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = self._xmat.tolist()
        vx, vy, vz, wx, wy, wz = self._qvel.tolist()
        # body-frame (MJCF axes) linear velocity v = Rᵀ v_world
        bx = R00 * vx + R10 * vy + R20 * vz
        by = R01 * vx + R11 * vy + R21 * vz
        bz = R02 * vx + R12 * vy + R22 * vz
        cur = self.current
        if cur is None:
            # FSD: u, v, w, p, q, r and the downward vertical
            f = self._wrench(self._hc, SCALAR, bx, -by, -bz, wx, -wy, -wz, -R20, R21, R22, fins[0], fins[1])
        else:
            k = int(self.data.time / self._h + 0.5)
            c0, c1 = cur.sample(k), None if cur.constant else cur.sample(k + 1)
            R = (R00, R01, R02, R10, R11, R12, R20, R21, R22)
            f = wrench_in_current(
                self._wrench, self._hc, SCALAR, R, (bx, by, bz), (wx, wy, wz), fins, self._ma_c, c0, c1, self._h
            )
        self._qfrc_applied[:] = self._kernel(
            R00, R01, R02, R10, R11, R12, R20, R21, R22, bx, by, bz, wx, wy, wz, f, self._qfrc_bias.tolist()
        )

    # -------------------------------------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        """NED state [x y z φ θ ψ u v w p q r] (ψ wrapped to (−π, π]), shape (12,)."""
        d = self.data
        qa, va = self.qadr, self.vadr
        pos = d.qpos[qa : qa + 3]
        R = d.xmat[self.body_id].reshape(3, 3)
        Rn = R * _T6[:3, None] * _T6[None, :3]  # T R T
        phi, theta, psi = euler_from_rotation(Rn)
        vb = R.T @ d.qvel[va : va + 3]
        om = d.qvel[va + 3 : va + 6]
        return np.array([pos[0], -pos[1], -pos[2], phi, theta, psi, vb[0], -vb[1], -vb[2], om[0], -om[1], -om[2]])

    def set_state(self, x: np.ndarray) -> None:
        """Write an NED state (12,) into qpos/qvel (MJCF world) and run ``mj_forward``."""
        d = self.data
        qa, va = self.qadr, self.vadr
        x = np.asarray(x, dtype=float)
        Rn = rotation_ned(x[3], x[4], x[5])
        R = Rn * _T6[:3, None] * _T6[None, :3]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R.reshape(-1))
        d.qpos[qa : qa + 3] = (x[0], -x[1], -x[2])
        d.qpos[qa + 3 : qa + 7] = quat
        vb = np.array([x[6], -x[7], -x[8]])
        d.qvel[va : va + 3] = R @ vb
        d.qvel[va + 3 : va + 6] = (x[9], -x[10], -x[11])
        d.qfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, d)

    def state_derivative(self, x: np.ndarray, fins: Sequence[float] | np.ndarray) -> np.ndarray:
        """Ẋ (12,) of MuJoCo's model at NED state x and fins: MuJoCo's qacc with the added-mass forces.

        Overwrites the data's state (callers save and restore).
        """
        self.set_state(x)
        self.apply(fins)
        mujoco.mj_forward(self.model, self.data)  # qacc from qfrc_applied
        d = self.data
        va = self.vadr
        R = d.xmat[self.body_id].reshape(3, 3)
        vw = d.qvel[va : va + 3]
        vb = R.T @ vw
        om = d.qvel[va + 3 : va + 6]
        acc = d.qacc[va : va + 6]
        nud = np.concatenate([R.T @ acc[:3] - np.cross(om, vb), acc[3:]])  # J q̈ + J̇ q̇
        out = np.empty(12)
        out[:3] = vw * np.array([1.0, -1.0, -1.0])
        out[3:6] = euler_rates(x[3], x[4], x[9], x[10], x[11])
        out[6:] = nud * _T6
        return out


def vehicle_params(
    params: RemusParams | FossenParams | Mapping | None, hydrodynamics: str | None = None
) -> tuple[RemusParams | FossenParams, str]:
    """The parameter set of a vehicle and its ``hydrodynamics`` name.

    Parameters
    ----------
    params : RemusParams, FossenParams, mapping of overrides or None
    hydrodynamics : {"prestero", "fossen"}, optional
        None: from the type of ``params`` (``"prestero"`` for a mapping or None).

    Raises
    ------
    PlantError
        Naming ``plant.hydrodynamics`` for an unknown model or one that contradicts ``params``' type.
    """
    if hydrodynamics is None:
        hydrodynamics = "fossen" if isinstance(params, FossenParams) else "prestero"
    if hydrodynamics not in HYDRODYNAMICS:
        raise PlantError(f"plant.hydrodynamics: expected one of {', '.join(HYDRODYNAMICS)}, got {hydrodynamics!r}")
    cls = FossenParams if hydrodynamics == "fossen" else RemusParams
    if params is None:
        params = cls()
    elif isinstance(params, Mapping):
        params = cls.from_dict(params)
    elif not isinstance(params, cls):
        raise PlantError(
            f"plant.hydrodynamics = {hydrodynamics!r} needs {cls.__name__} parameters, got {type(params).__name__}"
        )
    return params, hydrodynamics


class RemusVehicle(PlantBase):
    """REMUS 100 plant on MuJoCo: inputs (δr, δs) in rad, outputs a choice of the NED state.

    Parameters
    ----------
    params : RemusParams, FossenParams or mapping, optional
        Vehicle parameters (a mapping is passed to :meth:`RemusParams.from_dict`, or with
        ``hydrodynamics="fossen"`` to :meth:`~auvsim.remus.fossen.FossenParams.from_dict`).
    physics_dt : float
        MuJoCo time step, s (default 0.01).
    control_dt : float, optional
        Control step, s; must be an integer multiple of ``physics_dt``. ``step(u, dt)`` checks its own dt
        the same way.
    outputs : sequence of str
        State names returned by :meth:`step` (default ``("z", "theta", "psi")``).
    x0 : array_like, shape (12,), optional
        Initial NED state (default: origin, level, u = √(X_prop/−X_uu), all else zero).
    rate_limit : bool
        Rate-limit the fins to ``params.fin_rate_max`` (per physics step).
    speed_bound : float
        |v| (m/s) beyond which the run is declared diverged (SimulationError, quantity ``"speed"``).
    rate_bound : float
        |ω| (rad/s) beyond which the run is declared diverged (quantity ``"angular_rate"``).
    xml : path, optional
        MJCF file (default ``assets/remus100.xml``; ``assets/scene.xml`` works too).
    current : OceanCurrent, sequence of 3 floats or mapping, optional
        Ocean current (:func:`~auvsim.remus.current.make_current`; a scenario's ``[environment]``); default still
        water. With a current the default ``x0`` moves with the water (:func:`~auvsim.remus.current.moving_with_water`);
        a given ``x0`` is taken as it is (ν relative to the earth).
    hydro_scale : mapping, optional
        ``{group: factor, buoyancy_offset: N}`` (:func:`~auvsim.remus.params.scale_hydro`): the simulated vehicle is
        ``params`` perturbed so; :attr:`nominal_params` keeps ``params``. Prestero's groups only: refused
        (PlantError) with ``hydrodynamics="fossen"``.
    hydrodynamics : {"prestero", "fossen"}, optional
        The force model: Prestero's table (:mod:`auvsim.remus.hydro`, the default) or Fossen's remus100
        (:mod:`auvsim.remus.fossen`, with its own rigid body and added mass on the same MJCF body). Default: from
        the type of ``params`` (``"prestero"`` when it is a mapping or None).

    Notes
    -----
    The design model (:meth:`model`) is always the nominal vehicle's in still water: with ``hydro_scale`` or a
    current it is the linearisation of a still-water twin built from :attr:`nominal_params` (a controller designed
    on it meets the perturbed vehicle and the current as a model error and a disturbance). :meth:`trim`,
    :meth:`linearize`, :meth:`xdot` and :meth:`jacobians` are of the simulated (perturbed) vehicle.

    ========  ===================  =======
    input     meaning              unit
    ========  ===================  =======
    delta_r   rudder angle         rad
    delta_s   stern-plane angle    rad
    ========  ===================  =======

    Fin commands are clipped to ±``fin_max`` and (if ``rate_limit``) slewed at ``fin_rate_max``.
    ``u0`` is the neutral fins (0, 0). The state is [x y z φ θ ψ u v w p q r] (NED m, rad; body m/s, rad/s)
    with ψ unwrapped (continuous).

    What was applied (read by the closed-loop runner, :mod:`auvsim.runner`):

    - :attr:`input_range` — ``((-fin_max, fin_max), (-fin_max, fin_max))`` rad, the actuator's travel,
      one (lo, hi) pair per input;
    - :attr:`applied_input` — ndarray (2,), rad: the command held over the last :meth:`step` after the
      clip to ±``fin_max`` (what the fin servos were told after saturation; the reset fins after a reset);
    - :attr:`fins` — ndarray (2,), rad: the actual (slewed) fin angles at the end of the last step. With
      the rate limit the fins move toward ``applied_input`` at ``fin_rate_max`` within the step, so they
      lag it after a large command change.

    The travel and slew limits are the :attr:`fin_actuator` (a :class:`~auvsim.remus.fins.FinActuator`, the
    same class the dm_control physics uses). :meth:`snapshot` / :meth:`restore` save and write back the MuJoCo
    data around a computation on it (:meth:`xdot`, :meth:`jacobians`, a benchmark).
    """

    name = "remus_mujoco"
    input_names = ("delta_r [rad]", "delta_s [rad]")
    state_names = tuple(f"{n} [{u}]" for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True))

    def __init__(
        self,
        params: RemusParams | FossenParams | Mapping | None = None,
        *,
        physics_dt: float = 0.01,
        control_dt: float | None = None,
        outputs: Sequence[str] = ("z", "theta", "psi"),
        x0: Sequence[float] | np.ndarray | None = None,
        rate_limit: bool = True,
        speed_bound: float = 10.0,
        rate_bound: float = 20.0,
        xml: str | Path | None = None,
        current: OceanCurrent | Sequence[float] | Mapping | None = None,
        hydro_scale: Mapping[str, float] | None = None,
        hydrodynamics: str | None = None,
    ) -> None:
        vp, self.hydrodynamics = vehicle_params(params, hydrodynamics)
        self.nominal_params: RemusParams | FossenParams = vp
        self.hydro_scale = dict(hydro_scale) if hydro_scale else {}
        if self.hydro_scale and isinstance(vp, FossenParams):
            raise PlantError(
                "plant.hydro_scale: the coefficient groups are Prestero's; they are not defined for "
                "plant.hydrodynamics = 'fossen' (remove hydro_scale, or use hydrodynamics = 'prestero')"
            )
        params = scale_hydro(vp, self.hydro_scale) if isinstance(vp, RemusParams) else vp
        self.params: RemusParams | FossenParams = params
        self._xml = xml
        if not (physics_dt > 0 and math.isfinite(physics_dt)):
            raise PlantError(f"RemusVehicle: physics_dt must be positive, got {physics_dt!r}")
        self.physics_dt = float(physics_dt)
        self.current = make_current(current, self.physics_dt)
        self.control_dt = None if control_dt is None else float(control_dt)
        if self.control_dt is not None:
            self._substeps(self.control_dt)
        self.outputs, self._out_idx, self.output_names = output_selection("RemusVehicle", outputs)
        self.fin_actuator = FinActuator.from_params(params, self.physics_dt, rate_limit)
        if not (speed_bound > 0 and rate_bound > 0):
            raise PlantError(f"RemusVehicle: bounds must be positive, got {speed_bound!r}, {rate_bound!r}")
        self.speed_bound = float(speed_bound)
        self.rate_bound = float(rate_bound)
        self.u0 = np.zeros(2)
        x_init = np.asarray(np.zeros(12) if x0 is None else x0, dtype=float).reshape(-1)
        if x0 is None:
            x_init[6] = params.trim_speed
        if x_init.shape != (12,) or not np.all(np.isfinite(x_init)):
            raise PlantError(f"RemusVehicle: x0 must be 12 finite numbers {STATE_NAMES}, got {x_init}")
        self.x0 = moving_with_water(x_init, self.current) if x0 is None else x_init

        self.mj_model = load_model(xml)
        apply_params(self.mj_model, params)
        self.mj_model.opt.timestep = self.physics_dt
        self.mj_model.opt.gravity[:] = 0.0
        self.mj_data = mujoco.MjData(self.mj_model)
        self.applier = HydroApplier(self.mj_model, self.mj_data, params, current=self.current)
        self.reset()

    @property
    def nominal(self) -> bool:
        """True for the nominal vehicle in still water (no ``hydro_scale``, no current)."""
        return self.current is None and self.params is self.nominal_params

    def design_twin(self) -> RemusVehicle:
        """The vehicle :meth:`model` linearises: ``self`` when :attr:`nominal`, else a still-water
        :class:`RemusVehicle` of :attr:`nominal_params` (same physics step, outputs and MJCF)."""
        if self.nominal:
            return self
        return RemusVehicle(
            self.nominal_params,
            physics_dt=self.physics_dt,
            outputs=self.outputs,
            rate_limit=False,
            xml=self._xml,
            hydrodynamics=self.hydrodynamics,
        )

    # ------------------------------------------------------------------------------------------
    def _substeps(self, dt: float) -> int:
        return physics_substeps("RemusVehicle", dt, self.physics_dt)

    def reset(self, x0: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """Back to ``x0`` (or the given state) with neutral fins; returns y(0)."""
        if x0 is not None:
            x = np.asarray(x0, dtype=float).reshape(-1)
            if x.shape != (12,) or not np.all(np.isfinite(x)):
                raise PlantError(f"RemusVehicle.reset: x0 must be 12 finite numbers, got {x0}")
            self.x0 = x
        mujoco.mj_resetData(self.mj_model, self.mj_data)
        self.applier.set_state(self.x0)
        self.fins = np.zeros(2)
        self.fin_actuator.reset((0.0, 0.0))
        self.applied_input = np.zeros(2)
        self.mj_data.ctrl[:] = 0.0
        self._psi_prev = float(self.x0[5])
        self._psi_turns = self.x0[5] - math.atan2(math.sin(self.x0[5]), math.cos(self.x0[5]))
        self._warn0 = self._warnings()
        self.history_t: list[float] = [0.0]
        self.history_x: list[np.ndarray] = [self.state]
        return self.output()

    @property
    def rate_limit(self) -> bool:
        """True when the fins slew at ``params.fin_rate_max`` (the :attr:`fin_actuator`'s rate limit)."""
        return self.fin_actuator.rate_limited

    @rate_limit.setter
    def rate_limit(self, on: bool) -> None:
        self.fin_actuator.rate_limited = bool(on) and math.isfinite(self.params.fin_rate_max)

    @property
    def input_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The fin travel per input, ((lo, hi) for δr, (lo, hi) for δs), rad: ±``params.fin_max``."""
        fm = float(self.params.fin_max)
        return ((-fm, fm), (-fm, fm))

    @property
    def output_range(self) -> tuple[tuple[float, float], ...]:
        """The physical range of each output's set-point, (lo, hi): depth z ≥ 0 (NED: 0 is the surface; a
        set-point above the water is refused before a run), every other output unbounded."""
        return tuple((0.0, math.inf) if o == "z" else (-math.inf, math.inf) for o in self.outputs)

    def _warnings(self) -> int:
        return int(self.mj_data.warning.number.sum())

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return float(self.mj_data.time)

    @property
    def state(self) -> np.ndarray:
        """NED state [x y z φ θ ψ u v w p q r], shape (12,), ψ continuous."""
        x = self.applier.get_state()
        psi = x[5] + self._psi_turns
        # unwrap against the previous reading
        k = round((self._psi_prev - psi) / (2 * math.pi))
        if k:
            self._psi_turns += 2 * math.pi * k
            psi += 2 * math.pi * k
        self._psi_prev = psi
        x[5] = psi
        return x

    def output(self) -> np.ndarray:
        """y = selected state entries, shape (q,)."""
        return self.state[self._out_idx]

    def physics_step(self, cmd: Sequence[float] | np.ndarray) -> None:
        """One MuJoCo step with fin command ``cmd`` (rad, already clipped): rate limit, hydro, added mass."""
        m, d = self.mj_model, self.mj_data
        fins = self.fin_actuator.step(cmd)
        mujoco.mj_step1(m, d)
        self.applier.apply(fins)
        mujoco.mj_step2(m, d)

    def _check(self) -> None:
        d = self.mj_data
        vx, vy, vz, wx, wy, wz = d.qvel.tolist()
        s2 = vx * vx + vy * vy + vz * vz
        w2 = wx * wx + wy * wy + wz * wz
        problem: tuple[str, str] | None = None
        if not (math.isfinite(s2) and math.isfinite(w2)) or not np.all(np.isfinite(d.qpos)):
            problem = ("state", "NaN or inf in the state")
        elif s2 > self.speed_bound**2:
            problem = ("speed", f"speed |v| = {math.sqrt(s2):.4g} m/s > bound {self.speed_bound:g} m/s")
        elif w2 > self.rate_bound**2:
            problem = (
                "angular_rate",
                f"angular rate |ω| = {math.sqrt(w2):.4g} rad/s > bound {self.rate_bound:g} rad/s",
            )
        elif self._warnings() != self._warn0:
            names = [mujoco.mjtWarning(i).name for i, n in enumerate(d.warning.number) if n]
            problem = ("mujoco_warning", f"MuJoCo warning {names}")
        if problem is not None:
            t = self.time
            traj = {"t": np.array(self.history_t), "X": np.array(self.history_x).T, "state_names": STATE_NAMES}
            raise SimulationError(
                diverged_message(self.name, t, problem[1]), time=t, quantity=problem[0], trajectory=traj
            )

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold fin command ``u`` = (δr, δs) rad for ``dt`` s (an integer multiple of ``physics_dt``).

        The command is clipped to ±``fin_max`` (that clipped value is :attr:`applied_input`) and the fins
        slew toward it at ``fin_rate_max`` (:attr:`fins` at the end).

        Returns
        -------
        ndarray, shape (q,)
            The selected outputs at the end of the step.

        Raises
        ------
        PlantError
            Bad input shape, non-finite input, or dt not a multiple of the physics step.
        SimulationError
            When the state diverges (names time and quantity; ``trajectory`` holds the states so far).
        """
        u = self._check_input(u, dt)
        n = self._substeps(float(dt))
        cmd = self.fin_actuator.clip(u)
        self.applied_input = np.array(cmd)
        d = self.mj_data
        d.ctrl[0], d.ctrl[1] = cmd
        for _ in range(n):
            self.physics_step(cmd)
            vx, vy, vz, wx, wy, wz = d.qvel.tolist()
            if not (
                vx * vx + vy * vy + vz * vz < self.speed_bound**2 and wx * wx + wy * wy + wz * wz < self.rate_bound**2
            ):
                self._check()
        self._check()
        self.fins = np.array(self.fin_actuator.angles)
        # mj_step2 leaves xpos/xmat at the start of the last step: bring the kinematics to the new qpos so
        # the reported state is not one physics step stale (the dynamics recompute them in mj_step1 anyway)
        mujoco.mj_kinematics(self.mj_model, d)
        x = self.state
        self.history_t.append(self.time)
        self.history_x.append(x)
        return x[self._out_idx]

    # ------------------------------------------------------------------------------------------
    def kinetic_energy(self) -> float:
        """½ νᵀ (M_RB + M_A) ν, J (rigid body plus added mass)."""
        nu = self.state[6:]
        h = self.applier.hydro
        return 0.5 * float(nu @ (h.rigid_body_mass_matrix() + h.added_mass_matrix()) @ nu)

    def potential_energy(self) -> float:
        """Hydrostatic potential, J: −W z_CG + B z_CB (NED depth; W pulls down at the CG, B up at the CB)."""
        x = self.state
        R = rotation_ned(x[3], x[4], x[5])
        p = self.params
        z_cg = x[2] + (R @ np.asarray(p.r_g))[2]
        z_cb = x[2] + (R @ np.asarray(p.r_b))[2]
        return -p.W * z_cg + p.B * z_cb

    # ------------------------------------------------------------------------------------------
    def snapshot(self) -> tuple:
        """The MuJoCo data this plant's helpers overwrite (qpos, qvel, time, qfrc_applied, ctrl), for :meth:`restore`.

        Fins, history and the ψ unwrapping are not included: the pair brackets a computation on the data
        (:meth:`xdot`, :meth:`jacobians`, a micro-benchmark), not a run.
        """
        d = self.mj_data
        return (d.qpos.copy(), d.qvel.copy(), d.time, d.qfrc_applied.copy(), d.ctrl.copy())

    def restore(self, s: tuple) -> None:
        """Write a :meth:`snapshot` back and run ``mj_forward``."""
        d = self.mj_data
        d.qpos[:], d.qvel[:], d.time, d.qfrc_applied[:], d.ctrl[:] = s[0], s[1], s[2], s[3], s[4]
        mujoco.mj_forward(self.mj_model, d)

    def xdot(self, x: Sequence[float] | np.ndarray, fins: Sequence[float] | np.ndarray) -> np.ndarray:
        """Continuous-time Ẋ (12,) of the MuJoCo model (qacc with the added-mass forces) at state x, fins."""
        saved = self.snapshot()
        try:
            return self.applier.state_derivative(np.asarray(x, dtype=float), fins)
        finally:
            self.restore(saved)

    def trim(self, speed: float | None = None, depth: float = 0.0) -> Trim:
        """Straight, level flight: solve Ẋ = 0 for (u, v, w, φ, θ, δr, δs) at heading 0, with ż = ẏ = 0.

        ``speed`` is not imposed (the propeller thrust X_prop is constant, so the drag balance fixes u);
        it only seeds the solver. The propeller torque K_prop rolls the vehicle slightly (φ ≈ −5°), so the
        trim has small v, δr as well.

        Raises
        ------
        PlantError
            When no trim within the fin travel is found.
        """
        from scipy.optimize import least_squares

        u0 = self.params.trim_speed if speed is None else float(speed)

        def state(z: np.ndarray) -> np.ndarray:
            x = np.zeros(12)
            x[2] = depth
            x[3], x[4], x[5] = z[3], z[4], z[5]
            x[6], x[7], x[8] = z[0], z[1], z[2]
            return x

        def res(z: np.ndarray) -> np.ndarray:
            xd = self.xdot(state(z), z[6:8])
            return np.concatenate([xd[6:], xd[1:3]])

        sol = least_squares(res, np.array([u0, 0, 0, 0, 0, 0, 0, 0], dtype=float), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        fins = sol.x[6:8]
        if not (np.max(np.abs(sol.fun)) < 1e-8 and np.all(np.abs(fins) <= self.params.fin_max)):
            raise PlantError(
                f"RemusVehicle.trim: no straight-level trim found "
                f"(residual {np.max(np.abs(sol.fun)):.3g}, "
                f"fins {np.degrees(fins)} deg)"
            )
        return Trim(state(sol.x), fins)

    def linearize(
        self,
        trim: Trim | None = None,
        outputs: Sequence[str] | None = None,
        states: Sequence[str] | None = None,
        eps: float = 1e-6,
    ) -> LinearModel:
        """Continuous LinearModel by central finite differences of MuJoCo's Ẋ about a trim.

        Parameters
        ----------
        trim : Trim, optional
            Operating point (default :meth:`trim`). Not necessarily an equilibrium.
        outputs : sequence of str, optional
            State names as outputs (default: the plant's outputs).
        states : sequence of str, optional
            Keep only these states (default all 12). The dropped states must not drive the kept ones
            (e.g. x, y, ψ, z of a straight run); PlantError otherwise.
        eps : float
            Relative central-difference step.

        Returns
        -------
        LinearModel
            A (n, n), B (n, 2), C (q, n) with the state order of ``states``.
        """
        if trim is None:
            trim = self.trim()
        outs = tuple(self.outputs if outputs is None else outputs)
        keep = tuple(STATE_NAMES if states is None else states)
        for nm in (*outs, *keep):
            if nm not in STATE_NAMES:
                raise PlantError(f"linearize: unknown state {nm!r}; choose from {STATE_NAMES}")
        missing = [o for o in outs if o not in keep]
        if missing:
            raise PlantError(f"linearize: outputs {missing} are not among the kept states {keep}")
        A, B = self.jacobians(trim, eps)
        idx = [STATE_NAMES.index(s) for s in keep]
        drop = [i for i in range(12) if i not in idx]
        if drop:
            coupling = np.max(np.abs(A[np.ix_(idx, drop)]))
            if coupling > 1e-6:
                raise PlantError(
                    f"linearize: dropped states {[STATE_NAMES[i] for i in drop]} drive the kept ones "
                    f"(max |A| entry {coupling:.3g}); keep them"
                )
        A = A[np.ix_(idx, idx)]
        B = B[idx, :]
        C = np.zeros((len(outs), len(idx)))
        for k, o in enumerate(outs):
            C[k, keep.index(o)] = 1.0
        return LinearModel(A, B, C)

    def jacobians(self, trim: Trim, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """(∂Ẋ/∂X, ∂Ẋ/∂δ) of the MuJoCo model at ``trim`` by central differences, shapes (12, 12), (12, 2)."""
        x0, f0 = trim.state, trim.fins
        A = np.zeros((12, 12))
        B = np.zeros((12, 2))
        saved = self.snapshot()
        try:
            for j in range(12):
                h = eps * max(1.0, abs(x0[j]))
                xp, xm = x0.copy(), x0.copy()
                xp[j] += h
                xm[j] -= h
                sd = self.applier.state_derivative
                A[:, j] = (sd(xp, f0) - sd(xm, f0)) / (2 * h)
            for j in range(2):
                h = eps
                fp, fm_ = f0.copy(), f0.copy()
                fp[j] += h
                fm_[j] -= h
                sd = self.applier.state_derivative
                B[:, j] = (sd(x0, fp) - sd(x0, fm_)) / (2 * h)
        finally:
            self.restore(saved)
        return A, B

    def model(self) -> LinearModel:
        """Linearisation about straight-level trim, all 12 states, the plant's outputs: of the nominal vehicle in
        still water (:meth:`design_twin`)."""
        twin = self.design_twin()
        return twin.linearize(twin.trim(), outputs=self.outputs)
