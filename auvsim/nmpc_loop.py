"""A tiny closed loop for the chapter 5 NMPC controllers (until ``auvsim.runner`` takes over).

Per sample t_i: measure y (plus any output disturbance), give the controller
Measurement(t, y, u_prev, x) with the full plant state, apply its u (or integrate its u̇),
add any input disturbance, and hold the result for dt.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controllers.base import Measurement

__all__ = ["simulate"]

Disturbance = Callable[[float], tuple[np.ndarray | float | None, np.ndarray | float | None]]


def simulate(
    plant,
    controller,
    r_of_t: Callable[[float], np.ndarray] | np.ndarray,
    duration: float,
    dt: float,
    disturbance: Disturbance | None = None,
) -> dict[str, np.ndarray]:
    """Run ``controller`` on ``plant`` for ``duration`` s at a sampling interval ``dt`` s.

    Parameters
    ----------
    plant : auvsim.plants.base.Plant
        Needs ``reset()``, ``step(u, dt)``, ``state`` and ``u0``.
    controller : controllers.base.Controller
    r_of_t : callable t -> (q,) or array_like (q,)
        Set-point.
    duration, dt : float
        Run length and sampling interval, s.
    disturbance : callable t -> (d_u, d_y), optional
        Input disturbance added to u (r,) and output disturbance added to the measured y (q,);
        either may be None.

    Returns
    -------
    dict
        ``t`` (K,), ``y`` (q, K) true outputs, ``y_meas`` (q, K), ``u`` (r, K) controller inputs
        (before the input disturbance), ``x`` (n, K), ``r`` (q, K), ``solve_time`` (K,) s,
        ``violation`` (K,) and ``moves`` (list of Move). Time is the last axis.
    """
    K = round(duration / dt)
    y = np.asarray(plant.reset(), dtype=float).reshape(-1)
    u = np.asarray(plant.u0, dtype=float).reshape(-1).copy()
    controller.reset(y, u)
    if callable(r_of_t):
        rfun = r_of_t
    else:
        r_const = np.asarray(r_of_t, dtype=float)

        def rfun(t: float) -> np.ndarray:
            return r_const

    out = {k: [] for k in ("t", "y", "y_meas", "u", "x", "r", "solve_time", "violation")}
    moves = []
    for i in range(K):
        t = i * dt
        du, dy = disturbance(t) if disturbance is not None else (None, None)
        ym = y + (0.0 if dy is None else np.asarray(dy, dtype=float))
        r = np.asarray(rfun(t), dtype=float).reshape(-1)
        mv = controller.step(Measurement(t, ym, u.copy(), plant.state), r)
        u = np.asarray(mv.u, dtype=float).reshape(-1) if mv.u is not None else u + dt * np.asarray(mv.udot)
        for k, v in (
            ("t", t),
            ("y", y),
            ("y_meas", ym),
            ("u", u),
            ("x", plant.state),
            ("r", r),
            ("solve_time", mv.solve_time),
            ("violation", mv.info.get("violation", 0.0)),
        ):
            out[k].append(v)
        moves.append(mv)
        y = np.asarray(plant.step(u + (0.0 if du is None else np.asarray(du, dtype=float)), dt), dtype=float)
    res = {k: (np.asarray(v).T if np.ndim(v[0]) else np.asarray(v)) for k, v in out.items()}
    res["moves"] = moves  # type: ignore[assignment]
    return res
