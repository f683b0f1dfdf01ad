"""The closed loop's one sample, written once for one run and for B runs on a leading batch axis.

:meth:`ClosedLoop.run` is the only place where a sample's phases happen, in this order at t_i = iΔt:

1. **measurement**: y = the plant's output + the active output disturbances (in their order) + white noise
   (:class:`MeasurementNoise`, each run's own ``numpy.random.default_rng(seed)`` stream); the set-point source
   is read;
2. **estimation and control**: the controller updates its observer and returns a move for [t_i, t_i + Δt),
   u = u(t_i − Δt) + Δt·u̇(t_i) (or the controller's u); a non-finite input or a controller error stops the run;
3. **actuation**: the active input disturbances are added (:class:`Disturbances`), the plant saturates to its
   ``input_range`` (:func:`saturate`); the recorded input is what the plant received and its rate
   (:func:`input_rate`); the next u_prev is the saturated command (without the unmeasured disturbance);
4. **logging** of the sample;
5. the **plant advances** by Δt (not after the last sample); divergence (:func:`diverged`) stops the run.

:func:`auvsim.runner.run` (one run, arrays (q,), any plant and controller) and
:func:`auvsim.batch.runner.run_batch` (B runs, arrays (B, q), the batched plants and controllers) are the two
subclasses: they say how each phase reads their plant, controller and set-point and where it logs, and what a
stop does (the single run raises; the batch drops the run's row and goes on). The stop messages are written here
once (:func:`nonfinite_stop`, :func:`error_stop`, :func:`divergence_stop`), so a batch sample stops with the
single run's message.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsim.errors import AuvsimError

__all__ = [
    "DIVERGENCE_BOUND",
    "NOISE_CHUNK",
    "ClosedLoop",
    "Disturbance",
    "Disturbances",
    "MeasurementNoise",
    "diverged",
    "divergence_stop",
    "error_stop",
    "input_rate",
    "nonfinite_stop",
    "saturate",
]

#: |y| or |u| above this is divergence
DIVERGENCE_BOUND = 1e9
#: noise draws per refill of a run's buffer (the stream is the single run's: one (q,) draw per sample time)
NOISE_CHUNK = 256

#: a stop: (message, time s, quantity), as :class:`~auvsim.errors.SimulationError`'s
Stop = tuple[str, float, str]


@dataclass
class Disturbance:
    """A step or pulse added to the inputs or to the measured outputs.

    Attributes
    ----------
    kind : {"input", "output"}
    magnitude : ndarray, shape (r,) or (q,)
        Added value per channel while active.
    start : float
        s.
    stop : float
        s (inf for a step).
    """

    kind: str
    magnitude: np.ndarray
    start: float
    stop: float = float("inf")

    def value(self, t: float) -> np.ndarray | None:
        if _active(self.start, self.stop, t):
            return self.magnitude
        return None


class Disturbances:
    """The d-th disturbance of one kind of every run as arrays: start, stop (D, B), magnitude (D, B, size).

    Parameters
    ----------
    per_run : sequence of B sequences of Disturbance
        Each run's disturbances (of every kind; only ``kind`` is kept, in order).
    kind : {"input", "output"}
    size : int
        r or q.
    single : bool
        One run (B = 1) on arrays without the batch axis: start, stop (D,), magnitude (D, size), and
        :meth:`add` takes and returns (size,).

    A run without a d-th disturbance has it never active (start = +inf).
    """

    def __init__(self, per_run: Sequence[Sequence[Disturbance]], kind: str, size: int, *, single: bool = False):
        lists = [[d for d in ds if d.kind == kind] for ds in per_run]
        B, D = len(lists), max((len(x) for x in lists), default=0)
        #: D, the most disturbances of this kind a run has (0: :meth:`add` adds nothing)
        self.n = D
        self.start = np.full((D, B), np.inf)
        self.stop = np.full((D, B), np.inf)
        self.mag = np.zeros((D, B, size))
        for i, ds in enumerate(lists):
            for j, d in enumerate(ds):
                mag = np.asarray(d.magnitude, dtype=float).reshape(-1)
                if mag.shape != (size,):
                    raise AuvsimError(f"batch: {kind} disturbance {j} of sample {i} has {mag.size} values, not {size}")
                self.start[j, i], self.stop[j, i], self.mag[j, i] = d.start, d.stop, mag
        #: one run's disturbances as (start, stop, magnitude (size,)) in plain floats (its per-step cost)
        self._one = None
        if single:
            self.start, self.stop, self.mag = self.start[:, 0], self.stop[:, 0], self.mag[:, 0]
            self._one = [(float(a), float(b), m) for a, b, m in zip(self.start, self.stop, self.mag, strict=True)]

    def select(self, idx: np.ndarray) -> None:
        """Keep only the runs ``idx`` (int array), in place."""
        self.start, self.stop, self.mag = self.start[:, idx], self.stop[:, idx], self.mag[:, idx]

    def add(self, t: float, v: np.ndarray) -> np.ndarray:
        """v (B, size) or (size,) plus the disturbances active at t, in their order (v itself when none is)."""
        if self._one is not None:
            for start, stop, mag in self._one:
                if _active(start, stop, t):
                    v = v + mag
            return v
        for j in range(self.start.shape[0]):
            act = _active(self.start[j], self.stop[j], t)
            if act.any():
                v = v + np.where(act[:, None], self.mag[j], 0.0)
        return v


def _active(start: Any, stop: Any, t: float) -> Any:
    """A disturbance is active on [start, stop) (less 1e-12 s at both ends), per run or for one."""
    return (start - 1e-12 <= t) & (t < stop - 1e-12)


class MeasurementNoise:
    """White measurement noise of B runs, each from its own generator, drawn :data:`NOISE_CHUNK` samples at a time.

    Parameters
    ----------
    stds : sequence of B (None, float or ndarray (q,))
        Standard deviation per run and output (None or all zero: no noise for that run).
    seeds : sequence of B int
        ``numpy.random.default_rng(seed)`` per run; its stream, drawn (NOISE_CHUNK, q) at a time, is the same
        numbers in the same order as one (q,) draw per sample time.
    q : int
        Outputs.

    Attributes
    ----------
    noisy : bool
        Some run has noise.
    """

    def __init__(self, stds: Sequence[Any], seeds: Sequence[int], q: int) -> None:
        B = len(stds)
        self.std = np.zeros((B, q))
        rows = []
        for i, s in enumerate(stds):
            if s is not None and np.any(np.asarray(s) > 0):
                self.std[i] = np.broadcast_to(np.asarray(s, dtype=float), (q,))
                rows.append(i)
        self.rngs = {i: np.random.default_rng(seeds[i]) for i in rows}
        self.noisy = bool(rows)
        self._q = q
        self._buf = np.zeros((B, NOISE_CHUNK, q)) if rows else np.zeros((B, 0, q))

    def stop(self, run: int) -> None:
        """Draw no more for ``run`` (original index): it has stopped."""
        self.rngs.pop(run, None)

    def add(self, k: int, y: np.ndarray, rows: Any) -> np.ndarray:
        """y plus sample k's noise of the runs ``rows`` (original indices: an int array, a slice, or an int for
        one run on arrays (q,))."""
        c = k % NOISE_CHUNK
        if c == 0:
            for o, g in self.rngs.items():
                self._buf[o] = g.standard_normal((NOISE_CHUNK, self._q))
        out: np.ndarray = y + self.std[rows] * self._buf[rows, c]
        return out


def saturate(u: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """u clipped to (lo, hi) (each broadcasting against u; ±inf where unbounded), u itself without bounds."""
    if bounds is None:
        return u
    out: np.ndarray = np.minimum(np.maximum(u, bounds[0]), bounds[1])
    return out


def input_rate(
    u_app: np.ndarray, u_cmd: np.ndarray, udot: np.ndarray, prev_u: np.ndarray, prev_same: Any, dt: float
) -> tuple[np.ndarray, Any]:
    """The recorded input rate and whether the applied input is the command, per run.

    Parameters
    ----------
    u_app, u_cmd, udot : ndarray, shape (B, r) or (r,)
        What the plant received, the command, the controller's rate.
    prev_u : ndarray, shape (B, r) or (r,)
        What the plant received at the previous sample.
    prev_same : ndarray of bool (B,) or bool
        It was the command then.
    dt : float
        s.

    Returns
    -------
    rate : ndarray, shape (B, r) or (r,)
        The controller's own u̇ where nothing was clipped or disturbed (now and at the previous sample: bit for
        bit), else the rate of what the plant received, (u_app − prev_u)/Δt.
    same : ndarray of bool (B,) or bool
        u_app equals u_cmd.
    """
    if u_app.ndim == 1:  # one run: the same rule on its one row, without the batch axis's masks (per-step cost)
        one = u_app is u_cmd or bool(np.array_equal(u_app, u_cmd))
        return (udot if one and prev_same else (u_app - prev_u) / dt), one
    same = (u_app == u_cmd).all(axis=1)
    rate: np.ndarray = np.where((same & prev_same)[:, None], udot, (u_app - prev_u) / dt)
    return rate, same


def diverged(y: np.ndarray) -> Any:
    """Per run, |y| exceeds :data:`DIVERGENCE_BOUND` somewhere or y is not finite: (B,) bool, or a numpy bool."""
    return ~(np.abs(y).max(axis=-1) <= DIVERGENCE_BOUND)


def divergence_stop(y: np.ndarray, t: float, names: Sequence[str]) -> Stop:
    """The stop of a run whose outputs y (q,) at t diverged (:func:`diverged`): the first offending output."""
    j = int(np.argmax(~np.isfinite(y) | (np.abs(y) > DIVERGENCE_BOUND)))
    return f"the simulation diverged at t = {t:.4g} s: {names[j]} = {float(y[j])!r}", float(t), f"y[{j}]"


def nonfinite_stop(u: np.ndarray, udot: np.ndarray, t: float) -> Stop:
    """The stop of a run whose controller returned a non-finite input u or rate udot (r,) at t."""
    j = int(np.flatnonzero(~np.isfinite(u + udot))[0])
    return f"controller returned a non-finite input at t = {t:.4g} s", float(t), f"u[{j}]"


def error_stop(exc: BaseException, t: float) -> Stop:
    """The stop of a run whose controller (or plant) raised ``exc`` at t."""
    return f"{type(exc).__name__} at t = {t:.4g} s: {exc}", float(t), type(exc).__name__


class ClosedLoop:
    """One run's or B runs' closed loop: :meth:`run` is the order of a sample, the subclasses its phases.

    A subclass sets the attributes below before :meth:`run` and implements :meth:`measure`, :meth:`reference`,
    :meth:`control`, :meth:`record`, :meth:`advance` and :meth:`finished`.

    Attributes
    ----------
    T : ndarray, shape (K,)
        Sample times, s.
    dt : float
        s.
    y_true : ndarray, shape (B, q) or (q,)
        The plant's output at the current sample.
    u_prev : ndarray, shape (B, r) or (r,)
        The base of u = u_prev + Δt·u̇: the previous command as the actuator saturates it.
    bounds : (lo, hi) or None
        The plant's input saturation, broadcasting against u.
    din : Disturbances
        The input disturbances.
    """

    T: np.ndarray
    dt: float
    y_true: np.ndarray
    u_prev: np.ndarray
    bounds: tuple[np.ndarray, np.ndarray] | None
    din: Disturbances

    def run(self) -> None:
        """Every sample in order, until the last one or a stop of every run; sample k: measure, estimate and
        control, actuate, log, advance (the phases bound once: a sample's cost is the phases', not the dispatch's).
        """
        measure, reference, control, record = self.measure, self.reference, self.control, self.record
        advance, finished = self.advance, self.finished
        disturb = self.din.add if self.din.n else None
        T = self.T
        last = T.size - 1
        for k in range(T.size):
            t = T[k]
            y = measure(k, t)
            r = reference(t, y)
            got = control(k, t, y, r)
            if got is None:  # every run has stopped
                break
            y, r, u, udot, u_cmd, move = got
            u_applied = u if disturb is None else disturb(t, u)
            bounds = self.bounds  # (of the runs that go on)
            # what the plant will apply (a plant's own report may replace it after the step: record's caller)
            u_sat = saturate(u_applied, bounds)
            record(k, y, r, u_cmd, udot, u_sat, move)
            # the next integration base: the command as the actuator saturates it (no disturbance)
            self.u_prev = saturate(u, bounds)
            if k == last:
                finished(k, last=True)
                break
            advance(k, t, u_applied)
            if not finished(k, last=False):
                break

    def measure(self, k: int, t: float) -> np.ndarray:
        """y at sample k: :attr:`y_true` plus output disturbances and noise (what is recorded as ``y``)."""
        raise NotImplementedError

    def reference(self, t: float, y: np.ndarray) -> np.ndarray:
        """The set-point at t (a guidance reads the measured y)."""
        raise NotImplementedError

    def control(self, k: int, t: float, y: np.ndarray, r: np.ndarray) -> tuple | None:
        """The controller's move: ``(y, r, u, udot, u_cmd, move)`` of the runs that go on (u_cmd: the command as
        recorded), None when none does."""
        raise NotImplementedError

    def record(
        self, k: int, y: np.ndarray, r: np.ndarray, u_cmd: np.ndarray, udot: np.ndarray, u_sat: np.ndarray, move: Any
    ) -> None:
        """Log sample k (the applied input u_sat, its rate, the command, the move's report)."""
        raise NotImplementedError

    def advance(self, k: int, t: float, u_applied: np.ndarray) -> None:
        """The plant holds u_applied for Δt; sets :attr:`y_true` and stops the runs that diverged."""
        raise NotImplementedError

    def finished(self, k: int, *, last: bool) -> bool:
        """Sample k is final (reported to observers); False: no run goes on."""
        raise NotImplementedError
