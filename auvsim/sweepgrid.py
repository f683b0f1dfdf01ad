"""The sweep grid and the executors that run it: shared by :mod:`auvsim.sweep` and :mod:`auvsim.campaign`.

The grid: ``parse_vary(["controller.p=1/20,1/15,1/10", "controller.N=3,5"])`` gives
``{"controller.p": ["1/20", "1/15", "1/10"], "controller.N": [3, 5]}`` (values parsed with
:func:`auvsim.scenario.parse_value`, so ``1/20`` stays the fraction string the scenario loader understands);
:func:`grid` turns it into one override list per run (the cartesian product, the first key varying slowest),
:func:`labels` into legend labels; :func:`check_key` checks a ``section.key`` name against the schema.

The executors: three behind one interface (:class:`Executor`), serial, a local ``spawn`` process pool, Dask
distributed. ``executor.imap(fn, tasks)`` yields ``(task index, result)`` in completion order, keeping at most a
few tasks per worker in flight (memory stays flat in the number of tasks); ``close()`` stops everything still
running. Every worker runs with one BLAS thread.

This module sits below both users: a sweep runs its points on these executors and a campaign expands its grid
with these functions, so neither imports the other's machinery (the campaign imports the sweep layer, never the
reverse).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any, Protocol

from auvsim.errors import AuvsimError, ScenarioError
from auvsim.scenario import SCHEMA, TOP_LEVEL, parse_value
from auvsim.schema import check_key_value

__all__ = [
    "BATCH_MODES",
    "CONNECT_TIMEOUT_S",
    "DaskExecutor",
    "Executor",
    "PoolExecutor",
    "SerialExecutor",
    "check_key",
    "format_value",
    "grid",
    "labels",
    "make_executor",
    "one_blas_thread",
    "parse_scheduler",
    "parse_vary",
]

#: ``batch=`` / ``--batch`` of a sweep, ``task["batch"]`` of a campaign: try the batch path (falling back to
#: single runs), or single runs only
BATCH_MODES = ("auto", "off")

#: seconds a ``tcp://`` scheduler has to answer before the campaign is refused (exit 2)
CONNECT_TIMEOUT_S = 10.0


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets, braces and quotes (``[1, 2],[3, 4]`` -> two items)."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def format_value(value: Any) -> str:
    """A value as ``--set`` text that :func:`auvsim.scenario.parse_value` reads back to the same value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return value if (parse_value(value) == value and "," not in value) else json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(json.dumps(v) if isinstance(v, str) else format_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{"
            + ", ".join(f"{k} = {json.dumps(v) if isinstance(v, str) else format_value(v)}" for k, v in value.items())
            + "}"
        )
    return str(value)


def check_key(key: str) -> None:
    """Check a ``section.key`` name against the scenario schema (a ScenarioError naming it otherwise)."""
    parts = key.split(".")
    if len(parts) < 2:
        if key in TOP_LEVEL:
            raise ScenarioError(
                f"--vary {key!r}: top-level keys cannot be swept; use section.key with a section "
                f"of {', '.join(SCHEMA)}",
                key=key,
            )
        raise ScenarioError(
            f"--vary: unknown key {key!r}; use section.key with a section of {', '.join(SCHEMA)} (e.g. controller.p)",
            key=key,
        )
    sec, name = parts[0], parts[1]
    if sec not in SCHEMA:
        raise ScenarioError(f"--vary: unknown section {sec!r} in {key!r}; valid: {', '.join(SCHEMA)}", key=key)
    if name not in SCHEMA[sec] and sec != "sensors":  # [sensors.<output name>]: any name (build checks)
        raise ScenarioError(
            f"--vary: unknown key {name!r} in [{sec}]; valid: {', '.join(sorted(SCHEMA[sec]))}", key=key
        )


def _check_value(key: str, value: Any) -> None:
    """Type-check one value against the schema's field for ``key`` (no scenario file needed)."""
    try:
        check_key_value(key, value)
    except ScenarioError as exc:
        raise ScenarioError(f"--vary value {format_value(value)!r}: {exc}") from None


def parse_vary(items: Iterable[str] | Mapping[str, Sequence[Any]]) -> dict[str, list[Any]]:
    """Parse ``KEY=V1,V2,...`` items into ``{key: [values]}`` and check them against the schema.

    Parameters
    ----------
    items : iterable of str, or mapping
        ``--vary`` arguments (commas inside ``[...]``, ``{...}`` or quotes do not split), or an
        already split mapping such as a scenario's ``[sweep]`` table.

    Returns
    -------
    dict
        Keys in the order given, each with its parsed values.

    Raises
    ------
    ScenarioError
        Naming the key: not ``KEY=VALUES``, an unknown section or key, a key given twice,
        no values, or a value of the wrong type.
    """
    pairs: list[tuple[str, list[Any]]] = []
    if isinstance(items, Mapping):
        for key, values in items.items():
            vals = list(values) if isinstance(values, list | tuple) else [values]
            pairs.append((str(key).strip(), vals))
    else:
        if isinstance(items, str):
            items = [items]
        for item in items:
            if "=" not in item:
                raise ScenarioError(f"--vary expects KEY=V1,V2,... (e.g. controller.p=1/20,1/15,1/10), got {item!r}")
            key, text = item.split("=", 1)
            texts = _split_top(text.strip())
            if any(t == "" for t in texts):
                raise ScenarioError(f"--vary {key.strip()}: empty value in {text!r}", key=key.strip())
            pairs.append((key.strip(), [parse_value(t) for t in texts]))
    out: dict[str, list[Any]] = {}
    for key, vals in pairs:
        check_key(key)
        if key in out:
            raise ScenarioError(f"--vary {key} given twice; put all its values in one --vary", key=key)
        if not vals:
            raise ScenarioError(f"--vary {key}: no values", key=key)
        for v in vals:
            _check_value(key, v)
        out[key] = vals
    return out


def grid(vary: Mapping[str, Sequence[Any]]) -> list[list[str]]:
    """The cartesian product of ``vary`` as override lists (``["controller.p=1/20", ...]``).

    The first key varies slowest.
    """
    keys = list(vary)
    return [
        [f"{k}={format_value(v)}" for k, v in zip(keys, combo, strict=True)]
        for combo in itertools.product(*(vary[k] for k in keys))
    ]


def labels(vary: Mapping[str, Sequence[Any]]) -> list[str]:
    """Legend labels of the grid points (``"p=1/20"``, ``"p=1/20, N=3"``), in grid order."""
    keys = list(vary)
    short = [k.split(".")[-1] for k in keys]
    if len(set(short)) != len(short):
        short = keys
    out = []
    for combo in itertools.product(*(vary[k] for k in keys)):
        out.append(", ".join(f"{s}={format_value(v)}" for s, v in zip(short, combo, strict=True)))
    return out


#: set in the workers' environment (unless already set): one BLAS thread per worker process
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Spawned workers inherit the environment: give each one BLAS thread (N workers on N cores)."""
    added = [v for v in _THREAD_VARS if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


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
        with one_blas_thread():
            self._pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init
            )
            # start the processes now, while the variables are set
            for f in [self._pool.submit(os.getpid) for _ in range(workers)]:
                f.result()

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
