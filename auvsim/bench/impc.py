"""Controller cost of IMPC against CMPC on the coupled tanks (the ``impc`` rows of ``auvsim bench loop``).

IMPC optimises once per open-loop interval Δ_ol and only updates its observer and plays
P_k η at the other fast samples, so its controller time per simulated second should fall
towards the per-sample floor (observer update and one matrix-vector product) as Δ_ol/Δt
grows; with limits the QP dominates and the cost falls about in proportion to Δt/Δ_ol,
less the growth of the QP with the number of constrained instants inside the interval.
"""

from __future__ import annotations

from collections.abc import Sequence

from auvsim.bench.timing import ratio

__all__ = ["bench_impc"]

#: the case-8 limits of §4.6 (L/s² and L/s)
CASE8_LIMITS = {
    "udot_min": "[-0.009, -0.01]",
    "udot_max": "[0.016, 0.02]",
    "u_min": "[0.0, 0.0]",
    "u_max": "[0.58, 1.532]",
}


def _time(name: str, overrides: list[str], repeats: int) -> tuple[float, float, int]:
    from auvsim.build import run_config
    from auvsim.scenario import load_scenario

    cfg = load_scenario(name, overrides)
    best = float("inf")
    solves = 0
    for _ in range(max(1, int(repeats))):
        tr = run_config(cfg)
        best = min(best, float(tr.meta["controller_time_s"]))
        solves = int(tr.qp_solved.sum())
    return best, float(cfg["simulation"]["duration"]), solves


def bench_impc(
    intervals: Sequence[float] = (0.5, 2.0, 4.0),
    repeats: int = 3,
    *,
    duration: float = 60.0,
    dt: float = 0.02,
    constrained: Sequence[bool] = (False, True),
) -> list[dict]:
    """Controller time per simulated second, IMPC at each Δ_ol vs CMPC at Δt, on the nonlinear tanks.

    Parameters
    ----------
    intervals : sequence of float
        Open-loop intervals Δ_ol, s (multiples of ``dt``).
    repeats : int
        Runs per configuration; the fastest is kept (least disturbed by the machine).
    duration : float, keyword-only
        Simulated time per run, s.
    dt : float, keyword-only
        Fast sampling interval Δt, s.
    constrained : sequence of bool, keyword-only
        Which modes to measure: unconstrained (4.1), and with the case-8 limits (CMPC imposes them
        at τ = 0 of each sample, IMPC at every fast sample of its interval).

    Returns
    -------
    list of dict
        One row per (mode, controller): ``mode`` ("unconstrained"/"constrained"), ``controller``
        ("cmpc"/"impc"), ``open_loop_interval`` (s), ``dt`` (s), ``optimisations`` (count per run),
        ``controller_time_s`` (best of ``repeats``), ``us_per_sim_s`` (µs of controller time per
        simulated second), ``ratio`` (to CMPC in the same mode) and ``ideal_ratio`` (Δt/Δ_ol).
    """
    base = [f"simulation.duration={float(duration)}", f"simulation.dt={float(dt)}", 'controller.p="1/15"']
    rows: list[dict] = []
    for con in constrained:
        mode = "constrained" if con else "unconstrained"
        lim = [f"constraints.{k}={v}" for k, v in CASE8_LIMITS.items()] if con else []
        if con:
            lim.append("qp.options={primal_tol = 1e-10}")  # as tanks_impc_case8: limits to 1e-10
        ct, dur, n = _time("tanks_cmpc_baseline", base + lim, repeats)
        ref = ct / dur * 1e6
        rows.append(
            {
                "mode": mode,
                "controller": "cmpc",
                "open_loop_interval": float(dt),
                "dt": float(dt),
                "optimisations": n,
                "controller_time_s": ct,
                "us_per_sim_s": ref,
                "ratio": 1.0,
                "ideal_ratio": 1.0,
            }
        )
        for ol in intervals:
            ov = [*base, *lim, f"controller.open_loop_interval={float(ol)}"]
            ct, dur, n = _time("tanks_impc_case1", ov, repeats)
            us = ct / dur * 1e6
            rows.append(
                {
                    "mode": mode,
                    "controller": "impc",
                    "open_loop_interval": float(ol),
                    "dt": float(dt),
                    "optimisations": n,
                    "controller_time_s": ct,
                    "us_per_sim_s": us,
                    "ratio": ratio(us, ref),
                    "ideal_ratio": float(dt) / float(ol),
                }
            )
    return rows
