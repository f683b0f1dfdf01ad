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

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from auvsim.errors import AuvsimError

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
        The scheduled set-point ``schedule(t) -> ndarray (q,)`` (a :class:`~auvsim.runner.Schedule`).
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

    def _f(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.stack(
            [
                np.clip(x[1], -self._vmax, self._vmax),
                x[2],
                self._c0 * (r - x[0]) - self._c1 * x[1] - self._c2 * x[2],
            ]
        )

    def state(self) -> np.ndarray:
        """(x_d, v_d, a_d) of the filtered channels at the last call, shape (3, n_channels)."""
        return self._x.copy()

    def __call__(self, t: float) -> np.ndarray:
        """The set-point at t ≥ 0, shape (q,)."""
        if self._t is None or t < self._t - 1e-12:
            self._restart()
        assert self._t is not None
        x = self._x
        while self._t < t - 1e-12:
            h = min(MAX_SUBSTEP, t - self._t)
            r = np.asarray(self.schedule(self._t), dtype=float)[self._idx]
            k1 = self._f(x, r)
            k2 = self._f(x + 0.5 * h * k1, r)
            k3 = self._f(x + 0.5 * h * k2, r)
            k4 = self._f(x + h * k3, r)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            self._t = self._t + h
        self._x = x
        out = np.array(self.schedule(t), dtype=float)
        out[self._idx] = x[0]
        return out
