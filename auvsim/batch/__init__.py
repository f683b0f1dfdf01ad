"""Batched closed loops: B runs of one scenario structure advanced together (leading batch axis).

:class:`~auvsim.batch.linear.BatchLinearPlant` (exact ZOH), :class:`~auvsim.batch.vehicle.BatchVehicle` (B REMUS
vehicles as B free bodies of one MuJoCo model) and :func:`~auvsim.batch.runner.run_batch` (the per-sample semantics
of :func:`auvsim.runner.run`). Scenario mappings become a batch in the builder layer,
:func:`auvsim.build.build_batch` (or an :class:`~auvsim.errors.AuvsimError` naming what they do not share);
``from auvsim.batch import build_batch`` (also ``stack_specs``, ``BatchSpec``) still works with a
DeprecationWarning. The batched controllers live in :mod:`controllers.batch`.
"""

from typing import Any

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.runner import BatchResult, BatchSchedule, run_batch
from auvsim.moved import moved

__all__ = ["BatchLinearPlant", "BatchResult", "BatchSchedule", "run_batch"]


def __getattr__(name: str) -> Any:
    return moved(__name__, name)  # the names that moved to a higher layer (auvsim.moved.MOVED), with a warning
