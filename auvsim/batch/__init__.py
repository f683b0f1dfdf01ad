"""Batched closed loops: B runs of one scenario structure advanced together (leading batch axis).

:class:`~auvsim.batch.linear.BatchLinearPlant` (exact ZOH), :class:`~auvsim.batch.vehicle.BatchVehicle` (B REMUS
vehicles as B free bodies of one MuJoCo model), :func:`~auvsim.batch.runner.run_batch` (the per-sample semantics
of :func:`auvsim.runner.run`) and :func:`~auvsim.batch.runner.build_batch` (scenario mappings to a batch, or an
:class:`~auvsim.errors.AuvsimError` naming what they do not share). The batched controllers live in
:mod:`controllers.batch`.
"""

from auvsim.batch.linear import BatchLinearPlant
from auvsim.batch.runner import BatchResult, BatchSchedule, BatchSpec, build_batch, run_batch, stack_specs

__all__ = ["BatchLinearPlant", "BatchResult", "BatchSchedule", "BatchSpec", "build_batch", "run_batch", "stack_specs"]
