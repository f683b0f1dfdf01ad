"""``[simulation]``: duration, dt, the set-point (constant or a schedule), disturbances, noise and the
reference models."""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING, Annotated, Any, TypeAlias

from pydantic import (
    Field,
    PlainValidator,
    model_validator,
)

from auvsim.schema.base import (
    ANGLE_UNITS,
    MAX_SAMPLES,
    RATE_UNITS,
    NonNegInt,
    NonNegReal,
    NonNegReals,
    PosReal,
    Section,
    Signal,
    _choices,
    _err,
    _real,
)


# ------------------------------------------------------------------------------- [simulation]
class SetpointEntry(Section):
    t: NonNegReal = 0.0
    r: Signal


if TYPE_CHECKING:
    OptSetpoints: TypeAlias = list[SetpointEntry] | None  # as OptBool: None is "not given", never an input
else:
    OptSetpoints = list[SetpointEntry]


class DisturbanceEntry(Section):
    kind: Annotated[Any, _choices("input", "output")]
    magnitude: Signal
    start: NonNegReal
    stop: Annotated[Any, PlainValidator(_real(allow_inf=True))] = math.inf
    channel: NonNegInt = None

    @model_validator(mode="after")
    def _interval(self) -> DisturbanceEntry:
        if not self.stop > self.start:
            raise _err("order", f"stop = {self.stop:g} must be after start = {self.start:g}")
        if self.channel is not None and isinstance(self.magnitude, list) and len(self.magnitude) != 1:
            raise _err(
                "shape", f"with channel = {self.channel}, magnitude must be one value, got {len(self.magnitude)}"
            )
        return self


class ReferenceModelEntry(Section):
    """The reference model of one output (:class:`auvsim.reference_model.ChannelModel`)."""

    omega: PosReal  # rad/s
    zeta: PosReal = 1.0
    rate_max: Annotated[Any, PlainValidator(_real(lo=0.0, lo_strict=True, units=RATE_UNITS))] = None
    start: Annotated[Any, PlainValidator(_real(units=ANGLE_UNITS))] = None


class Simulation(Section):
    """Exactly one of ``r`` (constant set-point) and ``setpoint`` (a schedule)."""

    duration: PosReal
    dt: PosReal
    r: Signal = None
    setpoint: OptSetpoints = None
    disturbances: list[DisturbanceEntry] = Field(default_factory=list)
    noise_std: NonNegReals = None
    seed: NonNegInt = 0
    reference_model: dict[str, ReferenceModelEntry] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Simulation:
        if self.r is not None and self.setpoint is not None:
            raise _err(
                "conflict",
                "give r or setpoint, not both: r = [...] is a constant set-point, "
                "setpoint = [{t, r}, …] a schedule (remove one)",
            )
        if self.r is None and self.setpoint is None:
            raise _err("missing", "give a set-point: r = [...] or setpoint = [{t = 0, r = [...]}]")
        if self.setpoint is not None:
            if not self.setpoint:
                raise _err("list", "setpoint must have at least one entry")
            times = [e.t for e in self.setpoint]
            if any(b < a for a, b in itertools.pairwise(times)):
                raise _err("order", f"setpoint times must not decrease, got {times}")
        if self.dt > self.duration:
            raise _err("range", f"dt = {self.dt:g} s is longer than duration = {self.duration:g} s")
        k = self.duration / self.dt
        if not k < MAX_SAMPLES:
            raise _err(
                "range",
                f"duration/dt = {k:.4g} samples; at most {MAX_SAMPLES:,} are allowed (raise dt or shorten the run)",
            )
        return self
