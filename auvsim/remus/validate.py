"""The MuJoCo vehicle against the reference ODE on a fixed set of open-loop manoeuvres.

Every manoeuvre starts at the origin, level, at u = √(X_prop/−X_uu) ≈ 1.544 m/s with all else zero,
with the table's parameters. The fin schedules are piecewise constant on a 0.1 s grid (the control step
the vehicle is driven with), so MuJoCo and the ODE see exactly the same inputs:

==========  =====  ==========================================================================
name        t (s)  fins
==========  =====  ==========================================================================
straight    20     neutral
turn10      60     rudder +10° held
dive5       60     stern plane +5° held
zigzag20    60     rudder ±20°, reversed when the heading passes ∓20° (switch times from the
                   reference, rounded up to the 0.1 s grid, then replayed on both)
random60    60     seeded (seed 60) random rudder and stern plane in ±10°, new values every 4 s
==========  =====  ==========================================================================

For validation the fin travel is opened to ±20° (so that zigzag20 is not clipped) and the fin rate
limit is off (the reference has no fin dynamics); both are actuator settings, not table values.

:func:`validate` returns ``{"manoeuvres": [...], "steady": {...}}``; see its docstring.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from auvsim.errors import PlantError
from auvsim.remus import reference
from auvsim.remus.current import make_current, moving_with_water
from auvsim.remus.kinematics import rotations_ned
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import STATE_NAMES, RemusVehicle

__all__ = ["CONTROL_DT", "MANOEUVRES", "Manoeuvre", "format_table", "validate"]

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
        (params, x0, t_final) → fins array of shape (n_steps, 2), rad, one row per CONTROL_DT interval.
    description : str
    """

    name: str
    t_final: float
    schedule: Callable[[RemusParams, np.ndarray, float], np.ndarray]
    description: str
    current: Mapping[str, Any] | None = None


def _n(t_final: float) -> int:
    return round(t_final / CONTROL_DT)


def _constant(dr: float, ds: float) -> Callable[[RemusParams, np.ndarray, float], np.ndarray]:
    def sched(params: RemusParams, x0: np.ndarray, t_final: float) -> np.ndarray:
        return np.tile([dr, ds], (_n(t_final), 1))

    return sched


def _random(seed: int, amp: float, hold: float) -> Callable[[RemusParams, np.ndarray, float], np.ndarray]:
    def sched(params: RemusParams, x0: np.ndarray, t_final: float) -> np.ndarray:
        rng = np.random.default_rng(seed)
        n = _n(t_final)
        per = round(hold / CONTROL_DT)
        vals = rng.uniform(-amp, amp, size=(n // per + 1, 2))
        return np.repeat(vals, per, axis=0)[:n]

    return sched


def _zigzag(amp: float, psi_sw: float) -> Callable[[RemusParams, np.ndarray, float], np.ndarray]:
    """Rudder ±amp, reversed when ψ − ψ0 passes ∓psi_sw (a positive rudder turns to port, ψ decreasing)."""

    def sched(params: RemusParams, x0: np.ndarray, t_final: float) -> np.ndarray:
        dyn = reference.Dynamics(params)
        n = _n(t_final)
        fins = np.zeros((n, 2))
        t, x, dr = 0.0, np.asarray(x0, dtype=float), amp
        psi0 = float(x0[5])
        while t < t_final - 1e-9:
            target = psi0 - psi_sw if dr > 0 else psi0 + psi_sw

            def event(_t: float, X: np.ndarray, _g: float = target) -> float:
                return X[5] - _g

            event.terminal = True  # type: ignore[attr-defined]

            sol = solve_ivp(
                lambda _t, X, _d=dr: dyn(X, (_d, 0.0)),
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
            fins[k0:k_sw, 0] = dr
            t_new = k_sw * CONTROL_DT
            if k_sw >= n:
                break
            x = solve_ivp(
                lambda _t, X, _d=dr: dyn(X, (_d, 0.0)), (t, t_new), x, method="DOP853", rtol=1e-9, atol=1e-10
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


def validation_params(params: RemusParams | None = None) -> RemusParams:
    """The table's parameters with fin travel ±20° and no rate limit (see the module docstring)."""
    p = params if params is not None else RemusParams()
    return p.replace(fin_max=max(p.fin_max, 20 * _DEG), fin_rate_max=math.inf)


def initial_state(params: RemusParams) -> np.ndarray:
    """Origin, level, u = √(X_prop/−X_uu), all else zero; shape (12,)."""
    x0 = np.zeros(12)
    x0[6] = params.trim_speed
    return x0


def _rot(X: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) from Euler columns of X (12, N)."""
    return rotations_ned(X[3], X[4], X[5])


def run_pair(
    man: Manoeuvre, params: RemusParams, physics_dt: float = 0.01, t_final: float | None = None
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
    fins = man.schedule(params, x0, T)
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
    if name == "turn10":
        sel = t >= t[-1] - 20.0
        return {
            "turning_diameter_m": _circle_diameter(X[0, sel], X[1, sel]),
            "yaw_rate_deg_s": float(np.degrees(np.mean(X[11, sel]))),
        }
    if name == "dive5":
        sel = t >= t[-1] - 10.0
        dz = (X[2, sel][-1] - X[2, sel][0]) / (t[sel][-1] - t[sel][0])
        return {"pitch_deg": float(np.degrees(np.mean(X[4, sel]))), "depth_rate_m_s": float(dz)}
    return {}


def validate(
    names: Sequence[str] | None = None,
    physics_dt: float = 0.005,
    params: RemusParams | None = None,
    t_final: float | None = None,
) -> dict:
    """Compare the MuJoCo vehicle with the reference ODE.

    Parameters
    ----------
    names : sequence of str, optional
        Manoeuvres to run (default all of :data:`MANOEUVRES`, in order).
    physics_dt : float
        MuJoCo step, s.
    params : RemusParams, optional
        Vehicle parameters (default the table); fin travel/rate are opened as in :func:`validation_params`.
    t_final : float, optional
        Shorten every manoeuvre to this many seconds (for quick tests).

    Returns
    -------
    dict
        ``{"manoeuvres": [{"name", "distance_m", "position_error_m", "attitude_error_deg",
        "speed_error_rel", "final_mujoco": {x y z phi theta psi u v w p q r},
        "final_reference": {...}}, ...], "steady": {"turn10": {"turning_diameter_m": {"mujoco", "reference"},
        "yaw_rate_deg_s": {...}}, "dive5": {"pitch_deg": {...}, "depth_rate_m_s": {...}}}}``.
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
    p = validation_params(params)
    out: dict = {"manoeuvres": [], "steady": {}}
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
