"""Batched linear closed loops against the single loop: µs per sample-step (:func:`bench_batch_linear`).

Each row builds B runs of a case with different set-points (r ± 10 %, so the constrained case's QPs differ per
sample), runs them as one batch with per-sample metrics accumulated on the fly (no trajectories), and measures
the single loop (:func:`auvsim.runner.run`, with its trajectory) in the same call. Figures are medians over
``repeats``; large batches run fewer sample times (``sample_steps`` per measurement at most) so that every
measurement costs about the same.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

__all__ = ["bench_batch_linear"]


def _cfgs(case: str, B: int, duration: float, seed: int = 0) -> list[dict]:
    from auvsim.scenario import load_scenario

    base = load_scenario(case, [f"simulation.duration={duration}"])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(B):
        cfg = dict(base)
        r = np.asarray(base["simulation"]["r"], dtype=float) * (1.0 + 0.1 * rng.uniform(-1.0, 1.0, size=2))
        cfg["simulation"] = {**base["simulation"], "r": r.tolist()}
        out.append(cfg)
    return out


def _single_us(case: str, repeats: int) -> float:
    from auvsim.build import run_config
    from auvsim.scenario import load_scenario

    cfg = load_scenario(case)
    run_config(cfg)  # warm-up: the process's first QP calls and caches are not per-step costs
    walls = []
    for _ in range(repeats):
        tr = run_config(cfg)
        walls.append(tr.meta["wall_time_s"] / tr.n_samples)
    return float(np.median(walls) * 1e6)


def bench_batch_linear(
    cases: Sequence[str] = ("extruder_cmpc_case2", "extruder_cmpc_case6"),
    Bs: Sequence[int] = (1, 10, 100, 1000, 10000),
    *,
    repeats: int = 3,
    sample_steps: float = 3e6,
) -> list[dict]:
    """µs per sample-step of the batch path per case and B, with the single loop measured in the same call.

    Parameters
    ----------
    cases : sequence of str
        Scenarios (linear plant, CMPC/IMPC).
    Bs : sequence of int
        Batch sizes.
    repeats : int
        Runs per figure (median).
    sample_steps : float
        At most this many sample-steps (B × K) per measured run: K = min(the scenario's, sample_steps/B).

    Returns
    -------
    list of dict
        ``{case, B, us_per_sample_step, single_us_per_step, ratio, samples}`` (``ratio`` = single/batch,
        ``samples`` the K of the batch run).
    """
    from auvsim.build import build_batch
    from auvsim.scenario import load_scenario

    rows = []
    for case in cases:
        single = _single_us(case, repeats)
        sim = load_scenario(case)["simulation"]
        dt, full = float(sim["dt"]), float(sim["duration"])
        for B in Bs:
            K = int(min(round(full / dt) + 1, max(2, sample_steps // B)))
            duration = round((K - 1) * dt, 12)
            cfgs = _cfgs(case, B, duration)
            walls = []
            for _ in range(repeats):
                batch = build_batch(cfgs)  # built outside the timed part, fresh per repeat (warm starts)
                t0 = time.perf_counter()
                batch.run(keep_trajectories=False)
                walls.append((time.perf_counter() - t0) / (B * K))
            us = float(np.median(walls) * 1e6)
            rows.append(
                {
                    "case": case,
                    "B": int(B),
                    "us_per_sample_step": us,
                    "single_us_per_step": single,
                    "ratio": single / us if us > 0 else float("inf"),
                    "samples": K,
                }
            )
    return rows
