"""Fossen's REMUS 100 hydrodynamics, the second force model of the MuJoCo vehicle (pure numpy, no MuJoCo).

Implemented from the equations of Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.
(Wiley 2021), ch. 8 (the cylinder-shaped AUV of section 8.4.2) with the parameters of his public ``remus100``
vehicle (Python Vehicle Simulator). Body frame: origin CO at the centre of buoyancy, x forward, y starboard,
z down; earth frame NED; ν_r = [u, v, w, p, q, r] the velocity relative to the water.

Model (everything but the rigid-body inertia, which MuJoCo or the reference ODE integrates)::

    f(ν_r, Θ, δ) = τ_fin + τ_prop + τ_liftdrag(ν_r) + τ_crossflow(ν_r) − C_A*(ν_r) ν_r − D(ν_r) ν_r − g(Θ)

- **Rigid body and added mass**: a prolate spheroid of semi-axes a = L/2, b = D/2 with the mass of the water it
  displaces, m = 4/3 π ρ a b², I_x = 2/5 m b², I_y = I_z = 1/5 m (a² + b²) about the CG, CG at r_g = (0, 0, z_g)
  below the CB; W = B = m g. M_A = diag(m k₁, m k₂, m k₂, r₄₄ I_x, k' I_y, k' I_y) with Lamb's k-factors of the
  spheroid (:attr:`FossenParams.lamb_k`). M_A is diagonal, so the MuJoCo plant's implicit added-mass step uses it
  as it is (:func:`added_mass_matrix`).
- **C_A\\***: the added-mass Coriolis–centripetal matrix C_A(ν_r) of M_A (Fossen's (6.43) form, zero upper-left
  block) with the entries (X, q), (X, r), (Y, r), (Z, q), (M, u), (M, w), (N, u), (N, v) removed, as in Fossen's
  remus100: they are the Munk moments (M_uw = −(Z_ẇ − X_u̇), N_uv = −(X_u̇ − Y_v̇)) and their force partners.
  Without them the hull has no destabilising moment; the remaining terms are
  Y = A₃₃ w p, Z = −A₂₂ v p, K = (A₂₂ − A₃₃) v w + (A₅₅ − A₆₆) q r, M = (A₆₆ − A₄₄) p r, N = (A₄₄ − A₅₅) p q.
- **Linear damping** D = diag(M₁₁/T_surge e^(−k U_r), M₂₂/T_sway e^(−k U_r), M₃₃/T_heave,
  2 ζ_roll ω_roll M₄₄, 2 ζ_pitch ω_pitch M₅₅, M₆₆/T_yaw), M = M_RB + M_A, ω_roll,pitch = √(W z_g / M₄₄,₅₅)
  (k = 3 s/m: surge and sway damping fade out at speed, where drag and lift take over).
- **Lift and drag** (vertical plane, angle of attack α = atan2(w, u), U_r = |ν_r[:3]|), a wing of span D and area
  S = 0.7 L D: C_L = C_Lα α with C_Lα = π A / (1 + √(1 + (A/2)²)), A = D²/S; C_D = C_D0 + C_L²/(π e A), C_D0 from
  the axial drag coefficient C_d = 0.42 on the frontal area π b²; F = ½ ρ U_r² S C, rotated from flow to body
  axes: X = −cos α F_D + sin α F_L, Z = −sin α F_D − cos α F_L. No lift in the horizontal plane and no lift
  moment (as in Fossen's remus100).
- **Cross-flow drag** (sway and yaw only), strip theory over the length with Hoerner's 2-D coefficient C_d,2D of
  a circular section: Y = −½ ρ D C_d,2D ∫ |v + x r|(v + x r) dx, N = −½ ρ D C_d,2D ∫ x |v + x r|(v + x r) dx,
  x from −L/2 to L/2, by the midpoint rule on ``crossflow_strips`` strips (Fossen's code sums 21 points of width
  L/20 from −L/2 to L/2, i.e. 5 % more length at the ends; README gives the effect).
- **Fins** at x_r = x_s = −L/2, area A = 2 S_fin each pair: Y = ½ ρ U_h² A C_Lδr δr, Z = −½ ρ U_v² A C_Lδs δs,
  N = x_r Y, M = −x_s Z, and their drag X = −½ ρ U_h² A C_Lδr δr² − ½ ρ U_v² A C_Lδs δs² (U_h² = u² + v²,
  U_v² = u² + w²). **Sign**: δr here is the project's (Prestero's) rudder angle, positive turning to port, which
  is minus Fossen's δr; the stern plane's sign is the same in both (positive dives).
- **Propeller**: the plant has no RPM input, so the shaft speed is a constant parameter ``rpm`` (the project's
  constant-thrust approach, with Fossen's thrust law instead of a constant force): thrust and torque from
  the linear K_T(J), K_Q(J) fits of a Wageningen B3-71.8 propeller, T = ρ D_p⁴ (K_T0 n² + (K_Tmax − K_T0)/J_max
  · (V_a/D_p) n) for n > 0 (V_a = 0.944 U_r, here the speed through the water; Fossen's code uses the ground
  speed), X_prop = (1 − t) T, K_prop = Q/10 (Fossen's factor to match measured roll). The default 882 rpm gives
  a cruise of 1.476 m/s, the trim speed of Prestero's vehicle (1.477 m/s), so the two models are compared at the
  same speed (Fossen's 1525 rpm is the vehicle's 2.5 m/s top speed).
- **Hydrostatics**: −g(Θ) = [(W − B) g_b; (W r_g − B r_b) × g_b] with g_b = Rᵀ e_z.

Fossen's own code also evaluates C_RB on ν_r and integrates with forward Euler; here the rigid-body inertia
and Coriolis act on ν (MuJoCo's, or the reference's M_RB ν̇ + C_RB(ν) ν), as in the Prestero model, and the
current enters through ν_r and M_A ν̇_c only. In still water the two coincide. Fossen's fin servo (a 0.1 s lag)
is replaced by the project's fin actuator (travel ±15°, slew rate 20°/s, :mod:`auvsim.remus.fins`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsim.errors import PlantError
from auvsim.remus.model import Ops, VehicleModel, stack_coefficients

__all__ = ["FossenModel", "FossenParams", "added_mass_matrix", "rigid_body_mass_matrix"]


@dataclass(frozen=True)
class FossenParams:
    """Fossen's remus100 parameters (published values); the mass properties derive from the hull geometry.

    Attributes not listed as fields (``m``, ``Ixx`` …, ``W``, ``B``, ``r_g``, ``r_b``) are properties computed
    from them, with the names the MuJoCo plant reads from :class:`~auvsim.remus.params.RemusParams`.
    """

    rho: float = 1026.0  # kg/m³           sea-water density
    g: float = 9.81  # m/s²                gravitational acceleration
    length: float = 1.6  # m               hull length L (spheroid 2a)
    diameter: float = 0.19  # m            hull diameter D (spheroid 2b)
    z_g: float = 0.02  # m                 CG below the CB
    Cd_axial: float = 0.42  # -            axial drag coefficient on the frontal area π b² (Allen et al. 2000)
    oswald: float = 0.7  # -               Oswald efficiency of the hull-as-wing
    r44: float = 0.3  # -                  roll added inertia A₄₄ = r44 · I_x
    S_fin: float = 0.00665  # m²           area of one fin
    CL_delta_r: float = 0.5  # -           rudder lift coefficient (per rad)
    CL_delta_s: float = 0.7  # -           stern-plane lift coefficient (per rad)
    T_surge: float = 20.0  # s             linear damping time constant, surge
    T_sway: float = 20.0  # s              sway
    T_heave: float = 20.0  # s             heave
    zeta_roll: float = 0.3  # -            relative damping, roll
    zeta_pitch: float = 0.8  # -           relative damping, pitch
    T_yaw: float = 1.0  # s                linear damping time constant, yaw
    damping_fade: float = 3.0  # s/m       surge/sway linear damping × exp(−damping_fade · U_r)
    Cd_crossflow: float = 1.198  # -       Hoerner's 2-D cross-flow coefficient of a circle (B/2T = 0.5)
    crossflow_strips: int = 20  # -        strips of the cross-flow integral (midpoint rule)
    rpm: float = 882.0  # rpm              constant propeller shaft speed (no RPM input; 1525 = top speed)
    D_prop: float = 0.14  # m              propeller diameter
    t_prop: float = 0.1  # -               thrust deduction
    wake: float = 0.944  # -               advance speed V_a = wake · U_r
    KT_0: float = 0.4566  # -              K_T at J = 0
    KT_max: float = 0.1798  # -            K_T at J = J_max
    KQ_0: float = 0.0700  # -              K_Q at J = 0
    KQ_max: float = 0.0312  # -            K_Q at J = J_max
    Ja_max: float = 0.6632  # -            advance ratio of the top speed
    roll_torque_factor: float = 0.1  # -   K_prop = factor · Q
    fin_max: float = math.radians(15.0)  # rad   fin travel ±fin_max
    fin_rate_max: float = math.radians(20.0)  # rad/s  fin slew rate; inf disables the limit

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise PlantError(f"FossenParams.{f.name} must be a number, got {type(v).__name__}: {v!r}")
            if f.name == "crossflow_strips":
                if int(v) != v or v < 1:
                    raise PlantError(f"FossenParams.crossflow_strips must be a positive integer, got {v!r}")
                object.__setattr__(self, f.name, int(v))
                continue
            object.__setattr__(self, f.name, float(v))
            if not (math.isfinite(v) or f.name == "fin_rate_max"):
                raise PlantError(f"FossenParams.{f.name} = {v!r}: must be finite")
        positive = [n for n in self.field_names() if n not in ("z_g", "rpm", "t_prop")]
        for n in positive:
            if not getattr(self, n) > 0:
                raise PlantError(f"FossenParams.{n} = {getattr(self, n)!r}: must be positive")
        if not self.length > self.diameter:
            raise PlantError(f"FossenParams: length {self.length} m must exceed the diameter {self.diameter} m")
        if not self.z_g > 0:
            raise PlantError(f"FossenParams.z_g = {self.z_g!r} m: the CG must be below the CB (z_g > 0)")
        if not (self.rpm >= 0 and 0 <= self.t_prop < 1):
            raise PlantError(f"FossenParams: rpm ≥ 0 and 0 ≤ t_prop < 1, got {self.rpm!r}, {self.t_prop!r}")
        if self.fin_max >= math.pi / 2:
            raise PlantError(f"FossenParams.fin_max = {self.fin_max!r} rad: fin travel must be below π/2")

    # ------------------------------------------------------------------------------------------
    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of all parameters, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, overrides: Mapping[str, Any] | None = None) -> FossenParams:
        """Parameters from a mapping of overrides (PlantError naming an unknown key and the valid ones)."""
        if overrides is None:
            return cls()
        if not isinstance(overrides, Mapping):
            raise PlantError(f"FossenParams.from_dict expects a mapping, got {type(overrides).__name__}")
        cls._check_keys(overrides)
        return cls(**dict(overrides))

    @classmethod
    def _check_keys(cls, keys: Mapping[str, Any]) -> None:
        unknown = [k for k in keys if k not in cls.field_names()]
        if unknown:
            raise PlantError(
                f"unknown Fossen REMUS parameter(s) {', '.join(map(repr, unknown))}; "
                f"valid keys are: {', '.join(cls.field_names())}"
            )

    def replace(self, **overrides: Any) -> FossenParams:
        """A copy with some fields changed (validated)."""
        self._check_keys(overrides)
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """All parameters as a plain dict."""
        return dataclasses.asdict(self)

    # ------------------------------------------------------------------------------------------
    @property
    def m(self) -> float:
        """Mass of the spheroid's displaced water, 4/3 π ρ a b², kg."""
        a, b = self.length / 2, self.diameter / 2
        return 4.0 / 3.0 * math.pi * self.rho * a * b * b

    @property
    def W(self) -> float:
        """Weight m g, N."""
        return self.m * self.g

    @property
    def B(self) -> float:
        """Buoyancy, N: equal to the weight (neutral)."""
        return self.W

    @property
    def r_g(self) -> tuple[float, float, float]:
        """CG relative to the CB, m."""
        return (0.0, 0.0, self.z_g)

    @property
    def r_b(self) -> tuple[float, float, float]:
        """CB relative to the body origin (the CB), m."""
        return (0.0, 0.0, 0.0)

    def inertia_com_full(self) -> tuple[tuple[float, ...], ...]:
        """Inertia about the CG, kg·m²: diag(2/5 m b², 1/5 m (a² + b²), 1/5 m (a² + b²))."""
        a, b, m = self.length / 2, self.diameter / 2, self.m
        ix, iy = 0.4 * m * b * b, 0.2 * m * (a * a + b * b)
        return ((ix, 0.0, 0.0), (0.0, iy, 0.0), (0.0, 0.0, iy))

    @property
    def Ixx(self) -> float:
        """Roll inertia about the CB (parallel axis), kg·m²."""
        return self.inertia_com_full()[0][0] + self.m * self.z_g**2

    @property
    def Iyy(self) -> float:
        """Pitch inertia about the CB, kg·m²."""
        return self.inertia_com_full()[1][1] + self.m * self.z_g**2

    @property
    def Izz(self) -> float:
        """Yaw inertia about the CB, kg·m²."""
        return self.inertia_com_full()[2][2]

    @property
    def lamb_k(self) -> tuple[float, float, float]:
        """Lamb's k-factors (k₁, k₂, k') of the prolate spheroid, from its eccentricity e = √(1 − (b/a)²)."""
        a, b = self.length / 2, self.diameter / 2
        e = math.sqrt(1.0 - (b / a) ** 2)
        lg = math.log((1.0 + e) / (1.0 - e))
        alpha0 = 2.0 * (1.0 - e * e) / e**3 * (0.5 * lg - e)
        beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e**3) * lg
        k1 = alpha0 / (2.0 - alpha0)
        k2 = beta0 / (2.0 - beta0)
        d = beta0 - alpha0
        kp = e**4 * d / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * d))
        return k1, k2, kp

    @property
    def added_mass_diagonal(self) -> tuple[float, float, float, float, float, float]:
        """(A₁₁ … A₆₆): m k₁, m k₂, m k₂ (kg), r44 I_x, k' I_y, k' I_y (kg·m²), I about the CG."""
        k1, k2, kp = self.lamb_k
        (ix, _, _), (_, iy, _), _ = self.inertia_com_full()
        m = self.m
        return (m * k1, m * k2, m * k2, self.r44 * ix, kp * iy, kp * iy)

    @property
    def trim_speed(self) -> float:
        """Surge speed, m/s, where the propeller's thrust balances the drag in straight, level flight with neutral
        fins (the plant's default initial speed; the trim solver starts from it)."""
        return _cruise_speed(self)

    @property
    def hydrodynamics(self) -> str:
        """``"fossen"`` (the ``[plant] hydrodynamics`` value of this parameter set)."""
        return "fossen"


@functools.lru_cache(maxsize=32)
def _cruise_speed(p: FossenParams) -> float:
    from scipy.optimize import brentq

    model = FossenModel(p)

    def surge(u: float) -> float:
        return model.scalar(u, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)[0]

    if p.rpm <= 0:
        return 0.0
    return float(brentq(surge, 1e-6, 20.0, xtol=1e-14))


def rigid_body_mass_matrix(p: FossenParams) -> np.ndarray:
    """M_RB about the CB, shape (6, 6): Hᵀ(r_g) diag(m, m, m, I_x, I_y, I_z) H(r_g) (kg, kg·m, kg·m²)."""
    m, zg = p.m, p.z_g
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    # −m S(r_g) with r_g = (0, 0, z_g): S = [[0, −z_g, 0], [z_g, 0, 0], [0, 0, 0]]
    M[0, 4] = m * zg
    M[1, 3] = -m * zg
    M[4, 0] = m * zg
    M[3, 1] = -m * zg
    M[3, 3], M[4, 4], M[5, 5] = p.Ixx, p.Iyy, p.Izz
    return M


def added_mass_matrix(p: FossenParams) -> np.ndarray:
    """M_A = diag(A₁₁ … A₆₆), shape (6, 6) (:attr:`FossenParams.added_mass_diagonal`)."""
    return np.diag(p.added_mass_diagonal)


class FossenModel(VehicleModel):
    """Fossen's force model (module docstring) with the coefficients of one :class:`FossenParams` bound.

    A :class:`~auvsim.remus.model.VehicleModel`, like :class:`~auvsim.remus.hydro.HydroModel`: :meth:`wrench` is
    the one source of the forces (floats or (B,) arrays), :meth:`scalar` takes the relative velocity, the downward
    vertical in body axes and the fins and returns the body-frame wrench about the CB.
    """

    __slots__ = ()
    _rigid_body = staticmethod(rigid_body_mass_matrix)
    _added_mass = staticmethod(added_mass_matrix)

    def __init__(self, params: FossenParams) -> None:
        if not isinstance(params, FossenParams):
            raise PlantError(f"FossenModel expects FossenParams, got {type(params).__name__}")
        self.params = p = params
        M = rigid_body_mass_matrix(p) + added_mass_matrix(p)
        _, A22, A33, A44, A55, A66 = p.added_mass_diagonal
        w_roll = math.sqrt(p.W * p.z_g / M[3, 3])
        w_pitch = math.sqrt(p.W * p.z_g / M[4, 4])
        d = (
            M[0, 0] / p.T_surge,
            M[1, 1] / p.T_sway,
            M[2, 2] / p.T_heave,
            2.0 * p.zeta_roll * w_roll * M[3, 3],
            2.0 * p.zeta_pitch * w_pitch * M[4, 4],
            M[5, 5] / p.T_yaw,
        )
        a, b = p.length / 2, p.diameter / 2
        S = 0.7 * p.length * p.diameter
        AR = p.diameter**2 / S
        CL_alpha = math.pi * AR / (1.0 + math.sqrt(1.0 + (AR / 2) ** 2))
        CD_0 = p.Cd_axial * math.pi * b * b / S
        half_rho = 0.5 * p.rho
        A_fin = 2.0 * p.S_fin
        n = p.rpm / 60.0
        Dp = p.D_prop
        # propeller: T = T0 + T1 U_r, Q = Q0 + Q1 U_r (n > 0; n = 0 gives nothing)
        T0 = p.rho * Dp**4 * p.KT_0 * n * n
        T1 = p.rho * Dp**4 * (p.KT_max - p.KT_0) / p.Ja_max * p.wake / Dp * n
        Q0 = p.rho * Dp**5 * p.KQ_0 * n * n
        Q1 = p.rho * Dp**5 * (p.KQ_max - p.KQ_0) / p.Ja_max * p.wake / Dp * n
        ns = p.crossflow_strips
        dx = p.length / ns
        strips = tuple(-a + (i + 0.5) * dx for i in range(ns))
        cf = -half_rho * p.diameter * p.Cd_crossflow * dx
        mg = p.W * p.z_g  # (W r_g − B r_b) = (0, 0, W z_g)
        self.coefficients = (
            *d,
            p.damping_fade,
            half_rho * S,
            CL_alpha,
            CD_0,
            1.0 / (math.pi * p.oswald * AR),
            half_rho * A_fin * p.CL_delta_r,
            half_rho * A_fin * p.CL_delta_s,
            -a,  # x_r = x_s
            (1.0 - p.t_prop) * T0,
            (1.0 - p.t_prop) * T1,
            p.roll_torque_factor * Q0,
            p.roll_torque_factor * Q1,
            1.0 if n > 0 else 0.0,  # the propeller turns
            cf,
            A22,
            A33,
            A44,
            A55,
            A66,
            p.W - p.B,
            mg,
            strips,  # the cross-flow strips' midpoints, m (``xp.strip_sums``)
        )

    @classmethod
    def stack(cls, models: Sequence[Any]) -> tuple[Any, ...]:
        """The coefficients of B models for :meth:`wrench` on (B,) arrays (floats where all agree, else (B,)
        arrays), the strips as ``(positions, valid)``: positions (S, 1) when all models have the same strips,
        else (S, B) padded to the most strips with ``valid`` (S, B) marking the real ones."""
        rows = [m.coefficients for m in models]
        c = stack_coefficients([r[:-1] for r in rows])
        strips = [r[-1] for r in rows]
        if all(st == strips[0] for st in strips):
            xs: tuple[np.ndarray, np.ndarray | None] = (np.array(strips[0], dtype=float)[:, None], None)
        else:
            ns, B = max(len(st) for st in strips), len(strips)
            pos = np.zeros((ns, B))
            valid = np.zeros((ns, B), dtype=bool)
            for i, st in enumerate(strips):
                pos[: len(st), i] = st
                valid[: len(st), i] = True
            xs = (pos, valid)
        return (*c, xs)

    @staticmethod
    def wrench(
        c: tuple, xp: Ops, u: Any, v: Any, w: Any, p: Any, q: Any, r: Any, gx: Any, gy: Any, gz: Any, dr: Any, ds: Any
    ) -> tuple[Any, ...]:
        """Fossen's forces and moments (the module docstring), on floats or on (B,) arrays: the parameters and the
        result of :meth:`VehicleModel.wrench <auvsim.remus.model.VehicleModel.wrench>` (``dr`` with the project's
        sign, positive turning to port). From the namespace ``xp`` it takes ``sqrt``, ``exp``, ``atan2``, ``cos``,
        ``sin`` and ``strip_sums`` (the cross-flow integral over ``c``'s strips).
        """
        (
            d1,
            d2,
            d3,
            d4,
            d5,
            d6,
            fade,
            qS,
            CL_alpha,
            CD_0,
            k_ind,
            k_r,
            k_s,
            x_f,
            X0,
            X1,
            K0,
            K1,
            prop_on,
            cf,
            A22,
            A33,
            A44,
            A55,
            A66,
            WmB,
            mg,
            xs,
        ) = c
        uu, vv, ww = u * u, v * v, w * w
        U = xp.sqrt(uu + vv + ww)
        ex = xp.exp(-fade * U)
        # lift and drag of the hull (vertical plane)
        alpha = xp.atan2(w, u)
        CL = CL_alpha * alpha
        CD = CD_0 + CL * CL * k_ind
        q2 = qS * U * U
        FD, FL = q2 * CD, q2 * CL
        ca, sa = xp.cos(alpha), xp.sin(alpha)
        # cross-flow drag (sway, yaw): the strips' sums
        Ycf, Ncf = xp.strip_sums(xs, v, r)
        Ycf = Ycf * cf
        Ncf = Ncf * cf
        # fins
        Yr = k_r * (uu + vv) * dr
        Zs = -k_s * (uu + ww) * ds
        Xfin = -k_r * (uu + vv) * dr * dr - k_s * (uu + ww) * ds * ds
        # propeller (constant shaft speed)
        # (1.0 or 0.0) × …: X0 = X1 = K0 = K1 = 0 when the shaft stands, so this is exact for finite U
        Xp = prop_on * (X0 + X1 * U)
        Kp = prop_on * (K0 + K1 * U)
        X = WmB * gx - ca * FD + sa * FL + Xfin + Xp - d1 * ex * u
        Y = WmB * gy + Ycf + Yr - d2 * ex * v + A33 * w * p
        Z = WmB * gz - sa * FD - ca * FL + Zs - d3 * w - A22 * v * p
        # (W r_g − B r_b) × g_b with r_g = (0, 0, z_g): (−W z_g g_y, W z_g g_x, 0)
        K = -mg * gy + Kp - d4 * p + (A22 - A33) * v * w + (A55 - A66) * q * r
        M = mg * gx - x_f * Zs - d5 * q + (A66 - A44) * p * r
        N = Ncf + x_f * Yr - d6 * r + (A44 - A55) * p * q
        return (X, Y, Z, K, M, N)
