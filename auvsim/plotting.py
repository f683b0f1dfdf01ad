"""Thesis-style figures (matplotlib, Agg canvas; no pyplot, no display, no global state).

The format follows the suffix (``.png``, ``.pdf``, ``.svg``; others are refused before
anything is drawn), and files are written atomically (:mod:`auvsim.outputs`).

The thesis shows every closed-loop response in three panels: the process output with its
set-point, the control signal u and its derivative u̇. :func:`plot_trajectory` draws these
three rows with one column per channel (set-points dashed, limits as red dotted horizontal
lines drawn once with one "limits" legend entry, u and u̇ as the piecewise-constant signals
they are); :func:`plot_sweep` overlays several runs on the same grid with a legend of the
varied value, like Figures 2.4–2.6. Every y axis carries its channel's unit (from names like
``"z [m]"``; rates per second), angles are drawn in degrees (the data stay SI), legends name
the channels, and the title is the scenario's description. ``tmax`` zooms on the transient.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from auvsim.errors import AuvsimError, RecordingError
from auvsim.trajectory import Trajectory, register_plotter, split_channel

__all__ = ["plot_sweep", "plot_trajectory"]

_ROWS = (
    ("y", "outputs", ("y_min", "y_max")),
    ("u", "inputs", ("u_min", "u_max")),
    ("udot", "inputs", ("udot_min", "udot_max")),
)
_LIMIT_STYLE = {"color": "tab:red", "linestyle": ":", "linewidth": 1.2}


#: SI angle units drawn in degrees
_DEGREES = {"rad": "deg", "rad/s": "deg/s"}


def _names(traj: Trajectory, key: str, n: int, prefix: str) -> list[str]:
    given = list(traj.names.get(key, []))
    return [given[i] if i < len(given) else f"{prefix}{i + 1}" for i in range(n)]


def _split(name: str) -> tuple[str, str | None]:
    """``"z [m]"`` -> ``("z", "m")``; ``"SME"`` -> ``("SME", None)``."""
    return split_channel(name)


def _scale(unit: str | None, degrees: bool) -> tuple[float, str | None]:
    """The factor and the unit a channel is drawn in (angles in degrees)."""
    if degrees and unit in _DEGREES:
        return 180.0 / math.pi, _DEGREES[unit]
    return 1.0, unit


def _rate(unit: str | None) -> str:
    return f"{unit}/s" if unit else "1/s"


def _ylabel(quantity: str, unit: str | None) -> str:
    return f"{quantity} [{unit}]" if unit else f"{quantity} [–]"


#: a figure title holds the scenario's name and the start of its description, at most this many characters
TITLE_CHARS = 150


def figure_title(name: str | None, description: str | None = None, stopped: str | None = None) -> str:
    """``"name: first sentence of the description"``, cut at a word boundary to :data:`TITLE_CHARS`
    (a description is up to 300 characters; the title is a line or two), plus the stop reason."""
    name = str(name or "").strip()
    desc = " ".join(str(description or "").split())
    first = re.split(r"(?<=[.;])\s(?=[A-Z])", desc, maxsplit=1)[0] if desc else ""  # not at "ch. 4"
    title = f"{name}: {first}" if name and first else (first or name)
    if len(title) > TITLE_CHARS:
        title = title[:TITLE_CHARS].rsplit(" ", 1)[0].rstrip(",;:") + " …"
    if stopped:
        title += f" (stopped: {stopped})"
    return title


def _title(traj: Trajectory) -> str:
    return figure_title(traj.meta.get("scenario"), traj.meta.get("description"), traj.meta.get("stopped"))


def _wrap(title: str, ncols: int) -> str:
    return "\n".join(textwrap.wrap(title, width=60 * max(1, ncols)))


def _limit(traj: Trajectory, name: str, i: int) -> float | None:
    v = traj.limits.get(name)
    if v is None:
        return None
    arr = list(np.atleast_1d(np.asarray(v, dtype=object)).tolist())
    x = arr[i] if i < len(arr) else (arr[0] if len(arr) == 1 else None)
    if x is None or not np.isfinite(float(x)):
        return None
    return float(x)


def _grid(trajs: Sequence[Trajectory], title: str | None, extra: int = 0):
    q = trajs[0].y.shape[0]
    r = trajs[0].u.shape[0]
    ncols = max(q, r, 1) + extra
    fig = Figure(figsize=(4.2 * ncols + 0.6, 8.0), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, ncols, squeeze=False, sharex=True)
    for row, n in enumerate((q, r, r)):
        for c in range(n, ncols):
            axes[row][c].set_visible(False)
    if title:
        fig.suptitle(_wrap(title, ncols))
    return fig, axes, q, r


def _scales(traj: Trajectory, q: int, r: int, degrees: bool) -> list[list[tuple[float, str | None]]]:
    """Per row (y, u, u̇) and channel: the drawing factor and unit."""
    outs = [_split(n)[1] for n in _names(traj, "outputs", q, "y")]
    ins = [_split(n)[1] for n in _names(traj, "inputs", r, "u")]
    return [
        [_scale(u, degrees) for u in outs],
        [_scale(u, degrees) for u in ins],
        [_scale(_rate(u) if u else None, degrees) if u else (1.0, "1/s") for u in ins],
    ]


def _label_axes(axes, traj: Trajectory, q: int, r: int, scales) -> None:
    outs = [_split(n)[0] for n in _names(traj, "outputs", q, "y")]
    ins = [_split(n)[0] for n in _names(traj, "inputs", r, "u")]
    for i in range(q):
        axes[0][i].set_title(f"output {outs[i]}")
        axes[0][i].set_ylabel(_ylabel(outs[i], scales[0][i][1]))
    for i in range(r):
        axes[1][i].set_title(f"control signal {ins[i]}")
        axes[1][i].set_ylabel(_ylabel(ins[i], scales[1][i][1]))
        axes[2][i].set_title(f"derivative of {ins[i]}")
        axes[2][i].set_ylabel(_ylabel(f"d/dt {ins[i]}", scales[2][i][1]))
    ncols = len(axes[0])
    for c in range(ncols):
        bottom = 2 if c < r else (0 if c < q else None)
        if bottom is not None:
            axes[bottom][c].set_xlabel("time [s]")
            axes[bottom][c].xaxis.set_tick_params(labelbottom=True)
    for row in axes:
        for ax in row:
            if ax.get_visible():
                ax.grid(True, alpha=0.3)


def _draw_limits(axes, traj: Trajectory, q: int, r: int, scales) -> None:
    """Limits as red dotted lines; one legend entry ("limits") per panel, however many lines."""
    for row, (_, _, names) in enumerate(_ROWS):
        n = q if row == 0 else r
        for i in range(n):
            first = True
            for name in names:
                v = _limit(traj, name, i)
                if v is not None:
                    label = "limits" if first else "_nolegend_"
                    axes[row][i].axhline(v * scales[row][i][0], **_LIMIT_STYLE, label=label)
                    first = False


def _zoom(axes, trajs: Sequence[Trajectory], tmax: float | None) -> None:
    if tmax is None:
        return
    tmax = float(tmax)
    if not math.isfinite(tmax) or tmax <= 0:
        raise AuvsimError(f"tmax must be a positive number of seconds, got {tmax}")
    t0 = min(float(tr.t[0]) for tr in trajs)
    for row in axes:
        for ax in row:
            if ax.get_visible():
                ax.set_xlim(t0, max(tmax, t0 + 1e-9))
                ax.relim(visible_only=True)
                ax.autoscale_view(scalex=False)


def _save(fig: Figure, path: str | Path, dpi: float | None = None) -> Path:
    """Write ``fig`` atomically in the format its suffix names (.png, .pdf, .svg)."""
    from auvsim.outputs import atomic_path, check_output, figure_format

    fmt = figure_format(path)
    if dpi is not None and not (isinstance(dpi, int | float) and math.isfinite(dpi) and 10 <= dpi <= 2400):
        raise AuvsimError(f"dpi must be a number between 10 and 2400, got {dpi!r}")
    p = check_output(path, fmt)
    try:
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi if dpi is not None else "figure")
    except OSError as exc:
        raise RecordingError(f"cannot write the figure {p}: {exc.strerror or exc}") from None
    except Exception as exc:  # matplotlib raises anything: a figure that fails is a RecordingError
        raise RecordingError(f"cannot draw the figure {p}: {type(exc).__name__}: {exc}") from exc
    return p


def _check_traj(traj: object, what: str) -> Trajectory:
    if not isinstance(traj, Trajectory):
        raise AuvsimError(f"{what} needs Trajectory objects, got {type(traj).__name__}")
    if traj.n_samples == 0:
        raise AuvsimError(f"{what}: the trajectory has no samples")
    return traj


def plot_trajectory(
    traj: Trajectory,
    path: str | Path | None = None,
    *,
    title: str | None = None,
    tmax: float | None = None,
    dpi: float | None = None,
    degrees: bool = True,
) -> Figure:
    """Draw the three thesis panels of one run; write them to a PNG, PDF or SVG file.

    Parameters
    ----------
    traj : Trajectory
    path : str or Path, optional
        The figure (.png, .pdf or .svg; parents created; another suffix is refused before
        anything is drawn). None: draw only, write nothing.
    title : str, optional
        Default: the scenario name and description (``meta["description"]``), and the stop
        reason when the run stopped early.
    tmax : float, optional
        Show only t ≤ tmax (s): zoom on the transient.
    dpi : float, optional
        Resolution of a PNG (default: the figure's, 110).
    degrees : bool
        Draw angle channels (``[rad]``, ``[rad/s]``) in degrees.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on an Agg canvas; no pyplot).

    Raises
    ------
    AuvsimError
        No samples, a bad ``tmax`` or ``dpi``, an unknown suffix.
    RecordingError
        The file cannot be written.
    """
    traj = _check_traj(traj, "plot_trajectory")
    if path is not None:
        from auvsim.outputs import figure_format

        figure_format(path)  # an unknown suffix fails before anything is drawn
    if title is None:
        title = _title(traj)
    guided = bool(traj.path.shape[0]) and "guidance" in traj.meta
    fig, axes, q, r = _grid([traj], title or None, extra=1 if guided else 0)
    if guided:
        _draw_path(fig, axes, traj)
    sc = _scales(traj, q, r, degrees)
    outs = [_split(n)[0] for n in _names(traj, "outputs", q, "y")]
    ins = [_split(n)[0] for n in _names(traj, "inputs", r, "u")]
    t = traj.t
    for i in range(q):
        ax = axes[0][i]
        f = sc[0][i][0]
        if traj.y_meas.shape[0]:  # what the controller saw (the sensors), under the truth
            ax.plot(
                t,
                traj.y_meas[i] * f,
                color="tab:blue",
                alpha=0.35,
                linewidth=0.8,
                drawstyle="steps-post",
                label=f"{outs[i]} measured",
            )
        ax.plot(t, traj.y[i] * f, color="tab:blue", linewidth=1.5, label=outs[i])
        ax.plot(t, traj.r[i] * f, color="black", linestyle="--", linewidth=1.0, label=f"{outs[i]} set-point")
    for i in range(r):
        axes[1][i].plot(
            t, traj.u[i] * sc[1][i][0], color="tab:blue", linewidth=1.5, drawstyle="steps-post", label=ins[i]
        )
        axes[2][i].plot(
            t,
            traj.udot[i] * sc[2][i][0],
            color="tab:blue",
            linewidth=1.5,
            drawstyle="steps-post",
            label=f"d/dt {ins[i]}",
        )
    _draw_limits(axes, traj, q, r, sc)
    _label_axes(axes, traj, q, r, sc)
    _zoom(axes, [traj], tmax)
    for row in axes:
        for ax in row:
            if ax.get_visible() and ax.get_legend_handles_labels()[0]:
                ax.legend(loc="best", fontsize="small")
    if path is not None:
        _save(fig, path, dpi)
    return fig


def _draw_path(fig: Figure, axes, traj: Trajectory) -> None:
    """A guided run's plan view (north up, east right: the track, the legs, the waypoints with their circles of
    acceptance, the LOS look-ahead point every 10 s) over the last column's top two rows, and the cross-track
    error below it."""
    gs = axes[0][-1].get_gridspec()
    for row in axes:
        row[-1].remove()  # removed from the figure; the grid's other loops never draw into it
    g = traj.meta["guidance"]
    wp = np.asarray(g["waypoints"], dtype=float)
    names = [_split(n)[0] for n in traj.names.get("states", [])]
    plan = fig.add_subplot(gs[0:2, -1])
    if "x" in names and "y" in names:
        plan.plot(traj.x[names.index("y")], traj.x[names.index("x")], color="tab:blue", linewidth=1.5, label="track")
    plan.plot(wp[:, 1], wp[:, 0], color="tab:orange", linestyle="--", marker="o", label="legs, waypoints")
    for w in wp:
        plan.add_patch(
            Circle((w[1], w[0]), g["acceptance_radius"], fill=False, color="tab:orange", linewidth=0.6, alpha=0.7)
        )
    dt = float(traj.t[1] - traj.t[0]) if traj.t.size > 1 else 1.0
    every = max(1, round(10.0 / dt))
    plan.plot(
        traj.path[4, ::every], traj.path[3, ::every], "x", color="tab:red", markersize=4, label="LOS point (10 s)"
    )
    plan.set_aspect("equal", adjustable="datalim")
    plan.set_xlabel("y east [m]")
    plan.set_ylabel("x north [m]")
    done = traj.path_metrics()
    plan.set_title(
        f"{g['law'].upper()} Δ = {g['lookahead']:g} m: "
        + (f"completed at {done['completion_time']:.1f} s" if done["completed"] else "NOT completed"),
        fontsize="small",
    )
    plan.legend(loc="best", fontsize="small")
    ct = fig.add_subplot(gs[2, -1])
    ct.plot(traj.t, traj.path[0], color="tab:blue", linewidth=1.2)
    ct.axhline(0.0, color="black", linewidth=0.6)
    ct.set_xlabel("t [s]")
    ct.set_ylabel("cross-track error [m]")


def plot_sweep(
    trajs: Sequence[Trajectory],
    labels: Sequence[str],
    path: str | Path,
    *,
    title: str | None = None,
    stopped: Sequence[float | None] | None = None,
    tmax: float | None = None,
    dpi: float | None = None,
    degrees: bool = True,
) -> Path:
    """Overlay several runs on the three thesis panels with a legend of the varied value.

    Parameters
    ----------
    trajs : sequence of Trajectory
        Runs with the same channels (partial runs are drawn as far as they went).
    labels : sequence of str
        One legend entry per run (e.g. ``"p=1/20"``).
    path : str or Path
        The figure (.png, .pdf or .svg).
    title : str, optional
    stopped : sequence of (float or None), optional
        Per run: None for a finished run, else the time (s) it stopped at. A stopped run is drawn dashed
        and thin, labelled ``"<label> (stopped at t = … s)"``, so it does not read as a finished one.
    tmax : float, optional
        Show only t ≤ tmax (s).
    dpi : float, optional
        Resolution of a PNG.
    degrees : bool
        Draw angle channels in degrees.

    Returns
    -------
    Path

    Raises
    ------
    AuvsimError
        No runs, a label count that does not match, or runs with different channels.
    RecordingError
        The file cannot be written.
    """
    trajs = [_check_traj(tr, "plot_sweep") for tr in trajs]
    labels = [str(s) for s in labels]
    if not trajs:
        raise AuvsimError("plot_sweep: no trajectories to draw")
    if len(labels) != len(trajs):
        raise AuvsimError(f"plot_sweep: {len(trajs)} trajectories but {len(labels)} labels")
    stops = [None] * len(trajs) if stopped is None else list(stopped)
    if len(stops) != len(trajs):
        raise AuvsimError(f"plot_sweep: {len(trajs)} trajectories but {len(stops)} stopped entries")
    labels = [
        lab if ts is None else f"{lab} (stopped at t = {ts:.4g} s)" for lab, ts in zip(labels, stops, strict=True)
    ]
    shapes = {(tr.y.shape[0], tr.u.shape[0]) for tr in trajs}
    if len(shapes) != 1:
        raise AuvsimError(f"plot_sweep: the runs have different channel counts (q, r): {sorted(shapes)}")
    from auvsim.outputs import figure_format

    figure_format(path)  # an unknown suffix fails before anything is drawn
    if title is None:
        title = _title(trajs[0]).split(" (stopped:")[0] or None
    fig, axes, q, r = _grid(trajs, title)
    colors = [f"C{j % 10}" for j in range(len(trajs))]
    ref = max(trajs, key=lambda tr: tr.n_samples)
    sc = _scales(ref, q, r, degrees)
    for i in range(q):
        axes[0][i].plot(ref.t, ref.r[i] * sc[0][i][0], color="black", linestyle="--", linewidth=1.0, label="set-point")
    for tr, lab, c, ts in zip(trajs, labels, colors, stops, strict=True):
        st = {"linewidth": 1.4} if ts is None else {"linewidth": 1.0, "linestyle": "--"}
        for i in range(q):
            axes[0][i].plot(tr.t, tr.y[i] * sc[0][i][0], color=c, label=lab, **st)
        for i in range(r):
            axes[1][i].plot(tr.t, tr.u[i] * sc[1][i][0], color=c, drawstyle="steps-post", label=lab, **st)
            axes[2][i].plot(tr.t, tr.udot[i] * sc[2][i][0], color=c, drawstyle="steps-post", label=lab, **st)
    _draw_limits(axes, ref, q, r, sc)
    _label_axes(axes, ref, q, r, sc)
    _zoom(axes, trajs, tmax)
    axes[0][0].legend(loc="best", fontsize="small")
    return _save(fig, path, dpi)


register_plotter(plot_trajectory)  # Trajectory.plot draws with plot_trajectory
