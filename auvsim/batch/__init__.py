"""Batched closed loops: B runs of one scenario structure advanced together (leading batch axis).

:class:`~auvsim.batch.linear.BatchLinearPlant` (exact ZOH), :class:`~auvsim.batch.vehicle.BatchVehicle` (B REMUS
vehicles as B free bodies of one MuJoCo model) and :func:`~auvsim.batch.runner.run_batch` (the per-sample semantics
of :func:`auvsim.runner.run`). Scenario mappings become a batch in the builder layer,
:func:`auvsim.build.batch.build_batch` (or an :class:`~auvsim.errors.AuvsimError` naming what they do not share);
``from auvsim.batch import build_batch`` (also ``stack_specs``, ``BatchSpec``) still works with a
DeprecationWarning. The batched controllers live in :mod:`controllers.batch`.
"""

from typing import Any

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.runner import MOVED_TO_BATCH_BUILD, BatchResult, BatchSchedule, moved_to_batch_build, run_batch

__all__ = ["BatchLinearPlant", "BatchResult", "BatchSchedule", "run_batch"]


def __getattr__(name: str) -> Any:
    if name in MOVED_TO_BATCH_BUILD:
        return moved_to_batch_build(__name__, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
