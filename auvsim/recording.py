"""Headless Rerun recordings of closed-loop runs (.rrd files; no viewer, no network, no global state).

Every recording goes through its own :class:`rerun.RecordingStream` writing to a file
(``RecordingStream.save``); nothing touches rerun's global recording. Scalars are sent in
columns (``send_columns``) against two index timelines: ``sim_time`` (simulated seconds,
a duration timeline) and ``sample`` (the sample index k).

Entity paths
------------
``<i>`` is an output or input channel (0-based), ``<k>`` a state index. A series is present
when the trajectory has it (limits only when set; ``observer`` only for controllers with an
observer; ``world`` only for the REMUS vehicle). Every time-varying series has one row per sample.

=============================  ==========================================================
entity path                    content
=============================  ==========================================================
``outputs/<i>/y``              measured output y_i(t_k)            (Scalars)
``outputs/<i>/r``              set-point r_i(t_k)                  (Scalars)
``inputs/<i>/u``               input u_i(t_k)                      (Scalars)
``inputs/<i>/udot``            input rate u̇_i(t_k)                 (Scalars)
``observer/xhat/<k>``          observer estimate X̂_k(t_k)          (Scalars)
``plant/x/<k>``                plant state x_k(t_k)                (Scalars)
``limits/<name>/<i>``          a limit in force, ``name`` one of ``u_min u_max udot_min
                               udot_max y_min y_max``; a constant series (Scalars)
``qp/iterations``              QP iterations at t_k                (Scalars)
``qp/solve_time_us``           QP wall time, µs                    (Scalars)
``qp/active``                  number of active constraints        (Scalars)
``qp/solved``                  1 when a QP ran at t_k, else 0      (Scalars)
``run/info``                   scenario, controller, stop reason   (TextDocument, static)
``world``                      NED frame (x north, y east, z down) (ViewCoordinates, static)
``world/vehicle``              REMUS pose: position, attitude      (Transform3D)
``world/vehicle/hull``         hull, 1.33 m × 0.191 m              (Ellipsoids3D, static)
``world/vehicle/rudder``       rudder turned by δr about body z    (Transform3D + Boxes3D)
``world/vehicle/sternplane``   stern planes turned by δs about y   (Transform3D + Boxes3D)
``world/trail``                path travelled so far               (LineStrips3D)
``world/setpoint/depth``       plate at the depth set-point        (Boxes3D)
``world/setpoint/heading``     arrow along the heading set-point   (Arrows3D)
=============================  ==========================================================

The default blueprint lays out the thesis's three panels (outputs with set-points and output
limits, inputs with amplitude limits, input rates with rate limits; one view per channel),
a row of QP statistics, and for REMUS a 3D view of ``world``.

A run that stops early: the runner raises :class:`~auvsim.errors.SimulationError` carrying
everything computed; :func:`record_partial` writes it. Loops of your own can stream samples
with :class:`Recorder` (``with Recorder(path, names=...) as rec: rec.log_sample(k, t, ...)``),
which leaves a readable file of what was logged even when the loop raises.

Files are written atomically: rerun writes to a hidden temporary file next to the
``.rrd`` (``.<name>.tmp-<pid>-<random>``), which replaces the ``.rrd`` once it is complete
(:mod:`auvsim.outputs`). A process killed meanwhile leaves the previous file, never a
truncated one; :func:`record_trajectory` is all or nothing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.errors import RecordingError, SimulationError
from auvsim.trajectory import Trajectory

__all__ = [
    "APPLICATION_ID",
    "LIMIT_NAMES",
    "TIMELINE",
    "Recorder",
    "check_writable",
    "check_writable_dir",
    "entity_paths",
    "is_remus",
    "record_partial",
    "record_trajectory",
]

APPLICATION_ID = "auvsim"
#: the simulated-time timeline (a duration timeline, seconds)
TIMELINE = "sim_time"
#: the sample-index timeline
SAMPLE_TIMELINE = "sample"
LIMIT_NAMES = ("y_min", "y_max", "u_min", "u_max", "udot_min", "udot_max")
POSE_STATES = ("x", "y", "z", "phi", "theta", "psi")

# REMUS 100 geometry (Prestero 2001; auvsim.remus.params): for drawing only
HULL_LENGTH = 1.33  # m
HULL_DIAMETER = 0.191  # m
X_FIN = -0.638  # m, fin post position aft of the CB
FIN_HALF = (0.04, 0.004, 0.07)  # m, half chord, half thickness, half span of a fin plate
#: at most this many points per trail strip, and about this many trail rows per recording
TRAIL_POINTS = 400
TRAIL_ROWS = 300

_PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


def _rr():
    try:
        import rerun as rr
    except ImportError as exc:  # pragma: no cover - rerun-sdk is a dependency
        raise RecordingError(
            f"recording needs rerun-sdk 0.41 (pip install 'rerun-sdk>=0.41,<0.42'): {exc}"
        ) from None
    return rr


def _bare(name: str) -> str:
    """``"z [m]"`` -> ``"z"``."""
    return name.split(" [", 1)[0].strip()


# --------------------------------------------------------------------------------------- paths
def check_writable(path: str | Path, kind: str | None = None, *, inputs: Sequence[str | Path] = ()) -> Path:
    """Fail early when a file cannot be written at ``path``.

    Creates the parent directories if needed and probes them with a temporary file (nothing
    is created, even for a moment, under ``path`` itself; an existing file is left untouched).
    See :func:`auvsim.outputs.check_output`.

    Parameters
    ----------
    path : str or Path
        The recording or figure to be written.
    kind : str, optional
        ``"rrd"``, ``"png"``, ``"pdf"``, ``"svg"``, ``"npz"``: refuse an existing non-empty
        file of another kind.
    inputs : sequence of path
        Files the run reads; refused as outputs.

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        (:class:`~auvsim.errors.OutputError`) When ``path`` is a directory, its parent cannot
        be created or written, or it is an input or holds another kind of content.
    """
    from auvsim.outputs import check_output

    return check_output(path, kind, inputs=inputs)


def check_writable_dir(directory: str | Path) -> Path:
    """Fail early when files cannot be created in ``directory`` (created if missing).

    Raises
    ------
    RecordingError
    """
    from auvsim.outputs import check_output_dir

    return check_output_dir(directory)


def is_remus(traj_or_names: Trajectory | Mapping, meta: Mapping | None = None) -> bool:
    """True for REMUS vehicle runs: ``meta["plant"] == "remus"`` or states named x y z φ θ ψ."""
    if isinstance(traj_or_names, Trajectory):
        names, meta = traj_or_names.names, traj_or_names.meta
    else:
        names = traj_or_names
    if str((meta or {}).get("plant", "")).lower() == "remus":
        return True
    states = {_bare(s) for s in names.get("states", [])}
    return set(POSE_STATES) <= states


def _channel_names(names: Mapping, key: str, n: int, prefix: str) -> list[str]:
    given = list(names.get(key, []))
    return [given[i] if i < len(given) else f"{prefix}{i + 1}" for i in range(n)]


def _active_limits(limits: Mapping, sizes: Mapping[str, int]) -> dict[str, list[float | None]]:
    out = {}
    for name in LIMIT_NAMES:
        v = limits.get(name)
        if v is None:
            continue
        n = sizes["y" if name.startswith("y") else "u"]
        arr = list(np.atleast_1d(np.asarray(v, dtype=object)).tolist())
        if len(arr) == 1 and n > 1:
            arr = arr * n
        vals = []
        for i in range(n):
            x = arr[i] if i < len(arr) else None
            vals.append(None if x is None or not math.isfinite(float(x)) else float(x))
        if any(x is not None for x in vals):
            out[name] = vals
    return out


def entity_paths(traj: Trajectory) -> list[str]:
    """The scalar entity paths a recording of ``traj`` holds (one row per sample each), sorted."""
    q, r = traj.y.shape[0], traj.u.shape[0]
    paths = [f"outputs/{i}/{s}" for i in range(q) for s in ("y", "r")]
    paths += [f"inputs/{i}/{s}" for i in range(r) for s in ("u", "udot")]
    paths += [f"observer/xhat/{k}" for k in range(traj.xhat.shape[0])]
    paths += [f"plant/x/{k}" for k in range(traj.x.shape[0])]
    for name, vals in _active_limits(traj.limits, {"y": q, "u": r}).items():
        paths += [f"limits/{name}/{i}" for i, v in enumerate(vals) if v is not None]
    paths += ["qp/iterations", "qp/solve_time_us", "qp/active", "qp/solved"]
    return sorted(paths)


# --------------------------------------------------------------------------------------- blueprint
def _blueprint(
    q: int,
    r: int,
    out_names: list[str],
    in_names: list[str],
    limits: Mapping,
    remus: bool,
    has_xhat: bool = True,
):
    import rerun.blueprint as rrb

    def view(name: str, contents: list[str]):
        return rrb.TimeSeriesView(origin="/", contents=contents, name=name)

    def lim(names: tuple[str, ...], i: int) -> list[str]:
        return [f"/limits/{n}/{i}" for n in names if n in limits and limits[n][i] is not None]

    outputs = rrb.Horizontal(
        *[
            view(
                f"output {out_names[i]}", [f"/outputs/{i}/y", f"/outputs/{i}/r", *lim(("y_min", "y_max"), i)]
            )
            for i in range(q)
        ],
        name="outputs",
    )
    inputs = rrb.Horizontal(
        *[view(f"input {in_names[i]}", [f"/inputs/{i}/u", *lim(("u_min", "u_max"), i)]) for i in range(r)],
        name="inputs",
    )
    rates = rrb.Horizontal(
        *[
            view(f"rate d/dt {in_names[i]}", [f"/inputs/{i}/udot", *lim(("udot_min", "udot_max"), i)])
            for i in range(r)
        ],
        name="input rates",
    )
    qp = rrb.Horizontal(
        view("QP iterations", ["/qp/iterations"]),
        view("QP time (µs)", ["/qp/solve_time_us"]),
        view("active constraints", ["/qp/active"]),
        name="QP",
    )
    panels = rrb.Vertical(outputs, inputs, rates, qp, row_shares=[3, 3, 3, 2], name="thesis panels")
    side = [rrb.Spatial3DView(origin="/world", name="REMUS")] if remus else []
    extra = [view("plant state", ["/plant/**"])]
    if has_xhat:
        extra.insert(0, view("observer estimate", ["/observer/**"]))
    side.append(rrb.Tabs(*extra, name="states"))
    return rrb.Blueprint(
        rrb.Horizontal(panels, rrb.Vertical(*side), column_shares=[3, 2]), collapse_panels=True
    )


# --------------------------------------------------------------------------------------- geometry
def _quat_ned(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of R = Rz(ψ)·Ry(θ)·Rx(φ) (body FSD to NED), shape (K, 4)."""
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.stack([x, y, z, w], axis=1)


def _quat_axis(axis: int, angle: np.ndarray) -> np.ndarray:
    q = np.zeros((angle.size, 4))
    q[:, axis] = np.sin(angle / 2)
    q[:, 3] = np.cos(angle / 2)
    return q


# --------------------------------------------------------------------------------------- recorder
class Recorder:
    """A Rerun recording written to ``path`` while (or after) a run computes.

    Samples are buffered and sent in columns every ``flush_every`` samples and on
    :meth:`close`; use it as a context manager so that a loop that raises (an error,
    Ctrl-C) still closes a readable file of everything logged so far.

    Parameters
    ----------
    path : str or Path
        The .rrd file (checked with :func:`check_writable` before anything runs).
    names : mapping
        ``outputs`` and ``inputs`` channel names (their lengths fix q and r), ``states`` optional.
    limits : mapping, optional
        ``u_min`` … ``y_max`` (lists, None where absent), drawn as constant series.
    meta : mapping, optional
        Scenario metadata; ``meta["plant"] == "remus"`` forces the 3D vehicle.
    blueprint : bool
        Write the default blueprint (thesis panels, QP row, 3D view).
    flush_every : int
        Samples per column batch.
    recording_id : str, optional
        Rerun recording id (default: a fresh one).
    has_xhat : bool
        Give the blueprint an observer-estimate view.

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
    ) -> None:
        from auvsim.outputs import temp_path

        self.path = check_writable(path, "rrd")
        rr = _rr()
        # rerun writes to a temporary file next to ``path``; close() moves it over ``path``
        self._tmp = temp_path(self.path)
        if "outputs" not in names or "inputs" not in names:
            raise RecordingError(
                f"Recorder needs names['outputs'] and names['inputs'], got keys {sorted(names)}"
            )
        self.names = {k: list(v) for k, v in names.items()}
        self.q = len(self.names["outputs"])
        self.r = len(self.names["inputs"])
        self.meta = dict(meta or {})
        self.limits = _active_limits(limits or {}, {"y": self.q, "u": self.r})
        self.remus = is_remus(self.names, self.meta)
        self.flush_every = max(1, int(flush_every))
        self.n_logged = 0
        self._closed = False
        self._buf: list[dict[str, Any]] = []
        self._trail: list[np.ndarray] = []  # positions of every sample so far (REMUS)
        self._trail_every = 1
        states = [_bare(s) for s in self.names.get("states", [])]
        self._pose_idx = {s: (states.index(s) if s in states else None) for s in POSE_STATES}
        outs = [_bare(s) for s in self.names["outputs"]]
        self._ref_idx = {s: (outs.index(s) if s in outs else None) for s in ("z", "psi")}
        ins = [_bare(s) for s in self.names["inputs"]]
        self._fin_idx = {s: (ins.index(s) if s in ins else None) for s in ("delta_r", "delta_s")}
        try:
            self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
            bp = None
            if blueprint:
                bp = _blueprint(
                    self.q,
                    self.r,
                    self.names["outputs"],
                    self.names["inputs"],
                    self.limits,
                    self.remus,
                    has_xhat,
                )
            self._rec.save(str(self._tmp), default_blueprint=bp)
            self._log_static()
        except BaseException as exc:
            self._closed = True
            self._discard()
            if isinstance(exc, RecordingError) or not isinstance(exc, Exception):
                raise
            # rerun raises its own types for sink errors
            raise RecordingError(f"cannot start a recording at {self.path}: {exc}") from exc

    # ---- static content
    def _log_static(self) -> None:
        rr = _rr()
        rec = self._rec
        info = {k: v for k, v in self.meta.items()}
        text = "# auvsim run\n\n```json\n" + json.dumps(info, indent=2, default=str) + "\n```\n"
        rec.log("run/info", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
        for i, n in enumerate(self.names["outputs"]):
            c = _PALETTE[i % len(_PALETTE)]
            rec.log(f"outputs/{i}/y", rr.SeriesLines(names=f"{n}", colors=[c], widths=2.0), static=True)
            rec.log(
                f"outputs/{i}/r",
                rr.SeriesLines(names=f"{n} set-point", colors=[(0, 0, 0)], widths=1.0),
                static=True,
            )
        for i, n in enumerate(self.names["inputs"]):
            c = _PALETTE[i % len(_PALETTE)]
            rec.log(f"inputs/{i}/u", rr.SeriesLines(names=f"{n}", colors=[c], widths=2.0), static=True)
            rec.log(
                f"inputs/{i}/udot", rr.SeriesLines(names=f"d/dt {n}", colors=[c], widths=2.0), static=True
            )
        for name, vals in self.limits.items():
            for i, v in enumerate(vals):
                if v is not None:
                    rec.log(
                        f"limits/{name}/{i}",
                        rr.SeriesLines(names=name, colors=[(214, 39, 40)], widths=1.0),
                        static=True,
                    )
        for path, label in (
            ("qp/iterations", "iterations"),
            ("qp/solve_time_us", "solve time (µs)"),
            ("qp/active", "active constraints"),
            ("qp/solved", "QP solved"),
        ):
            rec.log(path, rr.SeriesLines(names=label), static=True)
        for k, n in enumerate(self.names.get("states", [])):
            rec.log(f"plant/x/{k}", rr.SeriesLines(names=n), static=True)
        if self.remus:
            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
            rec.log(
                "world/vehicle/hull",
                rr.Ellipsoids3D(
                    half_sizes=[[HULL_LENGTH / 2, HULL_DIAMETER / 2, HULL_DIAMETER / 2]],
                    colors=[(255, 200, 0)],
                    fill_mode="solid",
                ),
                static=True,
            )
            off = HULL_DIAMETER / 2 + FIN_HALF[2]
            hx, ht, hs = FIN_HALF
            rec.log(
                "world/vehicle/rudder",
                rr.Boxes3D(
                    centers=[[-hx, 0, off], [-hx, 0, -off]],
                    half_sizes=[[hx, ht, hs]] * 2,
                    colors=[(80, 80, 80)],
                    fill_mode="solid",
                ),
                static=True,
            )
            rec.log(
                "world/vehicle/sternplane",
                rr.Boxes3D(
                    centers=[[-hx, off, 0], [-hx, -off, 0]],
                    half_sizes=[[hx, hs, ht]] * 2,
                    colors=[(80, 80, 80)],
                    fill_mode="solid",
                ),
                static=True,
            )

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
        xhat, x : array_like, optional
            Observer estimate and plant state.
        qp_iterations, qp_active : int
        qp_time : float
            QP wall time, s.
        qp_solved : bool
        """
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed")
        row = {
            "k": int(k),
            "t": float(t),
            "y": np.asarray(y, dtype=float).reshape(-1),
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
        self._buf.append(row)
        if len(self._buf) >= self.flush_every:
            self.flush()

    def log_trajectory(self, traj: Trajectory) -> None:
        """Send a whole trajectory in columns (one batch per entity)."""
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed")
        self.flush()
        K = traj.n_samples
        self._trail_every = max(1, math.ceil(K / TRAIL_ROWS))
        qp = {
            "qp_iterations": traj.qp_iterations.astype(float),
            "qp_time_us": traj.qp_time * 1e6,
            "qp_active": traj.qp_active.astype(float),
            "qp_solved": traj.qp_solved.astype(float),
        }
        self._send(np.arange(K), traj.t, traj.y, traj.r, traj.u, traj.udot, traj.xhat, traj.x, qp)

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

        qp = {
            k: np.array([row[k] for row in rows])
            for k in ("qp_iterations", "qp_time_us", "qp_active", "qp_solved")
        }
        self._trail_every = max(1, self.flush_every // 10)
        self._send(
            np.array([row["k"] for row in rows]),
            np.array([row["t"] for row in rows]),
            stack("y"),
            stack("r"),
            stack("u"),
            stack("udot"),
            stack("xhat"),
            stack("x"),
            qp,
        )

    def _send(
        self,
        ks: np.ndarray,
        t: np.ndarray,
        Y: np.ndarray,
        R: np.ndarray,
        U: np.ndarray,
        UD: np.ndarray,
        XH: np.ndarray,
        X: np.ndarray,
        qp: dict[str, np.ndarray],
    ) -> None:
        rr = _rr()
        rec = self._rec
        n = t.size
        if n == 0:
            return
        idx = [
            rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=float)),
            rr.TimeColumn(SAMPLE_TIMELINE, sequence=np.asarray(ks, dtype=np.int64)),
        ]

        def scalars(path: str, values: np.ndarray) -> None:
            rec.send_columns(
                path, indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float))
            )

        try:
            for i in range(Y.shape[0]):
                scalars(f"outputs/{i}/y", Y[i])
                scalars(f"outputs/{i}/r", R[i])
            for i in range(U.shape[0]):
                scalars(f"inputs/{i}/u", U[i])
                scalars(f"inputs/{i}/udot", UD[i])
            for k in range(XH.shape[0]):
                scalars(f"observer/xhat/{k}", XH[k])
            for k in range(X.shape[0]):
                scalars(f"plant/x/{k}", X[k])
            for name, vals in self.limits.items():
                for i, v in enumerate(vals):
                    if v is not None:
                        scalars(f"limits/{name}/{i}", np.full(n, v))
            scalars("qp/iterations", qp["qp_iterations"])
            scalars("qp/solve_time_us", qp["qp_time_us"])
            scalars("qp/active", qp["qp_active"])
            scalars("qp/solved", qp["qp_solved"])
            if self.remus and X.shape[0]:
                self._send_vehicle(ks, t, idx, R, U, X)
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(f"writing the recording {self.path} failed: {exc}") from exc
        self.n_logged += n

    def _send_vehicle(
        self, ks: np.ndarray, t: np.ndarray, idx: list, R: np.ndarray, U: np.ndarray, X: np.ndarray
    ) -> None:
        rr = _rr()
        rec = self._rec
        n = t.size

        def state(name: str) -> np.ndarray:
            i = self._pose_idx[name]
            return X[i] if i is not None and i < X.shape[0] else np.zeros(n)

        pos = np.stack([state("x"), state("y"), state("z")], axis=1)
        quat = _quat_ned(state("phi"), state("theta"), state("psi"))
        rec.send_columns(
            "world/vehicle", indexes=idx, columns=rr.Transform3D.columns(translation=pos, quaternion=quat)
        )
        for entity, fin, axis in (
            ("world/vehicle/rudder", "delta_r", 2),
            ("world/vehicle/sternplane", "delta_s", 1),
        ):
            j = self._fin_idx[fin]
            angle = U[j] if j is not None else np.zeros(n)
            rec.send_columns(
                entity,
                indexes=idx,
                columns=rr.Transform3D.columns(
                    translation=np.tile([X_FIN, 0.0, 0.0], (n, 1)), quaternion=_quat_axis(axis, angle)
                ),
            )
        iz, ipsi = self._ref_idx["z"], self._ref_idx["psi"]
        if iz is not None:
            centers = np.stack([pos[:, 0], pos[:, 1], R[iz]], axis=1)
            rec.send_columns(
                "world/setpoint/depth",
                indexes=idx,
                columns=rr.Boxes3D.columns(
                    centers=centers,
                    half_sizes=np.tile([2.0, 2.0, 0.001], (n, 1)),
                    colors=np.tile([0, 160, 255, 90], (n, 1)).astype(np.uint8),
                ),
            )
        if ipsi is not None:
            vec = np.stack([np.cos(R[ipsi]), np.sin(R[ipsi]), np.zeros(n)], axis=1) * HULL_LENGTH
            rec.send_columns(
                "world/setpoint/heading",
                indexes=idx,
                columns=rr.Arrows3D.columns(
                    origins=pos, vectors=vec, colors=np.tile([214, 39, 40, 255], (n, 1)).astype(np.uint8)
                ),
            )
        # the trail: one strip (decimated to TRAIL_POINTS) every _trail_every samples
        for j in range(n):
            self._trail.append(pos[j])
            kk = len(self._trail) - 1
            if kk % self._trail_every and j != n - 1:
                continue
            pts = np.asarray(self._trail)
            if pts.shape[0] > TRAIL_POINTS:
                sel = np.unique(np.linspace(0, pts.shape[0] - 1, TRAIL_POINTS).round().astype(int))
                pts = pts[sel]
            rec.set_time(TIMELINE, duration=float(t[j]))
            rec.set_time(SAMPLE_TIMELINE, sequence=int(ks[j]))
            rec.log("world/trail", rr.LineStrips3D([pts], colors=[(0, 160, 255)], radii=[0.01]))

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
            self.flush()
        finally:
            self._closed = True
            try:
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
def _names_of(traj: Trajectory) -> dict:
    names = dict(traj.names)
    names["outputs"] = _channel_names(traj.names, "outputs", traj.y.shape[0], "y")
    names["inputs"] = _channel_names(traj.names, "inputs", traj.u.shape[0], "u")
    names["states"] = _channel_names(traj.names, "states", traj.x.shape[0], "x")
    return names


def record_trajectory(
    traj: Trajectory, path: str | Path, *, blueprint: bool = True, recording_id: str | None = None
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

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        Unwritable path, or rerun failed.
    """
    if not isinstance(traj, Trajectory):
        raise RecordingError(f"record_trajectory needs a Trajectory, got {type(traj).__name__}")
    rec = Recorder(
        path,
        names=_names_of(traj),
        limits=traj.limits,
        meta=traj.meta,
        blueprint=blueprint,
        recording_id=recording_id,
        has_xhat=traj.xhat.shape[0] > 0,
    )
    try:
        rec.log_trajectory(traj)
    except BaseException:
        rec.abort()  # all or nothing: a failed write leaves the previous file in place
        raise
    return rec.close()


def record_partial(
    err_or_traj: SimulationError | Trajectory, path: str | Path, *, blueprint: bool = True
) -> Path:
    """Record what a run computed before it stopped.

    Parameters
    ----------
    err_or_traj : SimulationError or Trajectory
        The runner's error (its ``.trajectory`` is recorded, with the stop reason in
        ``run/info``) or a trajectory.
    path : str or Path

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        When there is nothing to record or the file cannot be written.
    """
    traj = err_or_traj
    if isinstance(err_or_traj, SimulationError):
        traj = err_or_traj.trajectory
        if traj is None:
            raise RecordingError(f"the run stopped with nothing to record: {err_or_traj}")
        traj = Trajectory(
            **{
                a: getattr(traj, a)
                for a in (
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
                )
            },
            qp_status=traj.qp_status,
            names=traj.names,
            limits=traj.limits,
            meta={**traj.meta, "stopped": str(err_or_traj)},
        )
    if not isinstance(traj, Trajectory):
        raise RecordingError(
            f"record_partial needs a SimulationError or a Trajectory, got {type(traj).__name__}"
        )
    return record_trajectory(traj, path, blueprint=blueprint)
