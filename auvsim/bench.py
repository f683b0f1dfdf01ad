"""Benchmarks behind ``auvsim bench``: medians over repeats, ratios against a baseline of the same run.

These machines are shared and noisy: every figure is a median, and each table has a
baseline measured in the same process so that the ratios mean something.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["bench_campaign", "bench_design", "bench_loop", "bench_qp", "format_result"]


def _median_time(fn, repeats: int) -> tuple[float, list[float]]:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), ts


def bench_design(repeats: int = 5) -> dict:
    """Exact (Gramian) vs Riemann-sum design of the copolymer controller (p = 0.1, N = 3, Tp = 100).

    Goal: exact ≥ 1000× faster and < 5 ms.
    """
    from auvsim.plants.copolymer import copolymer_model
    from auvsim.plants.extruder import extruder_model
    from controllers.cmpc import design
    from controllers.cmpc_riemann import riemann_design

    rows = []
    for name, model, p, N, Tp in (
        ("copolymer", copolymer_model(), 0.1, 3, 100.0),
        ("extruder", extruder_model(), 1 / 15, 3, 150.0),
    ):
        exact, _ = _median_time(lambda m=model, p=p, N=N, Tp=Tp: design(m, p, N, Tp), max(repeats, 5) * 4)
        riem, _ = _median_time(lambda m=model, p=p, N=N, Tp=Tp: riemann_design(m, p, N, Tp), max(1, repeats // 3))
        d = design(model, p, N, Tp)
        om, ps = riemann_design(model, p, N, Tp)
        rows.append(
            {
                "plant": name,
                "n_states": model.n,
                "eta": int(d.n_eta),
                "exact_ms": exact * 1e3,
                "riemann_ms": riem * 1e3,
                "speedup": riem / exact,
                "omega_rel_diff": float(np.max(np.abs(om - d.omega)) / np.max(np.abs(d.omega))),
                "psi_rel_diff": float(np.max(np.abs(ps - d.psi)) / np.max(np.abs(d.psi))),
            }
        )
    return {"design": rows}


def _loop_case(name: str, overrides: list[str], repeats: int) -> dict:
    from auvsim.build import run_config
    from auvsim.scenario import load_scenario

    cfg = load_scenario(name, overrides)
    walls, ctrls = [], []
    traj = None
    for _ in range(repeats):
        traj = run_config(cfg)
        walls.append(traj.meta["wall_time_s"] / traj.n_samples)
        ctrls.append(traj.meta["controller_time_s"] / traj.n_samples)
    m = traj.metrics()
    return {
        "scenario": name,
        "samples": traj.n_samples,
        "step_us": float(np.median(walls) * 1e6),
        "controller_us": float(np.median(ctrls) * 1e6),
        "qp_median_us": m["qp"]["median_us"],
        "qp_calls": m["qp"]["qp_calls"],
        "sim_seconds": float(traj.t[-1]),
        "controller_us_per_sim_s": float(np.median(ctrls) * traj.n_samples / max(traj.t[-1], 1e-9) * 1e6),
    }


def bench_loop(repeats: int = 3) -> dict:
    """µs per closed-loop step on the extruder, unconstrained and constrained (goals ≤ 30 and ≤ 150 µs),
    plus the IMPC, vehicle and NMPC loops when those are present."""
    rows = [_loop_case("extruder_cmpc_case2", [], repeats), _loop_case("extruder_cmpc_case6", [], repeats)]
    base = rows[0]["step_us"]
    for r in rows:
        r["ratio_to_unconstrained"] = r["step_us"] / base
    out = {"loop": rows}
    try:
        from auvsim.bench_impc import bench_impc
    except ImportError:
        pass
    else:
        out["impc"] = bench_impc(repeats=repeats)
    try:
        from auvsim.remus.vehicle import bench_vehicle
    except ImportError:
        pass
    else:
        out["vehicle_bare"] = bench_vehicle()
    try:
        from auvsim.bench_nmpc import bench_nmpc
    except ImportError:
        pass
    else:
        out["nmpc"] = bench_nmpc(repeats=1)
    try:
        from auvsim.bench_extra import bench_extra_loops
    except ImportError:
        pass
    else:
        out.update(bench_extra_loops(repeats=repeats))
    return out


def bench_qp(repeats: int = 3) -> dict:
    """The thesis's §3.6 comparison: closed-loop run time per method relative to unconstrained,
    SISO and MIMO, plus per-QP statistics on the QPs captured from the thesis scenarios."""
    from auvsim.qp_bench import run_qp_bench

    return run_qp_bench(repeats=repeats)


def bench_envs(repeats: int = 1) -> dict:
    """IMPC vs a tuned PID vs a random policy on the dm_control REMUS tasks."""
    from auvsim.envs.bench import run_env_bench

    return run_env_bench(repeats=repeats)


def bench_peers(plant: str | None = None, repeats: int = 1) -> dict:
    """CMPC vs discrete MPC, do-mpc and python-control (issue 8)."""
    from auvsim.peers import run_peer_bench

    return run_peer_bench(plant=plant, repeats=repeats)


def _table(rows: list[dict], cols: list[str]) -> str:
    def f(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    widths = [max(len(c), *(len(f(r.get(c, ""))) for r in rows)) for c in cols]
    lines = ["  ".join(c.rjust(w) for c, w in zip(cols, widths, strict=True)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(f(r.get(c, "")).rjust(w) for c, w in zip(cols, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def format_result(what: str, result: dict) -> str:
    """A human-readable rendering of a bench result."""
    parts = []
    for key, rows in result.items():
        if isinstance(rows, list) and rows and isinstance(rows[0], dict):
            cols = list(dict.fromkeys(k for r in rows for k in r if not isinstance(r[k], list | dict)))
            parts.append(f"[{what}: {key}]\n" + _table(rows, cols))
        else:
            parts.append(f"[{what}: {key}] {rows}")
    return "\n\n".join(parts)


def _bench_campaign_file(d, name: str, scenario: str, set_: list[str], samples: int) -> str:
    import json
    from pathlib import Path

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
    (``warm_up_s``) of both scenarios, the serial one in this process too.
    """
    import tempfile

    from auvsim.campaign import run_campaign
    from auvsim.campaign.execute import DaskExecutor, SerialExecutor

    rows = []
    with tempfile.TemporaryDirectory() as d:
        heavy = _bench_campaign_file(d, "heavy", "remus_impc_dive10", [], runs)
        light = _bench_campaign_file(d, "light", "extrudersiso_cmpc_qpcase1", ["simulation.duration=2"], runs)
        warm = [
            _bench_campaign_file(d, f"warm{i}", sc, st, 2 * workers)
            for i, (sc, st) in enumerate(
                (
                    ("remus_impc_dive10", ["simulation.duration=1"]),
                    ("extrudersiso_cmpc_qpcase1", ["simulation.duration=2"]),
                )
            )
        ]

        def warm_up(executor, tag: str) -> float:
            t = time.perf_counter()
            for i, w in enumerate(warm):
                run_campaign(w, f"{d}/warm-{tag}-{i}", executor=executor, progress=False)
            return time.perf_counter() - t

        warm_up(SerialExecutor(), "serial")
        t0 = time.perf_counter()
        dask = DaskExecutor(workers=workers)
        start = time.perf_counter() - t0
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
                        "speedup": s["wall_s"] / k["wall_s"],
                        "s_per_run": s["wall_s"] / runs,
                        "cluster_start_s": start,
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
