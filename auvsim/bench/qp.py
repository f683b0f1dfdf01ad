"""``auvsim bench qp``: the thesis's §3.6 solver comparison redone, plus per-QP statistics.

Part 1 (the §3.6 table): the closed loop of the SISO (``extrudersiso_cmpc_qpcase1``) and MIMO
(``extruder_cmpc_qpcase1``) extruder with the limits (3.30), run once unconstrained and once per
method, with the QP solved at every sample (``qp.shortcut = false``, as the thesis timed it);
the figure is each run's median wall time relative to the unconstrained run of the same process.
The thesis's MATLAB ratios (SISO): Hildreth 1.68, active set 1.61, PDIP 2.54, r-algorithm 10.5.

Part 2: QPs captured from the closed loops of the thesis scenarios (extruder cases with 8 and
24 rows, copolymer with 20 and 40, tanks case 8), each method timed on the same QPs
(:func:`bench_methods`): median and p99 µs, iterations, failures, largest KKT residual where it
claims optimal.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import numpy as np

from auvsim.bench.timing import call_times, ratio, timed_call
from controllers.errors import ProblemError, SolverNotFound
from controllers.qp import QP, QPResult, Status, available_methods, solve

__all__ = ["LOOP_CASES", "QP_SOURCES", "THESIS_RATIOS", "bench_methods", "bench_qp", "capture_qps", "record_qps"]

THESIS_RATIOS = {
    "SISO": {"hildreth": 1.68, "active_set": 1.61, "pdip": 2.54, "shor": 10.5},
    "MIMO": {"hildreth": 7.16 / 4.98, "active_set": 7.05 / 4.98, "pdip": 21.75 / 4.98, "shor": 113.69 / 4.98},
}
LOOP_CASES = {"SISO": "extrudersiso_cmpc_qpcase1", "MIMO": "extruder_cmpc_qpcase1"}
QP_SOURCES = (
    "extruder_cmpc_qpcase1",
    "extruder_cmpc_qpcase3",
    "copolymer_cmpc_case4a",
    "copolymer_cmpc_case5a",
    "tanks_impc_case8",
)


# ---------------------------------------------------------------------------
# per-QP timing of the methods
# ---------------------------------------------------------------------------


def _solver(method: str) -> Callable[[QP], QPResult]:
    """``qp -> QPResult`` for a registered method, or for a module ``controllers.qp.<method>``."""
    if method in available_methods():
        return lambda qp: solve(qp, method=method)
    try:
        mod = importlib.import_module(f"controllers.qp.{method}")
    except ImportError:
        mod = None
    fn = getattr(mod, "solve", None) if mod is not None else None
    if fn is None:
        raise SolverNotFound(f"bench_methods: unknown QP method {method!r}; available: {available_methods()}")
    return fn


def bench_methods(qps: list[QP], methods: list[str], repeats: int = 5) -> list[dict]:
    """Time every method on every QP.

    Each method solves every QP ``repeats`` times through the same front door the controllers use
    (:func:`controllers.qp.solve`), after one untimed warm-up call per method (imports, factor caches of
    the first QP). The time is the wall time of the whole call, so wrapper overhead counts.

    Parameters
    ----------
    qps : list of QP
        The problems (e.g. captured from closed loops).
    methods : list of str
        Method names accepted by :func:`controllers.qp.solve` (or a module name under
        ``controllers.qp`` exposing ``solve``, e.g. ``"daqp_native"``).
    repeats : int
        Timed solves per QP.

    Returns
    -------
    list of dict
        One dict per method with keys ``method``, ``n_qps``, ``median_us``, ``p99_us``
        (over all ``len(qps)·repeats`` timed calls), ``mean_iterations``, ``failures``
        (QPs whose status is not optimal), ``statuses`` (count per status) and
        ``max_kkt`` (largest KKT residual over the QPs a method called optimal; nan if none).
    """
    if repeats < 1:
        raise ProblemError(f"bench_methods: repeats must be >= 1, got {repeats}")
    out: list[dict] = []
    for method in methods:
        fn = _solver(method)
        if qps:
            fn(qps[0])
        times: list[np.ndarray] = []
        iters = []
        failures = 0
        statuses: dict[str, int] = {}
        max_kkt = float("nan")
        for qp in qps:
            res, first = timed_call(fn, qp)
            times.append(np.array([first]))
            times.append(call_times(fn, repeats - 1, qp))
            iters.append(res.iterations)
            statuses[str(res.status)] = statuses.get(str(res.status), 0) + 1
            if res.status != Status.OPTIMAL:
                failures += 1
            else:
                kkt = max(res.primal_residual, res.dual_residual, res.complementarity)
                max_kkt = kkt if np.isnan(max_kkt) else max(max_kkt, kkt)
        us = np.concatenate(times) * 1e6 if times else np.zeros(0)
        out.append(
            {
                "method": method,
                "n_qps": len(qps),
                "median_us": float(np.median(us)) if us.size else float("nan"),
                "p99_us": float(np.percentile(us, 99)) if us.size else float("nan"),
                "mean_iterations": float(np.mean(iters)) if iters else float("nan"),
                "failures": failures,
                "statuses": statuses,
                "max_kkt": max_kkt,
            }
        )
    return out


# ---------------------------------------------------------------------------
# QPs from closed loops
# ---------------------------------------------------------------------------


def record_qps(ctrl: Any) -> list[QP]:
    """Make a CMPC/IMPC controller record every QP it solves (the soft-constrained fallback's too), through
    its public QP solver ``ctrl.qp`` (:class:`controllers.qp.QPSolver`): an entry of its ``observers``.

    Returns
    -------
    list of QP
        The list the QPs are appended to, in solve order, as the controller runs.
    """
    captured: list[QP] = []
    ctrl.qp.observers.append(lambda qp, _res: captured.append(qp))
    return captured


def capture_qps(name: str, limit: int = 60, overrides: list[str] | None = None) -> list[QP]:
    """The QPs a scenario's controller solves (shortcut off), up to ``limit`` spread over the run."""
    from auvsim.build import build
    from auvsim.runner import run
    from auvsim.scenario import load_scenario

    cfg = load_scenario(name, ["qp.shortcut=false", "qp.method=daqp", *(overrides or [])])
    spec = build(cfg)
    ctrl = spec.controller
    captured = record_qps(ctrl)
    ctrl.shortcut = False
    sim = cfg["simulation"]
    run(
        spec.plant,
        ctrl,
        duration=sim["duration"],
        dt=sim["dt"],
        setpoint=spec.setpoint,
        disturbances=spec.disturbances,
        limits=spec.limits,
    )
    if len(captured) > limit:
        idx = np.unique(np.linspace(0, len(captured) - 1, limit).round().astype(int))
        captured = [captured[i] for i in idx]
    return captured


def _loop_time(name: str, overrides: list[str], repeats: int, unconstrained: bool = False) -> tuple[float, dict]:
    from auvsim.build import run_config
    from auvsim.scenario import load_scenario

    cfg = load_scenario(name, overrides)
    if unconstrained:
        cfg.pop("constraints", None)
    walls, traj = [], None
    for _ in range(repeats):
        traj = run_config(cfg)
        walls.append(traj.meta["wall_time_s"])
    assert traj is not None, "repeats must be at least 1"
    return float(np.median(walls)), traj.metrics()


def bench_qp(repeats: int = 3, methods: list[str] | None = None, qps_per_source: int = 40) -> dict:
    """The §3.6 comparison (closed-loop run time per method relative to unconstrained, SISO and MIMO)
    and per-QP statistics on the QPs captured from the thesis scenarios (module docstring).

    Parameters
    ----------
    repeats : int
        Closed-loop runs per (plant, method) (median) and timed solves per captured QP.
    methods : list of str, optional
        QP methods (default: every available one).
    qps_per_source : int
        QPs kept per source scenario, spread over its run.

    Returns
    -------
    dict
        ``{"closed_loop": [...], "per_qp": [...], "sources": [...]}``: ``closed_loop`` rows ``plant``,
        ``method``, ``run_s``, ``unconstrained_s``, ``ratio`` (same run), ``thesis_ratio``, ``failures``,
        ``qp_median_us``; ``per_qp`` the rows of :func:`bench_methods`; ``sources`` one row per scenario
        (``scenario``, ``qps``, ``rows`` or ``error``).
    """
    methods = methods or available_methods()
    loop_rows = []
    for kind, name in LOOP_CASES.items():
        base, _ = _loop_time(name, [], repeats, unconstrained=True)
        for m in methods:
            t, met = _loop_time(name, [f"qp.method={m}", "qp.shortcut=false"], repeats)
            loop_rows.append(
                {
                    "plant": kind,
                    "method": m,
                    "run_s": t,
                    "unconstrained_s": base,
                    "ratio": ratio(t, base),
                    "thesis_ratio": THESIS_RATIOS[kind].get(m),
                    "failures": met["qp"]["failures"],
                    "qp_median_us": met["qp"]["median_us"],
                }
            )
    qps: list[QP] = []
    sources = []
    for src in QP_SOURCES:
        try:
            got = capture_qps(src, qps_per_source)
        except Exception as exc:  # a source missing from this build
            sources.append({"scenario": src, "qps": 0, "error": str(exc)})
            continue
        sources.append({"scenario": src, "qps": len(got), "rows": int(got[0].m) if got else 0})
        qps.extend(got)
    per_qp = bench_methods(qps, methods, repeats=max(1, repeats)) if qps else []
    return {"closed_loop": loop_rows, "per_qp": per_qp, "sources": sources}
