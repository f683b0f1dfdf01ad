"""B closed loops of one structure in one loop: the per-sample semantics of :func:`auvsim.runner.run`.

Per sample and sample time t_i, exactly as the single runner: y = plant output + active output disturbances
(in their order) + ``noise_std``·N(0, 1) (the sample's own ``numpy.random.default_rng(seed)`` stream, drawn in
the single run's order); the controller's step; u = u_prev + Δt·u̇; input disturbances added; the plant
saturates to its ``input_range``; recorded u is what the plant received, u̇ its rate (the controller's own where
nothing was clipped or disturbed), u_cmd the command when it differs anywhere; u_prev is the saturated command.

A sample that stops early — divergence (|y| > :data:`auvsim.runner.DIVERGENCE_BOUND` or non-finite), a
non-finite input, a controller error (the ``raise`` QP policy's QPFailure) — is dropped from the batch at that
sample; the others run on. Its :class:`BatchResult` has ``status = "stopped"``, ``stop_reason`` the single
runner's :class:`~auvsim.errors.SimulationError` message, ``stopped_at`` and ``quantity`` as that error's, and
its trajectory (truncated where the single run's would be) has ``meta["stopped"]`` as the single run's.
"""

from __future__ import annotations

import importlib
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.reference import BatchReferenceModel
from auvsim.errors import AuvsimError
from auvsim.reference_model import ReferenceModel
from auvsim.runner import DIVERGENCE_BOUND, Disturbance
from auvsim.schedule import BatchSchedule, Schedule
from auvsim.trajectory import Trajectory
from controllers.batch import STATUS_CODES, BatchCMPC

__all__ = ["BatchResult", "BatchSchedule", "run_batch"]

#: noise draws per refill of a sample's buffer (the stream is the single run's: one (q,) draw per sample time)
NOISE_CHUNK = 256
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


class _Slots:
    """The d-th disturbance of a kind of every sample: start, stop (B,), magnitude (B, size); zero where absent."""

    def __init__(self, per_sample: Sequence[Sequence[Disturbance]], kind: str, size: int) -> None:
        lists = [[d for d in ds if d.kind == kind] for ds in per_sample]
        B, D = len(lists), max((len(x) for x in lists), default=0)
        self.start = np.full((D, B), np.inf)
        self.stop = np.full((D, B), np.inf)
        self.mag = np.zeros((D, B, size))
        for i, ds in enumerate(lists):
            for j, d in enumerate(ds):
                mag = np.asarray(d.magnitude, dtype=float).reshape(-1)
                if mag.shape != (size,):
                    raise AuvsimError(f"batch: {kind} disturbance {j} of sample {i} has {mag.size} values, not {size}")
                self.start[j, i], self.stop[j, i], self.mag[j, i] = d.start, d.stop, mag

    def select(self, idx: np.ndarray) -> None:
        self.start, self.stop, self.mag = self.start[:, idx], self.stop[:, idx], self.mag[:, idx]

    def add(self, t: float, v: np.ndarray) -> np.ndarray:
        for j in range(self.start.shape[0]):
            act = (self.start[j] - 1e-12 <= t) & (t < self.stop[j] - 1e-12)
            if act.any():
                v = v + np.where(act[:, None], self.mag[j], 0.0)
        return v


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
) -> list[BatchResult]:
    B = plant.n_samples
    if controller.n_samples != B:
        raise AuvsimError(f"run_batch: the plant has {B} samples, the controller {controller.n_samples}")
    if abs(controller.dt - dt) > 1e-12 * dt or abs(plant.dt - dt) > 1e-12 * dt:
        raise AuvsimError(f"run_batch: dt = {dt} but the controller has {controller.dt}, the plant {plant.dt}")
    K = round(duration / dt) + 1
    T = np.arange(K) * dt
    y_true = plant.reset()
    q = y_true.shape[1]
    u_prev = plant.u0.copy()
    r_dim = u_prev.shape[1]
    n_x = plant.x.shape[1]
    names = dict(names or plant.names)
    out_names = list(names.get("outputs") or [f"y{j + 1}" for j in range(q)])
    # set-points
    if isinstance(setpoints, BatchSchedule):
        sp: Any = BatchSchedule(setpoints.times, setpoints.values)  # select() must not change the caller's
    else:
        srcs = list(setpoints)
        if len(srcs) != B:
            raise AuvsimError(f"run_batch: {len(srcs)} set-point sources for {B} samples")
        sp = _setpoint_source(srcs)
    dist = [list(d) for d in disturbances] if disturbances is not None else [[] for _ in range(B)]
    if len(dist) != B:
        raise AuvsimError(f"run_batch: {len(dist)} disturbance lists for {B} samples")
    din, dout = _Slots(dist, "input", r_dim), _Slots(dist, "output", q)
    # noise: per sample its own generator, drawn in chunks (the same stream as one (q,) draw per sample time)
    stds = _per_sample(noise_std, B, "noise_std")
    seeds_l = [0] * B if seeds is None else [int(s) for s in seeds]
    if len(seeds_l) != B:
        raise AuvsimError(f"run_batch: {len(seeds_l)} seeds for {B} samples")
    noise = np.zeros((B, q))
    noisy = np.zeros(B, dtype=bool)
    for i, s in enumerate(stds):
        if s is not None and np.any(np.asarray(s) > 0):
            noise[i] = np.broadcast_to(np.asarray(s, dtype=float), (q,))
            noisy[i] = True
    rngs = {int(i): np.random.default_rng(seeds_l[i]) for i in np.flatnonzero(noisy)}
    zbuf = np.zeros((B, NOISE_CHUNK, q))
    lims_raw = [limits] * B if limits is None or isinstance(limits, dict) else _per_sample(list(limits), B, "limits")
    lims: list[dict] = [dict(x or {}) for x in lims_raw]
    metas = [dict(meta or {})] * B if meta is None or isinstance(meta, dict) else [dict(m or {}) for m in meta]
    bounds = plant.input_range  # (B, r, 2) or None
    controller.reset(y_true, u_prev)

    alive = np.arange(B)  # original index of each current row
    n_rec = np.full(B, K)  # samples recorded per original sample
    stops: dict[int, tuple[str, float, str]] = {}
    # input bookkeeping (per current row): applied over the previous interval, it equalled the command
    inp_u, inp_same = u_prev.copy(), np.ones(B, dtype=bool)
    differs = np.zeros(B, dtype=bool)  # per original sample: U differs from UC somewhere
    logged: dict[tuple[int, int], str] = {}
    if keep:
        Y = np.zeros((K, B, q))
        R = np.zeros((K, B, q))
        U = np.zeros((K, B, r_dim))
        UD = np.zeros((K, B, r_dim))
        UC = np.zeros((K, B, r_dim))
        XS = np.zeros((K, B, n_x))
        XH = np.zeros((K, B, controller.observer.n))
        solved = np.zeros((K, B), dtype=bool)
        ok = np.ones((K, B), dtype=bool)
        iters = np.zeros((K, B), dtype=int)
        qtime = np.zeros((K, B))
        active = np.zeros((K, B), dtype=int)
        status = np.zeros((K, B), dtype=np.int8)
    else:
        iae, ise = np.zeros((B, q)), np.zeros((B, q))
        prev_err, last_err = np.zeros((B, q)), np.zeros((B, q))
        acc = {"solves": np.zeros(B, int), "qp_calls": np.zeros(B, int), "failures": np.zeros(B, int)}
        acc.update(held=np.zeros(B, int), softened=np.zeros(B, int), iterations=np.zeros(B, int))
        lim_rows = {}
        for key, _, _ in _LIMITS:
            lr = _limit_rows(lims, key, r_dim)
            if lr is not None:
                lim_rows[key] = lr
        for key, _, _ in _YLIMITS:
            lr = _limit_rows(lims, key, q)
            if lr is not None:
                lim_rows[key] = lr
        viol = {key: np.full(B, -np.inf) for key in lim_rows}
    full = True  # every sample alive: record with slices, not fancy indices

    def drop(rows: np.ndarray, k_rec: int, msgs: list[tuple[str, float, str]]) -> np.ndarray:
        """Stop the current rows ``rows`` (k_rec samples recorded); returns the rows kept."""
        nonlocal alive, full
        for row, m in zip(rows, msgs, strict=True):
            o = int(alive[row])
            stops[o] = m
            n_rec[o] = k_rec
        keep_rows = np.setdiff1d(np.arange(alive.size), rows)
        alive = alive[keep_rows]
        full = False
        controller.select(keep_rows)
        plant.select(keep_rows)
        sp.select(keep_rows)
        din.select(keep_rows)
        dout.select(keep_rows)
        return keep_rows

    take_stops = getattr(plant, "take_stops", None)  # a plant that stops samples itself (BatchMissionPlant)
    t_wall = time.perf_counter()
    ctrl_time = 0.0
    for k in range(K):
        if alive.size == 0:
            break
        t = T[k]
        y = dout.add(t, y_true.copy())
        if noisy.any():
            c = k % NOISE_CHUNK
            if c == 0:
                for o, g in rngs.items():
                    if o in stops:
                        continue
                    zbuf[o] = g.standard_normal((NOISE_CHUNK, q))
            y = y + noise[alive] * zbuf[alive, c] if not full else y + noise * zbuf[:, c]
        r = sp(t)
        c0 = time.perf_counter()
        mv = controller.step(t, y, u_prev, r)
        ctrl_time += time.perf_counter() - c0
        udot = mv.udot
        u = u_prev + dt * udot
        bad = ~np.isfinite(u + udot).all(axis=1)
        if mv.errors or bad.any():
            rows, msgs = [], []
            for row, exc in mv.errors.items():
                rows.append(row)
                msgs.append((f"{type(exc).__name__} at t = {t:.4g} s: {exc}", float(t), type(exc).__name__))
            for row in np.flatnonzero(bad):
                if int(row) in mv.errors:
                    continue
                j = int(np.flatnonzero(~np.isfinite(u[row] + udot[row]))[0])
                rows.append(int(row))
                msgs.append((f"controller returned a non-finite input at t = {t:.4g} s", float(t), f"u[{j}]"))
            kr = drop(np.array(rows, dtype=int), k, msgs)
            if alive.size == 0:
                break
            y, r, u, udot, u_prev, y_true = y[kr], r[kr], u[kr], udot[kr], u_prev[kr], y_true[kr]
            inp_u, inp_same = inp_u[kr], inp_same[kr]
            mv = _rows(mv, kr)
        u_applied = din.add(t, u)
        u_sat = (
            u_applied
            if bounds is None
            else np.minimum(np.maximum(u_applied, plant.input_range[:, :, 0]), plant.input_range[:, :, 1])
        )
        same = (u_sat == u).all(axis=1)
        rate = np.where((same & inp_same)[:, None], udot, (u_sat - inp_u) / dt)
        inp_u, inp_same = u_sat, same
        if not same.all():
            differs[alive[~same]] = True
        for row, s in mv.logged.items():
            logged[(k, int(alive[row]))] = s
        if keep:
            a = slice(None) if full else alive
            Y[k, a], R[k, a], U[k, a], UD[k, a], UC[k, a] = y, r, u_sat, rate, u
            XS[k, a], XH[k, a] = plant.state, mv.xhat
            solved[k, a], ok[k, a], iters[k, a] = mv.solved, mv.ok, mv.iterations
            qtime[k, a], active[k, a], status[k, a] = mv.solve_time, mv.active, mv.status
        else:
            a = slice(None) if full else alive
            err = r - y
            if k > 0:
                h = T[k] - T[k - 1]
                pe = prev_err[a]
                iae[a] += np.abs(pe) * h
                ise[a] += pe * pe * h
            prev_err[a] = err
            last_err[a] = err
            acc["solves"][a] += mv.solved
            acc["qp_calls"][a] += mv.solved & (mv.solve_time > 0)
            acc["failures"][a] += mv.solved & ~mv.ok
            acc["iterations"][a] += np.where(mv.solved, mv.iterations, 0)
            for row, s in mv.logged.items():
                o = int(alive[row])
                acc["held"][o] += s.startswith("hold")
                acc["softened"][o] += s.startswith("soft")
            series = {"u": u_sat, "udot": rate, "y": y}
            for key, sig_name, sign in _LIMITS + _YLIMITS:
                lr = lim_rows.get(key)
                if lr is None:
                    continue
                lr = lr[a]
                dv = np.where(np.isfinite(lr), sign * (series[sig_name] - lr), -np.inf)
                viol[key][a] = np.maximum(viol[key][a], dv.max(axis=1))
        u_prev = (
            u if bounds is None else np.minimum(np.maximum(u, plant.input_range[:, :, 0]), plant.input_range[:, :, 1])
        )
        if k == K - 1:
            break
        y_true = plant.step(u_applied, dt)
        pstops = take_stops() if take_stops is not None else None
        if pstops:
            # the plant's own stop (the vehicle's speed or rate bound): as the single runner's, the samples up to
            # this one are kept (its record is cut), with the plant's message, time and quantity
            kr = drop(np.array([row for row, _ in pstops], dtype=int), k, [m for _, m in pstops])
            y_true, u_prev, inp_u, inp_same = y_true[kr], u_prev[kr], inp_u[kr], inp_same[kr]
            if alive.size == 0:
                break
        big = ~(np.abs(y_true).max(axis=1) <= DIVERGENCE_BOUND)
        if big.any():
            big_rows = np.flatnonzero(big)
            msgs = []
            for row in big_rows:
                yi = y_true[row]
                j = int(np.argmax(~np.isfinite(yi) | (np.abs(yi) > DIVERGENCE_BOUND)))
                msgs.append(
                    (
                        f"the simulation diverged at t = {t + dt:.4g} s: {out_names[j]} = {yi[j]!r}",
                        float(t + dt),
                        f"y[{j}]",
                    )
                )
            kr = drop(big_rows, k + 1, msgs)
            y_true, u_prev, inp_u, inp_same = y_true[kr], u_prev[kr], inp_u[kr], inp_same[kr]
    wall = time.perf_counter() - t_wall

    results = []
    for i in range(B):
        n = int(n_rec[i])
        info = {**metas[i], "batch_index": i, "batch_size": B}
        stop = stops.get(i)
        traj = None
        metrics: dict | None = None  # a sample stopped before its first record has no metrics (as a sweep row's)
        if keep:
            qs = [STATUS_CODES[c] if c != 3 else logged[(k, i)] for k, c in enumerate(status[:n, i].tolist())]
            traj = Trajectory(
                T[:n].copy(),
                Y[:n, i].T.copy(),
                R[:n, i].T.copy(),
                U[:n, i].T.copy(),
                UD[:n, i].T.copy(),
                XH[:n, i].T.copy(),
                XS[:n, i].T.copy(),
                solved[:n, i].copy(),
                iters[:n, i].copy(),
                qtime[:n, i].copy(),
                active[:n, i].copy(),
                ok[:n, i].copy(),
                qs,
                names=dict(names),
                limits=dict(lims[i]),
                meta=info,
                u_cmd=UC[:n, i].T.copy() if differs[i] else np.zeros((0, n)),
            )
            if stop is None:
                traj.meta["wall_time_s"] = wall
                traj.meta["controller_time_s"] = ctrl_time
            else:
                traj.meta["stopped"] = stop[0]
            if n:
                metrics = traj.metrics()
        elif n:
            outs = [
                {
                    "name": out_names[j],
                    "iae": float(iae[i, j]),
                    "ise": float(ise[i, j]),
                    "final_error": float(last_err[i, j]),
                }
                for j in range(q)
            ]
            solves = int(acc["solves"][i])
            cons = {}
            for key in lim_rows:
                if np.isfinite(lim_rows[key][i]).any():
                    cons[key] = float(max(0.0, viol[key][i]))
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
        if stop is None:
            results.append(BatchResult("ok", traj, metrics, samples=n))
        else:
            msg, t_stop, quantity = stop
            results.append(BatchResult("stopped", traj, metrics, f"{msg} after {n} samples", t_stop, quantity, n))
    return results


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


#: names that moved to the builder layer (:mod:`auvsim.batch_build`), still importable from here with a warning
MOVED_TO_BATCH_BUILD = ("BatchSpec", "build_batch", "stack_specs")


def moved_to_batch_build(module: str, name: str) -> Any:
    """``module.name`` for a name of :data:`MOVED_TO_BATCH_BUILD`: a DeprecationWarning naming the new place,
    then the object imported from :mod:`auvsim.batch_build` (a deprecated alias, not a dependency of this layer).
    """
    warnings.warn(
        f"{module}.{name} has moved: import it from auvsim.batch_build (from auvsim.batch_build import {name})",
        DeprecationWarning,
        stacklevel=3,
    )
    return getattr(importlib.import_module("auvsim.batch_build"), name)


def __getattr__(name: str) -> Any:
    if name in MOVED_TO_BATCH_BUILD:
        return moved_to_batch_build(__name__, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
