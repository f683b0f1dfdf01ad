"""What one run writes into a recording stream: its series in columns, limits, run info, the REMUS scene.

:class:`_Run` writes one run's entities under its layout's prefix (:mod:`.layout`); the stream
(:mod:`.stream`) owns the file and the buffering.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from auvsim.errors import RecordingError
from auvsim.recording.layout import POSE_STATES, SAMPLE_TIMELINE, TIMELINE, _bare, _Ch, _Layout, _rr, is_remus
from auvsim.remus.kinematics import quat_ned
from auvsim.remus.params import RemusParams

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
