"""Set-point schedules: piecewise-constant set-points over time, one (:class:`Schedule`) or B at once.

A schedule is below the closed loop: the reference models (:mod:`auvsim.reference_model`,
:mod:`auvsim.batch.reference`) smooth one, the runners (:mod:`auvsim.runner`, :mod:`auvsim.batch.runner`) read
one once per sample. Both forms follow one rule: the entry from its switching time − 1e-12 on, the first from
t = −∞.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from auvsim.errors import AuvsimError

__all__ = ["BatchSchedule", "Schedule"]


@dataclass
class Schedule:
    """A piecewise-constant set-point schedule.

    Parameters
    ----------
    times : sequence of float, shape (S,)
        Switching times, s, increasing; the first entry applies from t = −∞.
    values : array_like, shape (S, q)
        Set-point from each switching time on.
    """

    times: Sequence[float] | np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float).reshape(-1)
        self.times = times
        self.values = np.atleast_2d(np.asarray(self.values, dtype=float))
        if self.values.shape[0] != times.size:
            raise AuvsimError(f"set-point schedule: {times.size} times but {self.values.shape[0]} values")
        if np.any(np.diff(times) < 0):
            raise AuvsimError(f"set-point schedule times must increase, got {times.tolist()}")

    def __call__(self, t: float) -> np.ndarray:
        k = int(np.searchsorted(self.times, t + 1e-12, side="right")) - 1
        return self.values[max(k, 0)]


class BatchSchedule:
    """B piecewise-constant set-point schedules: values (B, S, q) from switching times (S,) or (B, S).

    Each sample follows :class:`Schedule`'s rule (the entry from its time − 1e-12 on; the first applies from
    t = −∞). Schedules with fewer entries are padded with +inf times.
    """

    def __init__(self, times: np.ndarray, values: np.ndarray) -> None:
        self.times = np.asarray(times, dtype=float)
        self.values = np.asarray(values, dtype=float)
        if self.values.ndim != 3 or self.times.shape[-1] != self.values.shape[1]:
            raise AuvsimError(f"batch schedule: times {self.times.shape} do not match values {self.values.shape}")
        self._rows = np.arange(self.values.shape[0])

    @classmethod
    def from_schedules(cls, schedules: Sequence[Schedule]) -> BatchSchedule:
        """Stack B :class:`Schedule` (same q)."""
        S = max(len(s.times) for s in schedules)
        q = {np.asarray(s.values).shape[1] for s in schedules}
        if len(q) != 1:
            raise AuvsimError(f"batch schedule: set-point sizes differ: {sorted(q)}")
        times = np.full((len(schedules), S), np.inf)
        values = np.zeros((len(schedules), S, q.pop()))
        for i, s in enumerate(schedules):
            n = len(s.times)
            times[i, :n] = s.times
            values[i, :n] = s.values
            values[i, n:] = s.values[-1]
        if np.all(times == times[0]):
            return cls(times[0], values)
        return cls(times, values)

    def select(self, idx: np.ndarray) -> None:
        """Keep only the samples ``idx``, in place."""
        self.values = self.values[idx]
        if self.times.ndim == 2:
            self.times = self.times[idx]
        self._rows = np.arange(self.values.shape[0])

    def __call__(self, t: float) -> np.ndarray:
        """The set-points at t, shape (B, q)."""
        if self.times.ndim == 1:
            k = int(np.searchsorted(self.times, t + 1e-12, side="right")) - 1
            out: np.ndarray = self.values[:, max(k, 0)]
            return out
        k = np.maximum(np.count_nonzero(self.times <= t + 1e-12, axis=1) - 1, 0)
        out = self.values[self._rows, k]
        return out
