"""Thesis-style figures (matplotlib, Agg canvas; no pyplot, no display, no global state).

The format follows the suffix (``.png``, ``.pdf``, ``.svg``; others are refused before
anything is drawn), and files are written atomically (:mod:`auvsim.outputs`).

The thesis shows every closed-loop response in three panels: the process output with its
set-point, the control signal u and its derivative u̇. :func:`plot_trajectory` draws these
three rows with one column per channel (set-points dashed, limits as red dotted horizontal
lines, u and u̇ as the piecewise-constant signals they are); :func:`plot_sweep` overlays
several runs on the same grid with a legend of the varied value, like Figures 2.4–2.6.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from auvsim.errors import AuvsimError, RecordingError
from auvsim.recording import check_writable
from auvsim.trajectory import Trajectory

__all__ = ["plot_sweep", "plot_trajectory"]

_ROWS = (
    ("y", "outputs", ("y_min", "y_max")),
    ("u", "inputs", ("u_min", "u_max")),
    ("udot", "inputs", ("udot_min", "udot_max")),
)
_LIMIT_STYLE = {"color": "tab:red", "linestyle": ":", "linewidth": 1.2}


def _names(traj: Trajectory, key: str, n: int, prefix: str) -> list[str]:
    given = list(traj.names.get(key, []))
    return [given[i] if i < len(given) else f"{prefix}{i + 1}" for i in range(n)]


def _limit(traj: Trajectory, name: str, i: int) -> float | None:
    v = traj.limits.get(name)
    if v is None:
        return None
    arr = list(np.atleast_1d(np.asarray(v, dtype=object)).tolist())
    x = arr[i] if i < len(arr) else (arr[0] if len(arr) == 1 else None)
    if x is None or not np.isfinite(float(x)):
        return None
    return float(x)


def _grid(trajs: Sequence[Trajectory], title: str | None):
    q = trajs[0].y.shape[0]
    r = trajs[0].u.shape[0]
    ncols = max(q, r, 1)
    fig = Figure(figsize=(4.2 * ncols + 0.6, 8.0), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, ncols, squeeze=False, sharex=True)
    for row, n in enumerate((q, r, r)):
        for c in range(n, ncols):
            axes[row][c].set_visible(False)
    if title:
        fig.suptitle(title)
    return fig, axes, q, r


def _label_axes(axes, traj: Trajectory, q: int, r: int) -> None:
    outs = _names(traj, "outputs", q, "y")
    ins = _names(traj, "inputs", r, "u")
    for i in range(q):
        axes[0][i].set_title(f"output {outs[i]}")
        axes[0][i].set_ylabel(outs[i])
    for i in range(r):
        axes[1][i].set_title(f"control signal {ins[i]}")
        axes[1][i].set_ylabel(ins[i])
        axes[2][i].set_title(f"derivative of {ins[i]}")
        axes[2][i].set_ylabel(f"d/dt {ins[i]}")
    ncols = len(axes[0])
    for c in range(ncols):
        bottom = 2 if c < r else (0 if c < q else None)
        if bottom is not None:
            axes[bottom][c].set_xlabel("Time (s)")
            axes[bottom][c].xaxis.set_tick_params(labelbottom=True)
    for row in axes:
        for ax in row:
            if ax.get_visible():
                ax.grid(True, alpha=0.3)


def _draw_limits(axes, traj: Trajectory, q: int, r: int) -> None:
    for row, (_, _, names) in enumerate(_ROWS):
        n = q if row == 0 else r
        for i in range(n):
            for name in names:
                v = _limit(traj, name, i)
                if v is not None:
                    axes[row][i].axhline(v, **_LIMIT_STYLE, label=name)


def _save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` atomically in the format its suffix names (.png, .pdf, .svg)."""
    from auvsim.outputs import atomic_path, figure_format

    fmt = figure_format(path)
    p = check_writable(path, fmt)
    try:
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format=fmt)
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


def plot_trajectory(traj: Trajectory, path: str | Path, *, title: str | None = None) -> Path:
    """Draw the three thesis panels of one run to a PNG, PDF or SVG file.

    Parameters
    ----------
    traj : Trajectory
    path : str or Path
        The figure (.png, .pdf or .svg; parents created).
    title : str, optional
        Default: the scenario name and the stop reason when the run stopped early.

    Returns
    -------
    Path

    Raises
    ------
    RecordingError
        The file cannot be written.
    """
    traj = _check_traj(traj, "plot_trajectory")
    if title is None:
        title = str(traj.meta.get("scenario") or "")
        if traj.meta.get("stopped"):
            title += f" (stopped: {traj.meta['stopped']})"
    fig, axes, q, r = _grid([traj], title or None)
    t = traj.t
    for i in range(q):
        ax = axes[0][i]
        ax.plot(t, traj.y[i], color="tab:blue", linewidth=1.5, label="y")
        ax.plot(t, traj.r[i], color="black", linestyle="--", linewidth=1.0, label="set-point")
    for i in range(r):
        axes[1][i].plot(t, traj.u[i], color="tab:blue", linewidth=1.5, drawstyle="steps-post", label="u")
        axes[2][i].plot(
            t, traj.udot[i], color="tab:blue", linewidth=1.5, drawstyle="steps-post", label="du/dt"
        )
    _draw_limits(axes, traj, q, r)
    _label_axes(axes, traj, q, r)
    for row in axes:
        for ax in row:
            if ax.get_visible() and ax.get_legend_handles_labels()[0]:
                ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def plot_sweep(
    trajs: Sequence[Trajectory], labels: Sequence[str], path: str | Path, *, title: str | None = None,
    stopped: Sequence[float | None] | None = None,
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
    labels = [lab if ts is None else f"{lab} (stopped at t = {ts:.4g} s)" for lab, ts in zip(labels, stops,
                                                                                            strict=True)]
    shapes = {(tr.y.shape[0], tr.u.shape[0]) for tr in trajs}
    if len(shapes) != 1:
        raise AuvsimError(f"plot_sweep: the runs have different channel counts (q, r): {sorted(shapes)}")
    if title is None:
        title = str(trajs[0].meta.get("scenario") or "") or None
    fig, axes, q, r = _grid(trajs, title)
    colors = [f"C{j % 10}" for j in range(len(trajs))]
    ref = max(trajs, key=lambda tr: tr.n_samples)
    for i in range(q):
        axes[0][i].plot(ref.t, ref.r[i], color="black", linestyle="--", linewidth=1.0, label="set-point")
    for tr, lab, c, ts in zip(trajs, labels, colors, stops, strict=True):
        st = {"linewidth": 1.4} if ts is None else {"linewidth": 1.0, "linestyle": "--"}
        for i in range(q):
            axes[0][i].plot(tr.t, tr.y[i], color=c, label=lab, **st)
        for i in range(r):
            axes[1][i].plot(tr.t, tr.u[i], color=c, drawstyle="steps-post", label=lab, **st)
            axes[2][i].plot(tr.t, tr.udot[i], color=c, drawstyle="steps-post", label=lab, **st)
    _draw_limits(axes, ref, q, r)
    _label_axes(axes, ref, q, r)
    axes[0][0].legend(loc="best", fontsize="small")
    return _save(fig, path)
