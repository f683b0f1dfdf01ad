"""``[guidance]``: LOS/ILOS waypoint path following."""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any

from pydantic import (
    PlainValidator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from auvsim.schema.base import RATE_UNITS, PosReal, Section, _choices, _err, _got, _real

# ------------------------------------------------------------------------------- [guidance]
#: plants whose state has the horizontal NED position (x, y) the guidance reads, and a heading output
GUIDED_PLANTS = ("remus", "remus_mission", "remus_vehicle_diveturn", "python")
#: the default outputs of the REMUS plants (when ``plant.outputs`` is not given)
_DEFAULT_OUTPUTS = {"remus": ("z", "theta", "psi"), "remus_mission": ("z", "psi"), "remus_vehicle_diveturn": ("y", "z")}


def _waypoints(v: Any) -> list[list[float]]:
    """At least two [x, y] or [x, y, z] rows (m, NED; the same length each, depth z ≥ 0)."""
    what = "a list of at least two waypoints [x, y] or [x, y, z] (m, NED)"
    if not isinstance(v, list | tuple) or len(v) < 2:
        raise _err("waypoints", f"expected {what}, got {_got(v)}")
    out: list[list[float]] = []
    for i, w in enumerate(v):
        if not isinstance(w, list | tuple) or len(w) not in (2, 3):
            raise _err("waypoints", f"[{i}] expected [x, y] or [x, y, z] (m), got {_got(w)}")
        row = []
        for j, c in enumerate(w):
            try:
                row.append(float(_real()(c)))
            except PydanticCustomError as exc:
                raise _err(exc.type, f"[{i}][{j}] {exc.message()}") from None
        if len(row) == 3 and row[2] < 0:
            raise _err("range", f"[{i}] depth z = {row[2]:g} m is above the surface (NED: z ≥ 0)")
        out.append(row)
    if len({len(r) for r in out}) != 1:
        raise _err("waypoints", f"expected every waypoint with the same number of coordinates, got {_got(v)}")
    return out


class GuidanceSection(Section):
    """``[guidance]``: LOS/ILOS waypoint path following (:mod:`auvsim.guidance`)."""

    law: Annotated[Any, _choices("los", "ilos")] = "ilos"
    lookahead: PosReal
    kappa: PosReal = None
    acceptance_radius: PosReal
    waypoints: Annotated[Any, PlainValidator(_waypoints)]
    #: the heading set-point's largest rate (rad/s, or "3 deg/s")
    turn_rate: Annotated[Any, PlainValidator(_real(lo=0.0, lo_strict=True, units=RATE_UNITS))] = None

    @model_validator(mode="after")
    def _consistent(self) -> GuidanceSection:
        def bad(key: str, msg: str) -> PydanticCustomError:
            return PydanticCustomError("not_read", "{msg}", {"key": key, "path": f"guidance.{key}", "msg": msg})

        if self.law == "los" and self.kappa is not None:
            raise bad("kappa", 'kappa (the ILOS integral gain) is not used by law = "los"; remove it or use "ilos"')
        if self.law == "ilos" and self.kappa is None:
            raise bad("kappa", 'law = "ilos" needs kappa, the integral gain (m/s, > 0), e.g. kappa = 0.3')
        for i, (a, b) in enumerate(itertools.pairwise(self.waypoints)):
            d = math.hypot(b[0] - a[0], b[1] - a[1])
            if d <= self.acceptance_radius:
                raise bad(
                    "waypoints",
                    f"waypoints [{i}] and [{i + 1}] are {d:.4g} m apart (horizontally), not more than "
                    f"acceptance_radius = {self.acceptance_radius:g} m: the leg would be switched as soon as it "
                    f"starts",
                )
        return self
