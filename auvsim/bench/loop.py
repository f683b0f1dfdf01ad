"""``auvsim bench loop``: µs per closed-loop step, and the REMUS closed loop's real-time factor.

Rows: the extruder unconstrained and constrained (goals ≤ 30 and ≤ 150 µs per step), IMPC against CMPC
on the tanks (:mod:`auvsim.bench.impc`), the bare vehicle (:mod:`auvsim.bench.vehicle`), the chapter 5 NMPC
variants (:mod:`auvsim.bench.nmpc`) and the REMUS closed loop (MuJoCo + hydro + observer + IMPC:
:func:`remus_loop_rows`). Figures are medians over ``repeats`` runs in this process (one core; the
machines are shared and noisy).
"""

from __future__ import annotations

import numpy as np

from auvsim.bench.timing import per_call_us, ratio, stopwatch

__all__ = ["VEHICLE_SCENARIOS", "bench_loop", "remus_loop_rows"]

#: the REMUS closed loops measured (the first is the headline: ``auvsim run`` with no argument)
VEHICLE_SCENARIOS = ("remus_impc_dive10",)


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
    assert traj is not None, "repeats must be at least 1"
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
    plus the IMPC, bare-vehicle, NMPC and REMUS closed-loop rows.

    Returns
    -------
    dict
        ``{"loop": [...], "impc": [...], "vehicle_bare": {...}, "nmpc": [...], "vehicle": [...]}``: ``loop``
        rows carry ``ratio_to_unconstrained`` (step time against the unconstrained extruder of the same run);
        the others are :func:`auvsim.bench.impc.bench_impc`, :func:`auvsim.bench.vehicle.bench_vehicle`,
        :func:`auvsim.bench.nmpc.bench_nmpc` (one repeat) and :func:`remus_loop_rows`.
    """
    from auvsim.bench.impc import bench_impc
    from auvsim.bench.nmpc import bench_nmpc
    from auvsim.bench.vehicle import bench_vehicle

    rows = [_loop_case("extruder_cmpc_case2", [], repeats), _loop_case("extruder_cmpc_case6", [], repeats)]
    base = rows[0]["step_us"]
    for r in rows:
        r["ratio_to_unconstrained"] = ratio(r["step_us"], base)
    out: dict = {"loop": rows}
    out["impc"] = bench_impc(repeats=repeats)
    out["vehicle_bare"] = bench_vehicle()
    out["nmpc"] = bench_nmpc(repeats=1)
    out.update(remus_loop_rows(repeats=repeats))
    return out


def _vehicle_case(name: str, repeats: int, micro_repeats: int) -> dict:
    from auvsim.build import build
    from auvsim.runner import run
    from auvsim.scenario import load_scenario

    cfg = load_scenario(name)
    sim = cfg["simulation"]
    walls, ctrls, builds = [], [], []
    traj = spec = None
    for _ in range(max(1, repeats)):
        with stopwatch() as sw:
            spec = build(cfg)
        builds.append(sw.seconds)
        traj = run(
            spec.plant,
            spec.controller,
            duration=sim["duration"],
            dt=sim["dt"],
            setpoint=spec.setpoint,
            disturbances=spec.disturbances,
            limits=spec.limits,
        )
        walls.append(traj.meta["wall_time_s"])
        ctrls.append(traj.meta["controller_time_s"])
    assert traj is not None and spec is not None  # max(1, repeats) runs
    plant = spec.plant
    sim_s = float(traj.t[-1])
    physics_steps = round(sim_s / plant.physics_dt)
    wall = float(np.median(walls))
    ctrl = float(np.median(ctrls))
    # micro-benchmarks at the end-of-mission state (10 m, trim fins), fins held; they move the plant on,
    # which is not used after them (the trajectory is already recorded)
    fins = tuple(float(f) for f in plant.fins)
    hydro = per_call_us(plant.applier.apply, micro_repeats, fins)  # hydro forces + implicit added mass
    phys = per_call_us(plant.physics_step, micro_repeats, fins)  # rate limiter, mj_step1, hydro, mj_step2
    m = traj.metrics()
    qp = m.get("qp", {}) if isinstance(m, dict) else {}
    return {
        "scenario": name,
        "sim_seconds": sim_s,
        "samples": int(traj.n_samples),
        "physics_steps": int(physics_steps),
        "wall_s": wall,
        "real_time_factor": sim_s / wall,
        "us_per_physics_step_loop": wall / physics_steps * 1e6,
        "us_per_physics_step_hydro": hydro,
        "us_per_physics_step_full": phys,
        "controller_us_per_sample": ctrl / traj.n_samples * 1e6,
        "controller_share": ctrl / wall,
        "qp_calls": qp.get("qp_calls"),
        "qp_median_us": qp.get("median_us"),
        "build_s": float(np.median(builds)),
        "final_depth_m": float(traj.x[2, -1]),
    }


def remus_loop_rows(repeats: int = 3, micro_repeats: int = 20000) -> dict:
    """Real-time factor of the REMUS closed loop and µs per physics step of hydro + added mass.

    Parameters
    ----------
    repeats : int
        Closed-loop runs per scenario (median).
    micro_repeats : int
        Calls per micro-benchmark (hydro + added mass; whole physics step).

    Returns
    -------
    dict
        ``{"vehicle": [row, ...]}``, one row per scenario of :data:`VEHICLE_SCENARIOS` with
        ``scenario``, ``real_time_factor`` (simulated s per wall s of the loop: MuJoCo + hydro + observer +
        IMPC; goal ≥ 50), ``us_per_physics_step_hydro`` (one hydro + implicit added-mass evaluation),
        ``us_per_physics_step_full`` (rate limiter + mj_step1 + hydro + mj_step2), ``us_per_physics_step_loop``
        (the loop's wall time per physics step, controller included), ``controller_us_per_sample``,
        ``controller_share``, ``qp_calls``, ``qp_median_us``, ``sim_seconds``, ``samples``,
        ``physics_steps``, ``wall_s``, ``build_s`` (plant trim + linearisation + design, not in the factor)
        and ``final_depth_m``.
    """
    return {"vehicle": [_vehicle_case(name, repeats, micro_repeats) for name in VEHICLE_SCENARIOS]}
