"""What a worker does: run a batch of a campaign's runs and return their rows as Parquet bytes.

Results travel (from a pool process or a Dask worker) as the bytes of a Parquet file, never as
pickled Python objects; the client writes them atomically into ``<out>/parts/``.

With ``task["batch"] == "auto"`` (the default of :func:`auvsim.campaign.run_campaign`), a task of two or more runs
first tries the batch path: its runs (one scenario, different overrides and draws) go to
:func:`auvsim.build.build_batch` and, when they share a structure, run together; the rows are the single path's
(same columns and values; ``wall_time_s`` is the batch's wall time, loading and building included, divided by its
runs). When the runs do not share a structure (or one cannot be built), they run one by one. An interrupt inside a
batch keeps nothing of that batch (its runs rerun on resume); rows of earlier tasks are already written.
"""

from __future__ import annotations

import io
import json
import os
import socket
import time
from collections.abc import Callable, Mapping
from typing import Any

from auvsim.errors import AuvsimError, SimulationError
from auvsim.schema import Scenario
from auvsim.sweepgrid import BATCH_MODES  # ``task["batch"]`` / ``--batch``: the batch path, or runs one by one

__all__ = ["BATCH_MODES", "TIMING_COLUMNS", "flat_metrics", "rows_to_parquet", "run_batch", "run_one"]

#: wall-clock QP timing columns: stored, but they differ between any two runs (not metrics)
TIMING_COLUMNS = ("timing.qp_median_us", "timing.qp_p99_us", "wall_time_s")


_OUTPUT_KEYS = ("iae", "rise_time", "settling_time", "overshoot", "final_error")
_INT_COLUMNS = {
    "run",
    "grid",
    "sample",
    "samples",
    "qp.solves",
    "qp.qp_calls",
    "qp.failures",
    "qp.held",
    "qp.softened",
    "qp.singular",
    "input_applied.samples_differing",
}
_STR_COLUMNS = {"campaign_id", "status", "stop_reason", "worker", "run_hash", "path"}


def _channel(name: str) -> str:
    return name.split(" [")[0].strip().replace(" ", "_") or name


def flat_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``Trajectory.metrics()`` as flat columns (``iae.<output>``, ``violation.<limit>``, ``qp.failures`` …).

    ``violation.max`` is the largest constraint violation; QP timings go to ``timing.*``.
    """
    out: dict[str, Any] = {}
    for o in metrics.get("outputs", []):
        ch = _channel(str(o.get("name", "y")))
        for k in _OUTPUT_KEYS:
            out[f"{k}.{ch}"] = o.get(k)
    viol = metrics.get("constraints") or {}
    for k, v in viol.items():
        out[f"violation.{k}"] = v
    vals = [float(v) for v in viol.values() if isinstance(v, int | float)]
    out["violation.max"] = max(vals) if vals else 0.0
    for k, v in (metrics.get("qp") or {}).items():
        if k in ("median_us", "p99_us"):
            out[f"timing.qp_{k}"] = v
        else:
            out[f"qp.{k}"] = v
    for k, v in (metrics.get("input_applied") or {}).items():
        out[f"input_applied.{k}"] = v
    return out


def rows_to_parquet(rows: list[dict], value_types: Mapping[str, str]) -> bytes:
    """Rows as one Parquet file's bytes, with stable column types (floats, int64 counts, strings)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = list(dict.fromkeys(k for r in rows for k in r))
    types = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string()}
    fields = []
    for c in cols:
        if c.startswith("value.") or c.startswith("factor."):
            t = types[value_types.get(c.split(".", 1)[1] if c.startswith("value.") else "factor:" + c[7:], "float")]
        elif c in _INT_COLUMNS:
            t = pa.int64()
        elif c in _STR_COLUMNS:
            t = pa.string()
        else:
            t = pa.float64()
        fields.append(pa.field(c, t))
    data = {}
    for f in fields:
        vals = [r.get(f.name) for r in rows]
        if f.type == pa.float64():
            vals = [None if v is None else float(v) for v in vals]
        data[f.name] = pa.array(vals, type=f.type)
    table = pa.table(data, schema=pa.schema(fields))
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return buf.getvalue()


def _encode(v: Any) -> Any:
    return v if isinstance(v, bool | int | float | str) or v is None else json.dumps(v)


def _load(raw: dict, scenario_path: str, overrides: list[str]) -> Scenario:
    """One run's typed scenario from the already-read ``raw`` and its overrides (validated once; the build takes
    it as it is)."""
    from pathlib import Path

    from auvsim.scenario import apply_overrides, validate_scenario

    sc = validate_scenario(apply_overrides(raw, overrides, source=scenario_path), source=scenario_path)
    return sc.locate(name=Path(scenario_path).stem, source=scenario_path)


def run_one(raw: dict, scenario_path: str, overrides: list[str]) -> tuple[str, Any, str | None, float | None]:
    """Load (from the already-read ``raw``) and run one scenario: (status, trajectory, reason, stop time)."""
    from auvsim.build import run_config
    from auvsim.trajectory import Trajectory

    try:
        return "ok", run_config(_load(raw, scenario_path, overrides)), None, None
    except SimulationError as exc:
        if exc.quantity == "interrupt":
            raise KeyboardInterrupt(str(exc)) from exc
        traj = exc.trajectory if isinstance(exc.trajectory, Trajectory) else None
        t = float(exc.time)
        if not t == t and traj is not None and traj.n_samples:
            t = float(traj.t[-1])
        return "stopped", traj, str(exc), (t if t == t else None)
    except AuvsimError as exc:
        return "error", None, f"{type(exc).__name__}: {exc}", None
    except Exception as exc:  # a run that raises is recorded, never retried forever
        return "error", None, f"{type(exc).__name__}: {exc}", None


def run_batched(task: Mapping[str, Any]) -> tuple[list[tuple] | None, str | None]:
    """A task's runs as one batch (:func:`auvsim.build.build_batch`).

    Returns
    -------
    results : list of (status, trajectory, reason, stop time), or None
        Per run, as :func:`run_one`'s; None when the runs cannot be batched.
    why : str or None
        Why not (``not batchable: …``, or a run that cannot be loaded or built: the single path records it).

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C during the batch: nothing of it is kept.
    """
    from auvsim.build import build_batch

    try:
        cfgs = [_load(task["raw"], task["scenario_path"], [*task["base"], *r[3]]) for r in task["runs"]]
        results = build_batch(cfgs).run(keep_trajectories=True)
    except Exception as exc:  # not batchable, or a run that does not build: one by one says which
        return None, f"{type(exc).__name__}: {exc}"
    return [r.outcome for r in results], None


def run_batch(
    task: Mapping[str, Any], *, partial_on_interrupt: bool = False, run: Callable[..., tuple] | None = None
) -> dict[str, Any]:
    """Run every run of a batch; returns ``{"parquet": bytes, "n", "ok", "stopped", "error", "interrupted",
    "batched", "not_batched"}``.

    Parameters
    ----------
    task : mapping
        ``campaign_id``, ``raw`` (the base scenario as read), ``scenario_path``, ``base`` (overrides of
        every run), ``runs`` (``[index, grid, sample, overrides, values, hash]`` each), ``value_types``,
        optionally ``batch`` (``"auto"``, the default, or ``"off"``; see the module docstring).
    partial_on_interrupt : bool
        On Ctrl-C, return the rows finished so far with ``interrupted = True`` instead of raising (on the batch
        path: no row of this task).
    run : callable, optional
        Replaces :func:`run_one` (tests inject faults with it); the runs then go one by one through it.

    Returns
    -------
    dict
        ``batched``: runs that went through the batch path (0 or ``n``); ``not_batched``: with ``batch="auto"``,
        why a task of two or more runs ran one by one (else None).
    """
    from threadpoolctl import threadpool_limits

    mode = task.get("batch", "auto")
    if mode not in BATCH_MODES:
        raise AuvsimError(f"task batch must be one of {', '.join(BATCH_MODES)}, got {mode!r}")
    worker = f"{socket.gethostname()}:{os.getpid()}"
    rows: list[dict] = []
    interrupted = False
    batched: list[tuple] | None = None
    not_batched = None
    wall_each = 0.0
    runs = task["runs"]
    with threadpool_limits(limits=1, user_api="blas"):
        if mode == "auto" and run is None and len(runs) > 1:
            t0 = time.perf_counter()
            try:
                batched, not_batched = run_batched(task)
            except KeyboardInterrupt:
                if not partial_on_interrupt:
                    raise
                interrupted = True
                runs = []  # nothing of this batch is kept
            wall_each = (time.perf_counter() - t0) / len(task["runs"])
        one = run or run_one
        for j, (index, g, s, overrides, values, h) in enumerate(runs):
            t0 = time.perf_counter()
            if batched is not None:
                status, traj, reason, t_stop = batched[j]
                wall = wall_each
            else:
                try:
                    status, traj, reason, t_stop = one(task["raw"], task["scenario_path"], [*task["base"], *overrides])
                except KeyboardInterrupt:
                    if not partial_on_interrupt:
                        raise
                    interrupted = True
                    break
                wall = time.perf_counter() - t0
            row: dict[str, Any] = {"campaign_id": task["campaign_id"], "run": index, "grid": g, "sample": s}
            for k, v in values.items():
                if k.startswith("factor:"):
                    row[f"factor.{k[7:]}"] = v
                else:
                    row[f"value.{k}"] = _encode(v)
            row.update(
                {
                    "status": status,
                    "stop_reason": reason,
                    "stopped_at": t_stop,
                    "samples": int(traj.n_samples) if traj is not None else 0,
                }
            )
            if status == "ok" and traj is not None:
                row.update(flat_metrics(traj.metrics()))
            # which loop computed the row: the batch path's QP statistics are its batched solver's (the same
            # optimum, certified; its own iteration counts)
            path = "batch" if batched is not None else "single"
            row.update({"wall_time_s": wall, "worker": worker, "run_hash": h, "path": path})
            rows.append(row)
    counts = {st: sum(1 for r in rows if r["status"] == st) for st in ("ok", "stopped", "error")}
    return {
        "parquet": rows_to_parquet(rows, task["value_types"]) if rows else b"",
        "n": len(rows),
        **counts,
        "interrupted": interrupted,
        "batched": len(rows) if batched is not None else 0,
        "not_batched": not_batched,
    }
