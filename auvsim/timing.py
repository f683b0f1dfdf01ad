"""The one timing helper of the benchmarks: wall-clock medians, per-call samples and a same-run baseline.

These machines are shared and noisy: every figure a benchmark reports is a median (or a mean over a
tight loop of many calls), and each table carries a baseline measured in the same process, so that
the ratios mean something. Every benchmark (:mod:`auvsim.bench`, and the campaign executors' own,
:mod:`auvsim.campaign.benchmark`) times through these functions (``time.perf_counter``, s) instead of its own
loops. It sits at the ground of the import layers, so any layer can be measured.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

__all__ = [
    "Stopwatch",
    "TimedController",
    "call_times",
    "median_time",
    "per_call_us",
    "ratio",
    "stopwatch",
    "timed_call",
]


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, list[float]]:
    """Median wall time of ``repeats`` calls of ``fn()``.

    Parameters
    ----------
    fn : callable
        Called with no argument, ``repeats`` times.
    repeats : int
        Number of timed calls (at least 1).

    Returns
    -------
    median : float
        Median wall time, s.
    samples : list of float
        Each call's wall time, s, in call order (length ``repeats``).
    """
    ts = []
    for _ in range(max(1, int(repeats))):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), ts


def call_times(fn: Callable[..., object], calls: int, *args: Any) -> np.ndarray:
    """Wall time of each of ``calls`` calls ``fn(*args)``, s, shape (calls,) (for medians and percentiles)."""
    out = np.empty(max(0, int(calls)))
    for k in range(out.size):
        t0 = time.perf_counter()
        fn(*args)
        out[k] = time.perf_counter() - t0
    return out


def per_call_us(fn: Callable[..., object], calls: int, *args: Any) -> float:
    """Mean µs per call of ``fn(*args)`` over one tight loop of ``calls`` calls (for calls of a few µs,
    where timing each call would cost as much as the call)."""
    n = max(1, int(calls))
    t0 = time.perf_counter()
    for _ in range(n):
        fn(*args)
    return (time.perf_counter() - t0) / n * 1e6


def ratio(value: float, baseline: float) -> float:
    """``value / baseline`` (a figure against the baseline of the same run); nan when the baseline is not > 0."""
    return float(value / baseline) if baseline > 0 else float("nan")


class Stopwatch:
    """Elapsed wall time of a ``with stopwatch() as sw:`` block: ``sw.seconds`` (s), set when the block ends."""

    def __init__(self) -> None:
        self.seconds = float("nan")


@contextmanager
def stopwatch() -> Iterator[Stopwatch]:
    """Time one block (one-off costs: a cluster start, a warm-up, an episode); see :class:`Stopwatch`."""
    sw = Stopwatch()
    t0 = time.perf_counter()
    try:
        yield sw
    finally:
        sw.seconds = time.perf_counter() - t0


class TimedController:
    """Wraps a controller and records the wall time of every ``step`` call (observer included), s.

    Parameters
    ----------
    ctrl : object
        Any ``reset(y0, u0)`` / ``step(meas, r)`` controller; ``times`` collects one entry per step.
    """

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl
        self.times: list[float] = []

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self.ctrl.reset(y0, u0)

    def step(self, meas: Any, r: np.ndarray) -> Any:
        t0 = time.perf_counter()
        mv = self.ctrl.step(meas, r)
        self.times.append(time.perf_counter() - t0)
        return mv


def timed_call(fn: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    """``(fn(*args), wall time of that call in s)``."""
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0
