"""``[constraints]``: the limits (2.21–2.24), their instants and the policy."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import (
    StrictBool,
    model_validator,
)

from auvsim.schema.base import Limit, NonNegReal, NonNegReals, RateLimit, Section, _choices, _err


# ------------------------------------------------------------------------------ [constraints]
class Constraints(Section):
    """Limits (2.21–2.24) and their instants; ``instants`` defaults to the design's own
    (τ = 0 for CMPC, every fast sample of the interval for IMPC)."""

    udot_min: RateLimit = None
    udot_max: RateLimit = None
    u_min: Limit = None
    u_max: Limit = None
    y_min: Limit = None
    y_max: Limit = None
    instants: NonNegReals = None
    output_instants: NonNegReals = None
    shrink_rate: NonNegReal = 0.0
    shrink_amplitude: NonNegReal = 0.0
    shrink_relative: StrictBool = False
    amplitude: Annotated[Any, _choices("continuous", "sampled")] = "continuous"
    policy: Annotated[Any, _choices("hold", "soft", "raise")] = "hold"

    @model_validator(mode="after")
    def _ordered(self) -> Constraints:
        for lo_key, hi_key in (("udot_min", "udot_max"), ("u_min", "u_max"), ("y_min", "y_max")):
            lo, hi = getattr(self, lo_key), getattr(self, hi_key)
            if lo is None or hi is None:
                continue
            lo_l = lo if isinstance(lo, list) else [lo]
            hi_l = hi if isinstance(hi, list) else [hi]
            if len(lo_l) != len(hi_l) and 1 not in (len(lo_l), len(hi_l)):
                raise _err("shape", f"{lo_key} has {len(lo_l)} values but {hi_key} has {len(hi_l)}")
            n = max(len(lo_l), len(hi_l))
            lo_l, hi_l = lo_l * (n if len(lo_l) == 1 else 1), hi_l * (n if len(hi_l) == 1 else 1)
            for i, (a, b) in enumerate(zip(lo_l, hi_l, strict=True)):
                if a > b:
                    raise _err("order", f"{lo_key}[{i}] = {a:g} is above {hi_key}[{i}] = {b:g}")
        return self
