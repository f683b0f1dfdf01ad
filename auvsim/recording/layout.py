"""Entity paths of a recording: channel names to paths, one :class:`_Layout` per run (see :mod:`auvsim.recording`).

The layout is what the stream (:mod:`.stream`, :mod:`.writer`) writes under and what the blueprint
(:mod:`.blueprint`) shows; it depends on the channel names only.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from auvsim.errors import RecordingError
from auvsim.trajectory import Trajectory, split_channel

__all__ = [
    "APPLICATION_ID",
    "DEGREES",
    "LIMIT_NAMES",
    "POSE_STATES",
    "SAMPLE_TIMELINE",
    "STATE_GROUPS",
    "TIMELINE",
    "entity_paths",
    "is_remus",
    "run_slug",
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
