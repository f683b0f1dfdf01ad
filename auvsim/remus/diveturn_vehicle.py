"""The MuJoCo REMUS seen through the dive/turn model (6.16), for the feedback-linearisation NMPC.

:class:`RemusVehicleDiveTurn` wraps a :class:`~auvsim.remus.missions.RemusMission` (the MuJoCo vehicle
started in straight-and-level trim) so that its inputs, outputs and state are those of
:class:`~auvsim.remus.diveturn.RemusDiveTurnNonlinear`, and ``symbolic()`` is that model's — so
``make_nmpcfl`` designs on (6.16) and the loop runs on MuJoCo: a model-mismatch experiment.

Inputs (the (6.16) convention: deflections about trim)
------------------------------------------------------
u = (δr − δr_trim, δs − δs_trim) rad. (6.16) is a model about straight-and-level flight (its
equilibrium is x = 0, u = 0), and the MuJoCo vehicle needs δs ≈ −9.34°, δr ≈ −0.93° to hold it (it is
7 N buoyant and the propeller torque rolls it). No sign change: the fin effectiveness has the same
sign in both (∂q̇/∂δs = −1.55 in MuJoCo, −1.75 in (6.16); ∂ṙ/∂δr = −1.54 vs −1.75). The actual fins
are u + fins_trim, clipped by the vehicle to ±fin_max (15°) and slewed at 20°/s.

State mapping (NED state [x y z φ θ ψ u v w p q r] → (6.16) state (y, z, θ, ψ, r, q))
-----------------------------------------------------------------------------------
Default (``model = "body"``), with the trim attitude (θ_t, ψ_t) = (−2.69°, 0.01°)::

    y_m = y − y_0,   z_m = z − z_0               (NED east / depth relative to the start)
    θ_m = θ − θ_t,   ψ_m = ψ − ψ_t               (body Euler angles about trim, ψ unwrapped)
    q_m = θ̇_Euler = q cos φ − r sin φ
    r_m = ψ̇_Euler cos θ_m,   ψ̇_Euler = (q sin φ + r cos φ) / cos θ

so (6.16)'s angle kinematics θ̇ = q, ψ̇ = r / cos θ hold *exactly* (φ ≈ −5.3° at trim is absorbed
into the rates). The mismatch is in the position rows — MuJoCo's ẏ, ż also carry the sway/heave
velocity (sideslip, angle of attack: w = −0.069 m/s at trim) and the speed is V ≈ 1.478 m/s, not
U = 1.54 — and in the rate rows: (6.16) has decoupled, stable r and q equations
(N_r/(I_z − N_ṙ) = −1.13 /s, M_q/(I_y − M_q̇) = −0.82 /s), while MuJoCo's full Prestero model has
−0.48 and −0.50 /s plus the sway→yaw (∂ṙ/∂v = −4.5) and heave→pitch (∂q̇/∂w = +4.6) Munk couplings, which
make its linearised sway–yaw and heave–pitch modes unstable (a real eigenvalue ≈ +0.85 /s in
sway–yaw; quadratic cross-flow drag bounds them at larger amplitude).

``model = "velocity"`` uses the velocity angles instead — θ_m = γ = asin(−v_n,z / V) (flight path),
ψ_m = χ = atan2(v_n,y, v_n,x) (course), v_n = R(φ, θ, ψ)(u, v, w) — which make ẏ = V cos γ sin χ,
ż = −V sin γ exact but move the mismatch into θ̇_m = γ̇ ≠ q_m, ψ̇_m = χ̇ (the α̇, β̇ transients, and a
direct fin-lift path fin → γ̇). It closed the loop less well (see the tests).

Either way the mapped state at the trim is exactly (0, 0, 0, 0, 0, 0), the (6.16) equilibrium.

Outputs: (y_m, z_m) m by default. ``model()`` is (6.16)'s Jacobian linearisation at the origin;
``symbolic()`` its :class:`~auvsim.plants.nonlinear.SymbolicModel`.

Heading outputs (``outputs = ("psi", "z")``, for path following under ``[guidance]``): (ψ_m, z_m), rad and m,
with (6.16)'s h = (ψ, z) (relative degrees 2 and 3; det β constant, non-singular for |θ| < 90° at any heading:
the (y, z) outputs' det β = −7.27 cos ψ cos θ vanishes flying east or west). ψ_m is then the NED heading itself
(unwrapped; the body mapping does not subtract ψ_t, the velocity mapping gives the course χ), so the guidance's
NED course set-point and the controller's output agree; (6.16) depends on ψ only through ẏ, which no output
feeds back, so the offset changes nothing else. The east position y_m is the zero dynamics.

Scenario keys (``[plant]``, name ``"remus_vehicle_diveturn"``): ``params``, ``physics_dt``, ``x0``, ``model`` (the
angle mapping: ``"body"``, default, or ``"velocity"``), ``outputs`` (``["y", "z"]``, default, or ``["psi", "z"]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from auvsim.errors import PlantError
from auvsim.plants.base import PlantBase
from auvsim.plants.nonlinear import SymbolicModel
from auvsim.remus.diveturn import DIVETURN_OUTPUTS, RemusDiveTurnNonlinear
from auvsim.remus.kinematics import euler_rates, rotation_ned
from auvsim.remus.missions import RemusMission
from auvsim.remus.params import RemusParams
from controllers.models import LinearModel

__all__ = ["MAPPINGS", "RemusVehicleDiveTurn", "map_state"]

#: ``model`` values: how the (6.16) angles are read off the NED state
MAPPINGS = ("body", "velocity")


def map_state(
    x: Sequence[float] | np.ndarray,
    origin: Sequence[float] | np.ndarray = (0.0, 0.0),
    angles: str = "body",
    trim: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """(6.16) state (y, z, θ, ψ, r, q) of an NED state (12,) (ψ continuous); ``origin`` = (y_0, z_0).

    ``angles``: ``"body"`` (θ − θ_t, ψ − ψ_t with ``trim`` the NED trim state, default zeros) or
    ``"velocity"`` (flight-path γ, course χ). See the module docstring. Shape (6,).
    """
    if angles not in MAPPINGS:
        raise PlantError(f"map_state: angles must be one of {MAPPINGS}, got {angles!r}")
    x = np.asarray(x, dtype=float)
    phi, th, psi = x[3], x[4], x[5]
    vn = rotation_ned(phi, th, psi) @ x[6:9]
    V = math.sqrt(float(vn @ vn))
    gamma = math.asin(max(-1.0, min(1.0, -vn[2] / V))) if V > 0 else th
    chi_raw = math.atan2(vn[1], vn[0]) if V > 0 else psi
    # course continuous with ψ: χ = ψ + wrap(χ_raw − ψ)
    d = chi_raw - psi
    chi = psi + math.atan2(math.sin(d), math.cos(d))
    _, thdot, psidot = euler_rates(phi, th, x[9], x[10], x[11])
    if angles == "body":
        t = np.zeros(12) if trim is None else np.asarray(trim, dtype=float)
        th_m, psi_m = th - t[4], psi - t[5]
        return np.array([x[1] - origin[0], x[2] - origin[1], th_m, psi_m, psidot * math.cos(th_m), thdot])
    return np.array([x[1] - origin[0], x[2] - origin[1], gamma, chi, psidot * math.cos(gamma), thdot])


class RemusVehicleDiveTurn(PlantBase):
    """The MuJoCo REMUS (in trim) with the inputs, outputs, state and symbolic model of (6.16).

    Parameters
    ----------
    params : RemusParams or mapping, optional
        Vehicle parameters (as :class:`RemusMission`).
    physics_dt : float
        MuJoCo step, s (default 0.01).
    x0 : array_like (12,), optional
        Initial NED state (default: the straight-and-level trim at the origin). The outputs are
        positions relative to this start.
    model : {"body", "velocity"}
        The angle mapping (module docstring; default ``"body"``).
    U : float
        Surge speed of the (6.16) design model (default 1.54 m/s, the thesis value; the MuJoCo
        trim speed is ≈ 1.478 m/s — part of the mismatch).
    outputs : sequence of str
        ``("y", "z")`` (default) or ``("psi", "z")`` (module docstring, "Heading outputs").

    Attributes
    ----------
    vehicle : RemusMission
        The MuJoCo plant (NED state ``vehicle.state``, actual fins ``vehicle.fins``).
    fins_trim : ndarray (2,)
        The trim fins, rad (u = 0 applies them).
    """

    name = "remus_vehicle_diveturn"
    input_names = ("delta_r - trim [rad]", "delta_s - trim [rad]")
    state_names = RemusDiveTurnNonlinear.state_names

    def __init__(
        self,
        params: RemusParams | Mapping | None = None,
        *,
        physics_dt: float = 0.01,
        x0: Sequence[float] | np.ndarray | None = None,
        U: float = 1.54,
        model: str = "body",
        outputs: Sequence[str] = ("y", "z"),
    ) -> None:
        if model not in MAPPINGS:
            raise PlantError(
                f"remus_vehicle_diveturn: model (the angle mapping) must be one of {MAPPINGS}, got {model!r}"
            )
        self.angles = model
        outputs = tuple(outputs)
        if outputs not in DIVETURN_OUTPUTS:
            raise PlantError(
                f"remus_vehicle_diveturn: outputs must be one of {[list(o) for o in DIVETURN_OUTPUTS]}, "
                f"got {list(outputs)}"
            )
        self.outputs = outputs
        self.vehicle = RemusMission(params, outputs=("y", "z"), physics_dt=physics_dt, x0=x0)
        self.params = self.vehicle.params
        self.physics_dt = self.vehicle.physics_dt
        self.fins_trim = self.vehicle.u0.copy()
        self.trim_point = self.vehicle.trim_point
        self.design = RemusDiveTurnNonlinear(U=U, outputs=outputs)
        self.output_names = self.design.output_names
        self.U = float(U)
        self.u0 = np.zeros(2)
        self.origin = (float(self.vehicle.x0[1]), float(self.vehicle.x0[2]))
        self.reset()

    # -- plant protocol ---------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Back to the start (trim state, trim fins); returns (y_m, z_m)."""
        self.vehicle.reset()
        self._applied = np.zeros(2)
        return self.output()

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold the deflections about trim ``u`` (2,) rad for ``dt`` s; returns (y_m, z_m)."""
        u = self._check_input(u, dt)
        (lo0, hi0), (lo1, hi1) = self.input_range
        self._applied = np.array([min(hi0, max(lo0, float(u[0]))), min(hi1, max(lo1, float(u[1])))])
        self.vehicle.step(self.fins_trim + u, dt)
        return self.output()

    @property
    def ned_state(self) -> np.ndarray:
        """The MuJoCo vehicle's NED state (12,)."""
        return self.vehicle.state

    @property
    def state(self) -> np.ndarray:
        """The (6.16) state (y, z, θ, ψ, r, q) mapped from the NED state, shape (6,)."""
        return map_state(self.vehicle.state, self.origin, self.angles, self._trim_ref)

    @property
    def _trim_ref(self) -> np.ndarray:
        """The NED state the body mapping measures θ, ψ from: the trim's, with ψ_t = 0 for heading outputs."""
        ref = self.trim_point.state.copy()
        if "psi" in self.outputs:
            ref[5] = 0.0
        return ref

    def output(self) -> np.ndarray:
        """(y_m, z_m), m; or (ψ_m, z_m), rad and m, with heading outputs."""
        x = self.vehicle.state
        if self.outputs == ("y", "z"):
            return np.array([x[1] - self.origin[0], x[2] - self.origin[1]])
        return np.array([self.state[3], x[2] - self.origin[1]])

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self.vehicle.time

    @property
    def input_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The deflections about trim the fin travel allows, per input (lo, hi), rad.

        (−fin_max − trim, fin_max − trim): the vehicle clips the actual fins to ±fin_max.
        """
        fm = float(self.params.fin_max)
        t = self.fins_trim
        return ((-fm - float(t[0]), fm - float(t[0])), (-fm - float(t[1]), fm - float(t[1])))

    @property
    def output_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Set-point ranges of (y, z) or (ψ, z): z is the depth relative to the start, so it may not rise above
        the surface (z ≥ −z0, m); y and ψ are unbounded."""
        return ((-math.inf, math.inf), (0.0 - float(self.vehicle.x0[2]), math.inf))

    @property
    def applied_input(self) -> np.ndarray:
        """The deflections about trim held over the last step after the vehicle's clip, (2,) rad.

        ``u`` clipped to :attr:`input_range` (the vehicle's ``applied_input`` minus the trim, without its
        rounding: an unclipped ``u`` is returned exactly); zeros after a reset.
        """
        return self._applied.copy()

    @property
    def fins(self) -> np.ndarray:
        """Actual fin angles (δr, δs), rad."""
        return self.vehicle.fins.copy()

    def fin_extremes(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest actual fin angle applied since the reset, rad, each (2,)."""
        return self.vehicle.fin_min.copy(), self.vehicle.fin_max_seen.copy()

    def model(self) -> LinearModel:
        """(6.16) linearised at its equilibrium (what a linear design would use)."""
        return self.design.model()

    def symbolic(self) -> SymbolicModel:
        """The (6.16) model, for :func:`auvsim.nmpc_factories.make_nmpcfl`."""
        return self.design.symbolic()

    def model_rhs(self, xm: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(6.16)'s f(x) + G(x) u at a mapped state, shape (6,)."""
        return self.design.rhs(0.0, np.asarray(xm, dtype=float), np.asarray(u, dtype=float))

    def mapped_derivative(self, x_ned: np.ndarray, u: np.ndarray, h: float = 1e-5) -> np.ndarray:
        """d/dt of the mapped state along MuJoCo's dynamics at NED state ``x_ned`` and deflections ``u``.

        Central difference of :func:`map_state` along MuJoCo's Ẋ (the map's Jacobian times Ẋ), (6,).
        """
        x_ned = np.asarray(x_ned, dtype=float)
        xd = self.vehicle.xdot(x_ned, self.fins_trim + np.asarray(u, dtype=float))
        return (
            map_state(x_ned + h * xd, self.origin, self.angles, self._trim_ref)
            - map_state(x_ned - h * xd, self.origin, self.angles, self._trim_ref)
        ) / (2 * h)
