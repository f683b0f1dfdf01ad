"""REMUS 100 coefficients and vehicle parameters (Prestero 2001, the thesis's [94]).

One frozen dataclass, :class:`RemusParams`. Body frame: origin at the centre of
buoyancy (CB), x forward, y starboard, z down. Every field's unit is given in the
comment beside it. Angles are in radians.

Known disagreements between the public copies of Prestero's table are kept as
parameters, not edited away:

* ``Y_vv = -1310`` kg/m but ``Z_ww = -131`` kg/m although the hull is axisymmetric (a
  cross-flow estimate gives about -131 for both). The table's values are the default;
  a scenario may override ``Y_vv`` with ``-131``.
* ``M_uw`` and ``N_uv`` are sums of body lift, Munk moment and fin lift
  (34.6 - 4.47 - 6.15 = 24.0); one copy omits the body term.
* ``B`` is 306 N here; copies give 306-310 N. ``W`` is 299 N (the thesis prints 309).

Overrides come from scenarios through :meth:`RemusParams.from_dict` or
:meth:`RemusParams.replace`; both validate the result.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from auvsim.errors import PlantError

__all__ = ["HYDRO_GROUPS", "HYDRO_SCALE_KEYS", "RemusParams", "coefficient_parts", "scale_hydro"]

_VEC3 = ("r_g", "r_b")


@dataclass(frozen=True)
class RemusParams:
    """Prestero's REMUS 100 model: hydrodynamic coefficients and rigid-body data.

    Coefficient names follow SNAME: ``X_uu`` multiplies u|u| in the surge force, ``X_udot``
    multiplies u̇ (and is part of the added-mass matrix, not of the force model), and so on.
    Units are in the comment beside each field.
    """

    # --- axial force X -------------------------------------------------------------------------
    X_uu: float = -1.62  # kg/m        axial drag, X = X_uu u|u|
    X_udot: float = -0.930  # kg       added mass (mass matrix)
    X_wq: float = -35.5  # kg/rad      added-mass cross term
    X_qq: float = -1.93  # kg·m/rad    added-mass cross term
    X_vr: float = 35.5  # kg/rad       added-mass cross term
    X_rr: float = -1.93  # kg·m/rad    added-mass cross term
    X_prop: float = 3.86  # N          propeller thrust (constant)
    # --- lateral force Y -----------------------------------------------------------------------
    Y_vv: float = -1310.0  # kg/m      cross-flow drag (table value; -131 by symmetry with Z_ww)
    Y_rr: float = 0.632  # kg·m/rad²   cross-flow drag
    Y_uv: float = -28.6  # kg/m        body lift and fin lift
    Y_vdot: float = -35.5  # kg        added mass (mass matrix)
    Y_rdot: float = 1.93  # kg·m/rad   added mass (mass matrix)
    Y_ur: float = 5.22  # kg/rad       added mass cross term and fin lift
    Y_wp: float = 35.5  # kg/rad       added-mass cross term
    Y_pq: float = 1.93  # kg·m/rad     added-mass cross term
    Y_uudr: float = 9.64  # kg/(m·rad) rudder lift, Y = Y_uudr u² δr
    # --- normal force Z ------------------------------------------------------------------------
    Z_ww: float = -131.0  # kg/m       cross-flow drag
    Z_qq: float = -0.632  # kg·m/rad²  cross-flow drag
    Z_uw: float = -28.6  # kg/m        body lift and fin lift
    Z_wdot: float = -35.5  # kg        added mass (mass matrix)
    Z_qdot: float = -1.93  # kg·m/rad  added mass (mass matrix)
    Z_uq: float = -5.22  # kg/rad      added mass cross term and fin lift
    Z_vp: float = -35.5  # kg/rad      added-mass cross term
    Z_rp: float = 1.93  # kg/rad       added-mass cross term
    Z_uuds: float = -9.64  # kg/(m·rad) stern-plane lift, Z = Z_uuds u² δs
    # --- roll moment K -------------------------------------------------------------------------
    K_pp: float = -0.130  # kg·m²/rad² roll drag, K = K_pp p|p|
    K_pdot: float = -0.0704  # kg·m²/rad added mass (mass matrix)
    K_prop: float = -0.543  # N·m      propeller torque (constant)
    # --- pitch moment M ------------------------------------------------------------------------
    M_ww: float = 3.18  # kg           cross-flow drag
    M_qq: float = -188.0  # kg·m²/rad² cross-flow drag
    M_uw: float = 24.0  # kg           body and fin lift and Munk moment (a sum: 34.6 - 4.47 - 6.15)
    M_wdot: float = -1.93  # kg·m      added mass (mass matrix)
    M_qdot: float = -4.88  # kg·m²/rad added mass (mass matrix)
    M_uq: float = -2.00  # kg·m/rad    added mass cross term and fin lift
    M_vp: float = -1.93  # kg·m/rad    added-mass cross term
    M_rp: float = 4.86  # kg·m²/rad²   added-mass cross term
    M_uuds: float = -6.15  # kg/rad    stern-plane moment, M = M_uuds u² δs
    # --- yaw moment N --------------------------------------------------------------------------
    N_vv: float = -3.18  # kg          cross-flow drag
    N_rr: float = -94.0  # kg·m²/rad²  cross-flow drag
    N_uv: float = -24.0  # kg          body and fin lift and Munk moment (a sum)
    N_vdot: float = 1.93  # kg·m       added mass (mass matrix)
    N_rdot: float = -4.88  # kg·m²/rad added mass (mass matrix)
    N_ur: float = -2.00  # kg·m/rad    added mass cross term and fin lift
    N_wp: float = -1.93  # kg·m/rad    added-mass cross term
    N_pq: float = -4.86  # kg·m²/rad²  added-mass cross term
    N_uudr: float = -6.15  # kg/rad    rudder moment, N = N_uudr u² δr
    # --- rigid body and hydrostatics -----------------------------------------------------------
    m: float = 30.48  # kg             vehicle mass
    W: float = 299.0  # N              weight (the thesis prints 309; Prestero 299 = m·g)
    B: float = 306.0  # N              buoyancy (copies give 306-310)
    r_g: tuple[float, float, float] = (0.0, 0.0, 0.0196)  # m  CG relative to the CB (body axes)
    r_b: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m     CB relative to the body origin (= 0)
    Ixx: float = 0.177  # kg·m²        roll inertia about the CB (Prestero)
    Iyy: float = 3.45  # kg·m²         pitch inertia about the CB
    Izz: float = 3.45  # kg·m²         yaw inertia about the CB
    # --- environment and geometry --------------------------------------------------------------
    rho: float = 1030.0  # kg/m³       sea-water density
    g: float = 9.81  # m/s²            gravitational acceleration (only for reporting m·g)
    length: float = 1.33  # m          hull length
    diameter: float = 0.191  # m       maximum hull diameter
    x_fin: float = -0.638  # m         fin post (hinge) position, for the MJCF sites only
    # --- actuators -----------------------------------------------------------------------------
    fin_max: float = math.radians(15.0)  # rad   fin travel ±fin_max (rudder and stern plane)
    fin_rate_max: float = math.radians(20.0)  # rad/s  fin slew rate; inf disables the limit
    u_nominal: float = field(default=math.sqrt(3.86 / 1.62))  # m/s  √(X_prop/−X_uu) ≈ 1.544

    # ------------------------------------------------------------------------------------------
    def __post_init__(self) -> None:
        for name in _VEC3:
            val = getattr(self, name)
            try:
                vec = tuple(float(c) for c in val)
            except (TypeError, ValueError):
                raise PlantError(f"RemusParams.{name} must be 3 numbers (m), got {val!r}") from None
            if len(vec) != 3:
                raise PlantError(f"RemusParams.{name} must be 3 numbers (m), got {len(vec)}: {val!r}")
            object.__setattr__(self, name, vec)
        for f in dataclasses.fields(self):
            if f.name in _VEC3:
                continue
            val = getattr(self, f.name)
            if isinstance(val, bool) or not isinstance(val, int | float):
                raise PlantError(f"RemusParams.{f.name} must be a number, got {type(val).__name__}: {val!r}")
            object.__setattr__(self, f.name, float(val))
        self.validate()

    # ------------------------------------------------------------------------------------------
    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of all parameters, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **overrides: Any) -> RemusParams:
        """A copy with some fields changed (validated).

        Raises
        ------
        PlantError
            For an unknown name (the message lists the valid ones) or an invalid value.
        """
        self._check_keys(overrides)
        return dataclasses.replace(self, **overrides)

    @classmethod
    def from_dict(cls, overrides: Mapping[str, Any] | None = None) -> RemusParams:
        """Parameters from a (scenario) mapping of overrides on top of the table's values.

        Parameters
        ----------
        overrides : mapping of str to number (or 3-sequence for ``r_g``, ``r_b``), optional

        Raises
        ------
        PlantError
            For an unknown key (listing the valid keys), a non-numeric value or a wrong sign.
        """
        if overrides is None:
            return cls()
        if not isinstance(overrides, Mapping):
            raise PlantError(f"RemusParams.from_dict expects a mapping, got {type(overrides).__name__}")
        cls._check_keys(overrides)
        return cls(**dict(overrides))

    @classmethod
    def _check_keys(cls, keys: Mapping[str, Any]) -> None:
        valid = cls.field_names()
        unknown = [k for k in keys if k not in valid]
        if unknown:
            raise PlantError(
                f"unknown REMUS parameter(s) {', '.join(map(repr, unknown))}; valid keys are: {', '.join(valid)}"
            )

    def to_dict(self) -> dict[str, Any]:
        """All parameters as a plain dict (tuples for the vectors)."""
        return dataclasses.asdict(self)

    # ------------------------------------------------------------------------------------------
    def validate(self) -> None:
        """Check the signs that physics fixes.

        Drag must oppose motion (X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr < 0), mass, weight, buoyancy,
        inertias, density and the fin travel must be positive, the added-mass diagonal must be
        non-positive (X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ ≤ 0: water adds inertia) and the inertias about
        the CG must stay positive after the parallel-axis shift.

        Raises
        ------
        PlantError
            Naming the coefficient, its value and the sign it must have.
        """
        for name in ("X_uu", "Y_vv", "Z_ww", "K_pp", "M_qq", "N_rr"):
            v = getattr(self, name)
            if not v < 0:
                raise PlantError(f"RemusParams.{name} = {v!r}: drag coefficients must be negative (they oppose motion)")
        for name in ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot"):
            v = getattr(self, name)
            if not v <= 0:
                raise PlantError(f"RemusParams.{name} = {v!r}: added-mass diagonal terms must be ≤ 0")
        for name, unit in (
            ("m", "kg"),
            ("W", "N"),
            ("B", "N"),
            ("Ixx", "kg·m²"),
            ("Iyy", "kg·m²"),
            ("Izz", "kg·m²"),
            ("rho", "kg/m³"),
            ("fin_max", "rad"),
            ("fin_rate_max", "rad/s"),
            ("length", "m"),
            ("diameter", "m"),
            ("g", "m/s²"),
        ):
            v = getattr(self, name)
            if not v > 0:
                raise PlantError(f"RemusParams.{name} = {v!r} {unit}: must be positive")
        for name in ("u_nominal",):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise PlantError(f"RemusParams.{name} = {v!r} m/s: must be finite and ≥ 0")
        if self.fin_max >= math.pi / 2:
            raise PlantError(f"RemusParams.fin_max = {self.fin_max!r} rad: fin travel must be below π/2")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if f.name == "fin_rate_max":
                continue  # inf allowed: no rate limit
            if not all(math.isfinite(c) for c in vals):
                raise PlantError(f"RemusParams.{f.name} = {v!r}: must be finite")
        m = self.m
        Ic = self.inertia_com
        for axis, val in zip("xyz", Ic, strict=True):
            if not val > 0:
                raise PlantError(
                    f"RemusParams: inertia I{axis}{axis} about the CG is {val:.4g} kg·m² after the "
                    f"parallel-axis "
                    f"shift by m = {m} kg, r_g = {self.r_g} m; it must be positive"
                )

    # ------------------------------------------------------------------------------------------
    @property
    def inertia_com(self) -> tuple[float, float, float]:
        """Principal inertias about the CG, kg·m²: I_CB − m(|r_g|² − r_g,i²) (parallel axis).

        Off-diagonal parallel-axis products (m x_g z_g etc.) are returned by :meth:`inertia_com_full`;
        they vanish for the table's r_g = (0, 0, z_g).
        """
        xg, yg, zg = self.r_g
        m = self.m
        return (
            self.Ixx - m * (yg * yg + zg * zg),
            self.Iyy - m * (xg * xg + zg * zg),
            self.Izz - m * (xg * xg + yg * yg),
        )

    def inertia_com_full(self) -> tuple[tuple[float, ...], ...]:
        """The full 3×3 inertia about the CG, kg·m²: I_CB − m(|r_g|² I − r_g r_gᵀ)."""
        r = self.r_g
        n2 = sum(c * c for c in r)
        Icb = (self.Ixx, self.Iyy, self.Izz)
        return tuple(
            tuple((Icb[i] if i == j else 0.0) - self.m * ((n2 if i == j else 0.0) - r[i] * r[j]) for j in range(3))
            for i in range(3)
        )

    @property
    def trim_speed(self) -> float:
        """√(X_prop / −X_uu), m/s: the surge speed where thrust balances axial drag."""
        return math.sqrt(max(self.X_prop, 0.0) / -self.X_uu)


# ----------------------------------------------------------------------------------------------
# Uncertainty: Prestero's coefficient groups, scaled by a factor each
# ----------------------------------------------------------------------------------------------
#: coefficients that belong to one group as a whole
HYDRO_GROUPS: dict[str, tuple[str, ...]] = {
    "axial_drag": ("X_uu",),
    "crossflow_drag": ("Y_vv", "Y_rr", "Z_ww", "Z_qq", "M_ww", "M_qq", "N_vv", "N_rr"),
    "lift": (),
    "added_mass": (
        # the acceleration derivatives (M_A) ...
        "X_udot",
        "Y_vdot",
        "Y_rdot",
        "Z_wdot",
        "Z_qdot",
        "K_pdot",
        "M_wdot",
        "M_qdot",
        "N_vdot",
        "N_rdot",
        # ... and the added-mass cross (Coriolis) terms made of them
        "X_wq",
        "X_qq",
        "X_vr",
        "X_rr",
        "Y_wp",
        "Y_pq",
        "Z_vp",
        "Z_rp",
        "M_vp",
        "M_rp",
        "N_wp",
        "N_pq",
    ),
    "fin_lift": ("Y_uudr", "Z_uuds", "M_uuds", "N_uudr"),
}
#: the keys of ``hydro_scale``: the groups (factors) and ``buoyancy_offset`` (N)
HYDRO_SCALE_KEYS = (*HYDRO_GROUPS, "buoyancy_offset")


def coefficient_parts(p: RemusParams) -> dict[str, dict[str, float]]:
    """The combined coefficients split into their groups' parts, from the table's own values.

    The fin's angle of attack is (v + x_fin r)/u sideways and (w − x_fin q)/u vertically, so the fin lift parts
    follow from the fin lift coefficients Y_uuδr, Z_uuδs and the fin post x_fin (Prestero's decomposition)::

        Y_uv,f = −Y_uuδr,  Y_ur,f = x_fin Y_uv,f,  N_uv,f = x_fin Y_uv,f,  N_ur,f = x_fin² Y_uv,f
        Z_uw,f = Z_uuδs,   Z_uq,f = −x_fin Z_uw,f, M_uw,f = −x_fin Z_uw,f, M_uq,f = x_fin² Z_uw,f

    the Munk moments (potential flow, ``added_mass``) are M_uw,a = −(Z_ẇ − X_u̇), N_uv,a = −(X_u̇ − Y_v̇), and the
    remainder is body lift (``lift``: Y_uv, Z_uw, M_uw, N_uv) or the added-mass cross term (``added_mass``: Y_ur,
    Z_uq, M_uq, N_ur). With the table: Y_uv = −18.96 (body) − 9.64 (fin); M_uw = 34.57 (Munk) − 4.42 (body) −
    6.15 (fin); Y_ur = −0.93 (added mass) + 6.15 (fin).

    Returns
    -------
    dict
        coefficient name → {group: part}; the parts add up to the coefficient (to rounding).
    """
    xf = p.x_fin
    yf = -p.Y_uudr
    zf = p.Z_uuds
    fin = {
        "Y_uv": yf,
        "Y_ur": xf * yf,
        "N_uv": xf * yf,
        "N_ur": xf * xf * yf,
        "Z_uw": zf,
        "Z_uq": -xf * zf,
        "M_uw": -xf * zf,
        "M_uq": xf * xf * zf,
    }
    munk = {"M_uw": -(p.Z_wdot - p.X_udot), "N_uv": -(p.X_udot - p.Y_vdot)}
    out: dict[str, dict[str, float]] = {}
    for name, f in fin.items():
        total = getattr(p, name)
        a = munk.get(name, 0.0)
        rest = "lift" if name in ("Y_uv", "Z_uw", "M_uw", "N_uv") else "added_mass"
        parts = {"fin_lift": f, rest: total - f - a}
        if a:
            parts["added_mass"] = a
        out[name] = parts
    return out


def scale_hydro(p: RemusParams, scale: Mapping[str, float] | None) -> RemusParams:
    """A perturbed vehicle: Prestero's coefficient groups scaled, the buoyancy offset.

    Parameters
    ----------
    p : RemusParams
        The nominal vehicle.
    scale : mapping, optional
        ``{group: factor}`` with groups of :data:`HYDRO_GROUPS` (factor finite and > 0) and ``buoyancy_offset``
        (N, added to B; positive = more buoyant). A coefficient of a group is multiplied by its factor; a combined
        coefficient (:func:`coefficient_parts`) becomes the sum of its parts, each times its group's factor.
        Rigid-body data, propeller, roll drag K_pp and the fin geometry are not scaled. None or {} returns ``p``.

    Raises
    ------
    PlantError
        Naming ``hydro_scale.<key>`` for an unknown group, a factor that is not finite and > 0, a non-finite offset
        or one that leaves B ≤ 0.
    """
    if not scale:
        return p
    if not isinstance(scale, Mapping):
        raise PlantError(f"hydro_scale must be a table {{group = factor}}, got {scale!r}")
    factors: dict[str, float] = {}
    offset = 0.0
    for k, v in scale.items():
        if k not in HYDRO_SCALE_KEYS:
            raise PlantError(f"hydro_scale.{k}: unknown group {k!r}; valid: {', '.join(HYDRO_SCALE_KEYS)}")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise PlantError(f"hydro_scale.{k}: expected a finite number, got {v!r}")
        if k == "buoyancy_offset":
            offset = float(v)
            if not p.B + offset > 0:
                raise PlantError(
                    f"hydro_scale.buoyancy_offset = {v!r} N leaves the buoyancy B = {p.B:g} N + offset ≤ 0"
                )
        elif not v > 0:
            raise PlantError(f"hydro_scale.{k}: a factor must be > 0, got {v!r}")
        else:
            factors[k] = float(v)
    new: dict[str, Any] = {}
    for g, f in factors.items():
        for name in HYDRO_GROUPS[g]:
            new[name] = getattr(p, name) * f
    if factors:
        for name, parts in coefficient_parts(p).items():
            if any(g in factors for g in parts):
                new[name] = sum(part * factors.get(g, 1.0) for g, part in parts.items())
    if offset:
        new["B"] = p.B + offset
    return p.replace(**new) if new else p
