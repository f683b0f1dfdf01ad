"""The benchmarks' timing helpers: :mod:`auvsim.timing` (they moved there so that every layer can be timed).

This path keeps working for the benchmarks and for users' imports.
"""

from auvsim.timing import (
    Stopwatch,
    TimedController,
    call_times,
    median_time,
    per_call_us,
    ratio,
    stopwatch,
    timed_call,
)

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
