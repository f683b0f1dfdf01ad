"""Three executors behind one interface: serial, a local process pool, Dask distributed.

They live in :mod:`auvsim.sweepgrid`, below both :mod:`auvsim.sweep` and this package (a sweep runs its points
on them too); this module keeps the campaign's import path: ``executor.imap(fn, tasks)`` yields
``(task index, result)`` in completion order, ``close()`` stops everything still running, every worker runs
with one BLAS thread. The scheduler timeout is :data:`auvsim.sweepgrid.CONNECT_TIMEOUT_S` (set it there).
"""

from __future__ import annotations

from auvsim.sweepgrid import (
    CONNECT_TIMEOUT_S,
    DaskExecutor,
    Executor,
    PoolExecutor,
    SerialExecutor,
    make_executor,
    parse_scheduler,
)

__all__ = [
    "CONNECT_TIMEOUT_S",
    "DaskExecutor",
    "Executor",
    "PoolExecutor",
    "SerialExecutor",
    "make_executor",
    "parse_scheduler",
]
