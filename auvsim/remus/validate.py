"""The MuJoCo vehicle against the reference ODE on a fixed set of open-loop manoeuvres.

Every manoeuvre starts at the origin in the straight-and-level trim of the model (:func:`reference_trim`: the
reference ODE's equilibrium, speed, roll, pitch and the trim fins δ₀), and its fins are δ₀ plus the deflection
below, so that ``straight`` stays straight, ``turn10`` is a turn and ``dive5`` a dive rather than the departure
from an un-trimmed start. The fin schedules are piecewise constant on a 0.1 s grid (the control step the vehicle
is driven with), so MuJoCo and the ODE see exactly the same inputs:

==========  =====  ==========================================================================
name        t (s)  fins (added to the trim fins δ₀)
==========  =====  ==========================================================================
straight    20     none (the trim fins)
turn10      60     rudder +10° held
dive5       60     stern plane +5° held
zigzag20    60     rudder ±20°, reversed when the heading passes ∓20° from the trim heading (switch
                   times from the reference, rounded up to the 0.1 s grid, then replayed on both)
random60    60     seeded (seed 60) random rudder and stern plane in ±10°, new values every 4 s
==========  =====  ==========================================================================

The model is Prestero's (RemusParams, the default) or Fossen's remus100 (FossenParams, ``hydrodynamics =
"fossen"``), each against its own reference ODE. For validation the fin travel is opened to ±25° (so that the
trim fins plus zigzag20's 20° are not clipped) and the fin rate limit is off (the reference has no fin
dynamics); both are actuator settings, not model values.

:func:`validate` returns ``{"manoeuvres": [...], "steady": {...}}``; see its docstring.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from auvsim.errors import PlantError
from auvsim.remus import reference
from auvsim.remus.current import make_current, moving_with_water
from auvsim.remus.fossen import FossenParams
from auvsim.remus.kinematics import rotations_ned
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import STATE_NAMES, RemusVehicle, Trim, vehicle_params

__all__ = [
    "CONTROL_DT",
    "MANOEUVRES",
    "Manoeuvre",
    "format_open_loop",
    "format_table",
    "open_loop",
    "reference_trim",
    "validate",
]

Params = RemusParams | FossenParams

CONTROL_DT = 0.1  # s, fin-schedule grid and sampling of both trajectories
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Manoeuvre:
    """An open-loop fin schedule from the standard initial state.

    Attributes
    ----------
    name : str
    t_final : float
        Duration, s.
    schedule : callable
        (params, x0, t_final, trim_fins) → fins array of shape (n_steps, 2), rad, one row per CONTROL_DT
        interval (the trim fins included).
    description : str
    """

    name: str
    t_final: float
    schedule: Callable[[Params, np.ndarray, float, np.ndarray], np.ndarray]
    description: str
    current: Mapping[str, Any] | None = None


def _n(t_final: float) -> int:
    return round(t_final / CONTROL_DT)


def _constant(dr: float, ds: float) -> Callable[[Params, np.ndarray, float, np.ndarray], np.ndarray]:
    def sched(params: Params, x0: np.ndarray, t_final: float, f0: np.ndarray) -> np.ndarray:
        return np.tile([f0[0] + dr, f0[1] + ds], (_n(t_final), 1))

    return sched


def _random(seed: int, amp: float, hold: float) -> Callable[[Params, np.ndarray, float, np.ndarray], np.ndarray]:
    def sched(params: Params, x0: np.ndarray, t_final: float, f0: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(seed)
        n = _n(t_final)
        per = round(hold / CONTROL_DT)
        vals = rng.uniform(-amp, amp, size=(n // per + 1, 2))
        return np.repeat(vals, per, axis=0)[:n] + np.asarray(f0)

    return sched


def _zigzag(amp: float, psi_sw: float) -> Callable[[Params, np.ndarray, float, np.ndarray], np.ndarray]:
    """Rudder δ₀ ± amp, reversed when ψ − ψ0 passes ∓psi_sw (a positive rudder turns to port, ψ decreasing)."""

    def sched(params: Params, x0: np.ndarray, t_final: float, f0: np.ndarray) -> np.ndarray:
        dyn = reference.dynamics(params)
        n = _n(t_final)
        fins = np.tile(np.asarray(f0, dtype=float), (n, 1))
        t, x, dr = 0.0, np.asarray(x0, dtype=float), amp
        psi0 = float(x0[5])
        while t < t_final - 1e-9:
            target = psi0 - psi_sw if dr > 0 else psi0 + psi_sw

            def event(_t: float, X: np.ndarray, _g: float = target) -> float:
                return X[5] - _g

            event.terminal = True  # type: ignore[attr-defined]

            sol = solve_ivp(
                lambda _t, X, _d=dr: dyn(X, (f0[0] + _d, f0[1])),
                (t, t_final),
                x,
                method="DOP853",
                rtol=1e-9,
                atol=1e-10,
                events=event,
            )
            t_sw = t_final if sol.t_events[0].size == 0 else float(sol.t_events[0][0])
            k_sw = min(n, math.ceil(t_sw / CONTROL_DT - 1e-9))
            k0 = round(t / CONTROL_DT)
            fins[k0:k_sw, 0] = f0[0] + dr
            t_new = k_sw * CONTROL_DT
            if k_sw >= n:
                break
            x = solve_ivp(
                lambda _t, X, _d=dr: dyn(X, (f0[0] + _d, f0[1])),
                (t, t_new),
                x,
                method="DOP853",
                rtol=1e-9,
                atol=1e-10,
            ).y[:, -1]
            t, dr = t_new, -dr
        return fins

    return sched


MANOEUVRES: dict[str, Manoeuvre] = {
    m.name: m
    for m in (
        Manoeuvre("straight", 20.0, _constant(0.0, 0.0), "fins neutral, 20 s"),
        Manoeuvre("turn10", 60.0, _constant(10 * _DEG, 0.0), "rudder +10° held, 60 s"),
        Manoeuvre("dive5", 60.0, _constant(0.0, 5 * _DEG), "stern plane +5° held, 60 s"),
        Manoeuvre("zigzag20", 60.0, _zigzag(20 * _DEG, 20 * _DEG), "20°/20° rudder zig-zag, 60 s"),
        Manoeuvre("random60", 60.0, _random(60, 10 * _DEG, 4.0), "seeded random fins ±10° every 4 s, 60 s"),
        Manoeuvre(
            "straight_current",
            20.0,
            _constant(0.0, 0.0),
            "fins neutral, 20 s, in a 0.4 m/s cross current (to the east)",
            {"current": [0.0, 0.4, 0.0]},
        ),
        Manoeuvre(
            "turn10_current",
            60.0,
            _constant(10 * _DEG, 0.0),
            "rudder +10° held, 60 s, in a 0.4 m/s cross current (to the east)",
            {"current": [0.0, 0.4, 0.0]},
        ),
        Manoeuvre(
            "random60_gmcurrent",
            60.0,
            _random(60, 10 * _DEG, 4.0),
            "random60's fins in a Gauss–Markov current: mean 0.3 m/s to the north-east, τ = 10 s, σ = 0.1 m/s, seed 13",
            {
                "current": [0.3 * math.sqrt(0.5), 0.3 * math.sqrt(0.5), 0.0],
                "current_variation": {"tau": 10.0, "sigma": 0.1, "seed": 13},
            },
        ),
    )
}


#: the validation's fin travel, rad: the trim fins (Prestero's stern plane −9.3°) plus the largest deflection
VALIDATION_FIN_MAX = 25 * _DEG


def validation_params(params: Params | None = None, hydrodynamics: str | None = None) -> Params:
    """The model's parameters with fin travel ±25° and no rate limit (see the module docstring)."""
    p, _ = vehicle_params(params, hydrodynamics)
    return p.replace(fin_max=max(p.fin_max, VALIDATION_FIN_MAX), fin_rate_max=math.inf)


@functools.lru_cache(maxsize=16)
def reference_trim(params: Params) -> Trim:
    """Straight, level flight of the reference ODE: Ẋ = 0 for (u, v, w, φ, θ, ψ, δr, δs) with ẏ = ż = 0.

    Solved on :func:`auvsim.remus.reference.dynamics` (independently of the MuJoCo plant's own
    :meth:`~auvsim.remus.vehicle.RemusVehicle.trim`), at the origin; the speed follows from the thrust.

    Raises
    ------
    PlantError
        When no trim within the fin travel is found.
    """
    from scipy.optimize import least_squares

    dyn = reference.dynamics(params)

    def state(z: np.ndarray) -> np.ndarray:
        x = np.zeros(12)
        x[3:6] = z[3:6]
        x[6:9] = z[0:3]
        return x

    def res(z: np.ndarray) -> np.ndarray:
        xd = dyn(state(z), z[6:8])
        return np.concatenate([xd[6:], xd[1:3]])

    z0 = np.zeros(8)
    z0[0] = params.trim_speed
    sol = least_squares(res, z0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    if not (np.max(np.abs(sol.fun)) < 1e-8 and np.all(np.abs(sol.x[6:8]) <= params.fin_max)):
        raise PlantError(f"reference_trim: no straight-level trim (residual {np.max(np.abs(sol.fun)):.3g})")
    return Trim(state(sol.x), sol.x[6:8])


def initial_state(params: Params) -> np.ndarray:
    """The reference's straight-and-level trim state at the origin (:func:`reference_trim`); shape (12,)."""
    return reference_trim(params).state.copy()


def _rot(X: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) from Euler columns of X (12, N)."""
    return rotations_ned(X[3], X[4], X[5])


def run_pair(
    man: Manoeuvre, params: Params, physics_dt: float = 0.01, t_final: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run one manoeuvre on MuJoCo and on the reference.

    Returns
    -------
    t : ndarray (N,)
    X_mj, X_ref : ndarray (12, N)
        States sampled every CONTROL_DT (time last).
    fins : ndarray (N-1, 2)
    """
    T = man.t_final if t_final is None else float(t_final)
    current = make_current(man.current, physics_dt)
    x0 = moving_with_water(initial_state(params), current)
    fins = man.schedule(params, x0, T, reference_trim(params).fins)
    n = fins.shape[0]
    t = np.arange(n + 1) * CONTROL_DT
    veh = RemusVehicle(params, physics_dt=physics_dt, control_dt=CONTROL_DT, rate_limit=False, x0=x0, current=current)
    Xm = np.empty((12, n + 1))
    Xm[:, 0] = veh.state
    for k in range(n):
        veh.step(fins[k], CONTROL_DT)
        Xm[:, k + 1] = veh.state
    changes = [k * CONTROL_DT for k in range(1, n) if np.any(fins[k] != fins[k - 1])]

    def fins_of_t(tt: float) -> np.ndarray:
        k = min(n - 1, max(0, math.floor(tt / CONTROL_DT + 1e-9)))
        return fins[k]

    _, Xr = reference.simulate(params, fins_of_t, t[-1], x0, t_eval=t, breakpoints=changes, current=current)
    return t, Xm, Xr, fins


def _errors(Xm: np.ndarray, Xr: np.ndarray) -> dict[str, float]:
    pos = np.linalg.norm(Xm[:3] - Xr[:3], axis=0)
    Rm, Rr = _rot(Xm), _rot(Xr)
    tr = np.einsum("kij,kij->k", Rm, Rr)  # trace(Rmᵀ Rr)
    ang = np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))
    sm = np.linalg.norm(Xm[6:9], axis=0)
    sr = np.linalg.norm(Xr[6:9], axis=0)
    dist = float(np.sum(np.linalg.norm(np.diff(Xr[:3], axis=1), axis=0)))
    return {
        "distance_m": dist,
        "position_error_m": float(np.max(pos)),
        "attitude_error_deg": float(np.max(ang)),
        "speed_error_rel": float(np.max(np.abs(sm - sr) / np.maximum(sr, 1e-9))),
    }


def _circle_diameter(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares (Kåsa) circle through the points; diameter in m."""
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    (cx2, cy2, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = cx2 / 2, cy2 / 2
    return float(2 * math.sqrt(max(c + cx * cx + cy * cy, 0.0)))


def _steady(name: str, t: np.ndarray, X: np.ndarray) -> dict[str, float]:
    """The turn's and the dive's figures over their last 20 s (turn10) or 10 s (dive5).

    turn10: Kåsa-circle diameter (m), mean yaw rate (°/s), speed loss 100 (1 − mean ‖v‖ / ‖v(0)‖) (% of the trim
    speed), mean pitch (°, ≈ 0 in a level turn) and depth rate (m/s); dive5: mean pitch (°), depth rate (m/s)
    and mean yaw rate (°/s, ≈ 0 in a straight dive).
    """
    speed = np.linalg.norm(X[6:9], axis=0)
    if name == "turn10":
        sel = t >= t[-1] - 20.0
        dz = (X[2, sel][-1] - X[2, sel][0]) / (t[sel][-1] - t[sel][0])
        return {
            "turning_diameter_m": _circle_diameter(X[0, sel], X[1, sel]),
            "yaw_rate_deg_s": float(np.degrees(np.mean(X[11, sel]))),
            "speed_loss_pct": float(100.0 * (1.0 - np.mean(speed[sel]) / speed[0])),
            "pitch_deg": float(np.degrees(np.mean(X[4, sel]))),
            "depth_rate_m_s": float(dz),
        }
    if name == "dive5":
        sel = t >= t[-1] - 10.0
        dz = (X[2, sel][-1] - X[2, sel][0]) / (t[sel][-1] - t[sel][0])
        return {
            "pitch_deg": float(np.degrees(np.mean(X[4, sel]))),
            "depth_rate_m_s": float(dz),
            "yaw_rate_deg_s": float(np.degrees(np.mean(X[11, sel]))),
        }
    return {}


#: the subsystems whose open-loop eigenvalues :func:`open_loop` reports (state names)
SUBSYSTEMS = {"sway_yaw": ("v", "r"), "heave_pitch": ("w", "q", "theta")}


def open_loop(params: Params | None = None, hydrodynamics: str | None = None) -> dict[str, Any]:
    """The trim and the open-loop eigenvalues of the MuJoCo vehicle's linearisation there.

    Parameters
    ----------
    params : RemusParams or FossenParams, optional
        The model (default: Prestero's table, or Fossen's with ``hydrodynamics="fossen"``).
    hydrodynamics : {"prestero", "fossen"}, optional

    Returns
    -------
    dict
        ``{"hydrodynamics", "trim": {"u" m/s, "phi", "theta", "delta_r", "delta_s" (°)}, "eigenvalues":
        {"sway_yaw": [...], "heave_pitch": [...], "all": [...]}}`` with eigenvalues (1/s) as [real, imaginary] pairs,
        sorted by real part (largest first): of the sub-matrices of ∂Ẋ/∂X on :data:`SUBSYSTEMS`' states and of the
        full 12-state matrix.
    """
    p, hyd = vehicle_params(params, hydrodynamics)
    veh = RemusVehicle(p, rate_limit=False)
    tr = veh.trim()
    A, _ = veh.jacobians(tr)

    def eig(states: Sequence[str]) -> list[list[float]]:
        i = [STATE_NAMES.index(s) for s in states]
        ev = np.linalg.eigvals(A[np.ix_(i, i)])
        return [[float(z.real), float(z.imag)] for z in sorted(ev, key=lambda z: (-z.real, -z.imag))]

    x, f = tr.state, tr.fins
    return {
        "hydrodynamics": hyd,
        "trim": {
            "u": float(x[6]),
            "phi": math.degrees(x[3]),
            "theta": math.degrees(x[4]),
            "delta_r": math.degrees(f[0]),
            "delta_s": math.degrees(f[1]),
        },
        "eigenvalues": {**{k: eig(v) for k, v in SUBSYSTEMS.items()}, "all": eig(STATE_NAMES)},
    }


def validate(
    names: Sequence[str] | None = None,
    physics_dt: float = 0.005,
    params: Params | None = None,
    t_final: float | None = None,
    hydrodynamics: str | None = None,
) -> dict:
    """Compare the MuJoCo vehicle with the reference ODE.

    Parameters
    ----------
    names : sequence of str, optional
        Manoeuvres to run (default all of :data:`MANOEUVRES`, in order).
    physics_dt : float
        MuJoCo step, s.
    params : RemusParams or FossenParams, optional
        Vehicle parameters (default the table, or Fossen's with ``hydrodynamics="fossen"``); fin travel/rate are
        opened as in :func:`validation_params`.
    t_final : float, optional
        Shorten every manoeuvre to this many seconds (for quick tests).
    hydrodynamics : {"prestero", "fossen"}, optional
        The model (default: from the type of ``params``, Prestero's for None).

    Returns
    -------
    dict
        ``{"manoeuvres": [{"name", "distance_m", "position_error_m", "attitude_error_deg",
        "speed_error_rel", "final_mujoco": {x y z phi theta psi u v w p q r},
        "final_reference": {...}}, ...], "steady": {"turn10": {"turning_diameter_m": {"mujoco", "reference"},
        "yaw_rate_deg_s", "speed_loss_pct", "pitch_deg", "depth_rate_m_s": {...}}, "dive5": {"pitch_deg",
        "depth_rate_m_s", "yaw_rate_deg_s": {...}}}, "hydrodynamics", "trim": {"state", "fins"}}`` (:func:`_steady`;
        the trim is the reference's, :func:`reference_trim`).
        Errors are maxima over the run (sampled every 0.1 s): position in m, attitude as the rotation angle
        between the two attitudes in degrees, speed as |‖v_mj‖ − ‖v_ref‖| / ‖v_ref‖. Final states are NED m,
        rad, body m/s and rad/s.

    Raises
    ------
    PlantError
        For an unknown manoeuvre name (lists the valid ones).
    """
    sel = list(MANOEUVRES) if names is None else list(names)
    bad = [n for n in sel if n not in MANOEUVRES]
    if bad:
        raise PlantError(f"unknown manoeuvre(s) {bad}; valid: {', '.join(MANOEUVRES)}")
    p = validation_params(params, hydrodynamics)
    tr = reference_trim(p)
    out: dict = {
        "manoeuvres": [],
        "steady": {},
        "hydrodynamics": p.hydrodynamics if isinstance(p, FossenParams) else "prestero",
        "trim": {"state": [float(c) for c in tr.state], "fins": [float(c) for c in tr.fins]},
    }
    for name in sel:
        man = MANOEUVRES[name]
        t, Xm, Xr, _ = run_pair(man, p, physics_dt, t_final)
        entry = {
            "name": name,
            **_errors(Xm, Xr),
            "final_mujoco": {k: float(v) for k, v in zip(STATE_NAMES, Xm[:, -1], strict=True)},
            "final_reference": {k: float(v) for k, v in zip(STATE_NAMES, Xr[:, -1], strict=True)},
        }
        out["manoeuvres"].append(entry)
        sm, sr = _steady(name, t, Xm), _steady(name, t, Xr)
        if sm:
            out["steady"][name] = {k: {"mujoco": sm[k], "reference": sr[k]} for k in sm}
    return out


def format_open_loop(ol: dict) -> str:
    """Plain text of :func:`open_loop`'s result: the trim and the subsystems' eigenvalues."""
    t = ol["trim"]

    def fmt(z: Sequence[float]) -> str:
        return f"{z[0]:+.4g}" if z[1] == 0 else f"{z[0]:+.4g}{z[1]:+.4g}j"

    lines = [
        f"open loop ({ol['hydrodynamics']}): trim u = {t['u']:.4f} m/s, phi = {t['phi']:.3f}°, "
        f"theta = {t['theta']:.3f}°, delta_r = {t['delta_r']:.3f}°, delta_s = {t['delta_s']:.3f}°"
    ]
    for k, states in SUBSYSTEMS.items():
        ev = ", ".join(fmt(z) for z in ol["eigenvalues"][k])
        lines.append(f"  eigenvalues {k} ({', '.join(states)}): {ev} 1/s")
    return "\n".join(lines)


def format_table(result: dict) -> str:
    """A plain-text table of :func:`validate`'s result."""
    from auvsim.tables import text_table

    rows = [
        [
            e["name"],
            f"{e['distance_m']:.2f}",
            f"{e['position_error_m']:.4f}",
            f"{100 * e['position_error_m'] / max(e['distance_m'], 1e-9):.3f}",
            f"{e['attitude_error_deg']:.4f}",
            f"{100 * e['speed_error_rel']:.3f}",
        ]
        for e in result["manoeuvres"]
    ]
    lines = [text_table(["manoeuvre", "dist m", "pos err m", "pos %", "att err °", "speed %"], rows)]
    for name, vals in result.get("steady", {}).items():
        for k, v in vals.items():
            lines.append(f"{name}: {k} mujoco {v['mujoco']:.4g}, reference {v['reference']:.4g}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    res = validate(physics_dt=float(sys.argv[1]) if len(sys.argv) > 1 else 0.01)
    print(format_table(res))
    print(json.dumps(res, indent=1)[:2000])
