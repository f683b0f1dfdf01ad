"""Three executors behind one interface: serial, a local process pool, Dask distributed.

``executor.imap(fn, tasks)`` yields ``(task index, result)`` in completion order, keeping at most a few
tasks per worker in flight (memory stays flat in the number of tasks); ``close()`` stops everything
still running. Every worker runs with one BLAS thread.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from auvsim.errors import AuvsimError, ScenarioError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "DaskExecutor",
    "Executor",
    "PoolExecutor",
    "SerialExecutor",
    "make_executor",
    "parse_scheduler",
]

#: seconds a ``tcp://`` scheduler has to answer before the campaign is refused (exit 2)
CONNECT_TIMEOUT_S = 10.0

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Executor(Protocol):
    """Runs tasks; yields ``(index, result)`` as they complete."""

    workers: int
    name: str

    def imap(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        """Run ``fn(task)`` for every task; yield ``(index, result)`` in completion order."""
        ...

    def close(self) -> None:
        """Stop whatever still runs and release the workers."""
        ...


class SerialExecutor:
    """In this process, in order."""

    workers = 1
    name = "serial"

    def imap(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        """Run the tasks one after the other."""
        for i, t in enumerate(tasks):
            yield i, fn(t)

    def close(self) -> None:
        """Nothing to release."""


def _worker_init() -> None:
    # Ctrl-C on a terminal reaches the whole process group: the client alone decides to stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class PoolExecutor:
    """A ``spawn`` process pool on this machine (one BLAS thread per process)."""

    name = "pool"

    def __init__(self, workers: int) -> None:
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        added = [v for v in _THREAD_VARS if v not in os.environ]
        for v in added:
            os.environ[v] = "1"
        try:
            self._pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init
            )
            # start the processes now, while the variables are set
            for f in [self._pool.submit(os.getpid) for _ in range(workers)]:
                f.result()
        finally:
            for v in added:
                os.environ.pop(v, None)

    def imap(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        """Submit with at most two tasks per worker in flight."""
        from concurrent.futures import FIRST_COMPLETED, wait

        it = iter(enumerate(tasks))
        pending: dict[Any, int] = {}

        def fill() -> None:
            while len(pending) < 2 * self.workers:
                nxt = next(it, None)
                if nxt is None:
                    return
                pending[self._pool.submit(fn, nxt[1])] = nxt[0]

        fill()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                i = pending.pop(f)
                yield i, f.result()
            fill()

    def close(self) -> None:
        """Cancel what is queued and end the worker processes."""
        procs = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        for p in procs:
            with contextlib.suppress(Exception):
                p.join(5)


class DaskExecutor:
    """Dask distributed: a ``LocalCluster`` on 127.0.0.1 (``local:N``) or a scheduler at ``tcp://HOST:PORT``.

    A worker that dies loses nothing: the scheduler reruns its tasks on another worker.
    """

    name = "dask"

    def __init__(
        self, address: str | None = None, workers: int | None = None, *, timeout: float | None = None, retries: int = 2
    ) -> None:
        from distributed import Client, LocalCluster

        timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
        self.retries = retries
        self.cluster = None
        if address is None:
            n = int(workers or 1)
            # loopback only (scheduler, workers, status page); one thread per worker; nannies set OMP_NUM_THREADS=1
            import logging

            self.cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                scheduler_port=0,
                silence_logs=logging.WARNING,
            )
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=f"{timeout}s")
            except (OSError, TimeoutError) as exc:
                raise ScenarioError(
                    f"the Dask scheduler {address} did not answer within {timeout:g} s ({type(exc).__name__})",
                    key="--scheduler",
                ) from None
        info = self.client.scheduler_info()
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def imap(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        """Submit with at most two tasks per worker thread in flight; results as they complete."""
        from distributed import as_completed

        it = iter(enumerate(tasks))
        index: dict[Any, int] = {}  # by the future's key

        def submit(n: int) -> list:
            out = []
            for _ in range(n):
                nxt = next(it, None)
                if nxt is None:
                    break
                fut = self.client.submit(fn, nxt[1], pure=False, retries=self.retries)
                index[fut.key] = nxt[0]
                out.append(fut)
            return out

        self._futures = submit(2 * self.workers)
        ac = as_completed(self._futures)
        for fut in ac:
            i = index.pop(fut.key)
            result = fut.result()
            fut.release()
            yield i, result
            for f in submit(1):
                ac.add(f)

    def close(self) -> None:
        """Cancel what is in flight, close the client and the local cluster."""
        with contextlib.suppress(Exception):
            self.client.cancel(getattr(self, "_futures", []))
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def parse_scheduler(text: str) -> tuple[str | None, int | None]:
    """``local:N`` -> (None, N); ``tcp://HOST:PORT`` (or ``tls://``) -> (address, None).

    Raises
    ------
    ScenarioError
        Anything else, naming the value.
    """
    if text.startswith("local:"):
        n = text[6:]
        if not n.isdigit() or int(n) < 1:
            raise ScenarioError(f"--scheduler {text!r}: local:N needs a positive number of workers", key="--scheduler")
        return None, int(n)
    if text.startswith(("tcp://", "tls://")) and ":" in text.split("://", 1)[1]:
        return text, None
    raise ScenarioError(
        f"--scheduler {text!r}: expected local:N or tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786)", key="--scheduler"
    )


def make_executor(workers: int = 1, scheduler: str | None = None) -> Executor:
    """The executor for ``--workers N`` (1: serial, > 1: a process pool) or ``--scheduler``."""
    if scheduler:
        address, n = parse_scheduler(scheduler)
        return DaskExecutor(address, n)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise AuvsimError(f"workers must be a positive integer, got {workers!r}")
    return SerialExecutor() if workers == 1 else PoolExecutor(workers)
