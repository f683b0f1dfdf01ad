"""CMPC against what a user would pick instead (issue 8): ``auvsim bench peers``.

For each plant the chapter 2/4 constrained case is run closed loop through
:func:`auvsim.runner.run` at the scenario's sampling interval Δt with the same
set-point schedule, disturbances, limits and plant:

``cmpc``
    auvsim's Laguerre CMPC (N = 3 per input, the default QP method), built from the scenario.
``discrete_daqp`` / ``discrete_osqp``
    A conventional discrete-time MPC on the same augmented model, prediction step h (stated per plant
    in :data:`CASES`), condensed DAQP or sparse OSQP
    (:class:`auvsim.autopilot.peers.discrete_mpc.DiscreteMPC`).
``do_mpc``
    do-mpc (CasADi + IPOPT) on the continuous velocity-form model
    (:class:`auvsim.autopilot.peers.dompc.DoMPCController`).
``python_control``
    ``control.optimal.create_mpc_iosystem`` on the discrete model [X; u] at step
    max(h, Tp/:data:`PC_STEPS`) (its SLSQP with finite-difference gradients is too slow for more)
    (:class:`auvsim.autopilot.peers.pycontrol.PythonControlMPC`).

All use CMPC's observer gain and the scenario's Q and R.

Timing: wall time of every ``controller.step`` call (observer included) in the same process
(:class:`auvsim.bench.timing.TimedController`); median and 99th percentile in µs. The slow peers (do-mpc,
python-control) run the full schedule when it fits ``slow_budget_s`` per run, otherwise the prefix that
does; such rows say so (``duration_s``) and carry CMPC's IAE over the same window (``cmpc_iae_same_window``).

For the discrete MPC, N_c is swept (:data:`NC_GRID`) and the smallest N_c whose total IAE
(summed over outputs) is at most 1.05 × CMPC's is reported (:func:`smallest_matching_nc`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from auvsim.autopilot.peers import dompc, pycontrol
from auvsim.autopilot.peers.discrete_mpc import DiscreteMPC
from auvsim.bench.table import make_table, render
from auvsim.bench.timing import TimedController, ratio
from controllers.constraints import Limits

__all__ = [
    "CASES",
    "DT_GRID",
    "IAE_TOL",
    "NC_GRID",
    "PC_STEPS",
    "PeerCase",
    "bench_peers",
    "format_peers",
    "smallest_matching_nc",
]

#: the N_c values tried, smallest first
NC_GRID = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 25, 30)

#: N_c values of the comparison sweep at h = Δt (the textbook discrete MPC)
DT_GRID = (4, 16, 32)

#: most prediction steps given to python-control (its SLSQP takes ~12 s a step at 75 steps × 2 inputs)
PC_STEPS = 15

#: IAE tolerance of the N_c match
IAE_TOL = 0.05


@dataclass(frozen=True)
class PeerCase:
    """One plant's benchmark case.

    Attributes
    ----------
    scenario : str
        The shipped constrained scenario.
    overrides : tuple of str
        ``--set`` overrides applied to it.
    h : float
        Prediction step of the discrete MPC / do-mpc / python-control, s (a multiple of Δt).
    """

    scenario: str
    overrides: tuple[str, ...]
    h: float


#: the three constrained cases. The tanks run is CMPC at every 0.02 s sample with the §4.6 case-8
#: limits: tanks_cmpc_baseline (CMPC, p = 1/15) plus tanks_impc_case8's limits, policy and QP options
#: (``--set controller.type=cmpc`` on the IMPC file is refused: its open_loop_interval is an IMPC key)
_TANKS_CASE8 = (
    "constraints.udot_min=[-0.009, -0.01]",
    "constraints.udot_max=[0.016, 0.02]",
    "constraints.u_min=[0.0, 0.0]",
    "constraints.u_max=[0.58, 1.532]",
    'constraints.policy="soft"',
    'qp.method="daqp"',
    "qp.options={primal_tol = 1e-10}",
)
CASES: dict[str, PeerCase] = {
    "extruder": PeerCase("extruder_cmpc_case6", (), 2.0),
    "tanks": PeerCase("tanks_cmpc_baseline", _TANKS_CASE8, 2.0),
    "copolymer": PeerCase("copolymer_cmpc_case4a", (), 1.0),
}


def smallest_matching_nc(iae_by_nc: dict[int, float], iae_ref: float, tol: float = IAE_TOL) -> int | None:
    """The smallest N_c whose total IAE is at most (1 + tol)·iae_ref, or None when none is."""
    for nc in sorted(iae_by_nc):
        v = iae_by_nc[nc]
        if v is not None and np.isfinite(v) and v <= (1.0 + tol) * iae_ref:
            return nc
    return None


# ---------------------------------------------------------------------------
# the benchmark
# ---------------------------------------------------------------------------


def scenario_spec(case: PeerCase):
    from auvsim.build import build
    from auvsim.scenario import load_scenario

    cfg = load_scenario(case.scenario, list(case.overrides))
    return cfg, build(cfg)


def timed_closed_loop(cfg: dict, spec, ctrl, duration: float | None = None):
    from auvsim.runner import run

    sim = cfg["simulation"]
    timed = TimedController(ctrl)
    traj = run(
        spec.plant,
        timed,
        duration=float(duration or sim["duration"]),
        dt=sim["dt"],
        setpoint=spec.setpoint,
        disturbances=spec.disturbances,
        noise_std=sim.get("noise_std"),
        seed=sim.get("seed", 0),
        limits=spec.limits,
    )
    return traj, np.asarray(timed.times)


def _iae(traj, k: int | None = None) -> list[float]:
    from auvsim.trajectory import step_metrics

    t = traj.t if k is None else traj.t[:k]
    return [float(step_metrics(t, traj.y[i, : t.size], traj.r[i, : t.size])["iae"]) for i in range(traj.y.shape[0])]


def _max_violation(traj) -> float:
    v = traj.violations()
    return float(max(v.values())) if v else 0.0


def _row(controller: str, n_c, times_list, traj, dv, ncons, **extra) -> dict:
    times = np.concatenate(times_list) * 1e6
    row = {
        "controller": controller,
        "n_c": n_c,
        "median_us": float(np.median(times)),
        "p99_us": float(np.percentile(times, 99)),
        "iae": _iae(traj),
        "max_violation": _max_violation(traj),
        "skipped": None,
        "decision_variables": dv,
        "constraints_per_step": ncons,
        "ratio_to_cmpc": None,
    }
    row["iae_total"] = float(sum(row["iae"]))
    qt = traj.qp_time[traj.qp_solved & (traj.qp_time > 0)] * 1e6
    row["qp_calls"] = int(qt.size)  # steps on which an optimiser ran (not the unconstrained shortcut)
    row["qp_median_us"] = float(np.median(qt)) if qt.size else 0.0
    row["samples"] = int(traj.n_samples)
    row["duration_s"] = float(traj.t[-1])
    row.update(extra)
    return row


def _skipped(controller: str, reason: str, **extra) -> dict:
    row: dict[str, Any] = {
        "controller": controller,
        "n_c": None,
        "median_us": None,
        "p99_us": None,
        "iae": [],
        "max_violation": None,
        "skipped": reason,
        "decision_variables": None,
        "constraints_per_step": None,
        "ratio_to_cmpc": None,
    }
    row.update(extra)
    return row


def _run_slow(make, cfg, spec, cmpc_traj, budget_s: float, duration: float | None, probe: int = 2):
    """Run a slow peer: the whole schedule if it fits ``budget_s``, else the prefix that does."""
    sim = cfg["simulation"]
    full = float(duration or sim["duration"])
    dt = float(sim["dt"])
    ctrl = make()
    _, t = timed_closed_loop(cfg, spec, ctrl, duration=probe * dt)
    per_step = float(np.median(t))
    steps = int(budget_s / max(per_step, 1e-9))
    dur = full if steps * dt >= full else max(probe, steps) * dt
    ctrl = make()
    traj, times = timed_closed_loop(cfg, spec, ctrl, duration=dur)
    extra: dict[str, Any] = {}
    if dur < full:
        extra["cmpc_iae_same_window"] = _iae(cmpc_traj, traj.n_samples)
        extra["note"] = (
            f"prefix of {dur:g} s of the {full:g} s run (≈{per_step * 1e3:.0f} ms/step would need "
            f"{per_step * (full / dt):.0f} s); iae over that window"
        )
    return ctrl, traj, times, extra


def bench_peers(
    plant: str | None = None,
    repeats: int = 1,
    *,
    duration: float | None = None,
    nc_grid: tuple[int, ...] = NC_GRID,
    dt_grid: tuple[int, ...] = DT_GRID,
    slow_budget_s: float = 60.0,
    peers: tuple[str, ...] = ("discrete", "do_mpc", "python_control"),
) -> dict:
    """CMPC against the discrete MPC (DAQP dense, OSQP sparse), do-mpc and python-control.

    Parameters
    ----------
    plant : {"extruder", "tanks", "copolymer"}, optional
        One plant (default all three).
    repeats : int
        Closed-loop runs per timed controller (per-step times are pooled).
    duration : float, optional
        Shorter run, s (the tests); default the scenario's.
    nc_grid : tuple of int
        N_c values of the sweep, smallest first; the sweep stops at the first match.
    dt_grid : tuple of int
        N_c values of the extra sweep with the textbook prediction step h = Δt (``nc_sweep_h_dt``).
    slow_budget_s : float
        Wall-time budget per do-mpc / python-control run.
    peers : tuple of str
        Which peers to run besides CMPC.

    Returns
    -------
    dict
        ``{"plants": [{"plant": ..., "rows": [...]}, ...]}`` (module docstring, issue 8).
    """
    names = [plant] if plant else list(CASES)
    for nm in names:
        if nm not in CASES:
            raise ValueError(f"unknown plant {nm!r}; choose from {sorted(CASES)}")
    grids = (nc_grid, dt_grid)
    return {"plants": [_bench_case(nm, repeats, duration, grids, slow_budget_s, peers) for nm in names]}


def _bench_case(
    nm: str,
    repeats: int,
    duration: float | None,
    grids: tuple[tuple[int, ...], tuple[int, ...]],
    slow_budget_s: float,
    peers: tuple[str, ...],
) -> dict:
    """One plant of :func:`bench_peers`: CMPC's row, then the peers' rows, with their ratios to CMPC."""
    case = CASES[nm]
    cfg, spec = scenario_spec(case)  # one plant and CMPC per case: run() resets both
    dt = float(cfg["simulation"]["dt"])
    d = spec.design
    lim = Limits(**{k: spec.limits.get(k) for k in ("udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max")})
    # the scenario's model, observer gain, limits, horizon and weights as the CMPC design took them
    problem = (d.model, dt, spec.observer_gain, lim, float(d.Tp))
    rows, traj_c = _cmpc_row(cfg, spec, repeats, duration)
    if "discrete" in peers:
        rows += _discrete_rows(cfg, spec, case, problem, repeats, duration, grids, rows[0]["iae_total"])
    rows += _slow_rows(cfg, spec, case, problem, traj_c, slow_budget_s, duration, peers)
    base = rows[0]["median_us"]
    for row in rows:
        if row["median_us"] is not None:
            row["ratio_to_cmpc"] = ratio(row["median_us"], base)
    return {"plant": nm, "rows": rows}


def _cmpc_row(cfg: dict, spec: Any, repeats: int, duration: float | None) -> tuple[list[dict], Any]:
    """CMPC's row (after an untimed warm-up run that pays the imports and first-call costs) and its last run."""
    dt = float(cfg["simulation"]["dt"])
    d = spec.design
    timed_closed_loop(cfg, spec, spec.controller, 20 * dt)
    times, traj_c = [], None
    for _ in range(max(1, repeats)):
        traj_c, t = timed_closed_loop(cfg, spec, spec.controller, duration)
        times.append(t)
    cons = spec.controller.constraints
    row = _row(
        "cmpc",
        None,
        times,
        traj_c,
        int(d.n_eta),
        int(cons.m) if cons is not None else 0,
        N=[int(v) for v in d.laguerre.N],
        p=[float(v) for v in d.laguerre.p],
        Tp_s=float(d.Tp),
    )
    return [row], traj_c


def _sweep_entry(nc: int, tr: Any, t: Any) -> dict:
    return {
        "n_c": nc,
        "iae_total": float(sum(_iae(tr))),
        "median_us": float(np.median(t) * 1e6),
        "max_violation": _max_violation(tr),
    }


def _discrete_rows(
    cfg: dict,
    spec: Any,
    case: Any,
    problem: tuple,
    repeats: int,
    duration: float | None,
    grids: tuple[tuple[int, ...], tuple[int, ...]],
    ref_iae: float,
) -> list[dict]:
    """The discrete MPC's rows (DAQP, OSQP) at the smallest N_c matching CMPC's IAE, with both N_c sweeps."""
    model, dt, K, lim, Tp = problem
    nc_grid, dt_grid = grids
    Q, R = spec.design.Q, spec.design.R
    sweep, iae_by, chosen = [], {}, None
    for nc in nc_grid:
        ctrl = DiscreteMPC(model, dt, K, lim, Tp, case.h, nc, Q, R, solver="daqp")
        if ctrl.n_c != nc:
            break
        tr, t = timed_closed_loop(cfg, spec, ctrl, duration)
        sweep.append(_sweep_entry(nc, tr, t))
        iae_by[nc] = sweep[-1]["iae_total"]
        if smallest_matching_nc(iae_by, ref_iae) is not None:
            chosen = nc
            break
    matched = chosen is not None
    if chosen is None:
        chosen = max(iae_by) if iae_by else nc_grid[0]
    # the textbook set-up for comparison: prediction step h = Δt, moves at the first N_c samples
    sweep_dt = []
    for nc in dt_grid:
        ctrl = DiscreteMPC(model, dt, K, lim, Tp, dt, nc, Q, R, solver="daqp")
        tr, t = timed_closed_loop(cfg, spec, ctrl, duration)
        sweep_dt.append(_sweep_entry(nc, tr, t))
        if sweep_dt[-1]["iae_total"] <= (1.0 + IAE_TOL) * ref_iae:
            break
    rows = []
    for solver in ("daqp", "osqp"):
        times = []  # max(1, repeats) runs: tr and ctrl are the last one's
        for _ in range(max(1, repeats)):
            ctrl = DiscreteMPC(model, dt, K, lim, Tp, case.h, chosen, Q, R, solver=solver)
            tr, t = timed_closed_loop(cfg, spec, ctrl, duration)
            times.append(t)
        extra: dict[str, Any] = {"h_s": ctrl.h, "Np": ctrl.Np, "iae_matched": matched}
        if solver == "daqp":
            extra["nc_sweep"] = sweep
            extra["nc_sweep_h_dt"] = sweep_dt
        size = (ctrl.decision_variables, ctrl.constraints_per_step)
        rows.append(_row(f"discrete_{solver}", int(chosen), times, tr, *size, **extra))
    return rows


def _slow_rows(
    cfg: dict,
    spec: Any,
    case: Any,
    problem: tuple,
    traj_c: Any,
    slow_budget_s: float,
    duration: float | None,
    peers: tuple[str, ...],
) -> list[dict]:
    """do-mpc's and python-control's rows (a peer that is missing or fails is a skipped row, not an error)."""
    model, dt, K, lim, Tp = problem
    Q, R = spec.design.Q, spec.design.R
    # SLSQP with finite-difference gradients grows ~cubically with the number of input values:
    # python-control gets at most PC_STEPS prediction steps over the same Tp
    h_pc = max(case.h, dt * math.ceil(Tp / PC_STEPS / dt - 1e-9))
    slow_peers = (
        ("do_mpc", dompc, partial(dompc.DoMPCController, model, dt, K, lim, Tp, case.h, Q, R)),
        ("python_control", pycontrol, partial(pycontrol.PythonControlMPC, model, dt, K, lim, Tp, h_pc, Q, R)),
    )
    rows = []
    for name, module, make in slow_peers:
        if name not in peers:
            continue
        why = module.unavailable()
        if why:
            rows.append(_skipped(name, why))
            continue
        try:
            ctrl, tr, t, extra = _run_slow(make, cfg, spec, traj_c, slow_budget_s, duration)
            rows.append(
                _row(
                    name,
                    None,
                    [t],
                    tr,
                    ctrl.decision_variables,
                    ctrl.constraints_per_step,
                    h_s=ctrl.h,
                    Np=ctrl.Np,
                    **extra,
                )
            )
        except Exception as exc:  # a peer that cannot run is reported, not fatal
            rows.append(_skipped(name, f"failed: {type(exc).__name__}: {exc}"))
    return rows


def format_peers(result: dict, *, terminal: bool | None = None) -> str:
    """One table per plant: controller, N_c, decision variables, constraints, µs, ratio, IAE, violation
    (:func:`auvsim.bench.table.render`), then the N_c sweeps and CMPC's QP statistics."""
    cols = ["controller", "n_c", "vars", "cons", "median_us", "p99_us", "ratio", "iae", "max_viol", "note"]
    parts = []
    for pl in result["plants"]:
        lines = []
        for r in pl["rows"]:
            if r.get("skipped"):
                lines.append([r["controller"], "-", "-", "-", "-", "-", "-", "-", "-", f"skipped: {r['skipped']}"])
                continue
            note = []
            if r.get("controller", "").startswith("discrete"):
                note.append(
                    f"h={r.get('h_s'):g}s Np={r.get('Np')}" + ("" if r.get("iae_matched", True) else " IAE NOT matched")
                )
            if r.get("note"):
                note.append(r["note"])
                if r.get("cmpc_iae_same_window"):
                    note.append("cmpc iae same window " + "/".join(f"{v:.3g}" for v in r["cmpc_iae_same_window"]))
            lines.append(
                [
                    r["controller"],
                    "-" if r["n_c"] is None else str(r["n_c"]),
                    str(r["decision_variables"]),
                    str(r["constraints_per_step"]),
                    f"{r['median_us']:.1f}",
                    f"{r['p99_us']:.1f}",
                    f"{r['ratio_to_cmpc']:.1f}x",
                    "/".join(f"{v:.4g}" for v in r["iae"]),
                    f"{r['max_violation']:.2g}",
                    "; ".join(note),
                ]
            )
        txt = [f"[peers: {pl['plant']}]", render(make_table(cols, lines, justify="left"), terminal=terminal)]
        for r in pl["rows"]:
            for key, what in (
                ("nc_sweep", "N_c sweep (discrete_daqp, h as above)"),
                ("nc_sweep_h_dt", "N_c sweep at h = dt (textbook)"),
            ):
                if r.get(key):
                    txt.append(
                        f"{what}: "
                        + ", ".join(f"{s['n_c']}: IAE {s['iae_total']:.4g}, {s['median_us']:.0f} us" for s in r[key])
                    )
        cm = pl["rows"][0] if pl["rows"] else {}
        if cm.get("controller") == "cmpc" and cm.get("iae_total") is not None:
            txt.append(
                f"CMPC total IAE {cm['iae_total']:.4g}; QP on {cm.get('qp_calls')} of {cm.get('samples')} "
                f"steps, QP median {cm.get('qp_median_us', 0):.1f} us"
            )
        parts.append("\n".join(txt))
    return "\n\n".join(parts)
