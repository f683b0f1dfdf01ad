"""Closed-loop results: time-last arrays with named channels, metrics, .npz save/load.

Shapes (K samples): ``t`` (K,), ``y`` and ``r`` (q, K), ``u`` and ``udot`` (r, K),
``u_cmd`` (r, K) or (0, K), ``y_meas`` (q, K) or (0, K), ``xhat`` (n_a, K), ``x`` (n, K), QP statistics (K,),
``path`` (G, K) or (0, K).
The same for SISO and MIMO.
"""

from __future__ import annotations

import importlib
import json
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.errors import AuvsimError
from controllers.base import MoveStatus, parse_status

__all__ = ["Trajectory", "channel_unit", "path_metrics", "register_plotter", "split_channel", "step_metrics"]

_ARRAYS = (
    "t",
    "y",
    "r",
    "u",
    "udot",
    "xhat",
    "x",
    "qp_solved",
    "qp_iterations",
    "qp_time",
    "qp_active",
    "qp_ok",
    "u_cmd",
    "path",
    "y_meas",
)
#: arrays that files written before they existed lack (load gives the field's default)
_OPTIONAL = ("u_cmd", "path", "y_meas")
#: optional arrays written only when they have rows (a run without sensors writes the same file as before them)
_SAVED_IF_ROWS = ("y_meas",)

#: settling band of the 2 % settling time
SETTLING_BAND = 0.02
#: a set-point step smaller than this (relative to max(1, |r|)) has no rise time or overshoot
STEP_THRESHOLD = 1e-3


def _names(names: dict, key: str, n: int, prefix: str) -> list[str]:
    got = list(names.get(key) or [])
    return got if len(got) == n else [f"{prefix}{i + 1}" for i in range(n)]


_UNIT = re.compile(r"\[([^\]]+)\]\s*$")


def split_channel(name: str) -> tuple[str, str | None]:
    """A channel name's quantity and unit: ``"z [m]"`` -> ``("z", "m")``, ``"SME"`` -> ``("SME", None)``.

    The one reading of the ``"quantity [unit]"`` convention of plant channel names (build's unit checks,
    the recordings, the figures and the data frames all use it).
    """
    m = _UNIT.search(name)
    if m is None:
        return name.strip(), None
    return name[: m.start()].strip(), m.group(1).strip() or None


def channel_unit(name: str) -> str | None:
    """The unit of a channel name (``"delta_r [rad]"`` -> ``"rad"``), None when it carries none."""
    return split_channel(name)[1]


def _optional(module: str):
    """Import an optional dependency of the data-frame methods, or say which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise AuvsimError(
            f"{module} is not installed; it is an optional dependency of auvsim: "
            f'pip install "auvsim[api]" (or: pip install {module})'
        ) from None


def _nan_to_none(v: float | None) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def step_metrics(t: np.ndarray, y: np.ndarray, r: np.ndarray) -> dict:
    """Step-response metrics of one output channel.

    The step is the last change of the set-point (or t = 0): from y at that instant to the
    set-point after it. Rise time 10–90 % of the step, 2 % settling time, overshoot in %
    of the step; IAE over the whole run; final error r − y at the end.

    Parameters
    ----------
    t : ndarray, shape (K,)
    y, r : ndarray, shape (K,)

    Returns
    -------
    dict
        ``rise_time``, ``settling_time`` (s, None when not reached or no step),
        ``overshoot`` (%), ``iae``, ``final_error``.
    """
    iae = float(np.sum(np.abs(r - y)[:-1] * np.diff(t))) if t.size > 1 else 0.0
    out = {"rise_time": None, "settling_time": None, "overshoot": None, "iae": iae, "final_error": float(r[-1] - y[-1])}
    changes = np.flatnonzero(np.abs(np.diff(r)) > 0)
    k0 = int(changes[-1] + 1) if changes.size else 0
    target = float(r[-1])
    start = float(y[k0])
    delta = target - start
    if abs(delta) < STEP_THRESHOLD * max(1.0, abs(target)):
        return out  # a regulated output (no step worth measuring): only IAE and final error
    ts, frac = t[k0:] - t[k0], (y[k0:] - start) / delta
    i10 = np.flatnonzero(frac >= 0.1)
    i90 = np.flatnonzero(frac >= 0.9)
    if i10.size and i90.size:
        out["rise_time"] = float(ts[i90[0]] - ts[i10[0]])
    outside = np.flatnonzero(np.abs(frac - 1.0) > SETTLING_BAND)
    if outside.size == 0:
        out["settling_time"] = 0.0
    elif outside[-1] < frac.size - 1:
        out["settling_time"] = float(ts[outside[-1] + 1])
    out["overshoot"] = float(max(0.0, (np.max(frac) - 1.0) * 100.0))
    return out


def path_metrics(t: np.ndarray, path: np.ndarray, n_legs: int) -> dict:
    """Path-following metrics of a guided run.

    Parameters
    ----------
    t : ndarray, shape (K,)
        s.
    path : ndarray, shape (len(PATH_ROWS), K)
        The guidance record (:meth:`auvsim.guidance.Guidance.log`, rows
        :data:`auvsim.guidance.PATH_ROWS`: cross-track error m, progress, leg index, ...).
    n_legs : int
        W − 1.

    Returns
    -------
    dict
        ``cross_track_rms``, ``cross_track_max`` (m, over the samples up to the completion, or the whole run
        when the path was not completed), ``along_track_progress`` (the largest fraction of the total path
        length covered, 0…1: completed legs plus the along-track position on the current one, clipped to it),
        ``completion_time`` (s at the first sample with the last waypoint inside the circle of acceptance;
        None when it was never reached) and ``completed`` (completion_time is not None).
    """
    if path.shape[1] == 0:
        return {
            "cross_track_rms": None,
            "cross_track_max": None,
            "along_track_progress": 0.0,
            "completion_time": None,
            "completed": False,
        }
    done = np.flatnonzero(path[2] >= n_legs)
    end = int(done[0]) + 1 if done.size else path.shape[1]
    e = path[0, :end]
    return {
        "cross_track_rms": float(np.sqrt(np.mean(e * e))),
        "cross_track_max": float(np.max(np.abs(e))),
        "along_track_progress": float(np.max(path[1])),
        "completion_time": float(t[done[0]]) if done.size else None,
        "completed": bool(done.size),
    }


#: the function that draws a trajectory (:meth:`Trajectory.plot`), registered by :mod:`auvsim.plotting` when it is
#: imported; until then :meth:`Trajectory.plot` loads :data:`PLOT_BACKEND` by name (as pandas loads its plotting
#: backend), so this module, below the figures, imports nothing of them
_PLOTTER: Callable[..., Any] | None = None
#: the module that registers the default plotter
PLOT_BACKEND = "auvsim.plotting"


def register_plotter(fn: Callable[..., Any]) -> None:
    """Make ``fn(traj, path, *, title)`` the function :meth:`Trajectory.plot` draws with."""
    global _PLOTTER
    _PLOTTER = fn


@dataclass
class Trajectory:
    """A closed-loop run.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times t_i, s.
    y, r : ndarray, shape (q, K)
        Output and set-point at t_i: y is the plant's output plus any output disturbance (and the white noise of
        ``simulation.noise_std``, when given) — the truth the metrics and limits are computed on.
    u, udot : ndarray, shape (r, K)
        The input the plant received and applied over [t_i, t_i + Δt) — the controller's command plus any
        input disturbance, after the plant's own saturation (``plant.applied_input``, e.g. the vehicle's
        fin clip at ±fin_max) — and its rate u̇(t_i) = (u(t_i) − u(t_i − Δt))/Δt (the controller's u̇
        itself wherever nothing was clipped or disturbed). The limits' violations are computed on these.
        The last sample's input is never held (the run ends): it is recorded as the plant would apply it.
    u_cmd : ndarray, shape (r, K) or (0, K)
        The controller's command u(t_i) when it differs from ``u`` at any sample (a clipped fin, an input
        disturbance); shape (0, K) — no rows — when ``u`` is the command everywhere (then
        :attr:`command` is ``u``). Files written before this field existed load with no rows.
    y_meas : ndarray, shape (q, K) or (0, K)
        What the controller saw of y at t_i (``Measurement.y``) when the run had sensors (``[sensors]``,
        :mod:`auvsim.sensors`): y where no sensor is configured, else the sensor's latest sample (noise, bias,
        hold); shape (0, K) — no rows — without sensors (then the controller saw ``y``, :attr:`measured`).
        Files written before this field existed, or without sensors, load with no rows.
    xhat : ndarray, shape (n_a, K)
        Observer estimate at t_i (empty rows for controllers without one).
    x : ndarray, shape (n, K)
        Plant state at t_i.
    qp_solved, qp_ok : ndarray of bool, shape (K,)
        Whether a QP ran at t_i, and whether it ended optimal.
    qp_iterations, qp_active : ndarray of int, shape (K,)
    qp_time : ndarray, shape (K,)
        QP wall time, s.
    qp_status : list of str
        Per-sample status.
    names : dict
        ``outputs``, ``inputs``, ``states`` channel names.
    limits : dict
        ``u_min`` … ``y_max`` as lists (None when absent), for metrics and plots.
    meta : dict
        Scenario name, controller, timings, anything JSON-serialisable; ``meta["guidance"]`` the path and the
        guidance law's parameters of a guided run (:meth:`auvsim.guidance.Guidance.describe`).
    path : ndarray, shape (G, K) or (0, K)
        A guided run's per-sample guidance record (rows ``names["path"]``, :data:`auvsim.guidance.PATH_ROWS`:
        cross-track error, progress, leg, look-ahead point, LOS course, ILOS integral); no rows otherwise.
    """

    t: np.ndarray
    y: np.ndarray
    r: np.ndarray
    u: np.ndarray
    udot: np.ndarray
    xhat: np.ndarray
    x: np.ndarray
    qp_solved: np.ndarray
    qp_iterations: np.ndarray
    qp_time: np.ndarray
    qp_active: np.ndarray
    qp_ok: np.ndarray
    qp_status: list[str] = field(default_factory=list)
    names: dict = field(default_factory=dict)
    limits: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    u_cmd: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    y_meas: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def __post_init__(self) -> None:
        self.path = np.asarray(self.path, dtype=float)
        if self.path.size == 0:
            self.path = np.zeros((0, np.asarray(self.t).size))
        elif self.path.ndim != 2 or self.path.shape[1] != np.asarray(self.t).size:
            raise AuvsimError(f"Trajectory: path has shape {self.path.shape} for {np.asarray(self.t).size} samples")
        self.y_meas = np.asarray(self.y_meas, dtype=float)
        if self.y_meas.size == 0:
            self.y_meas = np.zeros((0, np.asarray(self.t).size))
        elif self.y_meas.shape != np.shape(self.y):
            raise AuvsimError(f"Trajectory: y_meas has shape {self.y_meas.shape}, y has {np.shape(self.y)}")
        self.u_cmd = np.asarray(self.u_cmd, dtype=float)
        if self.u_cmd.size == 0:
            self.u_cmd = np.zeros((0, np.asarray(self.t).size))
        elif self.u_cmd.shape != np.shape(self.u):
            raise AuvsimError(f"Trajectory: u_cmd has shape {self.u_cmd.shape}, u has {np.shape(self.u)}")

    @property
    def n_samples(self) -> int:
        """K."""
        return int(self.t.size)

    @property
    def measured(self) -> np.ndarray:
        """What the controller saw of the outputs, shape (q, K): ``y_meas`` when stored, else ``y``."""
        return self.y_meas if self.y_meas.shape[0] else self.y

    @property
    def command(self) -> np.ndarray:
        """The controller's command, shape (r, K): ``u_cmd`` when stored, else ``u``."""
        return self.u_cmd if self.u_cmd.shape[0] else self.u

    def truncated(self, k: int) -> Trajectory:
        """The first ``k`` samples."""
        kw = {a: getattr(self, a)[..., :k] for a in _ARRAYS}
        return Trajectory(
            **kw, qp_status=self.qp_status[:k], names=self.names, limits=self.limits, meta=dict(self.meta)
        )

    # ----------------------------------------------------------------- metrics
    def violations(self) -> dict:
        """Largest violation of each limit (0 when held), in the limit's units.

        On what the plant received: ``u`` and ``udot`` (not the command ``u_cmd``), and on ``y`` (not on the
        sensors' ``y_meas``).
        """
        out = {}
        for key, series, sign in (
            ("udot_min", self.udot, -1),
            ("udot_max", self.udot, 1),
            ("u_min", self.u, -1),
            ("u_max", self.u, 1),
            ("y_min", self.y, -1),
            ("y_max", self.y, 1),
        ):
            lim = self.limits.get(key)
            if lim is None:
                continue
            lim = np.asarray([np.nan if v is None else v for v in lim], dtype=float)
            if not np.any(np.isfinite(lim)) or series.shape[1] == 0:
                continue
            diff = sign * (series - lim[:, None])
            diff = np.where(np.isfinite(lim)[:, None], diff, -np.inf)
            out[key] = float(max(0.0, np.max(diff)))
        return out

    def metrics(self) -> dict:
        """Per-output step metrics, constraint violations and QP statistics (the ``--json`` body).

        ``input_applied``: ``samples_differing`` (samples where the command ``u_cmd`` differs from the
        applied ``u``) and ``max_difference`` (largest |u_cmd − u|, the input's units); 0 when none. With sensors
        (``y_meas`` stored), ``sensors``: per measured output, ``name``, ``key`` (its ``[sensors]`` table),
        ``mean_error`` and ``std_error`` of y_meas − y (the output's unit); the step metrics stay on the true y.
        ``path`` (guided runs only): :meth:`path_metrics`.
        """
        outputs = []
        for i in range(self.y.shape[0]):
            m = step_metrics(self.t, self.y[i], self.r[i])
            m = {k: (_nan_to_none(v) if isinstance(v, float) or v is None else v) for k, v in m.items()}
            m["name"] = self.names.get("outputs", [f"y{i + 1}"] * (i + 1))[i]
            outputs.append(m)
        times = self.qp_time[self.qp_solved & (self.qp_time > 0)] * 1e6
        qp = {
            "solves": int(np.count_nonzero(self.qp_solved)),
            "qp_calls": int(times.size),
            "median_us": float(np.median(times)) if times.size else 0.0,
            "p99_us": float(np.percentile(times, 99)) if times.size else 0.0,
            "failures": int(np.count_nonzero(self.qp_solved & ~self.qp_ok)),
            "mean_iterations": float(np.mean(self.qp_iterations[self.qp_solved])) if self.qp_solved.any() else 0.0,
            "held": sum(1 for s in self.qp_status if parse_status(s)[0] == MoveStatus.HOLD),
            "softened": sum(1 for s in self.qp_status if parse_status(s)[0] == MoveStatus.SOFT),
            "singular": sum(1 for s in self.qp_status if s == MoveStatus.SINGULAR_BETA),
        }
        gap = np.abs(self.u_cmd - self.u) if self.u_cmd.shape[0] else np.zeros((0, self.n_samples))
        applied = {
            "samples_differing": int(np.count_nonzero(np.any(gap > 0, axis=0))) if gap.size else 0,
            "max_difference": float(np.max(gap)) if gap.size else 0.0,
        }
        out = {"outputs": outputs, "constraints": self.violations(), "qp": qp, "input_applied": applied}
        if self.path.shape[0]:
            out["path"] = self.path_metrics()
        if self.y_meas.shape[0]:
            out["sensors"] = self._sensor_metrics()
        return out

    def path_metrics(self) -> dict:
        """A guided run's path metrics (:func:`path_metrics`): ``cross_track_rms``,
        ``cross_track_max`` (m), ``along_track_progress`` (0…1), ``completion_time`` (s, None when the last
        waypoint was not reached), ``completed``. The ``path`` block of ``--json``."""
        return path_metrics(self.t, self.path, int(self.meta.get("guidance", {}).get("legs", 0)))

    def _sensor_metrics(self) -> list[dict]:
        """Per measured output (``meta["sensors"]``, else every output): the mean and the standard deviation of
        the measurement error y_meas − y over the run, in the output's unit."""
        outs = _names(self.names, "outputs", self.y.shape[0], "y")
        described = self.meta.get("sensors") or {}
        rows = []
        for i, name in enumerate(outs):
            if described and name not in described:
                continue
            err = self.y_meas[i] - self.y[i]
            rows.append(
                {
                    "name": name,
                    "key": (described.get(name) or {}).get("key"),
                    "mean_error": float(np.mean(err)) if err.size else 0.0,
                    "std_error": float(np.std(err)) if err.size else 0.0,
                }
            )
        return rows

    # -------------------------------------------------------------- save/load
    def save(self, path: str | Path) -> Path:
        """Write an .npz (arrays plus a JSON header) atomically; returns the path.

        The archive goes to a temporary file in the same directory, is fsynced and then
        replaces ``path`` (:func:`auvsim.outputs.atomic_file`): a process killed while saving
        leaves the previous file (or none), never a truncated one.

        Parameters
        ----------
        path : str or Path
            ``.npz`` is appended when the suffix differs; parents are created.

        Returns
        -------
        Path
        """
        from auvsim.outputs import atomic_file

        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        header = json.dumps(
            {"qp_status": self.qp_status, "names": self.names, "limits": self.limits, "meta": self.meta}, default=str
        )
        with atomic_file(path) as fh:
            arrays = {a: getattr(self, a) for a in _ARRAYS if a not in _SAVED_IF_ROWS or getattr(self, a).shape[0]}
            np.savez_compressed(fh, header=np.array(header), **arrays)
        return path

    # ------------------------------------------------------------ data frames
    def _channels(self) -> list[tuple[str, list[str], np.ndarray]]:
        """(signal, channel names, array (c, K)) for every per-channel signal."""
        q, r = self.y.shape[0], self.u.shape[0]
        outs = _names(self.names, "outputs", q, "y")
        ins = _names(self.names, "inputs", r, "u")
        states = _names(self.names, "states", self.x.shape[0], "x")
        rows = [("y", outs, self.y), ("r", outs, self.r), ("u", ins, self.u), ("udot", ins, self.udot)]
        if self.y_meas.shape[0]:
            rows.insert(1, ("y_meas", outs, self.y_meas))
        if self.u_cmd.shape[0]:
            rows.append(("u_cmd", ins, self.u_cmd))
        rows.append(("x", states, self.x))
        if self.xhat.shape[0]:
            rows.append(("xhat", [f"xhat{i + 1}" for i in range(self.xhat.shape[0])], self.xhat))
        return rows

    def units(self) -> dict[tuple[str, str], str | None]:
        """The unit of each (signal, channel): from the channel name's brackets (``"h1 [%]"`` → ``"%"``);
        ``udot`` is that unit per second; None where the name carries none."""
        out: dict[tuple[str, str], str | None] = {}
        for sig, names, _ in self._channels():
            for n in names:
                u = channel_unit(n)
                out[(sig, n)] = (f"{u}/s" if u else "1/s") if sig == "udot" else u
        return out

    def to_pandas(self) -> Any:  # a pandas.DataFrame (pandas is optional)
        """The run as a :class:`pandas.DataFrame`: one row per sample, indexed by ``t`` (s).

        Columns are a two-level MultiIndex (signal, channel): ``y``, ``y_meas`` (with sensors), ``r`` (per
        output), ``u``, ``udot``
        (and ``u_cmd`` when the command differs) per input, ``x`` per state, ``xhat`` per estimate, and
        ``qp`` with ``solved``, ``ok``, ``iterations``, ``active``, ``time`` (s) and ``status``. Units are
        in ``df.attrs["units"]`` ({(signal, channel): unit or None}); ``df.attrs`` also holds ``meta``,
        ``limits`` and ``names``. Needs pandas (``pip install "auvsim[api]"``).
        """
        pd = _optional("pandas")
        cols: dict[tuple[str, str], np.ndarray] = {}
        for sig, names, arr in self._channels():
            for i, n in enumerate(names):
                cols[(sig, n)] = arr[i]
        for k in ("solved", "ok", "iterations", "active", "time"):
            cols[("qp", k)] = getattr(self, f"qp_{k}")
        cols[("qp", "status")] = np.asarray(
            self.qp_status + [""] * (self.n_samples - len(self.qp_status)), dtype=object
        )
        df = pd.DataFrame(cols, index=pd.Index(self.t, name="t"))
        df.columns = pd.MultiIndex.from_tuples(list(cols), names=["signal", "channel"])
        units = self.units()
        units.update({("qp", "time"): "s"})
        df.attrs.update(units=units, meta=dict(self.meta), limits=dict(self.limits), names=dict(self.names))
        return df

    def to_xarray(self) -> Any:  # an xarray.Dataset (xarray is optional)
        """The run as an :class:`xarray.Dataset` with coordinate ``t`` (s).

        Variables ``y``, ``y_meas`` (with sensors), ``r`` (dims ``t``, ``output``), ``u``, ``udot``, ``u_cmd``
        (``t``, ``input``), ``x`` (``t``, ``state``), ``xhat`` (``t``, ``estimate``) and ``qp_solved``, ``qp_ok``,
        ``qp_iterations``, ``qp_active``, ``qp_time``, ``qp_status`` (``t``); the channel coordinates
        carry the names. Each variable's ``attrs["units"]`` lists the unit of each channel ("" when none);
        the dataset's attrs hold ``scenario``, ``controller``, ``dt``, ``duration`` where known and the
        limits as JSON. Needs xarray (``pip install "auvsim[api]"``).
        """
        xr = _optional("xarray")
        dims = {
            "y": "output",
            "y_meas": "output",
            "r": "output",
            "u": "input",
            "udot": "input",
            "u_cmd": "input",
            "x": "state",
            "xhat": "estimate",
        }
        units = self.units()
        # xarray's (dims, values[, attrs]) tuples
        data: dict[str, tuple[Any, ...]] = {}
        coords: dict[str, tuple[Any, ...]] = {"t": ("t", self.t, {"units": "s"})}
        for sig, names, arr in self._channels():
            d = dims[sig]
            coords.setdefault(d, (d, list(names)))
            data[sig] = (("t", d), arr.T, {"units": [units[(sig, n)] or "" for n in names]})
        for k in ("solved", "ok", "iterations", "active", "time"):
            data[f"qp_{k}"] = ("t", getattr(self, f"qp_{k}"), {"units": "s"} if k == "time" else {})
        data["qp_status"] = (
            "t",
            np.asarray(self.qp_status, dtype=str) if self.qp_status else np.full(self.n_samples, "", dtype=str),
        )
        attrs = {k: v for k, v in self.meta.items() if isinstance(v, str | int | float | bool)}
        attrs["limits"] = json.dumps(self.limits)
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def plot(self, path: str | Path | None = None, *, title: str | None = None):
        """The thesis's three panels (y with set-point, u, u̇) as a matplotlib Figure.

        Parameters
        ----------
        path : str or Path, optional
            Also write the figure there (.png, .pdf, .svg; atomically).
        title : str, optional

        Returns
        -------
        matplotlib.figure.Figure
        """
        if _PLOTTER is None:
            importlib.import_module(PLOT_BACKEND)  # registers its plotter
        if _PLOTTER is None:
            raise AuvsimError(f"Trajectory.plot: {PLOT_BACKEND} registered no plotter")
        return _PLOTTER(self, path, title=title)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save` (:class:`~auvsim.errors.AuvsimError` naming the file and what
        is wrong with it when it is not one: missing, not a ``.npz`` archive, truncated, or without its arrays)."""
        p = Path(path)
        try:
            with p.open("rb") as f:
                magic = f.read(4)
        except OSError as exc:
            raise AuvsimError(f"cannot read trajectory {path}: {exc.strerror or exc}") from None
        if magic != b"PK\x03\x04":  # np.load would take any other file for pickled data or a bare array
            raise AuvsimError(
                f"cannot read trajectory {path}: not a trajectory file (a .npz archive written by Trajectory.save); "
                f"it starts with {magic!r}"
            )
        try:
            with np.load(p, allow_pickle=False) as z:
                header = json.loads(str(z["header"]))
                arrays = {a: z[a] for a in _ARRAYS if a in z.files or a not in _OPTIONAL}
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            what = "truncated or damaged archive" if isinstance(exc, zipfile.BadZipFile | EOFError) else str(exc)
            raise AuvsimError(f"cannot read trajectory {path}: {what}") from None
        return cls(**arrays, **header)
