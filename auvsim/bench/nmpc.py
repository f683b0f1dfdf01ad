"""Controller cost of the chapter 5 NMPC variants (the ``nmpc`` rows of ``auvsim bench loop``): µs per step.

The feedback-linearisation NMPC on (5.15) with its input limits imposed three ways —
the linear QP (5.10) at the solve instant, the nonlinear constraints (5.11)–(5.12) by SLSQP
and by Shor's r-algorithm — and the Taylor-series NMPC on the CSTR with output limits.
The mimo515 cases solve every 10 samples and run the linearising law at every sample, so
their µs per step is the law's cost plus a tenth of a solve; the Taylor design solves a QP
(with ``relinearize`` re-evaluations) at every sample.

Per run: ``meta["controller_time_s"]`` (the runner's wall time inside ``controller.step``)
divided by the number of samples; the median over ``repeats`` runs is reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from statistics import median

from auvsim.bench.timing import ratio

__all__ = ["DEFAULT_SCENARIOS", "bench_nmpc"]

#: scenario -> label of the variant it measures
DEFAULT_SCENARIOS: dict[str, str] = {
    "mimo515_nmpcfl_constrained": "fl linear_qp",
    "mimo515_nmpcfl_constrainednonlinear": "fl nonlinear_slsqp",
    "mimo515_nmpcfl_constrainedshor": "fl nonlinear_shor",
    "cstr_nmpctaylor_outputlimits": "taylor",
}


def bench_nmpc(repeats: int = 1, scenarios: Sequence[str] | None = None) -> list[dict]:
    """µs of controller time per step for each NMPC variant.

    Parameters
    ----------
    repeats : int
        Runs per scenario; the median is reported.
    scenarios : sequence of str, optional
        Scenario names (default: :data:`DEFAULT_SCENARIOS`).

    Returns
    -------
    list of dict
        One row per scenario: ``scenario``, ``variant``, ``samples`` (K), ``solves`` (samples at which the
        MPC was solved), ``us_per_step`` (median over repeats), ``us_per_step_runs`` (each run),
        ``us_per_solve`` (median controller time per solve, all steps' time charged to the solves),
        ``ratio`` (to the first row, the linear QP), ``max_violation`` (largest limit excess of the
        last run's applied input, in the limit's units: 0 for the FL-NMPC, which saturates its law),
        ``max_clipped`` (largest excess of the control law's own u that the controller clipped off,
        ``input_applied.max_difference``; 0 when it never clipped).
    """
    from auvsim.build import run_config
    from auvsim.scenario import load_scenario

    names = list(DEFAULT_SCENARIOS) if scenarios is None else list(scenarios)
    rows: list[dict] = []
    for name in names:
        cfg = load_scenario(name)
        per_step, per_solve = [], []
        tr = None
        for _ in range(max(1, int(repeats))):
            tr = run_config(cfg)
            ct = float(tr.meta["controller_time_s"])
            per_step.append(ct / tr.n_samples * 1e6)
            per_solve.append(ct / max(1, int(tr.qp_solved.sum())) * 1e6)
        assert tr is not None
        viol = tr.violations()
        rows.append(
            {
                "scenario": name,
                "variant": DEFAULT_SCENARIOS.get(name, cfg["controller"].get("type", "?")),
                "samples": tr.n_samples,
                "solves": int(tr.qp_solved.sum()),
                "us_per_step": float(median(per_step)),
                "us_per_step_runs": per_step,
                "us_per_solve": float(median(per_solve)),
                "max_violation": float(max(viol.values(), default=0.0)),
                "max_clipped": float(tr.metrics()["input_applied"]["max_difference"]),
            }
        )
    ref = rows[0]["us_per_step"] if rows else 1.0
    for row in rows:
        row["ratio"] = ratio(row["us_per_step"], ref)
    return rows
