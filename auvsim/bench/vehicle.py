"""Speed of the bare MuJoCo REMUS (the ``vehicle_bare`` row of ``auvsim bench loop``).

The plant's step loop, one hydrodynamics-plus-added-mass evaluation (:meth:`HydroApplier.apply`) and, as the
baseline of the same run, bare ``mj_step1`` + ``mj_step2`` steps of the same model.
"""

from __future__ import annotations

import mujoco
import numpy as np

from auvsim.bench.timing import per_call_us, stopwatch
from auvsim.remus.vehicle import RemusVehicle

__all__ = ["bench_vehicle"]


def bench_vehicle(
    physics_dt: float = 0.01, sim_seconds: float = 20.0, control_dt: float = 0.1, repeats: int = 20000
) -> dict[str, float]:
    """Speed of the bare vehicle (for ``auvsim bench``).

    Parameters
    ----------
    physics_dt : float
        MuJoCo step, s.
    sim_seconds : float
        Simulated time of the step loop, s.
    control_dt : float
        Control step of the loop, s (a multiple of ``physics_dt``).
    repeats : int
        Calls of the two micro-benchmarks.

    Returns
    -------
    dict
        ``physics_dt`` (s); ``real_time_factor`` of :meth:`RemusVehicle.step` (fins (0.05, 0.02) rad, steps of
        ``control_dt``), ``us_per_physics_step`` of that loop, ``us_hydro_added_mass`` (one
        :meth:`HydroApplier.apply`: hydro forces plus the implicit added mass) and ``us_mujoco_step`` (bare
        mj_step1 + mj_step2, the baseline), µs.
    """
    veh = RemusVehicle(physics_dt=physics_dt, control_dt=control_dt)
    n = round(sim_seconds / control_dt)
    u = np.array([0.05, 0.02])
    with stopwatch() as sw:
        for _ in range(n):
            veh.step(u, control_dt)
    wall = sw.seconds
    m, d, ap = veh.mj_model, veh.mj_data, veh.applier
    us_apply = per_call_us(ap.apply, repeats, (0.05, 0.02))
    veh.reset()
    d.qfrc_applied[:] = 0.0  # bare MuJoCo: the free body coasts
    step1, step2 = mujoco.mj_step1, mujoco.mj_step2
    with stopwatch() as sw:
        for _ in range(repeats):
            step1(m, d)
            step2(m, d)
    us_mj = sw.seconds / repeats * 1e6
    return {
        "physics_dt": physics_dt,
        "real_time_factor": sim_seconds / wall,
        "us_per_physics_step": wall / (sim_seconds / physics_dt) * 1e6,
        "us_hydro_added_mass": us_apply,
        "us_mujoco_step": us_mj,
    }
