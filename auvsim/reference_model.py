"""Set-point reference models: a scheduled set-point smoothed into a trajectory the vehicle can fly.

A step in a set-point asks for an instant change no vehicle can make. The controller then answers each step
with a burst of fin motion, and a staircase of steps turns the bursts into a forced oscillation at the step
period. A reference model (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.,
2021, ch. 12, "reference models for guidance") turns the scheduled set-point r(t) into a smooth desired
trajectory x_d(t). On each channel it uses the third-order low-pass filter with a saturated velocity:

    ẋ_d = sat(v_d),   v̇_d = a_d,
    ȧ_d = ω³ (r − x_d) − (2ζ + 1) ω² v_d − (2ζ + 1) ω a_d,

with sat(v) = clip(v, −v_max, v_max). Without saturation this is the filter x_d/r = ω³ / ((s + ω)(s² + 2ζωs
+ ω²)): unit DC gain, no overshoot for ζ ≥ 1, continuous x_d, ẋ_d and ẍ_d. With saturation a large change is
flown at the constant rate v_max (a dive at a chosen descent rate) and joined smoothly at both ends.

The controller receives x_d as its set-point, and the trajectory records x_d as ``r``: the recorded
set-point is what the controller got.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from auvsim.errors import AuvsimError
from auvsim.schedule import Schedule

__all__ = ["ChannelModel", "ReferenceModel"]

#: longest integration substep, s (RK4 on a filter whose fastest pole is ω ≤ a few rad/s: ω·h ≤ 0.05)
MAX_SUBSTEP = 0.01


@dataclass(frozen=True)
class ChannelModel:
    """The reference model of one output channel.

    Attributes
    ----------
    omega : float
        Natural frequency ω, rad/s (> 0).
    zeta : float
        Relative damping ζ (> 0; 1 is critically damped).
    rate_max : float or None
        v_max, the largest |ẋ_d| in the channel's unit per second; None for no limit.
    start : float or None
        x_d(0), in the channel's unit; None starts at the set-point at t = 0 (no transient at the start).
    """

    omega: float
    zeta: float = 1.0
    rate_max: float | None = None
    start: float | None = None

    def __post_init__(self) -> None:
        for name in ("omega", "zeta"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise AuvsimError(f"reference model: {name} must be finite and > 0, got {v!r}")
        if self.rate_max is not None and not (np.isfinite(self.rate_max) and self.rate_max > 0):
            raise AuvsimError(f"reference model: rate_max must be finite and > 0, got {self.rate_max!r}")
        if self.start is not None and not np.isfinite(self.start):
            raise AuvsimError(f"reference model: start must be finite, got {self.start!r}")


class ReferenceModel:
    """A set-point source: ``schedule(t)`` on the channels without a model, x_d(t) on the others.

    Parameters
    ----------
    schedule : callable
        The scheduled set-point ``schedule(t) -> ndarray (q,)`` (a :class:`~auvsim.schedule.Schedule`).
        Its ``times`` and ``values`` attributes, when it has them, are exposed unchanged.
    channels : mapping of int to ChannelModel
        Output index → its reference model.

    Notes
    -----
    The filter state is integrated forward from the last call by classical Runge–Kutta in substeps of at
    most :data:`MAX_SUBSTEP`, with the scheduled set-point sampled at the start of each substep. A call at an
    earlier time than the last one restarts the filter from t = 0. The output is therefore a deterministic
    function of the call times. The runner calls it once per sample, in order.
    """

    def __init__(self, schedule, channels: Mapping[int, ChannelModel]) -> None:
        self.schedule = schedule
        self.channels = dict(channels)
        if not self.channels:
            raise AuvsimError("reference model: no channel given")
        self._idx = np.array(sorted(self.channels), dtype=int)
        models = [self.channels[i] for i in self._idx]
        w = np.array([m.omega for m in models])
        z = np.array([m.zeta for m in models])
        self._c0, self._c1, self._c2 = w**3, (2 * z + 1) * w**2, (2 * z + 1) * w
        self._vmax = np.array([np.inf if m.rate_max is None else m.rate_max for m in models])
        self._start = [m.start for m in models]
        self._t: float | None = None
        self._x = np.zeros((3, self._idx.size))
        times, values = getattr(schedule, "times", None), getattr(schedule, "values", None)
        self._table: tuple[list[float], list[list[float]]] | None = None
        if isinstance(schedule, Schedule) and times is not None and values is not None:
            rows = np.atleast_2d(np.asarray(values, dtype=float))[:, self._idx]
            self._table = ([float(v) for v in np.asarray(times, dtype=float).reshape(-1)], rows.tolist())

    @property
    def times(self):
        """The schedule's switching times (its ``times``)."""
        return self.schedule.times

    @property
    def values(self):
        """The schedule's values, shape (S, q) (its ``values``): the set-points before smoothing."""
        return self.schedule.values

    def _restart(self) -> None:
        r0 = np.asarray(self.schedule(0.0), dtype=float)[self._idx]
        self._x = np.zeros((3, self._idx.size))
        self._x[0] = [r0[j] if s is None else s for j, s in enumerate(self._start)]
        self._t = 0.0

    def _raw(self, t: float) -> list[float]:
        """The scheduled set-point of the filtered channels at t (a :class:`~auvsim.schedule.Schedule` is read by
        bisection on its times, with its own rule: the entry from its time − 1e-12 on)."""
        if self._table is None:
            return [float(v) for v in np.asarray(self.schedule(t), dtype=float)[self._idx]]
        times, rows = self._table
        return rows[max(bisect.bisect_right(times, t + 1e-12) - 1, 0)]

    def state(self) -> np.ndarray:
        """(x_d, v_d, a_d) of the filtered channels at the last call, shape (3, n_channels)."""
        return self._x.copy()

    def __call__(self, t: float) -> np.ndarray:
        """The set-point at t ≥ 0, shape (q,)."""
        if self._t is None or t < self._t - 1e-12:
            self._restart()
        assert self._t is not None
        # RK4 in plain floats, channel by channel: the same operations in the same order as the vector form
        # (bit for bit), at a tenth of its cost on the one or two channels a scenario smooths
        end = self._t
        for j in range(self._idx.size):
            x0, x1, x2 = (float(v) for v in self._x[:, j])
            c0, c1, c2, vm = float(self._c0[j]), float(self._c1[j]), float(self._c2[j]), float(self._vmax[j])
            tj = self._t
            while tj < t - 1e-12:
                h = min(MAX_SUBSTEP, t - tj)
                r = self._raw(tj)[j]
                hh = 0.5 * h
                a1, b1, c_1 = min(max(x1, -vm), vm), x2, c0 * (r - x0) - c1 * x1 - c2 * x2
                y0, y1, y2 = x0 + hh * a1, x1 + hh * b1, x2 + hh * c_1
                a2, b2, c_2 = min(max(y1, -vm), vm), y2, c0 * (r - y0) - c1 * y1 - c2 * y2
                y0, y1, y2 = x0 + hh * a2, x1 + hh * b2, x2 + hh * c_2
                a3, b3, c_3 = min(max(y1, -vm), vm), y2, c0 * (r - y0) - c1 * y1 - c2 * y2
                y0, y1, y2 = x0 + h * a3, x1 + h * b3, x2 + h * c_3
                a4, b4, c_4 = min(max(y1, -vm), vm), y2, c0 * (r - y0) - c1 * y1 - c2 * y2
                h6 = h / 6.0
                x0 = x0 + h6 * (a1 + 2 * a2 + 2 * a3 + a4)
                x1 = x1 + h6 * (b1 + 2 * b2 + 2 * b3 + b4)
                x2 = x2 + h6 * (c_1 + 2 * c_2 + 2 * c_3 + c_4)
                tj = tj + h
            self._x[:, j] = (x0, x1, x2)
            end = tj
        self._t = end  # every channel took the same substeps (there is at least one)
        out = np.array(self.schedule(t), dtype=float)
        out[self._idx] = self._x[0]
        return out
