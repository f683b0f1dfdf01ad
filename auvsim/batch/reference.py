"""B reference models (:class:`auvsim.reference_model.ReferenceModel`) integrated together on (B, channels) arrays.

The single model integrates its third-order filter channel by channel in plain floats; this one applies the same
operations in the same order to arrays, so each sample's set-point is the single model's bit for bit (IEEE
arithmetic is the same on a float and on an array element; ``min(max(v, −v_max), v_max)`` becomes
``minimum(maximum(v, −v_max), v_max)``). What must be shared: the smoothed channels and the call times (the
batch runner calls it once per sample time for every sample); ω, ζ, v_max, the start and the schedule may differ
per sample (the schedules as a :class:`~auvsim.schedule.BatchSchedule`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auvsim.errors import AuvsimError
from auvsim.reference_model import MAX_SUBSTEP, ReferenceModel
from auvsim.schedule import BatchSchedule, Schedule

__all__ = ["BatchReferenceModel"]


class BatchReferenceModel:
    """B :class:`~auvsim.reference_model.ReferenceModel` with one set of channels, as one set-point source.

    Parameters
    ----------
    schedule : BatchSchedule
        The B scheduled set-points, (B, q) at t.
    idx : ndarray of int, shape (nc,)
        The smoothed output channels (shared).
    c0, c1, c2 : ndarray, shape (B, nc)
        ω³, (2ζ + 1)ω², (2ζ + 1)ω per sample and channel.
    vmax : ndarray, shape (B, nc)
        v_max (inf: no limit).
    start : ndarray, shape (B, nc)
        x_d(0); NaN starts at the scheduled set-point at t = 0.
    """

    def __init__(self, schedule, idx, c0, c1, c2, vmax, start) -> None:
        self.schedule = schedule
        self._idx = np.asarray(idx, dtype=int)
        self._c0, self._c1, self._c2 = (np.asarray(a, dtype=float) for a in (c0, c1, c2))
        self._vmax = np.asarray(vmax, dtype=float)
        self._start = np.asarray(start, dtype=float)
        self._t: float | None = None
        self._x = np.zeros((3, *self._c0.shape))

    @classmethod
    def from_models(cls, models: Sequence[ReferenceModel]) -> BatchReferenceModel:
        """Stack B reference models over :class:`~auvsim.schedule.Schedule` schedules with the same channels.

        Raises
        ------
        AuvsimError
            A source that is not such a model, or channels that differ (the caller calls them one by one).
        """
        models = list(models)
        if not models or not all(type(m) is ReferenceModel and type(m.schedule) is Schedule for m in models):
            raise AuvsimError("batch reference model: every source must be a ReferenceModel over a Schedule")
        idx = models[0]._idx
        if any(not np.array_equal(m._idx, idx) for m in models):
            raise AuvsimError("batch reference model: the smoothed channels differ between the samples")
        start = np.array([[np.nan if s is None else float(s) for s in m._start] for m in models])
        return cls(
            BatchSchedule.from_schedules([m.schedule for m in models]),
            idx,
            np.stack([m._c0 for m in models]),
            np.stack([m._c1 for m in models]),
            np.stack([m._c2 for m in models]),
            np.stack([m._vmax for m in models]),
            start,
        )

    def select(self, rows: np.ndarray) -> None:
        """Keep only the samples ``rows`` (int array), in place."""
        self.schedule.select(rows)
        self._c0, self._c1, self._c2 = self._c0[rows], self._c1[rows], self._c2[rows]
        self._vmax, self._start = self._vmax[rows], self._start[rows]
        self._x = self._x[:, rows]

    def _restart(self) -> None:
        r0 = self.schedule(0.0)[:, self._idx]
        self._x = np.zeros((3, *self._c0.shape))
        self._x[0] = np.where(np.isnan(self._start), r0, self._start)
        self._t = 0.0

    def __call__(self, t: float) -> np.ndarray:
        """The set-points at t ≥ 0, shape (B, q): the scheduled ones with the smoothed channels replaced."""
        if self._t is None or t < self._t - 1e-12:
            self._restart()
        assert self._t is not None
        x0, x1, x2 = self._x
        c0, c1, c2, vm = self._c0, self._c1, self._c2, self._vmax
        nvm = -vm
        tj = self._t
        idx = self._idx
        while tj < t - 1e-12:
            h = min(MAX_SUBSTEP, t - tj)
            r = self.schedule(tj)[:, idx]
            hh = 0.5 * h
            a1, b1, c_1 = np.minimum(np.maximum(x1, nvm), vm), x2, c0 * (r - x0) - c1 * x1 - c2 * x2
            y0, y1, y2 = x0 + hh * a1, x1 + hh * b1, x2 + hh * c_1
            a2, b2, c_2 = np.minimum(np.maximum(y1, nvm), vm), y2, c0 * (r - y0) - c1 * y1 - c2 * y2
            y0, y1, y2 = x0 + hh * a2, x1 + hh * b2, x2 + hh * c_2
            a3, b3, c_3 = np.minimum(np.maximum(y1, nvm), vm), y2, c0 * (r - y0) - c1 * y1 - c2 * y2
            y0, y1, y2 = x0 + h * a3, x1 + h * b3, x2 + h * c_3
            a4, b4, c_4 = np.minimum(np.maximum(y1, nvm), vm), y2, c0 * (r - y0) - c1 * y1 - c2 * y2
            h6 = h / 6.0
            x0 = x0 + h6 * (a1 + 2 * a2 + 2 * a3 + a4)
            x1 = x1 + h6 * (b1 + 2 * b2 + 2 * b3 + b4)
            x2 = x2 + h6 * (c_1 + 2 * c_2 + 2 * c_3 + c_4)
            tj = tj + h
        self._x = np.stack([x0, x1, x2])
        self._t = tj
        out = np.array(self.schedule(t), dtype=float)
        out[:, idx] = x0
        return out
