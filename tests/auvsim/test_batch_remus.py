"""REMUS missions on the batch path: B vehicles of one MuJoCo model and their IMPC loops against B single runs.

The reference is :func:`auvsim.build.run_config` of each scenario (the single runner on a RemusMission): the batch
of the same scenarios (:func:`auvsim.build.build_batch`) must give every sample's trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.batch.mission import BatchMissionPlant
from auvsim.bench.batch_vehicle import _resident_mb
from auvsim.build import build_batch, run_config
from auvsim.errors import SimulationError
from auvsim.scenario import load_scenario

#: per sample, batch against single: the issue's bound for a 60 s mission. Measured: ≤ 1e-8 (the observer
#: estimate; outputs and inputs ≤ 1e-10) — the vectorised hydrodynamics sum in another order (1e-15 per step)
#: and the batched QP certifies to 1e-9 relative, which the closed loop carries but does not amplify
MISSION_TOL = 1e-6
FIELDS = ("y", "r", "u", "udot", "x", "xhat")

CASES = [
    ["simulation.duration=60"],
    ["simulation.duration=60", "plant.hydro_scale={crossflow_drag=1.1, buoyancy_offset=-1.0}"],
    ["simulation.duration=60", "simulation.noise_std=[0.01, 0.001, 0.001]", "simulation.seed=3"],
    ["simulation.duration=60", "environment.current=[0.1, 0.2, 0.0]", "simulation.setpoint=[{t=0, r=[6.0, 0.0, 0.1]}]"],
]


def test_dive_missions_equal_single_runs() -> None:
    cfgs = [load_scenario("remus_impc_dive10", o) for o in CASES]
    spec = build_batch(cfgs)
    assert isinstance(spec.plant, BatchMissionPlant)
    results = spec.run()
    for cfg, res in zip(cfgs, results, strict=True):
        single = run_config(cfg)
        assert res.status == "ok" and res.trajectory is not None
        b = res.trajectory
        assert b.n_samples == single.n_samples
        for f in FIELDS:
            a, s = getattr(b, f), getattr(single, f)
            assert a.shape == s.shape, f
            assert np.max(np.abs(a - s)) <= MISSION_TOL * (1.0 + np.max(np.abs(s))), f
        assert b.names["model_states"] == single.names["model_states"]
        assert list(b.qp_solved) == list(single.qp_solved)
        for mb, ms in zip(b.metrics()["outputs"], single.metrics()["outputs"], strict=True):
            assert mb["iae"] == pytest.approx(ms["iae"], rel=MISSION_TOL)


def test_a_vehicle_that_diverges_stops_alone_with_the_single_runs_reason() -> None:
    ok = ["simulation.duration=10"]
    spin = ["simulation.duration=10", "plant.x0=[0,0,0,0,0,0,1.5,0,0,0,0,19.0]"]  # |ω| past 20 rad/s in 0.01 s
    cfgs = [load_scenario("remus_impc_dive10", o) for o in (ok, spin, ok)]
    results = build_batch(cfgs).run()
    with pytest.raises(SimulationError) as info:
        run_config(cfgs[1])
    err = info.value
    stopped = results[1]
    assert stopped.status == "stopped"
    assert stopped.stop_reason == str(err)
    assert stopped.stopped_at == pytest.approx(err.time) and stopped.quantity == err.quantity == "angular_rate"
    assert stopped.samples == err.trajectory.n_samples == 0 and stopped.metrics is None
    single = run_config(cfgs[0])
    for i in (0, 2):
        assert results[i].status == "ok"
        assert np.max(np.abs(results[i].trajectory.y - single.y)) <= MISSION_TOL


def test_metrics_on_the_fly_for_missions() -> None:
    cfgs = [load_scenario("remus_impc_dive10", [*o, "simulation.duration=20"]) for o in CASES[:2]]
    kept = build_batch(cfgs).run()
    light = build_batch(cfgs).run(keep_trajectories=False)
    for a, b in zip(kept, light, strict=True):
        assert b.trajectory is None
        for ma, mb in zip(a.metrics["outputs"], b.metrics["outputs"], strict=True):
            assert mb["iae"] == pytest.approx(ma["iae"], rel=1e-9)
            assert mb["final_error"] == pytest.approx(ma["final_error"], rel=1e-12, abs=1e-15)


@pytest.mark.slow
def test_a_thousand_vehicle_batch_fits_in_two_gigabytes() -> None:
    # resident memory (MuJoCo's C allocations included, which tracemalloc does not see) of building 1,000 mission
    # scenarios, batching them and running their closed loops with trajectories; measured ≈ 1.1 GiB, almost all
    # of it the 1,000 single plants and controllers the batch is built from (≈ 1.1 MB each: a MjData per
    # vehicle), the batch itself ≈ 0.1 GiB
    before = _resident_mb()
    cfgs = [
        load_scenario(
            "remus_impc_dive10",
            ["simulation.duration=5", f"simulation.setpoint=[{{t=0, r=[{5 + 0.005 * i}, 0.0, 0.0]}}]"],
        )
        for i in range(1000)
    ]
    results = build_batch(cfgs).run()
    grown = _resident_mb() - before
    assert all(r.status == "ok" for r in results)
    assert grown < 2048, f"{grown:.0f} MiB"
