"""From a validated scenario to a plant, a controller and a run.

Controller types: ``cmpc`` (here), ``impc`` (:mod:`controllers.impc`), ``nmpcfl`` and
``nmpctaylor`` (:mod:`controllers.nmpc`); each gets the plant's linear model (or its
symbolic model) and the scenario's limits.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvsim.errors import ScenarioError
from auvsim.plants import make_plant
from auvsim.runner import Disturbance, Schedule, run
from auvsim.trajectory import Trajectory
from controllers.constraints import Limits, build_constraints
from controllers.errors import ControllersError

__all__ = ["CONTROLLERS", "RunSpec", "build", "controller_summary", "run_config"]

#: controller type -> "module:factory(cfg, plant, spec) -> Controller"
CONTROLLERS: dict[str, str] = {
    "cmpc": "auvsim.build:_make_cmpc",
    "impc": "auvsim.build:_make_impc",
    "nmpcfl": "auvsim.nmpc_factories:make_nmpcfl",
    "nmpctaylor": "auvsim.nmpc_factories:make_nmpctaylor",
}

LIMIT_KEYS = ("udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max")


@dataclass
class RunSpec:
    """Everything a run needs, built from a scenario."""

    cfg: dict
    plant: Any
    controller: Any
    setpoint: Schedule
    disturbances: list[Disturbance]
    limits: dict
    design: Any = None
    observer_gain: np.ndarray | None = None
    state_feedback: bool = False
    extra: dict = field(default_factory=dict)


def _src(cfg: dict) -> str | None:
    return cfg.get("source")


def _setpoint(cfg: dict, q: int) -> Schedule:
    sim = cfg["simulation"]
    if "setpoint" in sim:
        times, values = [], []
        for i, sp in enumerate(sim["setpoint"]):
            r = np.atleast_1d(np.asarray(sp.get("r"), dtype=float))
            if r.size == 1:
                r = np.full(q, float(r[0]))
            if r.shape != (q,):
                raise ScenarioError(f"set-point needs {q} values (one per output), got {r.size}", source=_src(cfg),
                                    key=f"simulation.setpoint[{i}].r")
            times.append(float(sp.get("t", 0.0)))
            values.append(r)
        return Schedule(times, np.array(values))
    r = np.atleast_1d(np.asarray(sim["r"], dtype=float))
    if r.size == 1:
        r = np.full(q, float(r[0]))
    if r.shape != (q,):
        raise ScenarioError(f"set-point needs {q} values (one per output), got {r.size}", source=_src(cfg),
                            key="simulation.r")
    return Schedule([0.0], r[None, :])


def _disturbances(cfg: dict, r: int, q: int) -> list[Disturbance]:
    out = []
    for i, d in enumerate(cfg["simulation"].get("disturbances", [])):
        size = r if d["kind"] == "input" else q
        mag = np.atleast_1d(np.asarray(d["magnitude"], dtype=float))
        if "channel" in d:
            ch = d["channel"]
            if not 0 <= ch < size:
                raise ScenarioError(f"channel must be in 0…{size - 1}, got {ch}", source=_src(cfg),
                                    key=f"simulation.disturbances[{i}].channel")
            v = np.zeros(size)
            v[ch] = float(mag[0])
            mag = v
        elif mag.size == 1:
            mag = np.full(size, float(mag[0]))
        if mag.shape != (size,):
            raise ScenarioError(f"magnitude needs 1 or {size} values, got {mag.size}", source=_src(cfg),
                                key=f"simulation.disturbances[{i}].magnitude")
        out.append(Disturbance(d["kind"], mag, float(d["start"]), float(d.get("stop", float("inf")))))
    return out


def _limits(cfg: dict) -> Limits:
    c = cfg.get("constraints", {})
    return Limits(**{k: c.get(k) for k in LIMIT_KEYS})


def _observer_gain(cfg: dict, design) -> np.ndarray:
    from controllers.observer import default_poles, discrete_gain, discrete_kalman_gain

    c = cfg.get("controller", {})
    kind = c.get("observer", "poles")
    aug = design.augmented
    dt = cfg["simulation"]["dt"]
    if kind == "poles":
        poles = c.get("observer_poles")
        poles = default_poles(design.laguerre.p, aug.n) if poles is None else np.atleast_1d(poles)
        return discrete_gain(aug, dt, poles, plant_model=design.model)
    if kind == "kalman":
        return discrete_kalman_gain(aug, dt, c.get("kalman_process_noise", 1.0),
                                    c.get("kalman_measurement_noise", 1.0), plant_model=design.model)
    raise ScenarioError(f'observer must be "poles" or "kalman", got {kind!r}', source=_src(cfg),
                        key="controller.observer")


def _design(cfg: dict, plant):
    from controllers.cmpc import design

    c = cfg.get("controller", {})
    for req in ("p", "N", "Tp"):
        if req not in c:
            raise ScenarioError(f"missing [controller] {req}", source=_src(cfg), key=f"controller.{req}")
    N = c["N"]
    N = [round(v) for v in N] if isinstance(N, list) else round(N)
    return design(plant.model(), c["p"], N, c["Tp"], c.get("Q"), c.get("R"), alpha=c.get("alpha", 0.0),
                  rbar=c.get("rbar", "thesis"))


def _make_cmpc(cfg: dict, plant, spec: RunSpec):
    from controllers.cmpc import CMPCController

    d = _design(cfg, plant)
    K = _observer_gain(cfg, d)
    dt = cfg["simulation"]["dt"]
    cons = cfg.get("constraints", {})
    lim = _limits(cfg)
    cm = None
    if lim.any():
        cm = build_constraints(d, lim, dt, cons.get("instants", [0.0]) if isinstance(cons.get("instants", [0.0]),
                                                                                    list) else [cons["instants"]],
                               shrink_rate=cons.get("shrink_rate", 0.0),
                               shrink_amplitude=cons.get("shrink_amplitude", 0.0),
                               shrink_relative=cons.get("shrink_relative", False),
                               amplitude=cons.get("amplitude", "continuous"),
                               output_instants=cons.get("output_instants"))
    qp = cfg.get("qp", {})
    spec.design, spec.observer_gain = d, K
    return CMPCController(d, dt, K, cm, method=qp.get("method"), policy=cons.get("policy", "hold"),
                          qp_options=qp.get("options"), shortcut=qp.get("shortcut", True))


def _make_impc(cfg: dict, plant, spec: RunSpec):
    try:
        from controllers.impc import IMPCController
    except ImportError as exc:  # pragma: no cover - present once the IMPC issue lands
        raise ScenarioError(f"controller type 'impc' is not available: {exc}", source=_src(cfg),
                            key="controller.type") from None
    d = _design(cfg, plant)
    K = _observer_gain(cfg, d)
    c = cfg.get("controller", {})
    cons = cfg.get("constraints", {})
    qp = cfg.get("qp", {})
    spec.design, spec.observer_gain = d, K
    return IMPCController(d, cfg["simulation"]["dt"], K, open_loop_interval=c.get("open_loop_interval",
                                                                                   cfg["simulation"]["dt"]),
                          predicted_steps=c.get("predicted_steps"), limits=_limits(cfg),
                          instants=cons.get("instants"), method=qp.get("method"),
                          policy=cons.get("policy", "hold"), qp_options=qp.get("options"),
                          shrink_rate=cons.get("shrink_rate", 0.0), shrink_amplitude=cons.get("shrink_amplitude", 0.0),
                          shrink_relative=cons.get("shrink_relative", False),
                          output_instants=cons.get("output_instants"))


def build(cfg: dict) -> RunSpec:
    """Plant, controller, set-point schedule, disturbances and limits of a validated scenario."""
    pl = dict(cfg["plant"])
    name = pl.pop("name")
    plant = make_plant(name, **pl)
    q = len(plant.output_names)
    r = len(plant.input_names)
    ctype = cfg.get("controller", {}).get("type", "cmpc")
    if ctype not in CONTROLLERS:
        raise ScenarioError(f"unknown controller type {ctype!r}; available: {', '.join(CONTROLLERS)}",
                            source=_src(cfg), key="controller.type")
    limits = {}
    for k in LIMIT_KEYS:
        v = cfg.get("constraints", {}).get(k)
        if v is not None:
            size = q if k.startswith("y") else r
            arr = np.atleast_1d(np.asarray(v, dtype=float))
            if arr.size == 1:
                arr = np.full(size, arr[0])
            if arr.size != size:
                raise ScenarioError(f"needs {size} values (one per channel), got {arr.size}", source=_src(cfg),
                                    key=f"constraints.{k}")
            limits[k] = arr.tolist()
    spec = RunSpec(cfg, plant, None, _setpoint(cfg, q), _disturbances(cfg, r, q), limits)
    rng = getattr(plant, "output_range", None)
    if rng is not None:
        for i, (lo, hi) in enumerate(rng):
            vals = spec.setpoint.values[:, i]
            if np.any(vals < lo) or np.any(vals > hi):
                raise ScenarioError(f"set-point for {plant.output_names[i]} must lie in [{lo:g}, {hi:g}], got "
                                    f"{vals.tolist()}", source=_src(cfg), key="simulation.r")
    mod, attr = CONTROLLERS[ctype].split(":")
    factory = getattr(importlib.import_module(mod), attr)
    try:
        spec.controller = factory(cfg, plant, spec)
    except ControllersError as exc:
        raise ScenarioError(f"{type(exc).__name__}: {exc}", source=_src(cfg), key="controller") from None
    return spec


def run_config(cfg: dict, *, progress=None, partial_dir=None) -> Trajectory:
    """Build and run a validated scenario; returns its trajectory."""
    spec = build(cfg)
    sim = cfg["simulation"]
    plant = spec.plant
    names = {"outputs": list(plant.output_names), "inputs": list(plant.input_names),
             "states": list(plant.state_names)}
    meta = {"scenario": cfg.get("name"), "controller": cfg.get("controller", {}).get("type", "cmpc"),
            "dt": sim["dt"], "duration": sim["duration"]}
    return run(plant, spec.controller, duration=sim["duration"], dt=sim["dt"], setpoint=spec.setpoint,
               disturbances=spec.disturbances, noise_std=sim.get("noise_std"), seed=sim.get("seed", 0),
               limits=spec.limits, names=names, meta=meta, progress=progress, partial_dir=partial_dir,
               state_feedback=spec.state_feedback)


def controller_summary(spec: RunSpec) -> dict:
    """The Laguerre set-up, Ω, Ψ, observer gain and closed-loop eigenvalues (``auvsim design``)."""
    d = spec.design
    ctrl = spec.controller
    extra = {}
    if d is None and getattr(ctrl, "design", None) is not None:
        # feedback-linearisation NMPC: the Laguerre CMPC runs on the Brunovsky model ż = Az + Bv
        d = ctrl.design
        lin = getattr(ctrl, "lin", None)
        if lin is not None and hasattr(lin, "relative_degrees"):
            extra["relative_degrees"] = list(lin.relative_degrees)
            extra["design_model"] = "Brunovsky (feedback-linearised)"
    if d is None:
        return {"controller": spec.cfg.get("controller", {}).get("type")}
    eig = d.closed_loop_eigenvalues()
    out = {
        "scenario": spec.cfg.get("name"),
        "model": {"n": d.model.n, "r": d.model.r, "q": d.model.q},
        "laguerre": {"p": d.laguerre.p.tolist(), "N": d.laguerre.N.tolist(), "Tp": d.Tp, "alpha": d.alpha},
        "omega": d.omega.tolist(),
        "psi": d.psi.tolist(),
        "omega_condition": float(np.linalg.cond(d.omega)),
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
        "stable": bool(np.all(eig.real < 0)),
        **extra,
    }
    if spec.observer_gain is not None:
        oe = spec.controller.observer.poles if hasattr(spec.controller, "observer") else np.zeros(0)
        out["observer_gain"] = spec.observer_gain.tolist()
        out["observer_poles"] = [[float(e.real), float(e.imag)] for e in oe]
    cons = getattr(ctrl, "constraints", None)
    if cons is not None and not hasattr(cons, "labels"):
        cons = None
    out["constraints"] = {"rows": int(cons.m) if cons is not None else 0,
                          "labels": list(cons.labels) if cons is not None else []}
    return out
