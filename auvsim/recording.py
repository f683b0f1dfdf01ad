"""Rerun recordings of closed-loop runs (.rrd files; headless by default, no global state).

Every recording goes through its own :class:`rerun.RecordingStream` writing to a file
(``RecordingStream.save``, optionally also to a local viewer); nothing touches rerun's global
recording. Everything time-varying is sent in columns (``send_columns``) against two index
timelines: ``sim_time`` (simulated seconds, a duration timeline) and ``sample`` (the sample
index k). There is no ``log_time`` timeline.

Entity paths
------------
``<ch>`` is a channel named by its quantity (``"z [m]"`` -> ``z``, ``"screw speed"`` ->
``screw_speed``), ``<s>`` a plant state by name (``plant/x/theta``). A series is present when
the trajectory has it (limits only when set; ``observer`` only for controllers with an
observer; ``world`` only for the REMUS vehicle). Data are SI, as in the trajectory; an angle
channel (``[rad]``, ``[rad/s]``) also has a sibling ``…_deg`` in degrees (deg, deg/s) that the
views plot.

=================================  ======================================================
entity path                        content
=================================  ======================================================
``outputs/<ch>/y``, ``…/r``        output (the truth) and its set-point (Scalars, per sample)
``outputs/<ch>/y_meas``            what the controller saw of it: the sensor output (runs with ``[sensors]``)
``inputs/<ch>/u``, ``…/udot``      input and its rate u̇ (per second)
``observer/xhat/dxdt/<s>``         observer estimate of the model state's rate, ``dx/dt[s]``
``observer/xhat/y/<ch>``           observer estimate of the output, ``y[ch]``
``plant/x/<s>``                    plant state
``limits/<name>/<ch>``             a limit in force (``u_min u_max udot_min udot_max y_min
                                   y_max``): two rows, at the first and the last sample
``qp/iterations``, ``qp/solve_time_us``, ``qp/active``, ``qp/solved``: QP statistics
``run/info``                       scenario, description, parameters, stop reason, metrics
                                   (TextDocument, static, markdown)
``world``                          NED frame (x north, y east, z down) (ViewCoordinates)
``world/vehicle``                  REMUS pose: position, attitude (Transform3D)
``world/vehicle/hull``             hull, 1.33 m × 0.191 m (Ellipsoids3D, static)
``world/vehicle/rudder``           rudder turned by δr about body z (Transform3D + Boxes3D)
``world/vehicle/sternplane``       stern planes turned by δs about y (Transform3D + Boxes3D)
``world/trail``                    path travelled so far (LineStrips3D, ``send_columns``)
``world/setpoint/depth``           plate at the depth set-point (Boxes3D)
``world/setpoint/heading``         arrow along the heading set-point (Arrows3D)
``world/path/legs``, ``…/waypoints`` a guided run's legs and waypoints (LineStrips3D, Points3D, static)
``world/path/los_target``          the LOS look-ahead point per sample (Points3D)
``path/cross_track``               the cross-track error, m (Scalars)
=================================  ======================================================

Several runs in one recording (:func:`record_runs`; ``auvsim run A B``, ``auvsim sweep
--record``) put each run's tree under ``runs/<label>/`` (``runs/p_1_20/outputs/SME/y`` for ``p=1/20``); every
series is labelled ``"<label>: <channel>"`` and the views overlay the runs.

Before 0.4 of this layout channels and states were numbered (``outputs/0/y``,
``plant/x/3``, ``observer/xhat/12``) and limits were a constant row per sample; the top-level
structure is unchanged.

The default blueprint shows the whole run on every time-series view (a visible time range and
an x axis from the first to the last sample, linked across plots): outputs with set-points and
output limits, inputs with amplitude limits, input rates with rate limits (one view per
channel), QP statistics (only when a QP was solved), the plant states grouped by unit
(positions, angles, linear and angular velocities; for REMUS x, y are in the 3D view instead),
the observer estimate grouped the same way, a text view of ``run/info`` and, for REMUS, an
overview of ``world`` and a chase view tracking the vehicle.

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

import dataclasses
import json
import math
import os
import re
import shutil
import sys
from collections.abc import Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.errors import RecordingError, SimulationError
from auvsim.remus.kinematics import quat_ned
from auvsim.remus.params import RemusParams
from auvsim.trajectory import Trajectory, split_channel

__all__ = [
    "APPLICATION_ID",
    "LIMIT_NAMES",
    "TIMELINE",
    "LiveView",
    "Recorder",
    "check_writable",
    "check_writable_dir",
    "entity_paths",
    "is_remus",
    "record_partial",
    "record_runs",
    "record_trajectory",
    "viewer_sink",
]

APPLICATION_ID = "auvsim"
#: the simulated-time timeline (a duration timeline, seconds)
TIMELINE = "sim_time"
#: the sample-index timeline
SAMPLE_TIMELINE = "sample"
LIMIT_NAMES = ("y_min", "y_max", "u_min", "u_max", "udot_min", "udot_max")
POSE_STATES = ("x", "y", "z", "phi", "theta", "psi")
#: the view unit of an SI angle unit, and the factor
DEGREES = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi)}
#: the state groups of the blueprint, by unit (anything else gets a view of its own unit)
STATE_GROUPS = (("positions", "m"), ("angles", "rad"), ("linear velocities", "m/s"), ("angular velocities", "rad/s"))

# REMUS 100 geometry (Prestero 2001; auvsim.remus.params): for drawing only
HULL_LENGTH = RemusParams().length  # m
HULL_DIAMETER = RemusParams().diameter  # m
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
_LIMIT_COLOR = (214, 39, 40)


def _rr():
    try:
        import rerun as rr
    except ImportError as exc:  # pragma: no cover - rerun-sdk is a dependency
        raise RecordingError(f"recording needs rerun-sdk 0.41 (pip install 'rerun-sdk>=0.41,<0.42'): {exc}") from None
    return rr


def _bare(name: str) -> str:
    """``"z [m]"`` -> ``"z"``."""
    return split_channel(name)[0]


def _unit(name: str) -> str | None:
    """``"z [m]"`` -> ``"m"``; None when the name carries no unit."""
    return split_channel(name)[1]


def _slug(name: str) -> str:
    """An entity-path part for a channel name: ``"screw speed [rpm]"`` -> ``"screw_speed"``."""
    s = re.sub(r"[^A-Za-z0-9_.+-]+", "_", _bare(name)).strip("_")
    return s or "ch"


def _unique(parts: Sequence[str]) -> list[str]:
    """Make entity-path parts unique (a repeated one gets ``_2``, ``_3``, …)."""
    seen: dict[str, int] = {}
    out = []
    for p in parts:
        n = seen.get(p, 0) + 1
        seen[p] = n
        out.append(p if n == 1 else f"{p}_{n}")
    return out


def _rate_unit(unit: str | None) -> str:
    return "1/s" if not unit else f"{unit}/s"


def run_slug(label: str | None) -> str:
    """The entity-path part of a run's label (``"p=1/20"`` -> ``"p_1_20"``)."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(label)).strip("_")
    return s or "run"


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
    names: Mapping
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


# --------------------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class _Ch:
    """One scalar series: its entity path (under the run's prefix), display name and SI unit."""

    path: str
    label: str
    unit: str | None

    @property
    def deg(self) -> tuple[str, float] | None:
        return DEGREES.get(self.unit or "")

    @property
    def view_path(self) -> str:
        """The series the views plot: the ``…_deg`` sibling for angles, else the series itself."""
        return self.path + "_deg" if self.deg else self.path

    @property
    def view_unit(self) -> str | None:
        return self.deg[0] if self.deg else self.unit

    @property
    def view_label(self) -> str:
        u = self.view_unit
        return f"{self.label} [{u}]" if u else self.label


class _Layout:
    """The entity paths of one run (channels named by their quantities)."""

    def __init__(
        self, names: Mapping, n_xhat: int, prefix: str = "", label: str | None = None, has_meas: bool = False
    ) -> None:
        self.prefix = prefix
        self.label = label
        outs = list(names["outputs"])
        ins = list(names["inputs"])
        states = list(names.get("states", []))
        o_slug, i_slug, s_slug = (
            _unique([_slug(n) for n in outs]),
            _unique([_slug(n) for n in ins]),
            _unique([_slug(n) for n in states]),
        )
        self.y = [_Ch(f"outputs/{s}/y", _bare(n), _unit(n)) for s, n in zip(o_slug, outs, strict=True)]
        self.r = [_Ch(f"outputs/{s}/r", f"{_bare(n)} set-point", _unit(n)) for s, n in zip(o_slug, outs, strict=True)]
        # the sensors' output (what the controller saw), beside the truth; only for runs with sensors
        self.y_meas = (
            [_Ch(f"outputs/{s}/y_meas", f"{_bare(n)} measured", _unit(n)) for s, n in zip(o_slug, outs, strict=True)]
            if has_meas
            else []
        )
        self.u = [_Ch(f"inputs/{s}/u", _bare(n), _unit(n)) for s, n in zip(i_slug, ins, strict=True)]
        self.udot = [
            _Ch(f"inputs/{s}/udot", f"d/dt {_bare(n)}", _rate_unit(_unit(n))) for s, n in zip(i_slug, ins, strict=True)
        ]
        self.x = [_Ch(f"plant/x/{s}", _bare(n), _unit(n)) for s, n in zip(s_slug, states, strict=True)]
        self.out_slugs, self.in_slugs = o_slug, i_slug
        # the augmented observer state: the model state's rate, then the outputs
        q = len(outs)
        n_m = max(0, n_xhat - q)
        model = list(names.get("model_states", []))
        if len(model) != n_m:
            model = states if len(states) == n_m else [f"x{k + 1}" for k in range(n_m)]
        m_slug = _unique([_slug(n) for n in model])
        xh = [
            _Ch(f"observer/xhat/dxdt/{s}", f"dx/dt[{_bare(n)}]", _rate_unit(_unit(n)) if _unit(n) else None)
            for s, n in zip(m_slug, model, strict=True)
        ]
        if n_xhat >= q:
            xh += [_Ch(f"observer/xhat/y/{s}", f"y[{_bare(n)}]", _unit(n)) for s, n in zip(o_slug, outs, strict=True)]
        else:  # an estimate that is not the augmented state: numbered
            xh = [_Ch(f"observer/xhat/{k}", f"xhat[{k}]", None) for k in range(n_xhat)]
        self.xhat = xh

    def p(self, path: str) -> str:
        return self.prefix + path

    def limit(self, name: str, i: int) -> _Ch:
        src = (self.y if name.startswith("y") else self.udot if name.startswith("udot") else self.u)[i]
        slug = (self.out_slugs if name.startswith("y") else self.in_slugs)[i]
        return _Ch(f"limits/{name}/{slug}", name, src.unit)

    def scalars(self, limits: Mapping) -> list[_Ch]:
        """Every scalar series of this run (without the ``_deg`` siblings)."""
        chans = [*self.y, *self.y_meas, *self.r, *self.u, *self.udot, *self.xhat, *self.x]
        for name, vals in limits.items():
            chans += [self.limit(name, i) for i, v in enumerate(vals) if v is not None]
        chans += [_Ch(f"qp/{s}", s, None) for s in ("iterations", "solve_time_us", "active", "solved")]
        return chans


def _names_of(traj: Trajectory) -> dict:
    names = dict(traj.names)
    names["outputs"] = _channel_names(traj.names, "outputs", traj.y.shape[0], "y")
    names["inputs"] = _channel_names(traj.names, "inputs", traj.u.shape[0], "u")
    names["states"] = _channel_names(traj.names, "states", traj.x.shape[0], "x")
    return names


def entity_paths(traj: Trajectory, *, degrees: bool = False) -> list[str]:
    """The scalar entity paths a recording of ``traj`` holds, sorted.

    Parameters
    ----------
    traj : Trajectory
    degrees : bool
        Include the ``…_deg`` siblings of the angle channels.

    Returns
    -------
    list of str
        Every series has one row per sample, except limits (two rows: first and last sample).
    """
    lay = _Layout(_names_of(traj), traj.xhat.shape[0], has_meas=bool(traj.y_meas.shape[0]))
    limits = _active_limits(traj.limits, {"y": traj.y.shape[0], "u": traj.u.shape[0]})
    chans = lay.scalars(limits)
    paths = [c.path for c in chans]
    if degrees:
        paths += [c.view_path for c in chans if c.deg]
    return sorted(paths)


# --------------------------------------------------------------------------------------- blueprint
def _time_range(t_range: tuple[float, float] | None) -> dict:
    import rerun.blueprint as rrb

    b = rrb.TimeRangeBoundary
    if t_range is None:
        return {"time_ranges": rrb.VisibleTimeRange(TIMELINE, start=b.infinite(), end=b.infinite())}
    t0, t1 = float(t_range[0]), float(max(t_range[1], t_range[0] + 1e-9))
    return {
        "time_ranges": rrb.VisibleTimeRange(TIMELINE, start=b.absolute(seconds=t0), end=b.absolute(seconds=t1)),
        "axis_x": rrb.TimeAxis(
            view_range=rrb.TimeRange(start=b.absolute(seconds=t0), end=b.absolute(seconds=t1)), link="LinkToGlobal"
        ),
    }


def _groups(chans: Sequence[_Ch], skip: AbstractSet[str] = frozenset()) -> list[tuple[str, list[_Ch]]]:
    """Channels grouped by unit: positions, angles, linear, angular velocities, then any other unit."""
    chans = [c for c in chans if c.label not in skip]
    out = []
    for title, unit in STATE_GROUPS:
        g = [c for c in chans if c.unit == unit]
        if g:
            out.append((title, g))
    known = {u for _, u in STATE_GROUPS}
    others: dict[str | None, list[_Ch]] = {}
    for c in chans:
        if c.unit not in known:
            others.setdefault(c.unit, []).append(c)
    for other, members in others.items():
        out.append((f"[{other}]" if other else "no unit", members))
    return out


def _blueprint(runs: Sequence[tuple[_Layout, Mapping]], *, qp: bool, remus: bool, t_range):
    """The default blueprint over one or several runs (views keyed by channel, runs overlaid)."""
    import rerun.blueprint as rrb

    tr = _time_range(t_range)

    def view(name: str, contents: list[str]):
        return rrb.TimeSeriesView(origin="/", contents=contents, name=name, **tr)

    def row(key: str, title) -> list:
        views: dict[str, tuple[str, list[str]]] = {}
        for lay, limits in runs:
            chans = getattr(lay, key)
            lim_names = {"y": ("y_min", "y_max"), "u": ("u_min", "u_max"), "udot": ("udot_min", "udot_max")}[key]
            for i, c in enumerate(chans):
                contents = views.setdefault(c.path, (title(c), []))[1]
                contents.append("/" + lay.p(c.view_path))
                if key == "y":
                    if lay.y_meas:
                        contents.append("/" + lay.p(lay.y_meas[i].view_path))
                    contents.append("/" + lay.p(lay.r[i].view_path))
                for n in lim_names:
                    if n in limits and limits[n][i] is not None:
                        contents.append("/" + lay.p(lay.limit(n, i).view_path))
        return [view(name, contents) for name, contents in views.values()]

    outputs = rrb.Horizontal(*row("y", lambda c: f"output {c.view_label}"), name="outputs")
    inputs = rrb.Horizontal(*row("u", lambda c: f"input {c.view_label}"), name="inputs")
    rates = rrb.Horizontal(*row("udot", lambda c: f"rate of {c.label[5:]} [{c.view_unit}]"), name="input rates")
    rows, shares = [outputs, inputs, rates], [3, 3, 3]
    if qp:
        stats = [("iterations", "QP iterations"), ("solve_time_us", "QP time [µs]"), ("active", "active constraints")]
        rows.append(
            rrb.Horizontal(*[view(title, ["/" + lay.p(f"qp/{s}") for lay, _ in runs]) for s, title in stats], name="QP")
        )
        shares.append(2)
    panels = rrb.Vertical(*rows, row_shares=shares, name="thesis panels")

    def grouped(section: str, key: str, skip: set[str]) -> list:
        by_title: dict[str, list[str]] = {}
        for lay, _ in runs:
            for title, g in _groups(getattr(lay, key), skip):
                unit = g[0].view_unit
                label = f"{section}: {title}" + (f" [{unit}]" if unit and not title.startswith("[") else "")
                by_title.setdefault(label, []).extend("/" + lay.p(c.view_path) for c in g)
        return [view(t, c) for t, c in by_title.items()]

    info = [
        rrb.TextDocumentView(origin="/" + lay.p("run/info"), name="run info" + (f" {lay.label}" if lay.label else ""))
        for lay, _ in runs
    ]
    tabs = [*info, *grouped("plant", "x", {"x", "y"} if remus else set()), *grouped("observer", "xhat", set())]
    side: list[Any] = []  # rerun blueprint containers (Horizontal, Tabs)
    if remus:
        multi = len(runs) > 1
        origin = "/runs" if multi else "/world"
        contents = ["/" + lay.p("world/**") for lay, _ in runs]
        side.append(
            rrb.Horizontal(
                rrb.Spatial3DView(origin=origin, contents=contents, name="REMUS overview"),
                rrb.Spatial3DView(
                    origin=origin,
                    contents=contents,
                    name="REMUS chase (follows the vehicle)",
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital, tracking_entity="/" + runs[0][0].p("world/vehicle")
                    ),
                ),
                name="3D",
            )
        )
    side.append(rrb.Tabs(*tabs, name="run info and states"))
    return rrb.Blueprint(rrb.Horizontal(panels, rrb.Vertical(*side), column_shares=[3, 2]), collapse_panels=True)


# --------------------------------------------------------------------------------------- run info
def _md_table(metrics: Mapping) -> str:
    def f(v) -> str:
        return "–" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))

    lines = [
        "| output | rise [s] | settle [s] | overshoot % | IAE | final error |",
        "|---|---|---|---|---|---|",
    ]
    for o in metrics.get("outputs", []):
        lines.append(
            f"| {o.get('name')} | {f(o.get('rise_time'))} | {f(o.get('settling_time'))} | "
            f"{f(o.get('overshoot'))} | {f(o.get('iae'))} | {f(o.get('final_error'))} |"
        )
    if metrics.get("constraints"):
        lines += ["", "largest limit violation: " + ", ".join(f"{k} {f(v)}" for k, v in metrics["constraints"].items())]
    qp = metrics.get("qp") or {}
    if qp.get("solves"):
        lines += [
            "",
            f"QP: {qp['solves']} solves ({qp.get('qp_calls')} needed the solver), median {f(qp.get('median_us'))} µs, "
            f"p99 {f(qp.get('p99_us'))} µs, {qp.get('failures')} failures",
        ]
    return "\n".join(lines)


def _info_text(meta: Mapping, info: Mapping | None, metrics: Mapping | None, label: str | None) -> str:
    info = dict(info or {})
    title = str(meta.get("scenario") or "auvsim run")
    parts = [f"# {title}" + (f" ({label})" if label and label != title else "")]
    desc = info.pop("description", None) or meta.get("description")
    if desc:
        parts.append(str(desc))
    stopped = meta.get("stopped")
    parts.append(f"**stopped early:** {stopped}" if stopped else "**finished** (ran the whole duration)")
    keys = ("controller", "dt", "duration", "wall_time_s", "controller_time_s")
    facts = [f"- {k}: {meta[k]}" for k in keys if k in meta]
    if facts:
        parts.append("\n".join(facts))
    if metrics:
        parts.append("## metrics\n\n" + _md_table(metrics))
    params = info.pop("parameters", None)
    if params:
        parts.append("## resolved parameters\n\n```json\n" + json.dumps(params, indent=2, default=str) + "\n```")
    rest = {k: v for k, v in meta.items() if k not in (*keys, "scenario", "stopped", "description")}
    rest.update(info)
    if rest:
        parts.append("## metadata\n\n```json\n" + json.dumps(rest, indent=2, default=str) + "\n```")
    return "\n\n".join(parts) + "\n"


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


class LiveView:
    """``auvsim run --view``: stream a run to a local Rerun viewer sample by sample, as it computes.

    The viewer is found or spawned by :func:`viewer_sink`; without one, :attr:`active` is False and
    :attr:`message` says why (the run then writes its recording file only). The live stream is for the
    viewer; the ``.rrd`` file of the run is written afterwards as without ``--view``. Pass it as the
    runner's ``on_sample`` hook: the runner calls :meth:`begin` with the channels, then it once a sample.

    Parameters
    ----------
    t_range : (float, float)
        The run's first and last sample times, s: the views open on the whole run.
    info : mapping, optional
        ``run/info`` text (description, parameters).
    flush_every : int
        Samples per batch sent to the viewer (10 at the default 0.1 s is one batch a simulated second).
    """

    def __init__(self, *, t_range: tuple[float, float], info: Mapping | None = None, flush_every: int = 10) -> None:
        sink, self.message = viewer_sink()
        self.active = sink is not None
        self._opts: dict[str, Any] = {"t_range": t_range, "info": info, "flush_every": flush_every}
        self._dir: str | None = None
        self._rec: Recorder | None = None

    def begin(self, names: Mapping, limits: Mapping | None, meta: Mapping | None) -> None:
        """Open the stream for these channels (``names``: outputs, inputs, states, model_states)."""
        import tempfile

        if not self.active or self._rec is not None:
            return
        self._dir = tempfile.mkdtemp(prefix="auvsim-view-")
        self._rec = Recorder(
            Path(self._dir) / "live.rrd", names=names, limits=limits, meta=meta, view=True, **self._opts
        )

    def __call__(self, k: int, sample: Mapping) -> None:
        """Send sample ``k`` (batched)."""
        if self._rec is None:
            return
        self._rec.log_sample(
            k,
            sample["t"],
            y=sample["y"],
            y_meas=sample.get("y_meas"),
            r=sample["r"],
            u=sample["u"],
            udot=sample["udot"],
            xhat=sample["xhat"],
            x=sample["x"],
            qp_iterations=sample["qp_iterations"],
            qp_time=sample["qp_time"],
            qp_active=sample["qp_active"],
            qp_solved=sample["qp_solved"],
        )

    def close(self) -> None:
        """Send what is buffered and drop the stream's scratch file."""
        if self._rec is not None:
            try:
                self._rec.close()
            finally:
                self._rec = None
                shutil.rmtree(self._dir or "", ignore_errors=True)


# --------------------------------------------------------------------------------------- geometry
def _quat_axis(axis: int, angle: np.ndarray) -> np.ndarray:
    q = np.zeros((angle.size, 4))
    q[:, axis] = np.sin(angle / 2)
    q[:, 3] = np.cos(angle / 2)
    return q


# --------------------------------------------------------------------------------------- writer
class _Run:
    """Writes one run's entities (under its layout's prefix) into a recording stream."""

    def __init__(
        self,
        rec,
        lay: _Layout,
        limits: Mapping,
        meta: Mapping,
        names: Mapping,
        *,
        info: Mapping | None = None,
        metrics: Mapping | None = None,
        color: int | None = None,
        path: Path,
    ) -> None:
        self.rec, self.lay, self.limits, self.meta, self.path = rec, lay, dict(limits), dict(meta), path
        self.info, self.metrics, self.color = info, metrics, color
        self.q, self.r = len(lay.y), len(lay.u)
        self.remus = is_remus(names, self.meta)
        self.n_logged = 0
        self.trail_every = 1
        self._trail: list[np.ndarray] = []
        self._limits_started = False
        states = [_bare(s) for s in names.get("states", [])]
        self._pose_idx = {s: (states.index(s) if s in states else None) for s in POSE_STATES}
        outs = [_bare(s) for s in names["outputs"]]
        self._ref_idx = {s: (outs.index(s) if s in outs else None) for s in ("z", "psi")}
        ins = [_bare(s) for s in names["inputs"]]
        self._fin_idx = {s: (ins.index(s) if s in ins else None) for s in ("delta_r", "delta_s")}

    def _name(self, text: str) -> str:
        return f"{self.lay.label}: {text}" if self.lay.label else text

    def _style(self, c: _Ch, color, width: float) -> None:
        rr = _rr()
        for path, label in ((c.path, c.label + (f" [{c.unit}]" if c.unit else "")), (c.view_path, c.view_label)):
            self.rec.log(
                self.lay.p(path), rr.SeriesLines(names=self._name(label), colors=[color], widths=width), static=True
            )
            if not c.deg:
                break

    def log_static(self) -> None:
        rr = _rr()
        rec, lay = self.rec, self.lay
        text = _info_text(self.meta, self.info, self.metrics, lay.label)
        rec.log(lay.p("run/info"), rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

        def col(i: int):
            return _PALETTE[(self.color if self.color is not None else i) % len(_PALETTE)]

        for i, c in enumerate(lay.y):
            self._style(c, col(i), 2.0)
            self._style(lay.r[i], (90, 90, 90) if self.color is not None else (0, 0, 0), 1.0)
        for i, c in enumerate(lay.y_meas):
            self._style(c, tuple(int(0.55 * v + 0.45 * 255) for v in col(i)), 1.0)  # the truth's colour, lighter
        for i, c in enumerate(lay.u):
            self._style(c, col(i), 2.0)
            self._style(lay.udot[i], col(i), 2.0)
        for name, vals in self.limits.items():
            for i, v in enumerate(vals):
                if v is not None:
                    self._style(lay.limit(name, i), _LIMIT_COLOR, 1.0)
        for s, label in (
            ("iterations", "iterations"),
            ("solve_time_us", "solve time [µs]"),
            ("active", "active constraints"),
            ("solved", "QP solved"),
        ):
            rec.log(lay.p(f"qp/{s}"), rr.SeriesLines(names=self._name(label), colors=[col(0)]), static=True)
        for k, c in enumerate(lay.x):
            self._style(c, col(k if self.color is None else 0), 1.5)
        for k, c in enumerate(lay.xhat):
            self._style(c, col(k if self.color is None else 0), 1.5)
        if self.remus:
            rec.log(lay.p("world"), rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
            hull = (255, 200, 0) if self.color is None else col(0)
            rec.log(
                lay.p("world/vehicle/hull"),
                rr.Ellipsoids3D(
                    half_sizes=[[HULL_LENGTH / 2, HULL_DIAMETER / 2, HULL_DIAMETER / 2]],
                    colors=[hull],
                    fill_mode="solid",
                    labels=[lay.label] if lay.label else None,
                ),
                static=True,
            )
            off = HULL_DIAMETER / 2 + FIN_HALF[2]
            hx, ht, hs = FIN_HALF
            rec.log(
                lay.p("world/vehicle/rudder"),
                rr.Boxes3D(
                    centers=[[-hx, 0, off], [-hx, 0, -off]],
                    half_sizes=[[hx, ht, hs]] * 2,
                    colors=[(80, 80, 80)],
                    fill_mode="solid",
                ),
                static=True,
            )
            rec.log(
                lay.p("world/vehicle/sternplane"),
                rr.Boxes3D(
                    centers=[[-hx, off, 0], [-hx, -off, 0]],
                    half_sizes=[[hx, hs, ht]] * 2,
                    colors=[(80, 80, 80)],
                    fill_mode="solid",
                ),
                static=True,
            )

    def send(self, ks, t, Y, R, U, UD, XH, X, qp: dict[str, np.ndarray], YM: np.ndarray | None = None) -> None:
        rr = _rr()
        rec, lay = self.rec, self.lay
        n = t.size
        if n == 0:
            return
        t = np.asarray(t, dtype=float)
        ks = np.asarray(ks, dtype=np.int64)

        def index(sel=slice(None)) -> list:
            return [rr.TimeColumn(TIMELINE, duration=t[sel]), rr.TimeColumn(SAMPLE_TIMELINE, sequence=ks[sel])]

        idx = index()

        def scalars(c: _Ch, values: np.ndarray, ix=idx) -> None:
            v = np.asarray(values, dtype=float)
            rec.send_columns(lay.p(c.path), indexes=ix, columns=rr.Scalars.columns(scalars=v))
            if c.deg:
                rec.send_columns(lay.p(c.view_path), indexes=ix, columns=rr.Scalars.columns(scalars=v * c.deg[1]))

        try:
            for i in range(Y.shape[0]):
                scalars(lay.y[i], Y[i])
                scalars(lay.r[i], R[i])
            if YM is not None and lay.y_meas:
                for i in range(YM.shape[0]):
                    scalars(lay.y_meas[i], YM[i])
            for i in range(U.shape[0]):
                scalars(lay.u[i], U[i])
                scalars(lay.udot[i], UD[i])
            for k in range(min(XH.shape[0], len(lay.xhat))):
                scalars(lay.xhat[k], XH[k])
            for k in range(min(X.shape[0], len(lay.x))):
                scalars(lay.x[k], X[k])
            # limits: a row at the first sample and one at the last of every batch (a line over the run)
            sel = [n - 1] if self._limits_started else sorted({0, n - 1})
            self._limits_started = True
            lim_idx = index(np.asarray(sel))
            for name, vals in self.limits.items():
                for i, v in enumerate(vals):
                    if v is not None:
                        scalars(lay.limit(name, i), np.full(len(sel), v), lim_idx)
            for s, key in (
                ("iterations", "qp_iterations"),
                ("solve_time_us", "qp_time_us"),
                ("active", "qp_active"),
                ("solved", "qp_solved"),
            ):
                scalars(_Ch(f"qp/{s}", s, None), qp[key])
            if self.remus and X.shape[0]:
                self._send_vehicle(ks, t, index, R, U, X)
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(f"writing the recording {self.path} failed: {exc}") from exc
        self.n_logged += n

    def send_path(self, ks, t, path: np.ndarray, guidance: Mapping, depth: float) -> None:
        """A guided run's path: the legs and waypoints (static, at their depth or ``depth``), the LOS
        look-ahead point and the cross-track error per sample (``world/path/…``, ``path/cross_track``)."""
        rr = _rr()
        rec, lay = self.rec, self.lay
        wp = np.asarray(guidance.get("waypoints", []), dtype=float)
        if wp.ndim != 2 or wp.shape[0] < 2 or path.shape[0] < 5:
            return
        z = wp[:, 2] if wp.shape[1] == 3 else np.full(wp.shape[0], depth)
        pts = np.stack([wp[:, 0], wp[:, 1], z], axis=1)
        rec.log(lay.p("world/path/legs"), rr.LineStrips3D([pts], colors=[(255, 165, 0)], radii=0.05), static=True)
        radius = float(guidance.get("acceptance_radius") or 0.5)
        rec.log(
            lay.p("world/path/waypoints"),
            rr.Points3D(
                pts, colors=[(255, 165, 0)], radii=min(radius, 2.0), labels=[f"wp{i}" for i in range(len(pts))]
            ),
            static=True,
        )
        t = np.asarray(t, dtype=float)
        idx = [rr.TimeColumn(TIMELINE, duration=t), rr.TimeColumn(SAMPLE_TIMELINE, sequence=np.asarray(ks))]
        target = np.stack([path[3], path[4], np.full(t.size, depth)], axis=1)
        rec.send_columns(
            lay.p("world/path/los_target"),
            indexes=idx,
            columns=rr.Points3D.columns(
                positions=target, colors=np.tile([214, 39, 40, 255], (t.size, 1)).astype(np.uint8)
            ),
        )
        rec.send_columns(lay.p("path/cross_track"), indexes=idx, columns=rr.Scalars.columns(scalars=path[0]))

    def _send_vehicle(self, ks, t, index, R, U, X) -> None:
        rr = _rr()
        rec, lay = self.rec, self.lay
        n = t.size
        idx = index()

        def state(name: str) -> np.ndarray:
            i = self._pose_idx[name]
            return X[i] if i is not None and i < X.shape[0] else np.zeros(n)

        pos = np.stack([state("x"), state("y"), state("z")], axis=1)
        quat = quat_ned(state("phi"), state("theta"), state("psi"))
        rec.send_columns(
            lay.p("world/vehicle"), indexes=idx, columns=rr.Transform3D.columns(translation=pos, quaternion=quat)
        )
        for entity, fin, axis in (("world/vehicle/rudder", "delta_r", 2), ("world/vehicle/sternplane", "delta_s", 1)):
            j = self._fin_idx[fin]
            angle = U[j] if j is not None else np.zeros(n)
            rec.send_columns(
                lay.p(entity),
                indexes=idx,
                columns=rr.Transform3D.columns(
                    translation=np.tile([X_FIN, 0.0, 0.0], (n, 1)), quaternion=_quat_axis(axis, angle)
                ),
            )
        iz, ipsi = self._ref_idx["z"], self._ref_idx["psi"]
        if iz is not None:
            rec.send_columns(
                lay.p("world/setpoint/depth"),
                indexes=idx,
                columns=rr.Boxes3D.columns(
                    centers=np.stack([pos[:, 0], pos[:, 1], R[iz]], axis=1),
                    half_sizes=np.tile([2.0, 2.0, 0.001], (n, 1)),
                    colors=np.tile([0, 160, 255, 90], (n, 1)).astype(np.uint8),
                ),
            )
        if ipsi is not None:
            vec = np.stack([np.cos(R[ipsi]), np.sin(R[ipsi]), np.zeros(n)], axis=1) * HULL_LENGTH
            rec.send_columns(
                lay.p("world/setpoint/heading"),
                indexes=idx,
                columns=rr.Arrows3D.columns(
                    origins=pos, vectors=vec, colors=np.tile([214, 39, 40, 255], (n, 1)).astype(np.uint8)
                ),
            )
        # the trail: one strip (decimated to TRAIL_POINTS) every trail_every samples, in one column batch
        rows, strips = [], []
        for j in range(n):
            self._trail.append(pos[j])
            kk = len(self._trail) - 1
            if kk % self.trail_every and j != n - 1:
                continue
            pts = np.asarray(self._trail)
            if pts.shape[0] > TRAIL_POINTS:
                pick = np.unique(np.linspace(0, pts.shape[0] - 1, TRAIL_POINTS).round().astype(int))
                pts = pts[pick]
            rows.append(j)
            strips.append(pts)
        color = (0, 160, 255) if self.color is None else _PALETTE[self.color % len(_PALETTE)]
        rec.send_columns(
            lay.p("world/trail"),
            indexes=index(np.asarray(rows)),
            columns=rr.LineStrips3D.columns(
                strips=strips,
                colors=np.tile([*color, 255], (len(rows), 1)).astype(np.uint8),
                radii=np.full(len(rows), 0.01, dtype=np.float32),
            ),
        )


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
        The .rrd file (checked with :func:`check_writable` before anything runs).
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

        self.path = check_writable(path, "rrd")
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
