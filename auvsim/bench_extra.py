"""Extra rows for ``auvsim bench loop``: the REMUS closed loop (MuJoCo + hydro + observer + IMPC).

:func:`bench_extra_loops` is picked up by :func:`auvsim.bench.bench_loop` when present. Figures are
medians over ``repeats`` runs in this process (one core; the machines are shared and noisy).
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["VEHICLE_SCENARIOS", "bench_extra_loops"]

#: the closed loops measured (the first is the headline: ``auvsim run`` with no argument)
VEHICLE_SCENARIOS = ("remus_impc_dive10",)


def _ensure_mission_plant() -> None:
    """Make ``remus_mission`` resolvable even before it is registered in :data:`auvsim.plants.PLANTS`."""
    from auvsim.plants import PLANTS

    PLANTS.setdefault("remus_mission", "auvsim.remus.missions:RemusMission")


def _hydro_us(plant, repeats: int) -> float:
    """µs per :meth:`HydroApplier.apply` (hydro forces + implicit added mass) at the plant's current state."""
    ap = plant.applier
    fins = tuple(float(f) for f in plant.fins)
    t0 = time.perf_counter()
    for _ in range(repeats):
        ap.apply(fins)
    return (time.perf_counter() - t0) / repeats * 1e6


def _physics_us(plant, repeats: int) -> float:
    """µs per full physics step (rate limiter, mj_step1, hydro + added mass, mj_step2), fins held."""
    cmd = tuple(float(f) for f in plant.fins)
    t0 = time.perf_counter()
    for _ in range(repeats):
        plant.physics_step(cmd)
    return (time.perf_counter() - t0) / repeats * 1e6


def _vehicle_case(name: str, repeats: int, micro_repeats: int) -> dict:
    from auvsim.build import build
    from auvsim.runner import run
    from auvsim.scenario import load_scenario

    cfg = load_scenario(name)
    sim = cfg["simulation"]
    walls, ctrls, builds = [], [], []
    traj = spec = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        spec = build(cfg)
        builds.append(time.perf_counter() - t0)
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
    plant = spec.plant
    sim_s = float(traj.t[-1])
    physics_steps = round(sim_s / plant.physics_dt)
    wall = float(np.median(walls))
    ctrl = float(np.median(ctrls))
    # micro-benchmarks at the end-of-mission state (10 m, trim fins), on a copy of the state
    saved = plant._save()
    try:
        hydro = _hydro_us(plant, micro_repeats)
        phys = _physics_us(plant, micro_repeats)
    finally:
        plant._restore(saved)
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


def bench_extra_loops(repeats: int = 3, micro_repeats: int = 20000) -> dict:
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
    _ensure_mission_plant()
    return {"vehicle": [_vehicle_case(name, repeats, micro_repeats) for name in VEHICLE_SCENARIOS]}
