"""``auvsim bench campaign``: serial against Dask campaign execution, and the Dask path's overhead per run.

It lives with the campaigns it measures (the benchmarks of :mod:`auvsim.bench` sit beside the campaign layer, not
above it); ``auvsim.bench.campaign`` still names it, deprecated.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from auvsim.timing import ratio, stopwatch

__all__ = ["bench_campaign"]


def _campaign_file(d: str, name: str, scenario: str, set_: list[str], samples: int) -> str:
    """A campaign file of ``samples`` runs of ``scenario`` drawing the noise seed and level; returns its path."""
    p = Path(d) / f"{name}.toml"
    p.write_text(
        f"scenario = {json.dumps(scenario)}\nset = {json.dumps(set_)}\nsamples = {samples}\nseed = 1\n"
        '[[draw]]\nkey = "simulation.seed"\ndist = "integers"\nlow = 0\nhigh = 1000000\n'
        '[[draw]]\nkey = "simulation.noise_std"\ndist = "uniform"\nlow = 0.0\nhigh = 0.001\n'
    )
    return str(p)


def bench_campaign(repeats: int = 1, runs: int = 200, workers: int = 2) -> dict:
    """Campaign execution: serial against a Dask ``LocalCluster`` of ``workers`` processes on ``runs`` runs of
    about 1 s (the REMUS 10 m dive with sensor noise; goal ≥ 1.8× on 2 cores), and the Dask path's overhead
    per run on runs of a few ms (``local:1`` against serial, same parallelism; goal ≤ 20 ms).

    Cluster start-up is timed separately (``cluster_start_s``), not in the ratios, and so is every
    process's first import of auvsim, scipy and MuJoCo: each executor first runs a short warm-up campaign
    of both scenarios, the serial one in this process too.

    Parameters
    ----------
    repeats : int
        Timed (serial, Dask) pairs per case.
    runs : int
        Runs per campaign.
    workers : int
        Processes of the speed-up cluster.

    Returns
    -------
    dict
        ``{"campaign": [row, ...]}``: ``case`` "speed-up" rows (``runs``, ``serial_s``,
        ``local<workers>_s``, ``speedup``, ``s_per_run``, ``cluster_start_s``) and "overhead" rows (``runs``,
        ``serial_s``, ``local1_s``, ``overhead_ms_per_run``, ``s_per_run``).
    """
    from auvsim.campaign import run_campaign
    from auvsim.campaign.execute import DaskExecutor, SerialExecutor

    rows = []
    with tempfile.TemporaryDirectory() as d:
        heavy = _campaign_file(d, "heavy", "remus_impc_dive10", [], runs)
        light = _campaign_file(d, "light", "extrudersiso_cmpc_qpcase1", ["simulation.duration=2"], runs)
        warm = [
            _campaign_file(d, f"warm{i}", sc, st, 2 * workers)
            for i, (sc, st) in enumerate(
                (
                    ("remus_impc_dive10", ["simulation.duration=1"]),
                    ("extrudersiso_cmpc_qpcase1", ["simulation.duration=2"]),
                )
            )
        ]

        def warm_up(executor, tag: str) -> None:
            for i, w in enumerate(warm):
                run_campaign(w, f"{d}/warm-{tag}-{i}", executor=executor, progress=False)

        warm_up(SerialExecutor(), "serial")
        with stopwatch() as start:
            dask = DaskExecutor(workers=workers)
        try:
            warm_up(dask, f"local{workers}")
            for r in range(repeats):
                s = run_campaign(heavy, f"{d}/s{r}", executor=SerialExecutor(), progress=False)
                k = run_campaign(heavy, f"{d}/k{r}", executor=dask, progress=False)
                rows.append(
                    {
                        "case": "speed-up",
                        "runs": runs,
                        "serial_s": s["wall_s"],
                        f"local{workers}_s": k["wall_s"],
                        "speedup": ratio(s["wall_s"], k["wall_s"]),
                        "s_per_run": s["wall_s"] / runs,
                        "cluster_start_s": start.seconds,
                    }
                )
        finally:
            dask.close()
        one = DaskExecutor(workers=1)
        try:
            warm_up(one, "local1")
            for r in range(repeats):
                s = run_campaign(light, f"{d}/ls{r}", executor=SerialExecutor(), progress=False)
                k = run_campaign(light, f"{d}/lk{r}", executor=one, progress=False)
                rows.append(
                    {
                        "case": "overhead",
                        "runs": runs,
                        "serial_s": s["wall_s"],
                        "local1_s": k["wall_s"],
                        "overhead_ms_per_run": (k["wall_s"] - s["wall_s"]) / runs * 1e3,
                        "s_per_run": s["wall_s"] / runs,
                    }
                )
        finally:
            one.close()
    return {"campaign": rows}
