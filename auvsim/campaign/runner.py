"""Run a campaign: plan, skip what is finished, batch, execute, stream rows to Parquet parts."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from auvsim.campaign.execute import Executor, make_executor
from auvsim.campaign.spec import Plan, load_campaign, make_plan
from auvsim.campaign.store import (
    FINISHED,
    manifest_for,
    nonce,
    prepare_out,
    read_rows,
    write_manifest,
    write_part,
)
from auvsim.campaign.worker import run_batch
from auvsim.errors import ScenarioError
from auvsim.progress import ProgressBar

__all__ = ["Progress", "batch_size", "make_tasks", "parse_keep", "run_campaign"]


class Progress(ProgressBar):
    """The campaign's bar: runs done of the total, with done / failed / running counts and an ETA (stderr)."""

    def __init__(self, total: int, enabled: bool | None = None) -> None:
        super().__init__("campaign", total, enabled)

    def update(self, done: int, failed: int = 0, running: int = 0) -> None:  # type: ignore[override]
        """Redraw: ``done`` finished runs, ``failed`` errors, ``running`` in flight."""
        super().update(done + failed, status=f"{done} done, {failed} failed, {running} running")


def batch_size(n_runs: int, workers: int, requested: int | None = None) -> int:
    """Runs per task: about four tasks per worker, at most 32 runs (a run lost in flight is rerun on resume)."""
    if requested:
        return requested
    return max(1, min(32, math.ceil(n_runs / (4 * max(1, workers)))))


def make_tasks(plan: Plan, runs: list, size: int, batch: str = "auto") -> list[dict]:
    """Batches of consecutive runs (runs of one grid point share a task where they can).

    ``batch`` (``"auto"`` or ``"off"``) goes into each task: with ``"auto"`` a task's runs try the batch path
    (:func:`auvsim.campaign.worker.run_batch`).
    """
    tasks = []
    for i in range(0, len(runs), size):
        chunk = runs[i : i + size]
        tasks.append(
            {
                "campaign_id": plan.campaign_id,
                "raw": plan.raw,
                "scenario_path": plan.scenario_path,
                "base": list(plan.base),
                "value_types": plan.value_types,
                "batch": batch,
                "runs": [[r.index, r.grid, r.sample, list(r.overrides), r.values, r.hash] for r in chunk],
            }
        )
    return tasks


def parse_keep(text: str | None) -> list[tuple[str, int]]:
    """``worst:5,best:5,17`` -> ``[("worst", 5), ("best", 5), ("run", 17)]``."""
    out: list[tuple[str, int]] = []
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        kind, _, n = item.partition(":") if ":" in item else ("run", "", item)
        if kind not in ("worst", "best", "run") or not n.isdigit():
            raise ScenarioError(f"--keep {item!r}: expected worst:N, best:N or a run index", key="--keep")
        out.append((kind, int(n)))
    return out


def _keep_runs(plan: Plan, out: Path, keep: list[tuple[str, int]], by: str, record: bool) -> list[str]:
    """Run the chosen runs again here (runs are deterministic) and save ``runs/run-<k>.npz`` (+ ``.rrd``)."""
    from auvsim.campaign.worker import run_one

    table = read_rows(out, {r.hash for r in plan.runs})
    rows = table.to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    cols = [c for c in table.column_names if c == by or c.startswith(by + ".")]
    if not cols and any(k != "run" for k, _ in keep):
        raise ScenarioError(
            f"--keep-by {by!r}: no such metric column (e.g. iae, overshoot, violation.max)", key="--keep-by"
        )

    def score(r: dict) -> float:
        return sum(float(r[c]) for c in cols if r.get(c) is not None)

    chosen: list[int] = []
    ranked = sorted(ok, key=score)
    for kind, n in keep:
        if kind == "run":
            if not 0 <= n < len(plan.runs):
                raise ScenarioError(f"--keep {n}: no such run (0 … {len(plan.runs) - 1})", key="--keep")
            chosen.append(n)
        elif kind == "best":
            chosen += [r["run"] for r in ranked[:n]]
        else:
            chosen += [r["run"] for r in ranked[::-1][:n]]
    saved = []
    d = out / "runs"
    d.mkdir(exist_ok=True)
    for k in dict.fromkeys(chosen):
        r = plan.runs[k]
        _, traj, _, _ = run_one(plan.raw, plan.scenario_path, [*plan.base, *r.overrides])
        if traj is None:
            continue
        traj.meta["campaign_run"] = k
        saved.append(str(traj.save(d / f"run-{k:06d}.npz")))
        if record:
            from auvsim.recording import record_trajectory

            saved.append(str(record_trajectory(traj, d / f"run-{k:06d}.rrd")))
    return saved


def run_campaign(
    name_or_path: str | Path,
    out: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    samples: int | None = None,
    keep: str | None = None,
    keep_by: str = "iae",
    keep_record: bool = True,
    progress: bool | None = None,
    executor: Executor | None = None,
    task_fn: Callable[[dict], dict] | None = None,
    batch: str = "auto",
) -> dict[str, Any]:
    """Run (or resume) a campaign into ``out``.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped campaign (``scenarios/campaigns/NAME.toml``) or a file.
    out : str or Path
        The results directory: new, empty, or holding this same campaign (then only the runs that are
        missing or ended in ``error`` run).
    workers : int
        1: serial in this process; > 1: a local process pool.
    scheduler : str, optional
        ``local:N`` (a Dask ``LocalCluster`` on 127.0.0.1) or ``tcp://HOST:PORT``.
    samples : int, optional
        Overrides the file's ``samples`` (the same campaign: sample s does not depend on the total).
    keep : str, optional
        ``worst:5,best:5,17``: save these runs' ``.npz`` (and ``.rrd``) in ``out/runs/`` afterwards.
    keep_by : str
        The metric that ranks ``worst``/``best`` (columns ``KEEP_BY`` or ``KEEP_BY.*`` summed).
    executor : Executor, optional
        Use this one instead of making one (it is not closed).
    task_fn : callable, optional
        Replaces :func:`auvsim.campaign.worker.run_batch` (tests inject faults with it).
    batch : {"auto", "off"}
        ``"auto"``: each task's runs (``batch_size`` of them) run as one batch (:func:`auvsim.build.build_batch`)
        when they share a structure, else one by one; ``"off"``: one by one. The rows are the same either way
        (``wall_time_s`` on the batch path: the batch's wall time divided by its runs). An interrupt inside a
        batch keeps none of its runs (they rerun on resume); finished tasks' rows are kept.

    Returns
    -------
    dict
        ``campaign_id``, ``out``, ``runs`` (planned), ``skipped`` (finished before), ``ran``, ``ok``,
        ``stopped``, ``error`` (of this invocation), ``interrupted``, ``executor``, ``wall_s``, ``kept``,
        ``batch`` (the mode), ``batched`` (runs of this invocation that ran on the batch path) and
        ``not_batched`` (with ``"auto"``: why the first task of several runs that ran one by one was not batched,
        else None).

    Raises
    ------
    ScenarioError, OutputError
        Bad input or an ``out`` of another campaign, before anything runs.
    """
    from auvsim.outputs import interrupt_signals
    from auvsim.sweepgrid import BATCH_MODES

    if batch not in BATCH_MODES:
        raise ScenarioError(f"--batch must be one of {', '.join(BATCH_MODES)}, got {batch!r}", key="--batch")
    campaign, path = load_campaign(name_or_path, samples=samples)
    plan = make_plan(campaign, path)
    keep_items = parse_keep(keep)
    d = prepare_out(out, plan.campaign_id, path.stem)
    write_manifest(d, manifest_for(plan))
    done_before = {r["run_hash"] for r in read_rows(d).to_pylist() if r["status"] in FINISHED}
    todo = [r for r in plan.runs if r.hash not in done_before]
    summary: dict[str, Any] = {
        "campaign_id": plan.campaign_id,
        "out": str(d),
        "runs": len(plan.runs),
        "skipped": len(plan.runs) - len(todo),
        "ran": 0,
        "ok": 0,
        "stopped": 0,
        "error": 0,
        "interrupted": False,
        "kept": [],
        "batch": batch,
        "batched": 0,
        "not_batched": None,
    }
    t0 = time.perf_counter()
    own = executor is None
    ex = executor or make_executor(workers, scheduler)
    summary["executor"] = ex.name
    size = batch_size(len(todo), ex.workers, campaign.batch_size)
    tasks = make_tasks(plan, todo, size, batch)
    bar = Progress(len(todo), progress)
    tag = nonce()
    try:
        with interrupt_signals():
            try:
                _run_tasks(ex, tasks, task_fn, d, tag, summary, bar, len(todo), size)
            except KeyboardInterrupt:
                summary["interrupted"] = True
    finally:
        bar.close()
        if own:
            ex.close()
    if keep_items and not summary["interrupted"]:
        summary["kept"] = _keep_runs(plan, d, keep_items, keep_by, keep_record)
    summary["wall_s"] = time.perf_counter() - t0
    return summary


def _run_tasks(
    ex: Executor,
    tasks: list[dict],
    task_fn: Callable[[dict], dict] | None,
    d: Path,
    tag: str,
    summary: dict,
    bar: Progress,
    n_todo: int,
    size: int,
) -> None:
    """Run the tasks on ``ex`` and store each result as it comes (serial: in this process, a task interrupted
    by Ctrl-C keeps its finished runs and raises KeyboardInterrupt after them)."""
    if ex.name == "serial" and task_fn is None:
        for task in tasks:
            res = run_batch(task, partial_on_interrupt=True)
            _take(d, task, res, tag, summary)
            bar.update(summary["ok"] + summary["stopped"], summary["error"], 1)
            if res["interrupted"]:
                raise KeyboardInterrupt
    else:
        for i, res in ex.imap(task_fn or run_batch, tasks):
            _take(d, tasks[i], res, tag, summary)
            left = n_todo - summary["ran"]
            bar.update(summary["ok"] + summary["stopped"], summary["error"], min(left, ex.workers * size))


def _take(d: Path, task: dict, res: dict, tag: str, summary: dict) -> None:
    from auvsim.outputs import deferred_interrupts

    if res["n"]:
        with deferred_interrupts():  # a part being written is finished first
            write_part(d, task["runs"][0][0], res["parquet"], tag)
    summary["ran"] += res["n"]
    summary["batched"] += res.get("batched", 0)
    if summary["not_batched"] is None and res.get("not_batched"):
        summary["not_batched"] = res["not_batched"]
    for k in ("ok", "stopped", "error"):
        summary[k] += res[k]
