"""``auvsim bench qp``: the thesis's §3.6 solver comparison redone, plus per-QP statistics.

Part 1 (the §3.6 table): the closed loop of the SISO (``extrudersiso_cmpc_qpcase1``) and MIMO
(``extruder_cmpc_qpcase1``) extruder with the limits (3.30), run once unconstrained and once per
method, with the QP solved at every sample (``qp.shortcut = false``, as the thesis timed it);
the figure is each run's median wall time relative to the unconstrained run of the same process.
The thesis's MATLAB ratios (SISO): Hildreth 1.68, active set 1.61, PDIP 2.54, r-algorithm 10.5.

Part 2: QPs captured from the closed loops of the thesis scenarios (extruder cases with 8 and
24 rows, copolymer with 20 and 40, tanks case 8), each method timed on the same QPs: median and
p99 µs, iterations, failures, largest KKT residual where it claims optimal.
"""

from __future__ import annotations

import numpy as np

from auvsim.build import build, run_config
from auvsim.runner import run
from auvsim.scenario import load_scenario
from controllers.qp import QP, available_methods
from controllers.qp.bench import bench_methods

__all__ = ["THESIS_RATIOS", "capture_qps", "run_qp_bench"]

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


def capture_qps(name: str, limit: int = 60, overrides: list[str] | None = None) -> list[QP]:
    """The QPs a scenario's controller solves (shortcut off), up to ``limit`` spread over the run."""
    cfg = load_scenario(name, ["qp.shortcut=false", "qp.method=daqp", *(overrides or [])])
    spec = build(cfg)
    ctrl = spec.controller
    captured: list[QP] = []
    inner = ctrl._solve

    def grab(qp, **kw):
        captured.append(qp)
        return inner(qp, **kw)

    ctrl._solve = grab
    ctrl._daqp = None  # the controller's DAQP hot path would bypass the capture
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
    cfg = load_scenario(name, overrides)
    if unconstrained:
        cfg.pop("constraints", None)
    walls, traj = [], None
    for _ in range(repeats):
        traj = run_config(cfg)
        walls.append(traj.meta["wall_time_s"])
    return float(np.median(walls)), traj.metrics()


def run_qp_bench(repeats: int = 3, methods: list[str] | None = None, qps_per_source: int = 40) -> dict:
    """Both parts; returns ``{"closed_loop": [...], "per_qp": [...], "sources": [...]}``."""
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
                    "ratio": t / base,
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
