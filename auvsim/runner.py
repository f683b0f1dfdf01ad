"""The closed loop of one run: the only place that knows both plant and controller.

One step at t_i = iΔt (the order is :meth:`auvsim.loop.ClosedLoop.run`, shared with the batched runner
:func:`auvsim.batch.runner.run_batch`; this module says how one run's plant, controller and set-point are read
and logged):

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
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from auvsim.errors import AuvsimError, SimulationError
from auvsim.loop import (
    DIVERGENCE_BOUND,
    ClosedLoop,
    Disturbance,
    Disturbances,
    MeasurementNoise,
    divergence_stop,
    error_stop,
    input_rate,
    nonfinite_stop,
)
from auvsim.plants.bounds import input_bounds
from auvsim.schedule import Schedule
from auvsim.trajectory import Trajectory
from controllers.base import Measurement
from controllers.errors import ControllersError

#: the old private name of :func:`auvsim.plants.bounds.input_bounds`, still importable here
_input_bounds = input_bounds

__all__ = ["DIVERGENCE_BOUND", "Disturbance", "GuidedSetpoint", "Schedule", "partial_path", "run"]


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


def _run(plant, controller, **kw) -> Trajectory:
    loop = _SingleLoop(plant, controller, **kw)
    loop.run()
    return loop.result()


class _SingleLoop(ClosedLoop):
    """One run of :func:`run`: the phases of :class:`~auvsim.loop.ClosedLoop` on arrays (q,), (r,), logged into
    (·, K) arrays; a stop raises :class:`~auvsim.errors.SimulationError` with the trajectory so far."""

    def __init__(
        self,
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
    ) -> None:
        K = round(duration / dt) + 1
        self.plant, self.controller, self.setpoint, self.sensors = plant, controller, setpoint, sensors
        self.dt, self.limits, self.names, self.progress = dt, limits, names, progress
        self.partial_dir, self.state_feedback, self.on_sample = partial_dir, state_feedback, on_sample
        y0 = np.asarray(plant.reset(), dtype=float)
        q = self.q = y0.size
        self.u_prev = np.asarray(plant.u0, dtype=float).copy()
        r_dim = self.u_prev.size
        x_dim = np.asarray(plant.state).size
        self.noise = MeasurementNoise([noise_std], [seed], q)
        if sensors is not None:
            sensors.reset()
            if hasattr(sensors, "describe"):  # the sensors' parameters travel with the trajectory (and its .npz)
                meta = {**(meta or {}), "sensors": sensors.describe()}
        self.meta = meta
        controller.reset(y0, self.u_prev)
        self.guided = isinstance(setpoint, GuidedSetpoint)
        if self.guided:
            setpoint.reset()
        self.T = np.arange(K) * dt
        self.Y = np.zeros((q, K))
        self.YM = np.zeros((q if sensors is not None else 0, K))  # what the controller saw (sensors only)
        self.R = np.zeros((q, K))
        self.U = np.zeros((r_dim, K))
        self.UD = np.zeros((r_dim, K))
        self.UC = np.zeros((r_dim, K))  # the command, kept when it differs from U anywhere
        self.bounds = input_bounds(plant, r_dim)
        # input bookkeeping: (applied over the previous interval, it equalled the command, U differs from UC)
        self.inp: tuple = (self.u_prev.copy(), True, False)
        self.X = np.zeros((x_dim, K))
        self.XH: np.ndarray | None = None
        self.solved = np.zeros(K, dtype=bool)
        self.ok = np.ones(K, dtype=bool)
        self.iters = np.zeros(K, dtype=int)
        self.qtime = np.zeros(K)
        self.active = np.zeros(K, dtype=int)
        self.status: list[str] = []
        self.din = Disturbances([disturbances], "input", r_dim, single=True)
        self.dout = Disturbances([disturbances], "output", q, single=True)
        self.out_names = (names or {}).get("outputs", [f"y{j + 1}" for j in range(q)])
        self.y_true = y0
        self.y_meas = y0
        self.k = 0
        self.t_wall = time.perf_counter()
        self.ctrl_time = 0.0
        if on_sample is not None and hasattr(on_sample, "begin"):
            on_sample.begin(dict(names or {}), dict(limits or {}), dict(meta or {}))

    # -- the phases -----------------------------------------------------------------------------------------

    def measure(self, k: int, t: float) -> np.ndarray:
        self.k = k
        y = self.y_true.copy()
        if self.dout.n:
            y = self.dout.add(t, y)
        if self.noise.noisy:
            y = self.noise.add(k, y, 0)
        sensors = self.sensors
        self.y_meas = y if sensors is None else np.asarray(sensors.measure(t, y), dtype=float).reshape(self.q)
        return y

    def reference(self, t: float, y: np.ndarray) -> np.ndarray:
        # the guidance reads what the controller reads: the measured outputs
        r: np.ndarray = self.setpoint.reference(t, self.y_meas, self.plant) if self.guided else self.setpoint(t)
        return r

    def control(self, k: int, t: float, y: np.ndarray, r: np.ndarray) -> tuple:
        plant, u_prev, dt = self.plant, self.u_prev, self.dt
        meas = Measurement(t=t, y=self.y_meas, u_prev=u_prev, x=plant.state if self.state_feedback else None)
        c0 = time.perf_counter()
        move = self.controller.step(meas, r)
        self.ctrl_time += time.perf_counter() - c0
        if move.u is not None:
            u = np.asarray(move.u, dtype=float)
            udot = (u - u_prev) / dt
        else:
            udot = np.asarray(move.udot, dtype=float)
            u = u_prev + dt * udot
        chk = float(u.sum()) + float(udot.sum())  # NaN or inf if any entry is
        if chk != chk or chk in (np.inf, -np.inf):
            raise self.fail(*nonfinite_stop(u, udot, t))
        if move.xhat is not None:
            if self.XH is None:
                self.XH = np.zeros((np.asarray(move.xhat).size, self.T.size))
            self.XH[:, k] = move.xhat
        # the command as recorded: the law's own u when the controller saturated it (sent: the saturated u)
        u_rec = u if move.u_unsaturated is None else np.asarray(move.u_unsaturated, dtype=float).reshape(u.shape)
        return y, r, u, udot, u_rec, move

    def record_input(self, k: int, u_cmd: np.ndarray, udot: np.ndarray, u_app: np.ndarray, before: tuple) -> None:
        """U, UD, UC at sample k: the applied input, its rate, the command (``before``: :attr:`inp` at k − 1)."""
        rate, same = input_rate(u_app, u_cmd, udot, before[0], before[1], self.dt)
        self.U[:, k] = u_app
        self.UC[:, k] = u_cmd
        self.UD[:, k] = rate
        self.inp = (u_app, same, before[2] or not same)

    def record(self, k, y, r, u_cmd, udot, u_sat, move) -> None:
        self.pending = (u_cmd, udot, u_sat, self.inp)  # a plant's report of what it held re-records the input
        self.record_input(k, u_cmd, udot, u_sat, self.inp)
        self.Y[:, k] = y
        if self.sensors is not None:
            self.YM[:, k] = self.y_meas
        self.R[:, k] = r
        self.X[:, k] = self.plant.state
        self.solved[k] = move.solved
        # a singular decoupling matrix (feedback-linearisation NMPC) is reported, not a QP failure
        self.ok[k] = move.ok
        self.iters[k] = move.iterations
        self.qtime[k] = move.solve_time
        self.active[k] = move.active
        self.status.append(move.logged_status())

    def advance(self, k: int, t: float, u_applied: np.ndarray) -> None:
        plant = self.plant
        y_true = self.y_true = np.asarray(plant.step(u_applied, self.dt), dtype=float)
        held = getattr(plant, "applied_input", None)
        if held is not None:
            u_cmd, udot, u_sat, before = self.pending
            held = np.asarray(held, dtype=float).reshape(-1)
            if held.shape == u_sat.shape and not np.array_equal(held, u_sat):
                self.record_input(k, u_cmd, udot, held, before)
        if not float(np.abs(y_true).max()) <= DIVERGENCE_BOUND:  # also catches NaN
            self.k = k + 1
            raise self.fail(*divergence_stop(y_true, t + self.dt, self.out_names))

    def finished(self, k: int, *, last: bool) -> bool:
        if self.on_sample is not None:
            self.on_sample(k, self.sample_record(k))
        if not last and self.progress is not None:
            self.progress(k + 1, self.T.size)
        return True

    # -- the record and the stops ---------------------------------------------------------------------------

    def run(self) -> None:
        T = self.T
        try:
            super().run()
        except SimulationError as exc:
            if isinstance(exc.trajectory, Trajectory):
                raise
            # a plant's own divergence report (e.g. the vehicle's speed bound): keep its time and quantity,
            # and return (and save) the closed-loop trajectory up to the stop
            raise self.fail(str(exc), exc.time if np.isfinite(exc.time) else T[self.k], exc.quantity, exc) from exc
        except KeyboardInterrupt as exc:
            # Ctrl-C, or SIGTERM under auvsim.outputs.interrupt_signals (str(exc) is then the signal's name)
            how = f"interrupted ({exc})" if str(exc) else "interrupted"
            raise self.fail(f"{how} at t = {T[self.k]:.4g} s", T[self.k], "interrupt", exc) from exc
        except (ControllersError, AuvsimError) as exc:
            raise self.fail(*error_stop(exc, T[self.k]), exc) from exc
        except (ArithmeticError, np.linalg.LinAlgError) as exc:
            # a numerical failure inside a controller or plant (an overflow of an extreme tuning, a singular
            # solve): the run stops like any other, with what was computed, instead of a traceback
            t = T[self.k]
            msg = f"numerical failure ({type(exc).__name__}) at t = {t:.4g} s: {exc}"
            raise self.fail(msg, t, type(exc).__name__, exc) from exc

    def result(self) -> Trajectory:
        """The whole run's trajectory, with its wall and controller time."""
        traj = self.make(self.T.size)
        traj.meta["wall_time_s"] = time.perf_counter() - self.t_wall
        traj.meta["controller_time_s"] = self.ctrl_time
        return traj

    def make(self, kk: int) -> Trajectory:
        """The trajectory of the first kk samples."""
        xh = self.XH[:, :kk] if self.XH is not None else np.zeros((0, kk))
        chan, info = dict(self.names or {}), dict(self.meta or {})
        if self.guided:
            chan["path"] = list(self.setpoint.row_names)
            info["guidance"] = self.setpoint.describe()
        return Trajectory(
            self.T[:kk],
            self.Y[:, :kk],
            self.R[:, :kk],
            self.U[:, :kk],
            self.UD[:, :kk],
            xh,
            self.X[:, :kk],
            self.solved[:kk],
            self.iters[:kk],
            self.qtime[:kk],
            self.active[:kk],
            self.ok[:kk],
            self.status[:kk],
            names=chan,
            limits=dict(self.limits or {}),
            meta=info,
            u_cmd=self.UC[:, :kk] if self.inp[2] else np.zeros((0, kk)),
            path=self.setpoint.log(kk) if self.guided else np.zeros((0, kk)),
            y_meas=self.YM[:, :kk],
        )

    def sample_record(self, k: int) -> dict:
        """Sample k as recorded (views into the arrays: read, do not keep)."""
        return {
            "t": self.T[k],
            "y": self.Y[:, k],
            "y_meas": self.YM[:, k] if self.sensors is not None else None,
            "r": self.R[:, k],
            "u": self.U[:, k],
            "udot": self.UD[:, k],
            "xhat": self.XH[:, k] if self.XH is not None else None,
            "x": self.X[:, k],
            "qp_solved": bool(self.solved[k]),
            "qp_iterations": int(self.iters[k]),
            "qp_time": float(self.qtime[k]),
            "qp_active": int(self.active[k]),
        }

    def fail(self, msg: str, t: float, quantity: str, cause: BaseException | None = None) -> SimulationError:
        """The SimulationError of a stop at t, carrying (and, with ``partial_dir``, saving) the first k samples."""
        k = self.k
        traj = self.make(k)
        traj.meta["stopped"] = msg
        path = None
        if self.partial_dir is not None:
            from auvsim.outputs import deferred_interrupts

            # a second Ctrl-C/SIGTERM while saving is acted on after the save (the write is atomic anyway)
            with deferred_interrupts(raise_pending=False):
                try:
                    path = str(traj.save(partial_path(self.partial_dir, self.meta)))
                except (OSError, AuvsimError):
                    path = None
        where = f"; partial trajectory ({k} samples) saved to {path}" if path else f" after {k} samples"
        err = SimulationError(f"{msg}{where}", time=t, quantity=quantity, trajectory=traj, partial_path=path)
        if cause is not None:
            err.__cause__ = cause
        return err
