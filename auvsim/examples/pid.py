"""A decentralised PID controller: output i is driven by input ``pairing[i]``.

u_j(t_i) = u0_j + Kp·e_i + Ki·∫e_i dt − Kd·dy_i/dt (derivative on the measurement, filtered with time
constant ``Tf``; the integrator stops while the input sits on a limit: conditional integration, no
wind-up), clipped to the ``[constraints]`` u and u̇ limits. Used by ``scenarios/extruder_python_pid.toml``::

    [controller]
    type = "python"
    factory = "auvsim.examples.pid:make"
    options = { Kp = [2.0, -100.0], Ki = [0.5, -10.0], Kd = [0.0, 0.0] }
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.base import Measurement, Move

__all__ = ["PID", "make"]


def _vec(name: str, v: float | Sequence[float], n: int) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} needs 1 or {n} finite values (one per loop), got {np.asarray(v).tolist()}")
    return a


class PID:
    """Decentralised PID on q loops.

    Parameters
    ----------
    Kp, Ki, Kd : ndarray, shape (q,)
        Gains per loop (input units per output unit; Ki per s, Kd in s).
    dt : float
        Sampling interval, s.
    pairing : sequence of int, shape (q,)
        Input index driven by each output's loop.
    r_inputs : int
        Number of plant inputs r (inputs no loop drives stay at u0).
    Tf : float
        Derivative filter time constant, s.
    limits : dict, optional
        ``u_min``, ``u_max``, ``udot_min``, ``udot_max`` lists (None entries: no limit).
    """

    def __init__(
        self,
        Kp: np.ndarray,
        Ki: np.ndarray,
        Kd: np.ndarray,
        dt: float,
        pairing: Sequence[int],
        r_inputs: int,
        Tf: float = 1.0,
        limits: dict | None = None,
    ) -> None:
        self.Kp, self.Ki, self.Kd = Kp, Ki, Kd
        self.dt = float(dt)
        self.pairing = np.asarray(pairing, dtype=int)
        self.r = int(r_inputs)
        self.Tf = float(Tf)
        lim = limits or {}

        def bound(key: str, default: float) -> np.ndarray:
            v = lim.get(key)
            if v is None:
                return np.full(self.r, default)
            return np.array([default if x is None else float(x) for x in v])

        self.u_lo, self.u_hi = bound("u_min", -np.inf), bound("u_max", np.inf)
        self.du_lo, self.du_hi = bound("udot_min", -np.inf), bound("udot_max", np.inf)

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start at rest: integrators at 0, the derivative filter at y0."""
        self.u0 = np.asarray(u0, dtype=float).copy()
        self.integral = np.zeros(len(self.Kp))
        self.y_filt = np.asarray(y0, dtype=float).copy()
        self.dy = np.zeros(len(self.Kp))

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: returns the input u(t_i) (shape (r,)) for the next interval."""
        e = r - meas.y
        a = self.dt / (self.Tf + self.dt)  # first-order filter of y for the derivative
        y_new = self.y_filt + a * (meas.y - self.y_filt)
        self.dy = (y_new - self.y_filt) / self.dt
        self.y_filt = y_new
        u = self.u0.copy()
        trial = self.integral + e * self.dt
        u[self.pairing] += self.Kp * e + self.Ki * trial - self.Kd * self.dy
        lo = np.maximum(self.u_lo, meas.u_prev + self.dt * self.du_lo)
        hi = np.minimum(self.u_hi, meas.u_prev + self.dt * self.du_hi)
        u_sat = np.minimum(np.maximum(u, lo), hi)
        free = u_sat[self.pairing] == u[self.pairing]  # integrate only where the input is not limited
        self.integral = np.where(free, trial, self.integral)
        status = "unconstrained" if np.all(free) else "saturated"
        return Move(u=u_sat, status=status, info={"integral": self.integral.copy()})


def make(
    model=None,
    *,
    dt: float,
    limits: dict | None = None,
    Kp: float | Sequence[float] = 1.0,
    Ki: float | Sequence[float] = 0.0,
    Kd: float | Sequence[float] = 0.0,
    pairing: Sequence[int] | None = None,
    Tf: float = 1.0,
) -> PID:
    """The factory a scenario names (``factory = "auvsim.examples.pid:make"``).

    Parameters
    ----------
    model : LinearModel or None
        The plant's design model; only its sizes are used (q loops, r inputs; q = r without one).
    dt : float
        ``[simulation] dt``, s (given by the build).
    limits : dict, optional
        The scenario's ``[constraints]`` limits (given by the build).
    Kp, Ki, Kd : float or list
        Per-loop gains (the ``[controller.options]``).
    pairing : list of int, optional
        Input of each loop (default: loop i drives input i).
    Tf : float
        Derivative filter time constant, s.
    """
    q = model.q if model is not None else len(np.atleast_1d(Kp))
    r = model.r if model is not None else q
    pairing = list(range(q)) if pairing is None else list(pairing)
    if len(pairing) != q or any(not 0 <= j < r for j in pairing):
        raise ValueError(f"pairing needs {q} input indices in 0…{r - 1}, got {pairing}")
    return PID(_vec("Kp", Kp, q), _vec("Ki", Ki, q), _vec("Kd", Kd, q), dt, pairing, r, Tf=Tf, limits=limits)
