"""Rerun recording streams: :class:`Recorder` (a file, optionally a live viewer too) and the front doors
:func:`record_trajectory`, :func:`record_runs`, :func:`record_partial` (see :mod:`auvsim.recording`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.errors import RecordingError, SimulationError
from auvsim.outputs import check_output
from auvsim.recording.blueprint import _blueprint
from auvsim.recording.layout import (
    APPLICATION_ID,
    _active_limits,
    _bare,
    _channel_names,
    _Layout,
    _names_of,
    _rr,
    is_remus,
    run_slug,
)
from auvsim.recording.writer import TRAIL_ROWS, _Run
from auvsim.trajectory import Trajectory

__all__ = ["VIEWER_PORT", "Recorder", "record_partial", "record_runs", "record_trajectory", "viewer_sink"]

# --------------------------------------------------------------------------------------- live viewer
#: the local viewer's gRPC address (loopback only)
VIEWER_PORT = 9876


def viewer_sink() -> tuple[Any | None, str]:
    """A sink to a local Rerun viewer for ``--view``, or None and why there is none.

    Connects to a viewer already listening on 127.0.0.1:9876, else spawns one (the ``rerun``
    executable) when there is a display. Never opens other than loopback connections and
    never waits for a viewer beyond the spawn itself.

    Returns
    -------
    sink : rerun.GrpcSink or None
    message : str
        What happened (for the user).
    """
    import socket

    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in (
        "darwin",
        "win32",
    )
    url = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
    listening = False
    try:
        with socket.create_connection(("127.0.0.1", VIEWER_PORT), timeout=0.2):
            listening = True
    except OSError:
        pass
    rr = _rr()
    if listening:
        return rr.GrpcSink(url), f"streaming to the Rerun viewer at 127.0.0.1:{VIEWER_PORT}"
    if not has_display:
        return None, "no display (DISPLAY/WAYLAND_DISPLAY unset) and no viewer listening on 127.0.0.1:9876"
    if shutil.which("rerun") is None:
        return None, "no Rerun viewer: the `rerun` executable is not on PATH"
    try:
        rr.spawn(port=VIEWER_PORT, connect=False)
    except Exception as exc:
        return None, f"could not start a Rerun viewer: {exc}"
    return rr.GrpcSink(url), f"streaming to a new Rerun viewer at 127.0.0.1:{VIEWER_PORT}"


def _open_stream(path: Path, tmp: Path, recording_id: str | None, bp, view: bool):
    """A recording stream writing to ``tmp`` (and to a local viewer with ``view``); returns (stream, message)."""
    rr = _rr()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    rec.set_log_time_enabled(False)
    message = None
    if view:
        sink, message = viewer_sink()
        if sink is not None:
            rec.set_sinks(rr.FileSink(str(tmp)), sink, default_blueprint=bp)
            return rec, message
        message += f"; --view falls back to the file {path}"
    rec.save(str(tmp), default_blueprint=bp)
    return rec, message


# --------------------------------------------------------------------------------------- recorder
class Recorder:
    """A Rerun recording written to ``path`` while (or after) a run computes.

    Samples are buffered and sent in columns every ``flush_every`` samples and on
    :meth:`close`; use it as a context manager so that a loop that raises (an error,
    Ctrl-C) still closes a readable file of everything logged so far.

    Parameters
    ----------
    path : str or Path
        The .rrd file (checked with :func:`auvsim.outputs.check_output` before anything runs).
    names : mapping
        ``outputs`` and ``inputs`` channel names (their lengths fix q and r), ``states`` and
        ``model_states`` (the observer model's states) optional.
    limits : mapping, optional
        ``u_min`` … ``y_max`` (lists, None where absent), drawn as lines over the run.
    meta : mapping, optional
        Scenario metadata; ``meta["plant"] == "remus"`` forces the 3D vehicle.
    blueprint : bool
        Write the default blueprint.
    flush_every : int
        Samples per column batch.
    recording_id : str, optional
        Rerun recording id (default: a fresh one).
    has_xhat : bool
        Give the blueprint observer-estimate views.
    info : mapping, optional
        For ``run/info``: ``description``, ``parameters`` (the resolved scenario), anything else.
    metrics : mapping, optional
        :meth:`Trajectory.metrics` for the metrics table of ``run/info``.
    qp : bool
        Give the blueprint the row of QP statistics.
    t_range : (float, float), optional
        The run's first and last sample time: the time-series views open on exactly this
        range (default: the whole timeline, unbounded).
    view : bool
        Also stream to a local Rerun viewer (:func:`viewer_sink`); without one the file
        alone is written and :attr:`view_message` says why.
    n_xhat : int, optional
        Length of the observer estimate (default: from the first sample).

    Raises
    ------
    RecordingError
        When the file cannot be written or rerun is missing.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        names: Mapping,
        limits: Mapping | None = None,
        meta: Mapping | None = None,
        blueprint: bool = True,
        flush_every: int = 200,
        recording_id: str | None = None,
        has_xhat: bool = True,
        info: Mapping | None = None,
        metrics: Mapping | None = None,
        qp: bool = True,
        t_range: tuple[float, float] | None = None,
        view: bool = False,
        n_xhat: int | None = None,
        _runs: Sequence[dict] | None = None,
    ) -> None:
        from auvsim.outputs import temp_path

        self.path = check_output(path, "rrd")
        _rr()
        self._tmp = temp_path(self.path)
        self.flush_every = max(1, int(flush_every))
        self._closed = False
        self._buf: list[dict[str, Any]] = []
        self.view_message: str | None = None
        specs: list[dict[str, Any]] = (
            list(_runs)
            if _runs is not None
            else [{"names": names, "limits": limits, "meta": meta, "info": info, "metrics": metrics, "label": None}]
        )
        for spec in specs:
            nm = spec["names"]
            if "outputs" not in nm or "inputs" not in nm:
                raise RecordingError(f"Recorder needs names['outputs'] and names['inputs'], got keys {sorted(nm)}")
        self._specs = specs
        self._n_xhat = n_xhat
        self._has_xhat = has_xhat
        self._bp_opts: dict[str, Any] = {"blueprint": blueprint, "qp": qp, "t_range": t_range}
        self._recording_id = recording_id
        self._view = view
        self._runs: list[_Run] = []
        self._rec: Any = None  # the rerun RecordingStream, once the stream starts
        if _runs is not None or n_xhat is not None or not has_xhat:
            self._start(n_xhat if n_xhat is not None else 0)

    # the stream starts once the observer's size is known (the first sample, or given)
    def _start(self, n_xhat_default: int, n_x: int = 0, has_meas: bool = False) -> None:
        try:
            multi = len(self._specs) > 1 or self._specs[0].get("label") is not None
            layouts = []
            for spec in self._specs:
                nm = {k: list(v) for k, v in spec["names"].items()}
                nm["states"] = _channel_names(nm, "states", max(n_x, len(nm.get("states", []))), "x")
                nx = spec.get("n_xhat", n_xhat_default)
                label = spec.get("label")
                meas = bool(spec.get("has_meas", has_meas))
                lay = _Layout(nm, nx, prefix=f"runs/{run_slug(label)}/" if multi else "", label=label, has_meas=meas)
                q, r = len(nm["outputs"]), len(nm["inputs"])
                lim = _active_limits(spec.get("limits") or {}, {"y": q, "u": r})
                layouts.append((lay, lim, nm, spec))
            remus = any(is_remus(nm, spec.get("meta") or {}) for _, _, nm, spec in layouts)
            bp = None
            if self._bp_opts["blueprint"]:
                bp = _blueprint(
                    [(lay, lim) for lay, lim, _, _ in layouts],
                    qp=self._bp_opts["qp"],
                    remus=remus,
                    t_range=self._bp_opts["t_range"],
                )
            self._rec, self.view_message = _open_stream(self.path, self._tmp, self._recording_id, bp, self._view)
            if multi and remus:
                self._rec.log("runs", _rr().ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
            for j, (lay, lim, nm, spec) in enumerate(layouts):
                run = _Run(
                    self._rec,
                    lay,
                    lim,
                    spec.get("meta") or {},
                    nm,
                    info=spec.get("info"),
                    metrics=spec.get("metrics"),
                    color=j if multi else None,
                    path=self.path,
                )
                run.log_static()
                self._runs.append(run)
        except BaseException as exc:
            self._closed = True
            self._discard()
            if isinstance(exc, RecordingError) or not isinstance(exc, Exception):
                raise
            raise RecordingError(f"cannot start a recording at {self.path}: {exc}") from exc

    @property
    def n_logged(self) -> int:
        """Samples sent so far (of the first run)."""
        return self._runs[0].n_logged if self._runs else 0

    @property
    def q(self) -> int:
        return len(self._specs[0]["names"]["outputs"])

    @property
    def r(self) -> int:
        return len(self._specs[0]["names"]["inputs"])

    # ---- samples
    def log_sample(
        self,
        k: int,
        t: float,
        *,
        y: Sequence[float],
        r: Sequence[float],
        u: Sequence[float],
        udot: Sequence[float],
        y_meas: Sequence[float] | None = None,
        xhat: Sequence[float] | None = None,
        x: Sequence[float] | None = None,
        qp_iterations: int = 0,
        qp_time: float = 0.0,
        qp_active: int = 0,
        qp_solved: bool = False,
    ) -> None:
        """Buffer one sample (sent every ``flush_every`` samples and on :meth:`close`).

        Parameters
        ----------
        k : int
            Sample index.
        t : float
            Simulated time, s.
        y, r : array_like, shape (q,)
        u, udot : array_like, shape (r,)
        y_meas : array_like, shape (q,), optional
            What the controller saw (the sensors' output); give it at every sample or never.
        xhat, x : array_like, optional
            Observer estimate and plant state.
        qp_iterations, qp_active : int
        qp_time : float
            QP wall time, s.
        qp_solved : bool
        """
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed")
        row: dict[str, Any] = {
            "k": int(k),
            "t": float(t),
            "y": np.asarray(y, dtype=float).reshape(-1),
            "y_meas": np.zeros(0) if y_meas is None else np.asarray(y_meas, dtype=float).reshape(-1),
            "r": np.asarray(r, dtype=float).reshape(-1),
            "u": np.asarray(u, dtype=float).reshape(-1),
            "udot": np.asarray(udot, dtype=float).reshape(-1),
            "xhat": np.zeros(0) if xhat is None else np.asarray(xhat, dtype=float).reshape(-1),
            "x": np.zeros(0) if x is None else np.asarray(x, dtype=float).reshape(-1),
            "qp_iterations": float(qp_iterations),
            "qp_time_us": float(qp_time) * 1e6,
            "qp_active": float(qp_active),
            "qp_solved": 1.0 if qp_solved else 0.0,
        }
        for key, n in (("y", self.q), ("r", self.q), ("u", self.r), ("udot", self.r)):
            if row[key].size != n:
                raise RecordingError(f"log_sample: {key} needs {n} values, got {row[key].size}")
        if row["y_meas"].size not in (0, self.q):
            raise RecordingError(f"log_sample: y_meas needs {self.q} values, got {row['y_meas'].size}")
        if self._rec is None:
            self._start(row["xhat"].size, row["x"].size, has_meas=bool(row["y_meas"].size))
        if row["y_meas"].size and not self._runs[0].lay.y_meas:
            raise RecordingError(
                "log_sample: y_meas given, but the recording started without it (give it from the first sample)"
            )
        self._buf.append(row)
        if len(self._buf) >= self.flush_every:
            self.flush()

    def log_trajectory(self, traj: Trajectory, run: int = 0) -> None:
        """Send a whole trajectory in columns (one batch per entity).

        Parameters
        ----------
        traj : Trajectory
        run : int
            Which run of a multi-run recording (:func:`record_runs`).
        """
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed")
        if self._rec is None:
            self._start(traj.xhat.shape[0])
        self.flush()
        K = traj.n_samples
        w = self._runs[run]
        w.trail_every = max(1, math.ceil(K / TRAIL_ROWS))
        qp = {
            "qp_iterations": traj.qp_iterations.astype(float),
            "qp_time_us": traj.qp_time * 1e6,
            "qp_active": traj.qp_active.astype(float),
            "qp_solved": traj.qp_solved.astype(float),
        }
        ym = traj.y_meas if traj.y_meas.shape[0] else None
        w.send(np.arange(K), traj.t, traj.y, traj.r, traj.u, traj.udot, traj.xhat, traj.x, qp, ym)
        if traj.path.shape[0] and "guidance" in traj.meta:
            zs = [i for i, n in enumerate(traj.names.get("outputs", [])) if _bare(n) == "z"]
            depth = float(np.median(traj.r[zs[0]])) if zs and K else 0.0
            try:
                w.send_path(np.arange(K), traj.t, traj.path, traj.meta["guidance"], depth)
            except Exception as exc:
                raise RecordingError(f"writing the recording {self.path} failed: {exc}") from exc

    def flush(self) -> None:
        """Send the buffered samples."""
        if not self._buf:
            return
        rows, self._buf = self._buf, []

        def stack(key: str) -> np.ndarray:
            sizes = {row[key].size for row in rows}
            if len(sizes) != 1:
                raise RecordingError(f"log_sample: {key} changed size between samples ({sorted(sizes)})")
            return np.stack([row[key] for row in rows], axis=1)

        qp = {k: np.array([row[k] for row in rows]) for k in ("qp_iterations", "qp_time_us", "qp_active", "qp_solved")}
        w = self._runs[0]
        w.trail_every = max(1, self.flush_every // 10)
        w.send(
            np.array([row["k"] for row in rows]),
            np.array([row["t"] for row in rows]),
            stack("y"),
            stack("r"),
            stack("u"),
            stack("udot"),
            stack("xhat"),
            stack("x"),
            qp,
            stack("y_meas"),
        )

    # ---- lifecycle
    def close(self) -> Path:
        """Send what is buffered, close the file and move it to :attr:`path`; returns the path.

        The recording is written to a temporary file next to ``path`` and replaces ``path``
        only once rerun has flushed it completely (:func:`auvsim.outputs.commit_temp`).
        Safe to call twice.
        """
        from auvsim.outputs import commit_temp

        if self._closed:
            return self.path
        try:
            if self._rec is None:
                self._start(0)
            self.flush()
        finally:
            self._closed = True
            try:
                if self._rec is not None:
                    self._rec.flush()
                    self._rec.disconnect()
                commit_temp(self._tmp, self.path)
            except BaseException as exc:
                self._discard()
                if not isinstance(exc, Exception):
                    raise
                raise RecordingError(f"closing the recording {self.path} failed: {exc}") from exc
        return self.path

    def abort(self) -> None:
        """Stop recording and leave :attr:`path` as it was (the temporary file is removed)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._rec is not None:
                self._rec.disconnect()
        except Exception:  # nothing of this recording is kept anyway
            pass
        self._discard()

    def _discard(self) -> None:
        from auvsim.outputs import discard_temp

        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            discard_temp(tmp)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        # also after an exception: what was logged so far is a readable recording
        self.close()


# --------------------------------------------------------------------------------------- front doors
def _metrics_of(traj: Trajectory) -> dict | None:
    try:
        return traj.metrics()
    except Exception:  # a run too short for metrics still records
        return None


def _with_stop(err_or_traj: SimulationError | Trajectory) -> Trajectory:
    if not isinstance(err_or_traj, SimulationError):
        return err_or_traj
    traj = err_or_traj.trajectory
    if traj is None:
        raise RecordingError(f"the run stopped with nothing to record: {err_or_traj}")
    # every field kept (u_cmd, y_meas, path, …: a copy field by field had dropped u_cmd), the stop reason added
    return dataclasses.replace(traj, meta={**traj.meta, "stopped": str(err_or_traj)})


def record_trajectory(
    traj: Trajectory,
    path: str | Path,
    *,
    blueprint: bool = True,
    recording_id: str | None = None,
    info: Mapping | None = None,
    view: bool = False,
) -> Path:
    """Write ``traj`` as a Rerun recording (the entity paths of this module's table).

    Parameters
    ----------
    traj : Trajectory
    path : str or Path
        The .rrd file; parents are created. Written atomically: ``path`` is either left
        as it was or replaced by the complete recording.
    blueprint : bool
        Include the default blueprint.
    recording_id : str, optional
    info : mapping, optional
        ``description`` and ``parameters`` (the resolved scenario) for ``run/info``.
    view : bool
        Also stream to a local Rerun viewer when one can be reached (see :func:`viewer_sink`).

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        Unwritable path, or rerun failed.
    """
    return record_runs([traj], path, blueprint=blueprint, recording_id=recording_id, infos=[info], view=view)


def record_runs(
    trajs: Sequence[Trajectory | SimulationError],
    path: str | Path,
    labels: Sequence[str] | None = None,
    *,
    infos: Sequence[Mapping | None] | None = None,
    blueprint: bool = True,
    recording_id: str | None = None,
    view: bool = False,
) -> Path:
    """Write several runs into one recording, overlaid in the same views.

    With ``labels`` (or more than one run) each run's tree is under ``runs/<label>/`` and its
    series are named ``"<label>: <channel>"``; one run without labels is laid out as
    :func:`record_trajectory` does.

    Parameters
    ----------
    trajs : sequence of Trajectory or SimulationError
        The runs (a stopped run's partial trajectory, with its stop reason).
    path : str or Path
    labels : sequence of str, optional
        One per run (default: the scenario names, numbered when repeated).
    infos : sequence of mapping, optional
        Per run, ``description`` and ``parameters`` for its ``run/info``.
    blueprint : bool
    recording_id : str, optional
    view : bool

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        No runs, a label count that does not match, an unwritable path, or rerun failed.
    """
    done: list[Trajectory] = [_with_stop(t) for t in trajs]
    if not done:
        raise RecordingError("record_runs: no runs to record")
    for tr in done:
        if not isinstance(tr, Trajectory):
            raise RecordingError(f"record_runs needs Trajectory objects, got {type(tr).__name__}")
    infos = list(infos) if infos is not None else [None] * len(done)
    if len(infos) != len(done):
        raise RecordingError(f"record_runs: {len(done)} runs but {len(infos)} infos")
    if labels is None and len(done) > 1:
        labels = [str(tr.meta.get("scenario") or f"run{j + 1}") for j, tr in enumerate(done)]
    if labels is not None:
        labels = [str(s) for s in labels]
        if len(labels) != len(done):
            raise RecordingError(f"record_runs: {len(done)} runs but {len(labels)} labels")
        slugs = [run_slug(s) for s in labels]
        if len(set(slugs)) != len(slugs):  # the same scenario twice: number them
            labels = [f"{lab} #{j + 1}" for j, lab in enumerate(labels)]
    specs = [
        {
            "names": _names_of(tr),
            "limits": tr.limits,
            "meta": tr.meta,
            "info": info,
            "metrics": _metrics_of(tr) if tr.n_samples else None,
            "label": None if labels is None else labels[j],
            "n_xhat": tr.xhat.shape[0],
            "has_meas": bool(tr.y_meas.shape[0]),
        }
        for j, (tr, info) in enumerate(zip(done, infos, strict=True))
    ]
    nonempty = [tr for tr in done if tr.n_samples]
    t_range = (min(tr.t[0] for tr in nonempty), max(tr.t[-1] for tr in nonempty)) if nonempty else None
    rec = Recorder(
        path,
        names=specs[0]["names"],
        blueprint=blueprint,
        recording_id=recording_id,
        qp=any(bool(tr.qp_solved.any()) for tr in done),
        t_range=t_range,
        view=view,
        _runs=specs,
    )
    try:
        for j, tr in enumerate(done):
            rec.log_trajectory(tr, run=j)
    except BaseException:
        rec.abort()  # all or nothing: a failed write leaves the previous file in place
        raise
    out = rec.close()
    if rec.view_message:
        print(f"auvsim: --view: {rec.view_message}", file=sys.stderr)
    return out


def record_partial(
    err_or_traj: SimulationError | Trajectory,
    path: str | Path,
    *,
    blueprint: bool = True,
    info: Mapping | None = None,
    view: bool = False,
) -> Path:
    """Record what a run computed before it stopped.

    Parameters
    ----------
    err_or_traj : SimulationError or Trajectory
        The runner's error (its ``.trajectory`` is recorded, with the stop reason in
        ``run/info``) or a trajectory.
    path : str or Path
    blueprint : bool
    info : mapping, optional
    view : bool

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        When there is nothing to record or the file cannot be written.
    """
    traj = _with_stop(err_or_traj)
    if not isinstance(traj, Trajectory):
        raise RecordingError(f"record_partial needs a SimulationError or a Trajectory, got {type(traj).__name__}")
    return record_trajectory(traj, path, blueprint=blueprint, info=info, view=view)
