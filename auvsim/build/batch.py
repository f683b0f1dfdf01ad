"""Scenarios to a batch: B built scenarios stacked into one :class:`BatchSpec` for the batched closed loop.

This is the builder layer's side of :mod:`auvsim.batch`: :func:`build_batch` builds each scenario mapping with
:func:`auvsim.build.build` and :func:`stack_specs` stacks the built runs (plant, controller, set-points,
disturbances, noise) for :func:`auvsim.batch.runner.run_batch`, or refuses with an
:class:`~auvsim.errors.AuvsimError` ``not batchable: …`` naming what they do not share. It was
``auvsim.batch.runner.build_batch``; the batched runner is the loop layer, below the builders, and no longer
imports them (``from auvsim.batch import build_batch`` still works, with a DeprecationWarning naming this module).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.runner import BatchResult, run_batch
from auvsim.errors import AuvsimError
from auvsim.schema import Scenario
from controllers.batch import BatchCMPC, BatchIMPC

__all__ = ["BatchSpec", "build_batch", "stack_specs"]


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
    from auvsim.build import build

    return stack_specs([build(c) for c in cfgs], qp=qp)
