"""Parameter sweeps: a grid of ``--vary KEY=V1,V2,...`` overrides run in parallel processes.

``parse_vary(["controller.p=1/20,1/15,1/10", "controller.N=3,5"])`` gives
``{"controller.p": ["1/20", "1/15", "1/10"], "controller.N": [3, 5]}`` (values parsed with
:func:`auvsim.scenario.parse_value`, so ``1/20`` stays the fraction string the scenario
loader understands); :func:`grid` turns it into one override list per run (the cartesian
product, the first key varying slowest); :func:`run_sweep` validates every grid point by
loading the scenario with its overrides *before* any run starts, then runs them in
worker processes (``spawn`` context, so results do not depend on inherited state) and
returns one row per run in grid order (the points run on the executors of :mod:`auvsim.sweepgrid`, which
``auvsim campaign`` uses too; the grid functions live there and are re-exported here)::

    {"overrides": ["controller.p=1/20"], "label": "p=1/20", "status": "ok", "stop_reason": None,
     "metrics": {...}, "partial_metrics": None, "stopped_at": None, "samples": 301,
     "trajectory": Trajectory, "error": None, "recording": None}

``status`` is one of :data:`STATUSES`:

- ``"ok"``: the run finished; ``metrics`` is ``traj.metrics()``, comparable across rows.
- ``"stopped"``: the run stopped early (divergence, a plant error, a raised QP policy). ``metrics`` is
  **None** — a partial run's IAE and rise time are not comparable with finished runs (a run that
  diverged after 3 s has a small IAE) — and the partial run's metrics are in ``partial_metrics``;
  ``stop_reason`` (= ``error``) says why, ``stopped_at`` when (s), ``samples`` how many were computed,
  ``trajectory`` holds them.
- ``"error"``: the grid point could not be built or run at all (e.g. an infeasible design): ``error``
  says why; no trajectory, no metrics, ``stop_reason`` None.

Ctrl-C stops the whole sweep (``KeyboardInterrupt``).

``batch="auto"`` (the default; ``auvsim sweep --batch auto|off``) first tries the batch path: every grid point's
scenario goes to :func:`auvsim.build.build_batch`; when they share a structure, all points run as one batch in
this process (``workers`` is then not used: one batch on one core is faster than the single loops on several) and the
rows are those of the single path (a stopped sample is a ``"stopped"`` row with the single run's
:class:`~auvsim.errors.SimulationError` message). When ``build_batch`` refuses (``not batchable: …``, or a point
that cannot be built), the sweep runs point by point as with ``batch="off"``. Each row's ``path`` says which ran
(``"batch"`` or ``"single"``) and ``not_batched`` why the batch path was not taken (None when it was, with
``batch="off"``, or for a sweep of one point, which runs single: a batch of one costs more than the single loop).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from auvsim.errors import AuvsimError, ScenarioError, SimulationError
from auvsim.scenario import load_scenario
from auvsim.sweepgrid import BATCH_MODES, format_value, grid, labels, make_executor, parse_vary
from auvsim.trajectory import Trajectory

__all__ = [
    "BATCH_MODES",
    "STATUSES",
    "format_value",
    "grid",
    "labels",
    "parse_vary",
    "run_sweep",
    "scenario_sweep",
    "validate_grid",
]

#: a sweep row's ``status``: finished, stopped early (partial run), or could not run
STATUSES = ("ok", "stopped", "error")


def scenario_sweep(name: str) -> dict[str, list[Any]]:
    """A scenario's own ``[sweep]`` table as a checked ``vary`` mapping (empty when it has none)."""
    cfg = load_scenario(name)
    table = cfg.get("sweep") or {}
    return parse_vary(table) if table else {}


def validate_grid(name: str, vary: Mapping[str, Sequence[Any]], base: Sequence[str] = ()) -> list[list[str]]:
    """Load the scenario once per grid point (base overrides first); returns the override lists.

    Raises
    ------
    ScenarioError
        For the first grid point that does not load, naming its overrides.
    """
    points = grid(vary)
    for ov in points:
        try:
            load_scenario(name, [*base, *ov])
        except ScenarioError as exc:
            raise ScenarioError(f"sweep point {', '.join(ov)}: {exc}") from None
    return points


def _run_point(name: str, overrides: list[str]) -> tuple[str, Any, str | None, float | None]:
    """Worker: load and run one grid point.

    Returns (status, trajectory or None, error text, stop time in s or None).
    """
    from auvsim.build import run_config
    from auvsim.scenario import load

    try:
        return "ok", run_config(load(name, overrides)), None, None  # the typed scenario: validated once
    except SimulationError as exc:
        if exc.quantity == "interrupt":  # Ctrl-C stops the sweep, not just this point
            raise KeyboardInterrupt(str(exc)) from exc
        traj = exc.trajectory if isinstance(exc.trajectory, Trajectory) else None
        t = float(exc.time)
        if not t == t and traj is not None and traj.n_samples:  # NaN: the last computed sample
            t = float(traj.t[-1])
        return "stopped", traj, str(exc), (t if t == t else None)
    except AuvsimError as exc:
        return "error", None, f"{type(exc).__name__}: {exc}", None


_SLUG = re.compile(r"[^A-Za-z0-9._=-]+")


def _slug(text: str) -> str:
    return _SLUG.sub("_", text.replace("/", "_")).strip("_") or "run"


def _row(
    overrides: list[str],
    label: str,
    result: tuple[str, Any, str | None, float | None],
    path: str,
    not_batched: str | None,
) -> dict:
    """One sweep row (module docstring) from a point's (status, trajectory or None, error, stop time)."""
    status, traj, err, t_stop = result
    metrics = traj.metrics() if isinstance(traj, Trajectory) and traj.n_samples else None
    return {
        "overrides": overrides,
        "label": label,
        "status": status,
        "stop_reason": err if status == "stopped" else None,
        "metrics": metrics if status == "ok" else None,
        "partial_metrics": metrics if status == "stopped" else None,
        "stopped_at": t_stop,
        "samples": traj.n_samples if isinstance(traj, Trajectory) else 0,
        "trajectory": traj,
        "error": err,
        "recording": None,
        "path": path,
        "not_batched": not_batched,
    }


def run_sweep(
    name: str,
    vary: Mapping[str, Sequence[Any]] | Iterable[str],
    workers: int = 1,
    record_dir: str | Path | None = None,
    *,
    base: Sequence[str] = (),
    on_result: Callable[[int, dict], None] | None = None,
    batch: str = "auto",
) -> list[dict]:
    """Run a scenario over the grid of ``vary``.

    Parameters
    ----------
    name : str
        Scenario name or path.
    vary : mapping or iterable of str
        ``{key: [values]}`` from :func:`parse_vary`, or raw ``KEY=V1,V2`` items.
    workers : int
        Worker processes (1: in this process, no pool). Workers are spawned with one BLAS
        thread each (``OMP_NUM_THREADS`` etc. set to 1 unless already set).
    record_dir : str or Path, optional
        Write one Rerun recording per run there (``NN_label.rrd``); checked writable first.
    base : sequence of str
        ``--set`` overrides applied to every point before the varied ones.
    on_result : callable(index, row), optional
        Called as each run finishes (in completion order; the returned list is in grid order).
    batch : {"auto", "off"}
        ``"auto"``: run the grid as one batch (:func:`auvsim.build.build_batch`) when its points share a
        structure, in this process, else point by point; ``"off"``: point by point.

    Returns
    -------
    list of dict
        Per run, in grid order: ``overrides``, ``label``, ``status`` (``"ok"``, ``"stopped"``,
        ``"error"``; see the module docstring), ``stop_reason`` (None or why it stopped), ``metrics``
        (``traj.metrics()`` of a finished run, None otherwise), ``partial_metrics`` (a stopped run's,
        else None), ``stopped_at`` (s, or None), ``samples`` (computed samples, 0 without a trajectory),
        ``trajectory``, ``error`` (None or the message), ``recording`` (path or None), ``path`` (``"batch"``
        or ``"single"``) and ``not_batched`` (with ``batch="auto"`` on the single path: why the batch path was
        not taken; else None).

    Raises
    ------
    ScenarioError
        An unknown key or a bad value (``batch`` included), before any run starts.
    RecordingError
        ``record_dir`` not writable, before any run starts.
    """
    vary = parse_vary(vary)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise AuvsimError(f"workers must be a positive integer, got {workers!r}")
    if batch not in BATCH_MODES:
        raise ScenarioError(f"batch must be one of {', '.join(BATCH_MODES)}, got {batch!r}", key="--batch")
    points = validate_grid(name, vary, base)
    names = labels(vary)
    rec_dir = None
    if record_dir is not None:
        from auvsim.outputs import check_output_dir

        rec_dir = check_output_dir(record_dir)
    rows: list[dict | None] = [None] * len(points)
    path, not_batched = "single", None

    def finish(i: int, result: tuple[str, Any, str | None, float | None]) -> None:
        row = _row(points[i], names[i], result, path, not_batched)
        traj = row["trajectory"]
        if rec_dir is not None and isinstance(traj, Trajectory):
            from auvsim.recording import record_trajectory

            traj.meta.setdefault("sweep_label", names[i])
            row["recording"] = str(record_trajectory(traj, rec_dir / f"{i:02d}_{_slug(names[i])}.rrd"))
        rows[i] = row
        if on_result is not None:
            on_result(i, row)

    full = [(name, [*base, *ov]) for ov in points]
    if batch == "auto" and len(full) > 1:  # one point runs single (a batch of one costs more than the loop)
        results, not_batched = _run_batched(full)
        if results is not None:
            path = "batch"
            for i, result in enumerate(results):
                finish(i, result)
            return [r for r in rows if r is not None]
    # the executors campaigns use too (auvsim.sweepgrid): serial, or a spawn pool with one BLAS thread per worker
    ex = make_executor(min(workers, len(points)))
    try:
        for i, result in ex.imap(_run_task, full):
            finish(i, result)
    finally:
        ex.close()
    return [r for r in rows if r is not None]


def _run_batched(full: list[tuple[str, list[str]]]) -> tuple[list[tuple] | None, str | None]:
    """The grid points ``(scenario, overrides)`` as one batch: (per point the result of :func:`_run_point`,
    None), or (None, why not) when :func:`auvsim.build.build_batch` refuses them or the batch cannot run.

    Ctrl-C (``KeyboardInterrupt``) propagates: it stops the sweep, as on the single path.
    """
    from auvsim.build import build_batch
    from auvsim.scenario import load

    try:
        spec = build_batch([load(n, ov) for n, ov in full])  # typed scenarios: each validated once
        results = spec.run(keep_trajectories=True)
    except Exception as exc:  # not batchable, or a point that cannot be built: the single path says which
        return None, f"{type(exc).__name__}: {exc}"
    return [res.outcome for res in results], None


def _run_task(task: tuple[str, list[str]]) -> tuple[str, Any, str | None, float | None]:
    """One grid point ``(scenario, overrides)`` for an executor."""
    return _run_point(*task)
