"""B closed loops of one structure in one loop: the per-sample semantics of :func:`auvsim.runner.run`.

Both runners are subclasses of :class:`auvsim.loop.ClosedLoop`, whose ``run`` is the one order of a sample;
this module says how B runs are read and logged on a leading batch axis and what a stop does to a row.

Per sample and sample time t_i, exactly as the single runner: y = plant output + active output disturbances
(in their order) + ``noise_std``·N(0, 1) (the sample's own ``numpy.random.default_rng(seed)`` stream, drawn in
the single run's order); the controller's step; u = u_prev + Δt·u̇; input disturbances added; the plant
saturates to its ``input_range``; recorded u is what the plant received, u̇ its rate (the controller's own where
nothing was clipped or disturbed), u_cmd the command when it differs anywhere; u_prev is the saturated command.

A sample that stops early — divergence (|y| > :data:`auvsim.loop.DIVERGENCE_BOUND` or non-finite), a
non-finite input, a controller error (the ``raise`` QP policy's QPFailure) — is dropped from the batch at that
sample; the others run on. Its :class:`BatchResult` has ``status = "stopped"``, ``stop_reason`` the single
runner's :class:`~auvsim.errors.SimulationError` message, ``stopped_at`` and ``quantity`` as that error's, and
its trajectory (truncated where the single run's would be) has ``meta["stopped"]`` as the single run's.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.reference import BatchReferenceModel
from auvsim.errors import AuvsimError
from auvsim.loop import (
    ClosedLoop,
    Disturbance,
    Disturbances,
    MeasurementNoise,
    diverged,
    divergence_stop,
    error_stop,
    input_rate,
    nonfinite_stop,
)
from auvsim.moved import moved
from auvsim.reference_model import ReferenceModel
from auvsim.schedule import BatchSchedule, Schedule
from auvsim.trajectory import Trajectory
from controllers.batch import STATUS_CODES, BatchCMPC

__all__ = ["BatchResult", "BatchSchedule", "run_batch"]

_LIMITS = (("udot_min", "udot", -1), ("udot_max", "udot", 1), ("u_min", "u", -1), ("u_max", "u", 1))
_YLIMITS = (("y_min", "y", -1), ("y_max", "y", 1))


class _PerSample:
    """B set-point sources called one by one (a ReferenceModel, any callable ``f(t) -> (q,)``)."""

    def __init__(self, sources: Sequence[Callable[[float], np.ndarray]]) -> None:
        self.sources = list(sources)

    def select(self, idx: np.ndarray) -> None:
        self.sources = [self.sources[i] for i in idx]

    def __call__(self, t: float) -> np.ndarray:
        return np.stack([np.asarray(s(t), dtype=float) for s in self.sources])


def _setpoint_source(srcs: list) -> Any:
    """B set-point sources as one: stacked schedules, stacked reference models, or called one by one."""
    if all(type(s) is Schedule for s in srcs):
        return BatchSchedule.from_schedules(srcs)
    if all(type(s) is ReferenceModel for s in srcs):
        try:
            return BatchReferenceModel.from_models(srcs)
        except AuvsimError:  # channels differ, or a schedule that is not a Schedule: one by one
            pass
    return _PerSample(srcs)


@dataclass
class BatchResult:
    """One sample of a batch, as a sweep row reports a run.

    Attributes
    ----------
    status : {"ok", "stopped"}
    trajectory : Trajectory or None
        The sample's trajectory (None with ``keep_trajectories=False``); a stopped sample's is truncated where
        the single run's would be and has ``meta["stopped"]``.
    metrics : dict or None
        ``trajectory.metrics()`` when kept, else the metrics accumulated on the fly (:func:`run_batch`); None for a
        sample stopped before its first sample was recorded (as a sweep row without samples).
    stop_reason : str or None
        The single runner's SimulationError message (without a partial file).
    stopped_at : float or None
        s.
    quantity : str or None
        What went wrong (``"y[0]"``, ``"u[1]"``, ``"QPFailure"``), as ``SimulationError.quantity``.
    samples : int
        Samples computed.
    """

    status: str
    trajectory: Trajectory | None
    metrics: dict | None
    stop_reason: str | None = None
    stopped_at: float | None = None
    quantity: str | None = None
    samples: int = 0

    @property
    def outcome(self) -> tuple[str, Trajectory | None, str | None, float | None]:
        """``(status, trajectory, stop_reason, stopped_at)``: what a single run of a sweep or campaign reports
        (the last two None for a finished sample)."""
        return self.status, self.trajectory, self.stop_reason, self.stopped_at


def _per_sample(value: Any, B: int, what: str) -> list:
    """A list or tuple is one value per sample (its length must be B); anything else is shared."""
    if isinstance(value, list | tuple):
        if len(value) != B:
            raise AuvsimError(f"run_batch: {what} has {len(value)} entries for {B} samples")
        return list(value)
    if isinstance(value, np.ndarray) and value.ndim == 2:
        if value.shape[0] != B:
            raise AuvsimError(f"run_batch: {what} has shape {value.shape} for {B} samples")
        return list(value)
    return [value] * B


def _limit_rows(limits: list[dict], key: str, size: int) -> np.ndarray | None:
    """(B, size) of one limit (nan where absent), None when no sample has a finite one."""
    rows = np.full((len(limits), size), np.nan)
    for i, lim in enumerate(limits):
        v = (lim or {}).get(key)
        if v is not None:
            rows[i] = [np.nan if x is None else float(x) for x in v]
    return rows if np.isfinite(rows).any() else None


def run_batch(
    plant: BatchLinearPlant,
    controller: BatchCMPC,
    *,
    duration: float,
    dt: float,
    setpoints: BatchSchedule | Sequence[Any],
    disturbances: Sequence[Sequence[Disturbance]] | None = None,
    noise_std: Any = None,
    seeds: Sequence[int] | None = None,
    limits: dict | Sequence[dict] | None = None,
    names: dict | None = None,
    meta: dict | Sequence[dict] | None = None,
    keep_trajectories: bool = True,
) -> list[BatchResult]:
    """Run B closed loops together for ``duration`` s at Δt (K = round(duration/Δt) + 1 samples each).

    Parameters
    ----------
    plant : BatchLinearPlant
        B samples.
    controller : BatchCMPC or BatchIMPC
        The same B samples (:meth:`controllers.batch.BatchCMPC.from_controllers`).
    duration, dt : float
        s, shared.
    setpoints : BatchSchedule or sequence of B set-point sources
        A :class:`BatchSchedule`, or per sample a :class:`~auvsim.runner.Schedule` (stacked into one), a
        :class:`~auvsim.reference_model.ReferenceModel` or any ``f(t) -> (q,)`` (called per sample, in time
        order).
    disturbances : sequence of B sequences of Disturbance, optional
    noise_std : None, float, ndarray (q,) or (B, q), or a list of B of None/float/(q,), optional
        White measurement noise per sample.
    seeds : sequence of B int, optional
        Noise seed per sample (default 0), the single run's stream.
    limits : dict or sequence of B dicts, optional
        As :func:`auvsim.runner.run`'s, for the metrics.
    names : dict, optional
        Channel names (default the plant's).
    meta : dict or sequence of B dicts, optional
        Each trajectory's ``meta`` (plus ``batch_index``, ``batch_size``, ``wall_time_s`` of the whole batch
        and ``controller_time_s`` of the whole batch, per sample).
    keep_trajectories : bool
        False keeps no per-sample arrays (memory O(B), not O(B·K)) and accumulates, per sample, the metrics
        that are exact on the fly: per output ``iae`` (as :func:`~auvsim.trajectory.step_metrics`, summed in
        time order: equal to it to rounding), ``ise`` (∫(r − y)² dt, the same rule) and ``final_error``; the
        ``constraints`` violations (as :meth:`Trajectory.violations`, exactly); ``qp``: ``solves``,
        ``qp_calls``, ``failures``, ``held``, ``softened``, ``mean_iterations`` (exactly). Rise time, settling
        time, overshoot and the QP time percentiles need the whole record and are not computed.

    Returns
    -------
    list of BatchResult
        One per sample, in order.
    """
    if not (dt > 0 and np.isfinite(dt)) or not (duration > 0 and np.isfinite(duration)):
        raise AuvsimError(f"run_batch: dt and duration must be positive, got {dt!r} and {duration!r}")
    from threadpoolctl import threadpool_limits

    from auvsim import blas_threads

    with threadpool_limits(limits=blas_threads(), user_api="blas"):
        return _run_batch(
            plant,
            controller,
            duration=float(duration),
            dt=float(dt),
            setpoints=setpoints,
            disturbances=disturbances,
            noise_std=noise_std,
            seeds=seeds,
            limits=limits,
            names=names,
            meta=meta,
            keep=keep_trajectories,
        )


def _run_batch(
    plant, controller, *, duration, dt, setpoints, disturbances, noise_std, seeds, limits, names, meta, keep
):
    loop = _BatchLoop(
        plant, controller, duration=duration, dt=dt, setpoints=setpoints, disturbances=disturbances, keep=keep
    )
    B, q = loop.y_true.shape
    stds = _per_sample(noise_std, B, "noise_std")
    seeds_l = [0] * B if seeds is None else [int(s) for s in seeds]
    if len(seeds_l) != B:
        raise AuvsimError(f"run_batch: {len(seeds_l)} seeds for {B} samples")
    # noise: per sample its own generator, drawn in chunks (the same stream as one (q,) draw per sample time)
    loop.noise = MeasurementNoise(stds, seeds_l, q)
    lims_raw = [limits] * B if limits is None or isinstance(limits, dict) else _per_sample(list(limits), B, "limits")
    lims: list[dict] = [dict(x or {}) for x in lims_raw]
    metas = [dict(meta or {})] * B if meta is None or isinstance(meta, dict) else [dict(m or {}) for m in meta]
    names = dict(names or plant.names)
    loop.out_names = list(names.get("outputs") or [f"y{j + 1}" for j in range(q)])
    loop.log = _Kept(loop) if keep else _Accumulated(loop, lims)
    controller.reset(loop.y_true, loop.u_prev)
    t_wall = time.perf_counter()
    loop.run()
    wall = time.perf_counter() - t_wall
    results = []
    for i in range(B):
        n = int(loop.n_rec[i])
        info = {**metas[i], "batch_index": i, "batch_size": B}
        stop = loop.stops.get(i)
        traj, metrics = loop.log.result(i, n, names=names, limits=lims[i], meta=info)
        if traj is not None:
            if stop is None:
                traj.meta["wall_time_s"] = wall
                traj.meta["controller_time_s"] = loop.ctrl_time
            else:
                traj.meta["stopped"] = stop[0]
        if stop is None:
            results.append(BatchResult("ok", traj, metrics, samples=n))
        else:
            msg, t_stop, quantity = stop
            results.append(BatchResult("stopped", traj, metrics, f"{msg} after {n} samples", t_stop, quantity, n))
    return results


def _bounds(plant) -> tuple[np.ndarray, np.ndarray] | None:
    """The current samples' (lo, hi), each (B, r), of ``plant.input_range`` (B, r, 2); None without one."""
    rng = plant.input_range
    return None if rng is None else (rng[:, :, 0], rng[:, :, 1])


class _BatchLoop(ClosedLoop):
    """B runs of :func:`run_batch`: the phases of :class:`~auvsim.loop.ClosedLoop` on arrays (B, ·); a stop drops
    the sample's row (:meth:`drop`) and the others go on.

    Attributes
    ----------
    alive : ndarray of int
        The original index of each current row.
    full : bool
        Every sample alive (records with slices, not fancy indices).
    n_rec : ndarray of int, shape (B,)
        Samples recorded per original sample.
    stops : dict
        Original index → (message, time s, quantity) of its stop.
    """

    def __init__(self, plant, controller, *, duration, dt, setpoints, disturbances, keep) -> None:
        B = plant.n_samples
        if controller.n_samples != B:
            raise AuvsimError(f"run_batch: the plant has {B} samples, the controller {controller.n_samples}")
        if abs(controller.dt - dt) > 1e-12 * dt or abs(plant.dt - dt) > 1e-12 * dt:
            raise AuvsimError(f"run_batch: dt = {dt} but the controller has {controller.dt}, the plant {plant.dt}")
        self.plant, self.controller, self.dt = plant, controller, dt
        K = round(duration / dt) + 1
        self.T = np.arange(K) * dt
        self.y_true = plant.reset()
        q = self.y_true.shape[1]
        self.u_prev = plant.u0.copy()
        r_dim = self.u_prev.shape[1]
        if isinstance(setpoints, BatchSchedule):
            self.sp: Any = BatchSchedule(setpoints.times, setpoints.values)  # select() must not change the caller's
        else:
            srcs = list(setpoints)
            if len(srcs) != B:
                raise AuvsimError(f"run_batch: {len(srcs)} set-point sources for {B} samples")
            self.sp = _setpoint_source(srcs)
        dist = [list(d) for d in disturbances] if disturbances is not None else [[] for _ in range(B)]
        if len(dist) != B:
            raise AuvsimError(f"run_batch: {len(dist)} disturbance lists for {B} samples")
        self.din, self.dout = Disturbances(dist, "input", r_dim), Disturbances(dist, "output", q)
        self.bounds = _bounds(plant)
        self.alive = np.arange(B)
        self.full = True
        self.n_rec = np.full(B, K)
        self.stops: dict[int, tuple[str, float, str]] = {}
        # input bookkeeping (per current row): applied over the previous interval, it equalled the command
        self.inp_u, self.inp_same = self.u_prev.copy(), np.ones(B, dtype=bool)
        self.differs = np.zeros(B, dtype=bool)  # per original sample: U differs from UC somewhere
        self.logged: dict[tuple[int, int], str] = {}
        self.take_stops = getattr(plant, "take_stops", None)  # a plant that stops samples itself (BatchMissionPlant)
        self.ctrl_time = 0.0
        self.noise: MeasurementNoise
        self.out_names: list[str]
        self.log: _Kept | _Accumulated

    def drop(self, rows: Any, k_rec: int, msgs: list[tuple[str, float, str]]) -> np.ndarray:
        """Stop the current rows ``rows`` (k_rec samples recorded); returns the rows kept."""
        rows = np.asarray(rows, dtype=int)
        for row, m in zip(rows, msgs, strict=True):
            o = int(self.alive[row])
            self.stops[o] = m
            self.n_rec[o] = k_rec
            self.noise.stop(o)
        keep_rows = np.setdiff1d(np.arange(self.alive.size), rows)
        self.alive = self.alive[keep_rows]
        self.full = False
        for part in (self.controller, self.plant, self.sp, self.din, self.dout):
            part.select(keep_rows)
        self.bounds = _bounds(self.plant)
        self.y_true, self.u_prev = self.y_true[keep_rows], self.u_prev[keep_rows]
        self.inp_u, self.inp_same = self.inp_u[keep_rows], self.inp_same[keep_rows]
        return keep_rows

    # -- the phases -----------------------------------------------------------------------------------------

    def measure(self, k: int, t: float) -> np.ndarray:
        y = self.dout.add(t, self.y_true.copy())
        if self.noise.noisy:
            y = self.noise.add(k, y, slice(None) if self.full else self.alive)
        return y

    def reference(self, t: float, y: np.ndarray) -> np.ndarray:
        r: np.ndarray = self.sp(t)
        return r

    def control(self, k: int, t: float, y: np.ndarray, r: np.ndarray) -> tuple | None:
        c0 = time.perf_counter()
        mv = self.controller.step(t, y, self.u_prev, r)
        self.ctrl_time += time.perf_counter() - c0
        udot = mv.udot
        u = self.u_prev + self.dt * udot
        bad = ~np.isfinite(u + udot).all(axis=1)
        if mv.errors or bad.any():
            rows = list(mv.errors)
            msgs = [error_stop(exc, t) for exc in mv.errors.values()]
            for row in np.flatnonzero(bad).tolist():
                if row not in mv.errors:
                    rows.append(row)
                    msgs.append(nonfinite_stop(u[row], udot[row], t))
            kr = self.drop(rows, k, msgs)
            if self.alive.size == 0:
                return None
            y, r, u, udot, mv = y[kr], r[kr], u[kr], udot[kr], _rows(mv, kr)
        return y, r, u, udot, u, mv

    def record(self, k, y, r, u_cmd, udot, u_sat, move) -> None:
        rate, same = input_rate(u_sat, u_cmd, udot, self.inp_u, self.inp_same, self.dt)
        self.inp_u, self.inp_same = u_sat, same
        if not same.all():
            self.differs[self.alive[~same]] = True
        for row, s in move.logged.items():
            self.logged[(k, int(self.alive[row]))] = s
        a = slice(None) if self.full else self.alive
        self.log.record(k, a, y, r, u_sat, rate, u_cmd, move)

    def advance(self, k: int, t: float, u_applied: np.ndarray) -> None:
        self.y_true = self.plant.step(u_applied, self.dt)
        pstops = self.take_stops() if self.take_stops is not None else None
        if pstops:
            # the plant's own stop (the vehicle's speed or rate bound): as the single runner's, the samples up to
            # this one are kept (its record is cut), with the plant's message, time and quantity
            self.drop([row for row, _ in pstops], k, [m for _, m in pstops])
            if self.alive.size == 0:
                return
        big = diverged(self.y_true)
        if big.any():
            rows = np.flatnonzero(big)
            self.drop(rows, k + 1, [divergence_stop(self.y_true[row], t + self.dt, self.out_names) for row in rows])

    def finished(self, k: int, *, last: bool) -> bool:
        return bool(self.alive.size)


class _Kept:
    """The per-sample record of a batch, (K, B, ·) arrays, and each sample's trajectory."""

    def __init__(self, loop: _BatchLoop) -> None:
        K, (B, q), r_dim = loop.T.size, loop.y_true.shape, loop.u_prev.shape[1]
        self.loop = loop
        self.Y = np.zeros((K, B, q))
        self.R = np.zeros((K, B, q))
        self.U = np.zeros((K, B, r_dim))
        self.UD = np.zeros((K, B, r_dim))
        self.UC = np.zeros((K, B, r_dim))
        self.XS = np.zeros((K, B, loop.plant.x.shape[1]))
        self.XH = np.zeros((K, B, loop.controller.observer.n))
        self.solved = np.zeros((K, B), dtype=bool)
        self.ok = np.ones((K, B), dtype=bool)
        self.iters = np.zeros((K, B), dtype=int)
        self.qtime = np.zeros((K, B))
        self.active = np.zeros((K, B), dtype=int)
        self.status = np.zeros((K, B), dtype=np.int8)

    def record(self, k, a, y, r, u_sat, rate, u, mv) -> None:
        self.Y[k, a], self.R[k, a], self.U[k, a], self.UD[k, a], self.UC[k, a] = y, r, u_sat, rate, u
        self.XS[k, a], self.XH[k, a] = self.loop.plant.state, mv.xhat
        self.solved[k, a], self.ok[k, a], self.iters[k, a] = mv.solved, mv.ok, mv.iterations
        self.qtime[k, a], self.active[k, a], self.status[k, a] = mv.solve_time, mv.active, mv.status

    def result(self, i: int, n: int, *, names: dict, limits: dict, meta: dict) -> tuple[Trajectory, dict | None]:
        """Sample i's trajectory (its first n samples) and its metrics (None without samples)."""
        logged = self.loop.logged
        qs = [STATUS_CODES[c] if c != 3 else logged[(k, i)] for k, c in enumerate(self.status[:n, i].tolist())]
        traj = Trajectory(
            self.loop.T[:n].copy(),
            self.Y[:n, i].T.copy(),
            self.R[:n, i].T.copy(),
            self.U[:n, i].T.copy(),
            self.UD[:n, i].T.copy(),
            self.XH[:n, i].T.copy(),
            self.XS[:n, i].T.copy(),
            self.solved[:n, i].copy(),
            self.iters[:n, i].copy(),
            self.qtime[:n, i].copy(),
            self.active[:n, i].copy(),
            self.ok[:n, i].copy(),
            qs,
            names=dict(names),
            limits=dict(limits),
            meta=meta,
            u_cmd=self.UC[:n, i].T.copy() if self.loop.differs[i] else np.zeros((0, n)),
        )
        # a sample stopped before its first record has no metrics (as a sweep row's)
        return traj, (traj.metrics() if n else None)


class _Accumulated:
    """The metrics of a batch accumulated on the fly (``keep_trajectories=False``): O(B) memory."""

    def __init__(self, loop: _BatchLoop, lims: list[dict]) -> None:
        (B, q), r_dim = loop.y_true.shape, loop.u_prev.shape[1]
        self.loop = loop
        self.iae, self.ise = np.zeros((B, q)), np.zeros((B, q))
        self.prev_err, self.last_err = np.zeros((B, q)), np.zeros((B, q))
        acc = {"solves": np.zeros(B, int), "qp_calls": np.zeros(B, int), "failures": np.zeros(B, int)}
        acc.update(held=np.zeros(B, int), softened=np.zeros(B, int), iterations=np.zeros(B, int))
        self.acc = acc
        self.lim_rows = {}
        for key, _, _ in _LIMITS:
            lr = _limit_rows(lims, key, r_dim)
            if lr is not None:
                self.lim_rows[key] = lr
        for key, _, _ in _YLIMITS:
            lr = _limit_rows(lims, key, q)
            if lr is not None:
                self.lim_rows[key] = lr
        self.viol = {key: np.full(B, -np.inf) for key in self.lim_rows}

    def record(self, k, a, y, r, u_sat, rate, u, mv) -> None:
        T, acc, viol = self.loop.T, self.acc, self.viol
        err = r - y
        if k > 0:
            h = T[k] - T[k - 1]
            pe = self.prev_err[a]
            self.iae[a] += np.abs(pe) * h
            self.ise[a] += pe * pe * h
        self.prev_err[a] = err
        self.last_err[a] = err
        acc["solves"][a] += mv.solved
        acc["qp_calls"][a] += mv.solved & (mv.solve_time > 0)
        acc["failures"][a] += mv.solved & ~mv.ok
        acc["iterations"][a] += np.where(mv.solved, mv.iterations, 0)
        for row, s in mv.logged.items():
            o = int(self.loop.alive[row])
            acc["held"][o] += s.startswith("hold")
            acc["softened"][o] += s.startswith("soft")
        series = {"u": u_sat, "udot": rate, "y": y}
        for key, sig_name, sign in _LIMITS + _YLIMITS:
            lr = self.lim_rows.get(key)
            if lr is None:
                continue
            lr = lr[a]
            dv = np.where(np.isfinite(lr), sign * (series[sig_name] - lr), -np.inf)
            viol[key][a] = np.maximum(viol[key][a], dv.max(axis=1))

    def result(self, i: int, n: int, *, names: dict, limits: dict, meta: dict) -> tuple[None, dict | None]:
        """No trajectory; sample i's accumulated metrics (None without samples)."""
        if not n:
            return None, None
        acc = self.acc
        outs = [
            {
                "name": self.loop.out_names[j],
                "iae": float(self.iae[i, j]),
                "ise": float(self.ise[i, j]),
                "final_error": float(self.last_err[i, j]),
            }
            for j in range(self.iae.shape[1])
        ]
        solves = int(acc["solves"][i])
        cons = {}
        for key in self.lim_rows:
            if np.isfinite(self.lim_rows[key][i]).any():
                cons[key] = float(max(0.0, self.viol[key][i]))
        metrics = {
            "outputs": outs,
            "constraints": cons,
            "qp": {
                "solves": solves,
                "qp_calls": int(acc["qp_calls"][i]),
                "failures": int(acc["failures"][i]),
                "mean_iterations": float(acc["iterations"][i] / solves) if solves else 0.0,
                "held": int(acc["held"][i]),
                "softened": int(acc["softened"][i]),
            },
            "samples": n,
        }
        return None, metrics


def _rows(mv, kr: np.ndarray):
    """The BatchMove of the rows ``kr`` only (logged statuses renumbered)."""
    from controllers.batch import BatchMove

    pos = {int(o): j for j, o in enumerate(kr)}
    return BatchMove(
        udot=mv.udot[kr],
        xhat=mv.xhat[kr],
        solved=mv.solved[kr],
        status=mv.status[kr],
        iterations=mv.iterations[kr],
        solve_time=mv.solve_time[kr],
        active=mv.active[kr],
        ok=mv.ok[kr],
        logged={pos[i]: s for i, s in mv.logged.items() if i in pos},
    )


def __getattr__(name: str) -> Any:
    return moved(__name__, name)  # the names that moved to a higher layer (auvsim.moved.MOVED), with a warning
