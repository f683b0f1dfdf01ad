"""Waypoint path following: line-of-sight (LOS) and integral LOS (ILOS) guidance.

The path is a list of NED waypoints p_0 … p_W−1 ([x, y] north/east in m, or [x, y, z] with a depth per
waypoint), flown as W − 1 straight legs. On leg k (from p_k to p_k+1, length L_k, path-tangential angle
π_k = atan2(y_k+1 − y_k, x_k+1 − x_k)) the vehicle at (x, y) has (Fossen, Handbook of Marine Craft
Hydrodynamics and Motion Control, 2nd ed., 2021, ch. 12)::

    along-track   s = (x − x_k) cos π_k + (y − y_k) sin π_k
    cross-track   e = −(x − x_k) sin π_k + (y − y_k) cos π_k      (e > 0: starboard of the leg)

and the guidance laws give a course set-point (Δ > 0 the look-ahead distance, m)::

    LOS    χ_d = π_k − atan(e / Δ)
    ILOS   χ_d = π_k − atan((e + κ y_int) / Δ),   ẏ_int = Δ e / (Δ² + (e + κ y_int)²)

(ILOS: Børhaug, Pavlov and Pettersen's integral LOS as in Fossen's eqs. for ILOS, κ > 0 the integral gain in
m/s, y_int in s; the denominator makes ẏ_int small when the error is large, so the integral does not wind up
during the approach to a leg or after a switch.) The integral is reset to 0 at every leg switch (the crab
angle the next leg needs differs: a return leg needs the opposite one) and integrated by forward Euler over
the control interval.

Heading. The vehicle's controller tracks a heading ψ; LOS gives a course. The heading set-point *is* the
LOS angle, ψ_d = χ_d: in still water, with no sideslip, course and heading agree; under a current the
course differs from the heading by the crab angle, which plain LOS leaves as a steady cross-track offset
(e_ss = Δ tan(asin(V_c/U)) for a cross current V_c at speed U through the water) and ILOS absorbs in
κ y_int (e → 0). χ_d is an angle in (−π, π]; the vehicle's heading output is continuous (unwrapped, it
counts turns), so the set-point handed to the controller is ψ_d = ψ + wrap(χ_d − ψ) with ψ the measured
heading: the heading error the controller sees, ψ_d − ψ, is the shortest turn, in (−π, π], and never jumps
by 2π when the course passes ±π (the lawnmower's 180° turns).

Turn rate. A leg switch makes χ_d jump (by 90° at a lawnmower's corner); a linear MPC asked for a 90° step
saturates its rudder. With ``turn_rate`` ρ (rad/s) the set-point moves toward χ_d at most ρ per second,
ψ_d,i = ψ_d,i−1 + clip(wrap(χ_d − ψ_d,i−1), −ρΔt, ρΔt), starting from the measured heading (a rate-limited
reference, what Fossen's reference models do to a LOS set-point); it is continuous by construction. Without
it ψ_d = ψ + wrap(χ_d − ψ) as above.

Leg switching. Leg k is left for leg k + 1 when the vehicle is inside the circle of acceptance around p_k+1
(|p − p_k+1| ≤ R) *or* its along-track position has passed the leg's end (s ≥ L_k), so a vehicle that
passes a waypoint wide of the circle does not turn back for it. The last waypoint counts as reached only
inside the circle of acceptance: that sample's time is the completion time. After it the guidance keeps
flying the last leg's extension (the LOS law on the last leg).

Depth. With 3-D waypoints the depth set-point is interpolated along each leg, z_d = z_k + (z_k+1 − z_k)
clip(s/L_k, 0, 1); with 2-D waypoints the depth set-point stays the scenario's own (``simulation.r`` or
``simulation.setpoint``, e.g. a staircase down to the survey depth).

Position. The guidance reads the vehicle's horizontal position through :func:`position_reader` — one small
function: today it reads the plant's true NED (x, y) (the REMUS plants' state; a controller's outputs need
not include x, y); a measured position (an acoustic fix) replaces that one function.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from auvsim.errors import AuvsimError
from auvsim.trajectory import path_metrics  # the metric of the record Guidance.log writes

__all__ = [
    "LAWS",
    "PATH_ROWS",
    "Guidance",
    "path_metrics",
    "position_reader",
    "wrap_angle",
]

#: guidance laws
LAWS = ("los", "ilos")
#: rows of the per-sample guidance log (Trajectory.path, shape (7, K))
PATH_ROWS = (
    "cross_track [m]",
    "progress",
    "leg",
    "los_x [m]",
    "los_y [m]",
    "los_course [rad]",
    "y_int [s]",
)


def wrap_angle(a: float) -> float:
    """``a`` wrapped to (−π, π], rad."""
    return math.atan2(math.sin(a), math.cos(a))


def position_reader(plant: Any) -> Callable[[], tuple[float, float]]:
    """A function returning the vehicle's horizontal NED position (x, y), m.

    The one place the guidance takes its position from: the plant's true NED state (``plant.ned_state``
    when it has one — the (6.16)-mapped vehicle — else ``plant.state``), at the entries named ``x`` and ``y``
    in its state names. A measured position (sensors) would be read here instead.

    Raises
    ------
    AuvsimError
        The plant's state has no x and y.
    """
    names = [str(n).split("[")[0].strip() for n in getattr(plant, "state_names", ())]
    if hasattr(plant, "ned_state"):
        from auvsim.remus.vehicle import STATE_NAMES

        names = list(STATE_NAMES)

        def state() -> np.ndarray:
            return np.asarray(plant.ned_state)
    else:

        def state() -> np.ndarray:
            return np.asarray(plant.state)

    if "x" not in names or "y" not in names:
        raise AuvsimError(
            f"guidance needs the vehicle's horizontal position (states x and y); "
            f"{getattr(plant, 'name', type(plant).__name__)} has states {names}"
        )
    ix, iy = names.index("x"), names.index("y")

    def read() -> tuple[float, float]:
        s = state()
        return float(s[ix]), float(s[iy])

    return read


class Guidance:
    """LOS/ILOS waypoint guidance as a set-point source of the closed loop (:func:`auvsim.runner.run`).

    At each control sample the runner calls :meth:`reference` with the measured outputs and the plant;
    it returns the base schedule's set-point with the heading entry (and, for 3-D waypoints, the depth
    entry) replaced by the guidance's, which is what the controller gets and what the trajectory records
    as ``r``.

    Parameters
    ----------
    waypoints : array_like, shape (W, 2) or (W, 3)
        NED waypoints [x, y] or [x, y, z], m; W ≥ 2.
    lookahead : float
        Look-ahead distance Δ, m (> 0).
    acceptance_radius : float
        Radius R of the circle of acceptance, m (> 0).
    base : callable t -> ndarray (q,)
        The scenario's set-point schedule (every other output's set-point).
    psi_index : int
        Index of the heading ψ among the measured outputs (continuous, rad).
    z_index : int, optional
        Index of the depth among the outputs (needed for 3-D waypoints).
    law : {"los", "ilos"}
    kappa : float
        ILOS integral gain κ, m/s (> 0 for ``"ilos"``, unused by ``"los"``).
    position : callable, optional
        () -> (x, y), m; default :func:`position_reader` of the plant at the first sample.
    turn_rate : float, optional
        Largest rate of change of the heading set-point, rad/s (> 0); None: none.
    """

    row_names = PATH_ROWS

    def __init__(
        self,
        waypoints: Sequence[Sequence[float]] | np.ndarray,
        *,
        lookahead: float,
        acceptance_radius: float,
        base: Callable[[float], np.ndarray],
        psi_index: int,
        z_index: int | None = None,
        law: str = "ilos",
        kappa: float = 0.0,
        position: Callable[[], tuple[float, float]] | None = None,
        turn_rate: float | None = None,
    ) -> None:
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[0] < 2 or wp.shape[1] not in (2, 3) or not np.all(np.isfinite(wp)):
            raise AuvsimError(f"guidance: waypoints must be ≥ 2 finite [x, y] or [x, y, z] rows, got {wp.tolist()}")
        if law not in LAWS:
            raise AuvsimError(f"guidance: law must be one of {LAWS}, got {law!r}")
        if not (lookahead > 0 and math.isfinite(lookahead)):
            raise AuvsimError(f"guidance: lookahead must be > 0, got {lookahead!r}")
        if not (acceptance_radius > 0 and math.isfinite(acceptance_radius)):
            raise AuvsimError(f"guidance: acceptance_radius must be > 0, got {acceptance_radius!r}")
        if turn_rate is not None and not (turn_rate > 0 and math.isfinite(turn_rate)):
            raise AuvsimError(f"guidance: turn_rate must be > 0, got {turn_rate!r}")
        self.turn_rate = None if turn_rate is None else float(turn_rate)
        if law == "ilos" and not (kappa > 0 and math.isfinite(kappa)):
            raise AuvsimError(f"guidance: ILOS needs kappa > 0, got {kappa!r}")
        d = np.diff(wp[:, :2], axis=0)
        self.lengths = np.hypot(d[:, 0], d[:, 1])
        if np.any(self.lengths <= acceptance_radius):
            i = int(np.argmax(self.lengths <= acceptance_radius))
            raise AuvsimError(
                f"guidance: waypoints {i} and {i + 1} are {self.lengths[i]:.4g} m apart, not more than the "
                f"acceptance radius {acceptance_radius:g} m"
            )
        if wp.shape[1] == 3 and z_index is None:
            raise AuvsimError("guidance: 3-D waypoints need the depth z among the outputs")
        self.waypoints = wp
        self.angles = np.arctan2(d[:, 1], d[:, 0])
        self.total_length = float(self.lengths.sum())
        self.lookahead = float(lookahead)
        self.acceptance_radius = float(acceptance_radius)
        self.law = law
        self.kappa = float(kappa) if law == "ilos" else 0.0
        self.base = base
        self.psi_index = int(psi_index)
        self.z_index = None if wp.shape[1] == 2 else z_index
        self._position = position
        self.reset()

    @property
    def n_legs(self) -> int:
        """W − 1."""
        return int(self.lengths.size)

    def reset(self) -> None:
        """Back to the first leg, integral 0, empty log."""
        self.leg = 0
        self.y_int = 0.0
        self._y_int_rate = 0.0
        self._t_prev: float | None = None
        self._psi_d: float | None = None
        self._log: list[tuple[float, ...]] = []
        self.completion_time: float | None = None

    # --------------------------------------------------------------------------------------- geometry
    def leg_coordinates(self, k: int, x: float, y: float) -> tuple[float, float]:
        """(s, e): along-track and cross-track position on leg k, m."""
        x0, y0 = self.waypoints[k, 0], self.waypoints[k, 1]
        c, s = math.cos(self.angles[k]), math.sin(self.angles[k])
        dx, dy = x - x0, y - y0
        return dx * c + dy * s, -dx * s + dy * c

    def _switch(self, x: float, y: float, t: float) -> None:
        """Advance ``leg`` past every waypoint reached (radius, or along-track past an intermediate leg's end)."""
        while self.leg < self.n_legs:
            k = self.leg
            end = self.waypoints[k + 1]
            inside = math.hypot(x - end[0], y - end[1]) <= self.acceptance_radius
            s, _ = self.leg_coordinates(k, x, y)
            passed = s >= self.lengths[k] and k < self.n_legs - 1
            if not (inside or passed):
                return
            self.leg += 1
            self.y_int = 0.0
            if self.leg == self.n_legs:
                self.completion_time = float(t)

    # ------------------------------------------------------------------------------------ the law
    def course(self, k: int, e: float) -> float:
        """χ_d on leg k at cross-track error e (the current integral), rad, in (−π, π]."""
        return wrap_angle(self.angles[k] - math.atan((e + self.kappa * self.y_int) / self.lookahead))

    def reference(self, t: float, y: np.ndarray, plant: Any) -> np.ndarray:
        """The set-point for the sample at ``t``: the base schedule's, with ψ_d (and z_d) from the guidance.

        Parameters
        ----------
        t : float
            s.
        y : ndarray, shape (q,)
            The measured outputs (the heading at ``psi_index``, continuous, rad).
        plant : Plant
            Read for the position on the first call (:func:`position_reader`).

        Returns
        -------
        ndarray, shape (q,)
        """
        if self._position is None:
            self._position = position_reader(plant)
        x, yy = self._position()
        h = 0.0 if self._t_prev is None else t - self._t_prev
        if self.law == "ilos":
            # the integral over the interval since the last sample, with that sample's leg and error
            self.y_int += h * self._y_int_rate
        self._t_prev = float(t)
        self._switch(x, yy, t)
        k = min(self.leg, self.n_legs - 1)
        s, e = self.leg_coordinates(k, x, yy)
        chi = self.course(k, e)
        a = self.kappa * self.y_int
        self._y_int_rate = self.lookahead * e / (self.lookahead**2 + (e + a) ** 2) if self.law == "ilos" else 0.0
        r = np.array(self.base(t), dtype=float)
        psi = float(y[self.psi_index])
        if self.turn_rate is None:
            psi_d = psi + wrap_angle(chi - psi)
        else:
            prev = psi if self._psi_d is None else self._psi_d
            step = self.turn_rate * h
            psi_d = prev + min(max(wrap_angle(chi - prev), -step), step)
        self._psi_d = psi_d
        r[self.psi_index] = psi_d
        frac = min(max(s / self.lengths[k], 0.0), 1.0)
        if self.z_index is not None:
            z0, z1 = self.waypoints[k, 2], self.waypoints[k + 1, 2]
            r[self.z_index] = z0 + (z1 - z0) * frac
        done = float(self.lengths[:k].sum()) + frac * float(self.lengths[k])
        progress = 1.0 if self.leg == self.n_legs else done / self.total_length
        # the look-ahead point: Δ ahead of the vehicle's projection on the leg
        c, sn = math.cos(self.angles[k]), math.sin(self.angles[k])
        w = self.waypoints[k]
        px, py = w[0] + (s + self.lookahead) * c, w[1] + (s + self.lookahead) * sn
        self._log.append((e, progress, float(self.leg), px, py, chi, self.y_int))
        return r

    # ------------------------------------------------------------------------------------ records
    def log(self, k: int) -> np.ndarray:
        """The first ``k`` samples' guidance record, shape (len(PATH_ROWS), k) (rows :data:`PATH_ROWS`)."""
        rows = np.array(self._log[:k], dtype=float).reshape(-1, len(PATH_ROWS))
        return rows.T.copy()

    def describe(self) -> dict:
        """What the trajectory's ``meta["guidance"]`` keeps (JSON): the path and the law's parameters."""
        return {
            "law": self.law,
            "lookahead": self.lookahead,
            "kappa": self.kappa if self.law == "ilos" else None,
            "acceptance_radius": self.acceptance_radius,
            "turn_rate": self.turn_rate,
            "waypoints": self.waypoints.tolist(),
            "legs": self.n_legs,
            "length": self.total_length,
        }
