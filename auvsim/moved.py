"""Names that moved to a higher import layer, still importable from their old module with a DeprecationWarning.

One table (:data:`MOVED`) and one resolver (:func:`moved`): an old module's ``__getattr__`` hands an unknown name to
:func:`moved`, which warns, naming the new import, and loads the new module by the name the table holds. The old
module so names no module of a higher layer in an ``import``: the deprecated alias is a lookup at first use, not a
dependency of its layer (``tests/test_import_layers.py``).
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

__all__ = ["MOVED", "moved"]

#: (old module, name) -> the module the name now lives in
MOVED: dict[tuple[str, str], str] = {
    ("auvsim.plants", "make_plant"): "auvsim.registry",
    ("auvsim.plants.nonlinear", "RemusDiveTurnNonlinear"): "auvsim.remus.diveturn",
    **{
        (old, name): "auvsim.build"
        for old in ("auvsim.batch", "auvsim.batch.runner")
        for name in ("BatchSpec", "build_batch", "stack_specs")
    },
    ("auvsim.bench.campaign", "bench_campaign"): "auvsim.campaign.benchmark",
}


def moved(module: str, name: str) -> Any:
    """``module.name`` for a name that moved (:data:`MOVED`): a DeprecationWarning naming the new import, then the
    object from its new module. Any other name: the ``AttributeError`` a module without it raises."""
    new = MOVED.get((module, name))
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(
        f"{module}.{name} has moved to {new}.{name}: import it from there (from {new} import {name})",
        DeprecationWarning,
        stacklevel=3,
    )
    return getattr(importlib.import_module(new), name)
