"""``[output]``: where a run's files go."""

from __future__ import annotations

from pydantic import (
    StrictBool,
    StrictStr,
)

from auvsim.schema.base import OptStr, Section


class Output(Section):
    dir: StrictStr = "out"
    save: StrictBool = False
    record: OptStr = None
    plot: OptStr = None
