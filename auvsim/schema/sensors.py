"""``[sensors]``: the instruments' noise, bias and rate."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, TypeAlias

from pydantic import (
    ConfigDict,
    Field,
    PlainValidator,
    model_validator,
)

from auvsim.schema.base import (
    ANGLE_UNITS,
    RATE_UNITS,
    NonNegInt,
    PosReal,
    Section,
    Signal,
    _err,
    _got,
    _real,
    _vec,
)

# ------------------------------------------------------------------------------------ [sensors]
#: the REMUS instruments of ``[sensors]`` and the outputs each measures, in this order (auvsim.sensors)
SENSOR_GROUPS: dict[str, tuple[str, ...]] = {
    "depth": ("z",),
    "ahrs": ("phi", "theta", "psi"),
    "dvl": ("u", "v", "w"),
    "gyro": ("p", "q", "r"),
    "position": ("x", "y"),
}
_SENSOR_UNITS = {**ANGLE_UNITS, **RATE_UNITS}


class SensorEntry(Section):
    """One sensor: white noise ``sigma`` (≥ 0) and constant ``bias`` in the output's unit (angles may carry a unit),
    one value or one per channel; ``rate`` in Hz (default: the control rate, 1/``simulation.dt``)."""

    sigma: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, units=_SENSOR_UNITS)))] = 0.0
    bias: Signal = 0.0
    rate: PosReal = None


class Sensors(Section):
    """``[sensors]``: ``seed`` and one table per sensor, keyed by a REMUS instrument (:data:`SENSOR_GROUPS`) or by
    an output's name (``[sensors.SME]``); which names exist is the plant's business (checked by the build)."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True, validate_default=False)
    __pydantic_extra__: dict[str, SensorEntry] = Field(init=False)
    seed: NonNegInt = 0

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise _err("table", f"expected a table, got {type(data).__name__} {_got(data)}")
        if not any(k != "seed" for k in data):
            raise _err(
                "no_sensor",
                "expected at least one sensor table: [sensors.depth], [sensors.ahrs], [sensors.dvl], "
                "[sensors.gyro], [sensors.position] (REMUS) or [sensors.<output name>]",
            )
        return data


if TYPE_CHECKING:
    OptSensors: TypeAlias = Sensors | None  # as OptBool: None is "not given", never an input
else:
    OptSensors = Sensors
