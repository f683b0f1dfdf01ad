"""The default Rerun blueprint of a recording: the thesis panels, QP statistics, states, run info, the 3D views.

See :mod:`auvsim.recording` for the layout it shows; :func:`_blueprint` is sent with the stream as its default.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import Any

from auvsim.recording.layout import STATE_GROUPS, TIMELINE, _Ch, _Layout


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
