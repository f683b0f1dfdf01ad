"""From a validated scenario to a plant, a controller and a run.

:func:`build` takes the typed :class:`auvsim.schema.Scenario` (validated once, by :func:`auvsim.scenario.load`)
and reads its sections as attributes (``scenario.controller.p``); a mapping (a hand-made scenario, the dict of
:func:`auvsim.scenario.load_scenario`) is validated once here and then built the same way.

Controller types and plant names map to their builders in the one registry (:mod:`auvsim.registry`):
``cmpc`` and ``impc`` (here), ``nmpcfl`` and ``nmpctaylor`` (:mod:`auvsim.nmpc_factories`), ``python``
(:mod:`auvsim.plugins`); each gets the plant's linear model (or its symbolic model) and the scenario's limits.

A batch of scenarios (the last section): :func:`build_batch` builds each with :func:`build` and
:func:`stack_specs` stacks the built runs (plant, controller, set-points, disturbances, noise) into one
:class:`BatchSpec` for :func:`auvsim.batch.runner.run_batch`, or refuses with an :class:`~auvsim.errors.AuvsimError`
``not batchable: …`` naming what they do not share. They were ``auvsim.batch.runner``'s; the batched runner is the
loop layer, below the builders (``from auvsim.batch import build_batch`` still works, with a DeprecationWarning).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.runner import BatchResult, run_batch
from auvsim.errors import AuvsimError, PlantError, ScenarioError
from auvsim.reference_model import ChannelModel, ReferenceModel
from auvsim.registry import CONTROLLERS as REGISTERED_CONTROLLERS
from auvsim.registry import controller_entry, make_plant, plant_entry
from auvsim.runner import Disturbance, Schedule, run
from auvsim.scenario import to_config, validate_scenario
from auvsim.schema import AutopilotController as AutopilotSection
from auvsim.schema import IMPCController as IMPCSection
from auvsim.schema import Quantity, Scenario, _Laguerre
from auvsim.trajectory import Trajectory, channel_unit, split_channel
from controllers.batch import BatchCMPC, BatchIMPC
from controllers.constraints import Limits, build_constraints
from controllers.errors import ControllersError

__all__ = [
    "BatchSpec",
    "RunSpec",
    "build",
    "build_batch",
    "controller_summary",
    "run_config",
    "run_spec",
    "stack_specs",
]


def __getattr__(name: str) -> Any:
    if name == "CONTROLLERS":  # controller type -> "module:builder" (the registry's, as a mapping of strings)
        import warnings

        warnings.warn(
            "auvsim.build.CONTROLLERS moved to auvsim.registry.CONTROLLERS (type -> ControllerEntry)",
            DeprecationWarning,
            stacklevel=2,
        )
        return {t: e.builder for t, e in REGISTERED_CONTROLLERS.items()}
    raise AttributeError(f"module 'auvsim.build' has no attribute {name!r}")


LIMIT_KEYS = ("udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max")
#: CMPC's constraint instants when the scenario gives none: τ = 0 (the input applied over the next interval)
CMPC_INSTANTS = [0.0]


def _as_list(v):
    return v if v is None or isinstance(v, list) else [v]


def _or(v: Any, default: Any) -> Any:
    """``v``, or ``default`` where the schema left the key unset (None: the design's own default)."""
    return default if v is None else v


@dataclass
class RunSpec:
    """Everything a run needs, built from a scenario.

    ``cfg`` is the resolved configuration as a mapping (:func:`auvsim.scenario.to_config` of ``scenario``, not
    validated again), ``scenario`` the typed :class:`auvsim.schema.Scenario` it was built from.
    """

    cfg: dict
    plant: Any
    controller: Any
    setpoint: Schedule | ReferenceModel
    disturbances: list[Disturbance]
    limits: dict
    design: Any = None
    observer_gain: np.ndarray | None = None
    state_feedback: bool = False
    extra: dict = field(default_factory=dict)
    #: the ``[guidance]`` set-point source (its base is ``setpoint``), None without one
    guidance: Any = None
    sensors: Any = None  # auvsim.sensors.SensorSuite of [sensors], None without
    #: the validated scenario (its typed sections)
    scenario: Any = None


def _setpoint(sc: Scenario, q: int) -> Schedule:
    sim = sc.simulation
    if sim.setpoint is not None:
        times, values = [], []
        for i, sp in enumerate(sim.setpoint):
            r = np.atleast_1d(np.asarray(sp.r, dtype=float))
            if r.size == 1:
                r = np.full(q, float(r[0]))
            if r.shape != (q,):
                raise ScenarioError(
                    f"set-point needs {q} values (one per output), got {r.size}",
                    source=sc.source,
                    key=f"simulation.setpoint[{i}].r",
                )
            times.append(float(sp.t))
            values.append(r)
        return Schedule(times, np.array(values))
    r = np.atleast_1d(np.asarray(sim.r, dtype=float))
    if r.size == 1:
        r = np.full(q, float(r[0]))
    if r.shape != (q,):
        raise ScenarioError(
            f"set-point needs {q} values (one per output), got {r.size}", source=sc.source, key="simulation.r"
        )
    return Schedule([0.0], r[None, :])


def _reference_model(sc: Scenario, plant, schedule: Schedule) -> Schedule | ReferenceModel:
    """The schedule, smoothed on the outputs ``simulation.reference_model`` names."""
    table = sc.simulation.reference_model
    if not table:
        return schedule
    outs = [split_channel(n)[0] for n in plant.output_names]
    channels = {}
    for name, entry in table.items():
        if name not in outs:
            raise ScenarioError(
                f"no output {name!r} to smooth; the plant's outputs are {outs}",
                source=sc.source,
                key=f"simulation.reference_model.{name}",
            )
        channels[outs.index(name)] = ChannelModel(
            float(entry.omega),
            float(entry.zeta),
            None if entry.rate_max is None else float(entry.rate_max),
            None if entry.start is None else float(entry.start),
        )
    return ReferenceModel(schedule, channels)


def _disturbances(sc: Scenario, r: int, q: int) -> list[Disturbance]:
    out = []
    for i, d in enumerate(sc.simulation.disturbances):
        size = r if d.kind == "input" else q
        mag = np.atleast_1d(np.asarray(d.magnitude, dtype=float))
        if d.channel is not None:
            ch = d.channel
            if not 0 <= ch < size:
                raise ScenarioError(
                    f"channel must be in 0…{size - 1}, got {ch}",
                    source=sc.source,
                    key=f"simulation.disturbances[{i}].channel",
                )
            v = np.zeros(size)
            v[ch] = float(mag[0])
            mag = v
        elif mag.size == 1:
            mag = np.full(size, float(mag[0]))
        if mag.shape != (size,):
            raise ScenarioError(
                f"magnitude needs 1 or {size} values, got {mag.size}",
                source=sc.source,
                key=f"simulation.disturbances[{i}].magnitude",
            )
        out.append(Disturbance(d.kind, mag, float(d.start), float(d.stop)))
    return out


def _limits(sc: Scenario) -> Limits:
    c = sc.constraints
    return Limits(**{k: getattr(c, k) for k in LIMIT_KEYS})


def _placed_poles(sc: Scenario, design) -> np.ndarray:
    """The observer's continuous poles: ``controller.observer_poles``, or the thesis's default for the design."""
    from controllers.observer import default_poles

    poles = sc.controller_as(_Laguerre).observer_poles
    return default_poles(design.laguerre.p, design.augmented.n) if poles is None else np.atleast_1d(poles)


def _observer_gain(sc: Scenario, design) -> np.ndarray:
    from controllers.observer import discrete_gain, discrete_kalman_gain

    c = sc.controller_as(_Laguerre)
    kind = c.observer
    aug = design.augmented
    dt = sc.simulation.dt
    if kind == "poles":
        return discrete_gain(aug, dt, _placed_poles(sc, design), plant_model=design.model)
    if kind == "kalman":
        return discrete_kalman_gain(
            aug, dt, c.kalman_process_noise, c.kalman_measurement_noise, plant_model=design.model
        )
    raise ScenarioError(
        f'observer must be "poles" or "kalman", got {kind!r}', source=sc.source, key="controller.observer"
    )


def _design(sc: Scenario, plant):
    from controllers.cmpc import design

    c = sc.controller_as(_Laguerre)  # p, N (integers), Tp required and checked by the schema
    return design(plant.model(), c.p, c.N, c.Tp, c.Q, c.R, alpha=c.alpha, rbar=c.rbar)


#: designs and observer gains kept per process (a campaign or sweep worker builds many runs that differ only in
#: their simulation keys); key: the plant and controller sections and dt, as JSON. Designs are never mutated.
_DESIGN_CACHE: dict[str, tuple] = {}
_DESIGN_CACHE_SIZE = 8


def _design_and_gain(sc: Scenario, plant, spec: RunSpec):
    """The Laguerre design and the observer gain, computed once per process for a plant and controller built
    from the same scenario sections (a user's plant object is never cached)."""
    key = spec.extra.get("design_key")
    if key is not None and key in _DESIGN_CACHE:
        return _DESIGN_CACHE[key]
    d = _design(sc, plant)
    out = (d, _observer_gain(sc, d))
    if key is not None:
        if len(_DESIGN_CACHE) >= _DESIGN_CACHE_SIZE:
            _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
        _DESIGN_CACHE[key] = out
    return out


def _make_cmpc(sc: Scenario, plant, spec: RunSpec):
    """``type = "cmpc"`` (the registry's builder): the Laguerre CMPC on ``plant.model()``."""
    from controllers.cmpc import CMPCController

    d, K = _design_and_gain(sc, plant, spec)
    dt = sc.simulation.dt
    cons = sc.constraints
    lim = _limits(sc)
    cm = None
    if lim.any():
        instants = _or(cons.instants, CMPC_INSTANTS)  # the schema leaves the default to the design
        cm = build_constraints(
            d,
            lim,
            dt,
            instants if isinstance(instants, list) else [instants],
            shrink_rate=cons.shrink_rate,
            shrink_amplitude=cons.shrink_amplitude,
            shrink_relative=cons.shrink_relative,
            amplitude=cons.amplitude,
            output_instants=_as_list(cons.output_instants),
        )
    qp = sc.qp
    spec.design, spec.observer_gain = d, K
    return CMPCController(
        d, dt, K, cm, method=qp.method, policy=cons.policy, qp_options=qp.options, shortcut=qp.shortcut
    )


def _make_impc(sc: Scenario, plant, spec: RunSpec):
    """``type = "impc"`` (the registry's builder): the intermittent MPC on ``plant.model()``."""
    from controllers.impc import IMPCController

    d, K = _design_and_gain(sc, plant, spec)
    c = sc.controller_as(IMPCSection)
    cons = sc.constraints
    qp = sc.qp
    dt = sc.simulation.dt
    spec.design, spec.observer_gain = d, K
    return IMPCController(
        d,
        dt,
        K,
        open_loop_interval=_or(c.open_loop_interval, dt),
        predicted_steps=c.predicted_steps,
        limits=_limits(sc),
        instants=_as_list(cons.instants),
        method=qp.method,
        policy=cons.policy,
        qp_options=qp.options,
        shrink_rate=cons.shrink_rate,
        shrink_amplitude=cons.shrink_amplitude,
        shrink_relative=cons.shrink_relative,
        output_instants=_as_list(cons.output_instants),
        shortcut=qp.shortcut,
    )


def _make_autopilot(sc: Scenario, plant, spec: RunSpec):
    """``type = "autopilot"`` (the registry's builder): an autopilot agent of :mod:`auvsim.autopilot` on a REMUS
    vehicle plant, fed the vehicle's state (:class:`auvsim.autopilot.controller.AgentController`)."""
    from auvsim.autopilot import make_agent
    from auvsim.autopilot.controller import AgentController
    from auvsim.remus.fossen import FossenParams
    from auvsim.remus.params import RemusParams

    c = sc.controller_as(AutopilotSection)
    params = getattr(plant, "params", None)
    if not isinstance(params, RemusParams | FossenParams) or len(getattr(plant, "input_names", ())) != 2:
        raise ScenarioError(
            f"controller type 'autopilot' flies a REMUS vehicle (plant name 'remus' or 'remus_mission'), got plant "
            f"{sc.plant.name!r}",
            key="controller.type",
            source=sc.source,
        )
    want = "psi" if c.task == "heading" else "z"
    names = [split_channel(n)[0] for n in plant.output_names]
    if want not in names:
        raise ScenarioError(
            f"controller type 'autopilot', task {c.task!r}: its target is the set-point of output {want!r}, which "
            f"the plant's outputs {names} do not include (add it to plant.outputs)",
            key="controller.task",
            source=sc.source,
        )
    spec.state_feedback = True
    return AgentController(make_agent(c.agent, c.task, params, sc.simulation.dt), names.index(want))


def _unit_checks(sc: Scenario, plant) -> list[tuple[str, Any, list[str], bool]]:
    """(key, values, the channels they land on, whether they are rates of those channels) of every value that
    may carry an angle unit."""
    ins, outs = list(plant.input_names), list(plant.output_names)
    states = list(getattr(plant, "state_names", ()))
    c, sim, pl = sc.constraints, sc.simulation, sc.plant
    checks: list[tuple[str, Any, list[str], bool]] = []
    checks += [(f"constraints.{k}", getattr(c, k), ins, k.startswith("udot")) for k in LIMIT_KEYS if k[0] == "u"]
    checks += [(f"constraints.{k}", getattr(c, k), outs, False) for k in ("y_min", "y_max")]
    checks.append(("simulation.r", sim.r, outs, False))
    checks += [(f"simulation.setpoint[{i}].r", sp.r, outs, False) for i, sp in enumerate(sim.setpoint or [])]
    for i, d in enumerate(sim.disturbances):
        names = ins if d.kind == "input" else outs
        if d.channel is not None and d.channel < len(names):
            names = [names[d.channel]]
        checks.append((f"simulation.disturbances[{i}].magnitude", d.magnitude, names, False))
    checks += [("plant.x0", getattr(pl, "x0", None), states, False), ("plant.u0", getattr(pl, "u0", None), ins, False)]
    bare = [split_channel(n)[0] for n in outs]
    for ch, entry in (sim.reference_model or {}).items():
        if ch in bare:
            full = [outs[bare.index(ch)]]
            checks.append((f"simulation.reference_model.{ch}.start", entry.start, full, False))
            checks.append((f"simulation.reference_model.{ch}.rate_max", entry.rate_max, full, True))
    return checks


def _check_units(sc: Scenario, plant) -> None:
    """A value written with an angle unit (``"15 deg"``) must land on an angle channel (``[rad]``), an angular
    rate (``"20 deg/s"``) on a ``[rad/s]`` channel or on the rate of an angle input (u̇ limits)."""
    for key, vals, names, rate_of in _unit_checks(sc, plant):
        if vals is None:
            continue
        vl = vals if isinstance(vals, list) else [vals] * len(names)
        for i, (v, ch) in enumerate(zip(vl, names, strict=False)):
            if not isinstance(v, Quantity):
                continue
            unit = channel_unit(ch)
            want = "rad" if rate_of else ("rad/s" if v.is_rate else "rad")
            if unit != want:
                what = "angular rate" if v.is_rate else "angle"
                on = f"the rate of {ch!r}" if rate_of else repr(ch)
                raise ScenarioError(
                    f"{what} unit {v.unit!r} given for {on}, whose unit is "
                    f"{'[' + unit + ']' if unit else 'not given'} (an {what} needs "
                    f"[{want}]{' inputs' if rate_of else ''}); write a plain number in the "
                    f"channel's unit",
                    source=sc.source,
                    key=f"{key}[{i}]" if isinstance(vals, list) else key,
                )


def _check_ranges(sc: Scenario, plant, spec: RunSpec) -> None:
    """Limits inside the actuators' range, set-points inside the outputs' physical range."""
    rng = getattr(plant, "input_range", None)
    if rng is not None:
        for k in ("u_min", "u_max"):
            lim = spec.limits.get(k)
            if lim is None:
                continue
            for i, v in enumerate(lim):
                lo_hi = rng[i] if i < len(rng) else None
                if lo_hi is None or not np.isfinite(v):
                    continue
                lo, hi = lo_hi
                if v < lo - 1e-12 or v > hi + 1e-12:
                    raise ScenarioError(
                        f"{v:.6g} for {plant.input_names[i]!r} is outside the actuator's range [{lo:.6g}, "
                        f"{hi:.6g}] (the plant clips there, so the limit could never be tested against what "
                        f"it applies); use a limit inside the range",
                        source=sc.source,
                        key=f"constraints.{k}[{i}]",
                    )
    rng = getattr(plant, "output_range", None)
    if rng is not None:
        key = "simulation.setpoint" if sc.simulation.setpoint is not None else "simulation.r"
        for i, (lo, hi) in enumerate(rng):
            vals = spec.setpoint.values[:, i]
            if np.any(vals < lo) or np.any(vals > hi):
                raise ScenarioError(
                    f"set-point for {plant.output_names[i]} must lie in [{lo:g}, {hi:g}], got {vals.tolist()}",
                    source=sc.source,
                    key=key,
                )


def _guidance(sc: Scenario, plant, base):
    """The ``[guidance]`` section as a :class:`~auvsim.guidance.Guidance` on the scenario's schedule: the heading
    set-point (and the depth's, for 3-D waypoints) comes from the guidance, every other output's from ``base``
    (the schedule, smoothed where ``simulation.reference_model`` says)."""
    from auvsim.errors import AuvsimError
    from auvsim.guidance import Guidance, position_reader

    g = sc.guidance
    if g is None:
        raise TypeError("_guidance needs a scenario with [guidance]")
    outs = [split_channel(n)[0] for n in plant.output_names]
    if "psi" not in outs:
        raise ScenarioError(
            f"guidance steers the heading: the plant's outputs must include psi, got {outs}",
            source=sc.source,
            key="plant.outputs",
        )
    three_d = len(g.waypoints[0]) == 3
    if three_d and "z" not in outs:
        raise ScenarioError(
            f"3-D waypoints give a depth set-point: the plant's outputs must include z, got {outs}",
            source=sc.source,
            key="guidance.waypoints",
        )
    smoothed = sc.simulation.reference_model or {}
    for ch in ("psi", "z") if three_d else ("psi",):
        if ch in smoothed:
            raise ScenarioError(
                f"the guidance gives the {ch} set-point, so a reference model on {ch} would never act; "
                "remove it (the guidance's turn_rate limits the heading set-point)",
                source=sc.source,
                key=f"simulation.reference_model.{ch}",
            )
    try:
        position = position_reader(plant)
        return Guidance(
            g.waypoints,
            lookahead=g.lookahead,
            acceptance_radius=g.acceptance_radius,
            base=base,
            psi_index=outs.index("psi"),
            z_index=outs.index("z") if three_d else None,
            law=g.law,
            kappa=_or(g.kappa, 0.0),
            position=position,
            turn_rate=g.turn_rate,
        )
    except AuvsimError as exc:
        raise ScenarioError(str(exc), source=sc.source, key="guidance") from None


def _make_plant(cfg: Any, name: str, pl: dict):
    """Plant ``name`` from its ``[plant]`` options ``pl`` (the section as keyword arguments), by the registry.

    ``cfg`` is the validated :class:`~auvsim.schema.Scenario` (named and typed as :mod:`auvsim.sensitivity`'s
    wrapper of this function expects).
    """
    sc: Scenario = cfg
    if plant_entry(name).user_code:  # user code: the factory is imported and called (auvsim.plugins)
        return make_plant(name, **pl, source=sc.source)
    env = sc.environment
    if env is not None and env.current is not None:  # the schema allows [environment] only on the REMUS vehicles
        pl["current"] = env.model_dump(exclude_none=True)
    return make_plant(name, **pl)


def _typed(cfg: dict | Scenario) -> Scenario:
    """The typed scenario: ``cfg`` itself, or a mapping validated (once) into one."""
    if isinstance(cfg, Scenario):
        return cfg
    return validate_scenario(cfg, source=cfg.get("source") if isinstance(cfg, dict) else None)


def _scenario_plant(sc: Scenario, cfg: dict, plant: Any) -> Any:
    """The plant object: the caller's (checked), or the scenario's ``[plant]`` built by the registry; every
    failure a ScenarioError naming the file and ``plant``."""
    pl = dict(cfg["plant"])
    name = pl.pop("name")
    try:
        if plant is not None:
            from auvsim.plugins import check_plant

            return check_plant(plant, f"the plant object {type(plant).__name__}", "plant")
        return _make_plant(sc, name, pl)
    except PlantError as exc:
        raise ScenarioError(f"plant {name!r}: {exc}", source=sc.source, key="plant") from None
    except ScenarioError as exc:
        raise ScenarioError(exc.detail, source=sc.source, key=exc.key) from None
    except (TypeError, ValueError, IndexError) as exc:  # a plant option the plant's own checks missed
        raise ScenarioError(
            f"plant {name!r} cannot be built from these options ({type(exc).__name__}: {exc})",
            source=sc.source,
            key="plant",
        ) from None


def _channel_limits(sc: Scenario, q: int, r: int) -> dict[str, list[float]]:
    """The ``[constraints]`` limits, one value per channel (a scalar repeated)."""
    limits = {}
    for k in LIMIT_KEYS:
        v = getattr(sc.constraints, k)
        if v is not None:
            size = q if k.startswith("y") else r
            arr = np.atleast_1d(np.asarray(v, dtype=float))
            if arr.size == 1:
                arr = np.full(size, arr[0])
            if arr.size != size:
                raise ScenarioError(
                    f"needs {size} values (one per channel), got {arr.size}", source=sc.source, key=f"constraints.{k}"
                )
            limits[k] = arr.tolist()
    return limits


def _attach_controller(sc: Scenario, spec: RunSpec, controller: Any) -> None:
    """The caller's controller object (checked at every step), or the scenario's ``[controller]`` built by its
    registry entry's builder (``builder(scenario, plant, spec)``)."""
    if controller is not None:
        from auvsim.plugins import check_controller

        spec.controller = check_controller(
            controller, f"the controller object {type(controller).__name__}", "controller"
        )
        spec.state_feedback = bool(getattr(controller, "state_feedback", False))
        return
    builder = controller_entry(sc.controller.type).load()
    try:
        spec.controller = builder(sc, spec.plant, spec)
    except PlantError as exc:  # e.g. a user plant without model() under a model-based design
        raise ScenarioError(f"plant {sc.plant.name!r}: {exc}", source=sc.source, key="plant") from None
    except ControllersError as exc:
        raise ScenarioError(f"{type(exc).__name__}: {exc}", source=sc.source, key="controller") from None


def build(cfg: dict | Scenario, *, plant=None, controller=None) -> RunSpec:
    """Plant, controller, set-point schedule, disturbances and limits of a scenario.

    Parameters
    ----------
    cfg : auvsim.schema.Scenario or dict
        The validated scenario (:func:`auvsim.scenario.load`), read as typed attributes; or a scenario mapping
        (:func:`auvsim.scenario.load_scenario`, a hand-made one), validated once here, so that it gets the same
        checks and defaults as a file.
    plant : Plant, optional
        Use this object instead of the scenario's ``[plant]`` (checked: :func:`auvsim.plugins.check_plant`);
        the scenario's controller is then designed on ``plant.model()``.
    controller : Controller, optional
        Use this object instead of the scenario's ``[controller]`` (checked at every step:
        :class:`auvsim.plugins.CheckedController`).

    Raises
    ------
    ScenarioError
        Anything wrong with the scenario, naming the file and the key, before any run.
    """
    sc = _typed(cfg)
    cfg = to_config(sc)
    cacheable = plant is None and not plant_entry(sc.plant.name).user_code  # user plants: not pure functions
    plant = _scenario_plant(sc, cfg, plant)
    q = len(plant.output_names)
    r = len(plant.input_names)
    _check_units(sc, plant)
    limits = _channel_limits(sc, q, r)
    spec = RunSpec(cfg, plant, None, _reference_model(sc, plant, _setpoint(sc, q)), _disturbances(sc, r, q), limits)
    spec.scenario = sc
    if sc.sensors is not None:
        from auvsim.sensors import SensorSuite

        spec.sensors = SensorSuite.from_config(
            cfg["sensors"], list(plant.output_names), sc.simulation.dt, plant_name=sc.plant.name, source=sc.source
        )
    if cacheable:
        spec.extra["design_key"] = json.dumps(
            [cfg["plant"], cfg["controller"], sc.simulation.dt], sort_keys=True, default=repr
        )
    _check_ranges(sc, plant, spec)
    if sc.guidance is not None:
        spec.guidance = _guidance(sc, plant, spec.setpoint)
    _attach_controller(sc, spec, controller)
    return spec


def run_config(
    cfg: dict | Scenario, *, progress=None, partial_dir=None, plant=None, controller=None, on_sample=None
) -> Trajectory:
    """Build and run a scenario (the typed one, or a mapping: validated once); returns its trajectory
    (``plant``/``controller``: as :func:`build`; ``on_sample``: as :func:`auvsim.runner.run`)."""
    spec = build(cfg, plant=plant, controller=controller)
    name = None if controller is None else type(controller).__name__
    return run_spec(spec, progress=progress, partial_dir=partial_dir, on_sample=on_sample, controller_name=name)


def run_spec(
    spec: RunSpec, *, progress=None, partial_dir=None, on_sample=None, controller_name: str | None = None
) -> Trajectory:
    """Run a built scenario (:func:`build`) through :func:`auvsim.runner.run`: the loop of ``auvsim run``.

    Use it instead of :func:`run_config` when the plant or controller is needed after the run (the REMUS
    mission's fin extremes, a controller's event log). ``controller_name`` goes into the trajectory's metadata
    instead of the scenario's controller type (a user's controller object: its class name).
    """
    cfg = spec.cfg
    sim = cfg["simulation"]
    plant = spec.plant
    names = {"outputs": list(plant.output_names), "inputs": list(plant.input_names), "states": list(plant.state_names)}
    model_states = getattr(plant, "design_state_names", None)  # the design model's states, when it is reduced
    if model_states is not None:
        names["model_states"] = list(model_states)
    ctype = controller_name or cfg["controller"]["type"]
    meta = {"scenario": cfg.get("name"), "controller": ctype, "dt": sim["dt"], "duration": sim["duration"]}
    return run(
        plant,
        spec.controller,
        duration=sim["duration"],
        dt=sim["dt"],
        setpoint=spec.setpoint if spec.guidance is None else spec.guidance,
        disturbances=spec.disturbances,
        noise_std=sim.get("noise_std"),
        seed=sim["seed"],
        limits=spec.limits,
        names=names,
        meta=meta,
        progress=progress,
        partial_dir=partial_dir,
        state_feedback=spec.state_feedback,
        on_sample=on_sample,
        sensors=spec.sensors,
    )


def _observer_report(sc: Scenario, design, gain: np.ndarray) -> dict:
    """``observer_gain_norm``, ``observer_eigenvector_condition`` (and ``observer_pole_residual`` for placed poles)."""
    from controllers.observer import observer_diagnostics

    poles = _placed_poles(sc, design) if getattr(sc.controller, "observer", None) == "poles" else None
    diag = observer_diagnostics(design.augmented, gain, sc.simulation.dt, poles, plant_model=design.model)
    return {f"observer_{k}": v for k, v in diag.items()}


def controller_summary(spec: RunSpec) -> dict:
    """The Laguerre set-up, Ω, Ψ, observer gain and closed-loop eigenvalues (``auvsim design``)."""
    d = spec.design
    ctrl = spec.controller
    extra: dict[str, Any] = {}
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
        out.update(_observer_report(_typed(spec.scenario or spec.cfg), d, spec.observer_gain))
    cons = getattr(ctrl, "constraints", None)
    if cons is not None and not hasattr(cons, "labels"):
        cons = None
    out["constraints"] = {
        "rows": int(cons.m) if cons is not None else 0,
        "labels": list(cons.labels) if cons is not None else [],
    }
    return out


# ---- a batch of scenarios: B built scenarios stacked for the batched closed loop (auvsim.batch.runner.run_batch)


@dataclass
class BatchSpec:
    """B built scenarios stacked into one batch (:func:`build_batch`); run with :meth:`run`."""

    specs: list
    plant: BatchLinearPlant
    controller: BatchCMPC
    setpoints: list
    disturbances: list
    noise_std: list
    seeds: list
    limits: list
    names: dict
    meta: list
    duration: float
    dt: float
    extra: dict = field(default_factory=dict)

    def run(self, *, keep_trajectories: bool = True) -> list[BatchResult]:
        """:func:`run_batch` on this batch."""
        return run_batch(
            self.plant,
            self.controller,
            duration=self.duration,
            dt=self.dt,
            setpoints=self.setpoints,
            disturbances=self.disturbances,
            noise_std=self.noise_std,
            seeds=self.seeds,
            limits=self.limits,
            names=self.names,
            meta=self.meta,
            keep_trajectories=keep_trajectories,
        )


def _unsupported(what: str) -> AuvsimError:
    return AuvsimError(f"not batchable: {what} (run these scenarios one by one)")


def _check_batchable(specs: list) -> None:
    """Refuse (``not batchable: …``) what the batch path does not support or what the runs do not share."""
    from auvsim.plants.linear import LinearPlant
    from auvsim.remus.vehicle import RemusVehicle
    from controllers.cmpc import CMPCController
    from controllers.impc import IMPCController

    if not specs:
        raise _unsupported("no scenarios")
    for s in specs:
        name = s.cfg.get("name") or "scenario"
        if not isinstance(s.plant, LinearPlant | RemusVehicle):
            raise _unsupported(f"{name}: plant {type(s.plant).__name__} is neither a linear plant nor a REMUS vehicle")
        if type(s.controller) not in (CMPCController, IMPCController):
            raise _unsupported(f"{name}: controller {type(s.controller).__name__} (only cmpc and impc are batched)")
        if s.guidance is not None:
            raise _unsupported(f"{name}: [guidance]")
        if s.sensors is not None:
            raise _unsupported(f"{name}: [sensors]")
        if s.state_feedback:
            raise _unsupported(f"{name}: state feedback")
    for what, objs in (("plant", [s.plant for s in specs]), ("controller", [s.controller for s in specs])):
        if len({id(o) for o in objs}) != len(objs):
            raise _unsupported(f"the same {what} object appears in more than one run (each run needs its own)")
    for what, get in (
        ("plant class", lambda s: type(s.plant).__name__),
        ("controller class", lambda s: type(s.controller).__name__),
        # the design model's (a plant's own model() may linearise anew at every call: a REMUS vehicle's does); the
        # plants' own dimensions are checked where they are stacked
        (
            "dimensions (n, r, q)",
            lambda s: (s.controller.design.model.n, s.controller.design.model.r, s.controller.design.model.q),
        ),
        ("simulation.dt", lambda s: s.cfg["simulation"]["dt"]),
        ("simulation.duration", lambda s: s.cfg["simulation"]["duration"]),
        (
            "controller dimensions (ΣN, rows)",
            lambda s: (
                s.controller.design.n_eta,
                0 if s.controller.constraints is None else s.controller.constraints.m,
            ),
        ),
        ("open-loop samples", lambda s: getattr(s.controller, "samples_per_interval", 1)),
    ):
        vals = [get(s) for s in specs]
        if any(v != vals[0] for v in vals[1:]):
            uniq = sorted({repr(v) for v in vals})
            raise _unsupported(f"the runs do not share their {what}: {', '.join(uniq)}")


def stack_specs(specs: Sequence[Any], *, qp: str = "batched") -> BatchSpec:
    """Stack B built scenarios (:class:`auvsim.build.RunSpec`) into a batch.

    Raises
    ------
    AuvsimError
        ``not batchable: …`` naming what they do not share or what the batch path does not support (a
        non-linear plant, a controller other than CMPC/IMPC, differing dimensions, Δt, duration, sample
        per open-loop interval, guidance, sensors, state feedback).
    """
    from auvsim.remus.vehicle import RemusVehicle
    from controllers.impc import IMPCController

    specs = list(specs)
    _check_batchable(specs)
    sim = specs[0].cfg["simulation"]
    dt, duration = float(sim["dt"]), float(sim["duration"])
    plant: Any
    if isinstance(specs[0].plant, RemusVehicle):
        from auvsim.batch.mission import BatchMissionPlant

        try:
            plant = BatchMissionPlant([s.plant for s in specs], dt)
        except AuvsimError as exc:  # the vehicles differ in physics step, force model, outputs or MJCF
            raise _unsupported(str(exc)) from None
    else:
        try:
            plant = BatchLinearPlant.from_plants([s.plant for s in specs], dt)
        except AuvsimError as exc:  # the plants' own dimensions differ
            raise _unsupported(str(exc)) from None
    cls = BatchIMPC if type(specs[0].controller) is IMPCController else BatchCMPC
    try:
        ctrl = cls.from_controllers([s.controller for s in specs], qp=qp)
    except Exception as exc:  # a DesignError of the stacking
        raise _unsupported(str(exc)) from None
    p0 = specs[0].plant
    names = {"outputs": list(p0.output_names), "inputs": list(p0.input_names), "states": list(p0.state_names)}
    model_states = getattr(p0, "design_state_names", None)  # as run_spec: a mission's reduced design model
    if model_states is not None:
        names["model_states"] = list(model_states)
    return BatchSpec(
        specs=specs,
        plant=plant,
        controller=ctrl,
        setpoints=[s.setpoint for s in specs],
        disturbances=[list(s.disturbances) for s in specs],
        noise_std=[s.cfg["simulation"].get("noise_std") for s in specs],
        seeds=[int(s.cfg["simulation"]["seed"]) for s in specs],
        limits=[dict(s.limits) for s in specs],
        names=names,
        meta=[
            {"scenario": s.cfg.get("name"), "controller": s.cfg["controller"]["type"], "dt": dt, "duration": duration}
            for s in specs
        ],
        duration=duration,
        dt=dt,
    )


def build_batch(cfgs: Sequence[dict | Scenario], *, qp: str = "batched") -> BatchSpec:
    """Build each scenario (typed, or a mapping: validated once) with :func:`auvsim.build.build` and stack them
    (:func:`stack_specs`).

    Raises
    ------
    ScenarioError
        A scenario is invalid (as :func:`auvsim.build.build`).
    AuvsimError
        ``not batchable: …`` (:func:`stack_specs`): the caller falls back to single runs.
    """
    return stack_specs([build(c) for c in cfgs], qp=qp)
