"""The closed loop: the only place that knows both plant and controller.

One step at t_i = iΔt:

1. the plant's output y(t_i) (plus output disturbance and ``noise_std`` noise) is measured by the sensors, when
   there are any (:mod:`auvsim.sensors`): the controller sees their output, the trajectory keeps both;
2. the controller updates its observer and returns a move for [t_i, t_i + Δt);
3. u(t_i) = u(t_i − Δt) + Δt·u̇(t_i) (or the controller's u), input disturbance added;
4. the plant advances by Δt;
5. everything is appended to the :class:`~auvsim.trajectory.Trajectory`.

What is recorded as the input is what the plant received: ``u`` = command + input disturbance after
the plant's own saturation (``plant.applied_input`` after the step, when the plant has it: ndarray (r,),
what it held over the step; else the clip of what it was sent to ``plant.input_range``, a (lo, hi) pair
per input, None or ±inf where unbounded; else what it was sent). ``udot`` is that input's rate; the
command goes to ``u_cmd`` when it differs anywhere — for a controller that saturates its own law to its limits
(the feedback-linearisation NMPC: ``Move.u_unsaturated``), the command recorded is what the law asked for, so
``u_cmd − u`` shows where and by how much it clipped, while the plant is sent the saturated ``Move.u``.
``Measurement.u_prev`` — the base of the next u = u_prev + Δt·u̇ — is the command sent after the actuator's
saturation (clipped to ``input_range``), without the input disturbance (unmeasured): a clipped command does not
wind up beyond the actuator.

A run that stops early (divergence, plant error, a raised QP policy, a numerical failure, Ctrl-C) raises
:class:`~auvsim.errors.SimulationError` carrying the trajectory up to that point
(and writes it to ``partial_dir/<scenario>.partial.npz`` when given, see :func:`partial_path`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from auvsim.errors import AuvsimError, SimulationError
from auvsim.plants.bounds import input_bounds as _input_bounds  # the old name stays importable here
from auvsim.schedule import Schedule
from auvsim.trajectory import Trajectory
from controllers.base import Measurement
from controllers.errors import ControllersError

__all__ = ["Disturbance", "GuidedSetpoint", "Schedule", "partial_path", "run"]

#: |y| or |u| above this is divergence
DIVERGENCE_BOUND = 1e9


@runtime_checkable
class GuidedSetpoint(Protocol):
    """A set-point source that reads the vehicle each sample (guidance, :class:`auvsim.guidance.Guidance`).

    :class:`Schedule` is the other kind (``setpoint(t)``). The runner calls ``reset()`` before the first
    sample and ``reference(t, y, plant)`` at every sample, with the measured outputs ``y`` (q,) and the plant,
    before the controller's step; what it returns, (q,), is what the controller gets and what is recorded as
    ``r``. The trajectory keeps ``log(k)`` (the first k samples' record, (G, k)) in ``Trajectory.path``,
    ``row_names`` in ``names["path"]`` and ``describe()`` in ``meta["guidance"]``.
    """

    row_names: Sequence[str]

    def reset(self) -> None: ...

    def reference(self, t: float, y: np.ndarray, plant: Any) -> np.ndarray: ...

    def log(self, k: int) -> np.ndarray: ...

    def describe(self) -> dict: ...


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
        if self.start - 1e-12 <= t < self.stop - 1e-12:
            return self.magnitude
        return None


def partial_path(partial_dir: str | Path, meta: dict | None = None) -> Path:
    """Where a run that stopped early saves what it computed: ``<partial_dir>/<name>.partial.npz``.

    Parameters
    ----------
    partial_dir : str or Path
    meta : dict, optional
        ``meta["scenario"]`` names the file (``"run"`` without one).

    Returns
    -------
    Path
        Never ``<name>.npz``: a partial result never replaces a complete one.
    """
    name = str((meta or {}).get("scenario") or "run")
    name = name.replace(os.sep, "_").replace("/", "_") or "run"
    return Path(partial_dir) / f"{name}.partial.npz"


def run(
    plant,
    controller,
    *,
    duration: float,
    dt: float,
    setpoint: Schedule | Callable[[float], np.ndarray] | GuidedSetpoint,
    disturbances: Sequence[Disturbance] = (),
    noise_std: np.ndarray | float | None = None,
    seed: int = 0,
    limits: dict | None = None,
    names: dict | None = None,
    meta: dict | None = None,
    progress: Callable[[int, int], None] | None = None,
    partial_dir: str | Path | None = None,
    state_feedback: bool = False,
    on_sample: Callable[[int, dict], None] | None = None,
    sensors=None,
) -> Trajectory:
    """Run the closed loop for ``duration`` seconds at sampling interval ``dt``.

    Parameters
    ----------
    plant : Plant
    controller : Controller
    duration, dt : float
        s; the run has K = round(duration/dt) + 1 samples (t = 0 … duration).
    setpoint : Schedule, callable or GuidedSetpoint
        The set-point source, called once per sample in time order: ``setpoint(t) -> ndarray (q,)`` (a
        :class:`Schedule`, or a :class:`~auvsim.reference_model.ReferenceModel` that smooths one), or a
        guidance that reads the measured outputs and the plant at every sample (:class:`GuidedSetpoint`).
    disturbances : sequence of Disturbance
    noise_std : float or array (q,), optional
        Standard deviation of white measurement noise added to y.
    seed : int
        Noise seed (of ``noise_std``).
    limits : dict, optional
        The limits (lists, None where absent), stored for metrics.
    state_feedback : bool
        Pass the plant state to the controller (the chapter 5 NMPC assumes it measured).
    on_sample : callable(k, sample), optional
        Called once per sample as soon as it is final (after the plant has reported what it applied):
        ``sample`` holds ``t``, ``y``, ``y_meas`` (None without sensors), ``r``, ``u``, ``udot``, ``xhat`` (None
        without an observer), ``x``, ``qp_solved``, ``qp_iterations``, ``qp_time``, ``qp_active`` (the live
        ``--view``). An ``on_sample`` with a ``begin(names, limits, meta)`` method is told the channels before the
        first sample.
    partial_dir : str or Path, optional
        A run that stops early (also Ctrl-C/SIGTERM) saves what it computed to
        ``partial_dir/<meta["scenario"]>.partial.npz`` (:func:`partial_path`), atomically.
    sensors : SensorSuite, optional
        :class:`auvsim.sensors.SensorSuite` (anything with ``reset()`` and ``measure(t, y) -> (q,)``): the
        controller's ``Measurement.y`` is ``sensors.measure(t, y)``; the trajectory's ``y`` stays y (plant output
        plus output disturbance and ``noise_std`` noise, as without sensors) and ``y_meas`` holds what the
        controller saw. ``Measurement.x`` (``state_feedback``) is the true state either way.

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        With ``.trajectory`` holding everything computed before the stop.
    """
    if not (dt > 0 and np.isfinite(dt)):
        raise AuvsimError(f"run: dt must be positive, got {dt!r}")
    if not (duration > 0 and np.isfinite(duration)):
        raise AuvsimError(f"run: duration must be positive, got {duration!r}")
    from auvsim.schema import MAX_SAMPLES

    if not duration / dt < MAX_SAMPLES:  # refuse before allocating (q + r + n + …) × K floats
        raise AuvsimError(f"run: duration/dt = {duration / dt:.4g} samples; at most {MAX_SAMPLES:,} are allowed")
    from threadpoolctl import threadpool_limits

    from auvsim import blas_threads

    # every matrix of a closed loop is small: BLAS threads only add synchronisation (auvsim/__init__.py)
    with threadpool_limits(limits=blas_threads(), user_api="blas"):
        return _run(
            plant,
            controller,
            duration=duration,
            dt=dt,
            setpoint=setpoint,
            disturbances=disturbances,
            noise_std=noise_std,
            seed=seed,
            limits=limits,
            names=names,
            meta=meta,
            progress=progress,
            partial_dir=partial_dir,
            state_feedback=state_feedback,
            on_sample=on_sample,
            sensors=sensors,
        )


def _run(
    plant,
    controller,
    *,
    duration,
    dt,
    setpoint,
    disturbances,
    noise_std,
    seed,
    limits,
    names,
    meta,
    progress,
    partial_dir,
    state_feedback,
    on_sample=None,
    sensors=None,
) -> Trajectory:
    K = round(duration / dt) + 1
    rng = np.random.default_rng(seed)
    y0 = np.asarray(plant.reset(), dtype=float)
    q = y0.size
    u_prev = np.asarray(plant.u0, dtype=float).copy()
    r_dim = u_prev.size
    x_dim = np.asarray(plant.state).size
    noise = None
    if noise_std is not None and np.any(np.asarray(noise_std) > 0):
        noise = np.broadcast_to(np.asarray(noise_std, dtype=float), (q,))
    if sensors is not None:
        sensors.reset()
        if hasattr(sensors, "describe"):  # the sensors' parameters travel with the trajectory (and its .npz)
            meta = {**(meta or {}), "sensors": sensors.describe()}
    controller.reset(y0, u_prev)
    guided = isinstance(setpoint, GuidedSetpoint)
    if guided:
        setpoint.reset()
    xhat_dim = 0
    T = np.arange(K) * dt
    Y = np.zeros((q, K))
    YM = np.zeros((q if sensors is not None else 0, K))  # what the controller saw (sensors only)
    R = np.zeros((q, K))
    U = np.zeros((r_dim, K))
    UD = np.zeros((r_dim, K))
    UC = np.zeros((r_dim, K))  # the command, kept when it differs from U anywhere
    bounds = _input_bounds(plant, r_dim)
    # input bookkeeping: [applied over the previous interval, it equalled the command, U differs from UC]
    inp = [u_prev.copy(), True, False]
    X = np.zeros((x_dim, K))
    XH: np.ndarray | None = None
    solved = np.zeros(K, dtype=bool)
    ok = np.ones(K, dtype=bool)
    iters = np.zeros(K, dtype=int)
    qtime = np.zeros(K)
    active = np.zeros(K, dtype=int)
    status: list[str] = []
    in_dist = [d for d in disturbances if d.kind == "input"]
    out_dist = [d for d in disturbances if d.kind == "output"]
    y_true = y0
    k = 0
    t_wall = time.perf_counter()
    ctrl_time = 0.0

    def make(kk: int) -> Trajectory:
        xh = XH[:, :kk] if XH is not None else np.zeros((0, kk))
        chan, info = dict(names or {}), dict(meta or {})
        if guided:
            chan["path"] = list(setpoint.row_names)
            info["guidance"] = setpoint.describe()
        return Trajectory(
            T[:kk],
            Y[:, :kk],
            R[:, :kk],
            U[:, :kk],
            UD[:, :kk],
            xh,
            X[:, :kk],
            solved[:kk],
            iters[:kk],
            qtime[:kk],
            active[:kk],
            ok[:kk],
            status[:kk],
            names=chan,
            limits=dict(limits or {}),
            meta=info,
            u_cmd=UC[:, :kk] if inp[2] else np.zeros((0, kk)),
            path=setpoint.log(kk) if guided else np.zeros((0, kk)),
            y_meas=YM[:, :kk],
        )

    def record_input(kk: int, u_cmd: np.ndarray, udot_cmd: np.ndarray, u_app: np.ndarray, before: tuple) -> None:
        """U, UD, UC at sample kk: the applied input, its rate, the command (``before``: inp at kk − 1)."""
        same = u_app is u_cmd or bool(np.array_equal(u_app, u_cmd))
        U[:, kk] = u_app
        UC[:, kk] = u_cmd
        # the controller's own u̇ where nothing was clipped or disturbed (bit-identical to it), else the
        # rate of what the plant received
        UD[:, kk] = udot_cmd if (same and before[1]) else (u_app - before[0]) / dt
        inp[0], inp[1], inp[2] = u_app, same, before[2] or not same

    def sample(kk: int) -> dict:
        """Sample kk as recorded (views into the arrays: read, do not keep)."""
        return {
            "t": T[kk],
            "y": Y[:, kk],
            "y_meas": YM[:, kk] if sensors is not None else None,
            "r": R[:, kk],
            "u": U[:, kk],
            "udot": UD[:, kk],
            "xhat": XH[:, kk] if XH is not None else None,
            "x": X[:, kk],
            "qp_solved": bool(solved[kk]),
            "qp_iterations": int(iters[kk]),
            "qp_time": float(qtime[kk]),
            "qp_active": int(active[kk]),
        }

    def fail(msg: str, t: float, quantity: str, cause: BaseException | None = None) -> SimulationError:
        traj = make(k)
        traj.meta["stopped"] = msg
        path = None
        if partial_dir is not None:
            from auvsim.outputs import deferred_interrupts

            # a second Ctrl-C/SIGTERM while saving is acted on after the save (the write is atomic anyway)
            with deferred_interrupts(raise_pending=False):
                try:
                    path = str(traj.save(partial_path(partial_dir, meta)))
                except (OSError, AuvsimError):
                    path = None
        where = f"; partial trajectory ({k} samples) saved to {path}" if path else f" after {k} samples"
        err = SimulationError(f"{msg}{where}", time=t, quantity=quantity, trajectory=traj, partial_path=path)
        if cause is not None:
            err.__cause__ = cause
        return err

    if on_sample is not None and hasattr(on_sample, "begin"):
        on_sample.begin(dict(names or {}), dict(limits or {}), dict(meta or {}))
    try:
        for k in range(K):
            t = T[k]
            y = y_true.copy()
            for d in out_dist:
                v = d.value(t)
                if v is not None:
                    y = y + v
            if noise is not None:
                y = y + noise * rng.standard_normal(q)
            y_meas = y if sensors is None else np.asarray(sensors.measure(t, y), dtype=float).reshape(q)
            # the guidance reads what the controller reads: the measured outputs
            r = setpoint.reference(t, y_meas, plant) if guided else setpoint(t)
            meas = Measurement(t=t, y=y_meas, u_prev=u_prev, x=plant.state if state_feedback else None)
            c0 = time.perf_counter()
            move = controller.step(meas, r)
            ctrl_time += time.perf_counter() - c0
            if move.u is not None:
                u = np.asarray(move.u, dtype=float)
                udot = (u - u_prev) / dt
            else:
                udot = np.asarray(move.udot, dtype=float)
                u = u_prev + dt * udot
            chk = float(u.sum()) + float(udot.sum())  # NaN or inf if any entry is
            if chk != chk or chk in (np.inf, -np.inf):
                bad = int(np.flatnonzero(~np.isfinite(u + udot))[0])
                raise fail(f"controller returned a non-finite input at t = {t:.4g} s", t, f"u[{bad}]")
            if move.xhat is not None:
                if XH is None:
                    xhat_dim = np.asarray(move.xhat).size
                    XH = np.zeros((xhat_dim, K))
                XH[:, k] = move.xhat
            u_applied = u
            for d in in_dist:
                v = d.value(t)
                if v is not None:
                    u_applied = u_applied + v
            before = (inp[0], inp[1], inp[2])
            # what the plant will apply; replaced by its own report (applied_input) after the step
            u_sat = u_applied if bounds is None else np.minimum(np.maximum(u_applied, bounds[0]), bounds[1])
            # the command as recorded: the law's own u when the controller saturated it (sent: the saturated u)
            u_rec = u if move.u_unsaturated is None else np.asarray(move.u_unsaturated, dtype=float).reshape(u.shape)
            record_input(k, u_rec, udot, u_sat, before)
            Y[:, k] = y
            if sensors is not None:
                YM[:, k] = y_meas
            R[:, k] = r
            X[:, k] = plant.state
            solved[k] = move.solved
            # a singular decoupling matrix (feedback-linearisation NMPC) is reported, not a QP failure
            ok[k] = move.ok
            iters[k] = move.iterations
            qtime[k] = move.solve_time
            active[k] = move.active
            status.append(move.logged_status())
            # the next integration base: the command as the actuator saturates it (no disturbance)
            u_prev = u if bounds is None else np.minimum(np.maximum(u, bounds[0]), bounds[1])
            if k == K - 1:
                if on_sample is not None:
                    on_sample(k, sample(k))
                break
            y_true = np.asarray(plant.step(u_applied, dt), dtype=float)
            held = getattr(plant, "applied_input", None)
            if held is not None:
                held = np.asarray(held, dtype=float).reshape(-1)
                if held.shape == u_sat.shape and not np.array_equal(held, u_sat):
                    record_input(k, u_rec, udot, held, before)
            if not float(np.abs(y_true).max()) <= DIVERGENCE_BOUND:  # also catches NaN
                i = int(np.argmax(~np.isfinite(y_true) | (np.abs(y_true) > DIVERGENCE_BOUND)))
                name = (names or {}).get("outputs", [f"y{j + 1}" for j in range(q)])[i]
                k += 1
                raise fail(f"the simulation diverged at t = {t + dt:.4g} s: {name} = {y_true[i]!r}", t + dt, f"y[{i}]")
            if on_sample is not None:
                on_sample(k, sample(k))
            if progress is not None:
                progress(k + 1, K)
    except SimulationError as exc:
        if isinstance(exc.trajectory, Trajectory):
            raise
        # a plant's own divergence report (e.g. the vehicle's speed bound): keep its time and quantity,
        # and return (and save) the closed-loop trajectory up to the stop
        raise fail(str(exc), exc.time if np.isfinite(exc.time) else T[k], exc.quantity, exc) from exc
    except KeyboardInterrupt as exc:
        # Ctrl-C, or SIGTERM under auvsim.outputs.interrupt_signals (str(exc) is then the signal's name)
        how = f"interrupted ({exc})" if str(exc) else "interrupted"
        raise fail(f"{how} at t = {T[k]:.4g} s", T[k], "interrupt", exc) from exc
    except (ControllersError, AuvsimError) as exc:
        raise fail(f"{type(exc).__name__} at t = {T[k]:.4g} s: {exc}", T[k], type(exc).__name__, exc) from exc
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        # a numerical failure inside a controller or plant (an overflow of an extreme tuning, a singular solve):
        # the run stops like any other, with what was computed, instead of a traceback
        raise fail(
            f"numerical failure ({type(exc).__name__}) at t = {T[k]:.4g} s: {exc}", T[k], type(exc).__name__, exc
        ) from exc
    traj = make(K)
    traj.meta["wall_time_s"] = time.perf_counter() - t_wall
    traj.meta["controller_time_s"] = ctrl_time
    return traj
