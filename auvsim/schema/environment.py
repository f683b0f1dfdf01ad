"""``[environment]``: the ocean current and its variation."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, TypeAlias

from pydantic import (
    PlainValidator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from auvsim.schema.base import NonNegInt, NonNegReal, PosReal, Section, _err, _got, _real, _vec

# ------------------------------------------------------------------------------ [environment]
#: plants an ocean current acts on (the MuJoCo REMUS vehicles)
CURRENT_PLANTS = ("remus", "remus_mission")


def _current(v: Any) -> list[float]:
    from auvsim.remus.current import MAX_CURRENT

    out = _vec(_real(), allow_scalar=False, length=3)(v)
    speed = math.sqrt(sum(c * c for c in out))
    if speed > MAX_CURRENT:
        raise _err(
            "range",
            f"expected a current of at most {MAX_CURRENT:g} m/s (the vehicle makes ≈ 1.5 m/s through the water and "
            f"could not make way against more), got {_got(v)} of speed {speed:.4g} m/s",
        )
    return out


class CurrentVariation(Section):
    """A first-order Gauss–Markov variation of the current's speed and direction (:mod:`auvsim.remus.current`)."""

    tau: PosReal
    sigma: NonNegReal
    seed: NonNegInt = 0


if TYPE_CHECKING:
    OptCurrentVariation: TypeAlias = CurrentVariation | None
else:
    OptCurrentVariation = CurrentVariation


class Environment(Section):
    """The water the vehicle moves in: ``current = [vN, vE, vD]`` m/s (NED) and its ``current_variation``."""

    current: Annotated[Any, PlainValidator(_current)] = None
    current_variation: OptCurrentVariation = None

    @model_validator(mode="after")
    def _consistent(self) -> Environment:
        from auvsim.remus.current import MAX_CURRENT

        var = self.current_variation
        if var is None:
            return self
        mean = self.current or [0.0, 0.0, 0.0]
        if not math.hypot(mean[0], mean[1]) > 0:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "path": "environment.current_variation",
                    "msg": "a current variation varies the speed and direction of a horizontal mean current: give "
                    f"environment.current with a horizontal part, got {mean}",
                },
            )
        top = math.sqrt(sum(c * c for c in mean)) + 3.0 * var.sigma
        if top > MAX_CURRENT:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "path": "environment.current_variation.sigma",
                    "msg": f"|current| + 3 sigma = {top:.4g} m/s exceeds {MAX_CURRENT:g} m/s (the vehicle could not "
                    f"make way against it), got sigma = {var.sigma!r}",
                },
            )
        return self
