"""The batch runner (auvsim.batch) against single auvsim.runner runs, sample by sample."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.build import build, build_batch, run_spec, stack_specs
from auvsim.errors import AuvsimError, SimulationError
from auvsim.scenario import load_scenario

#: per-sample agreement of batch and single trajectories, relative to the array's scale: the same arithmetic
#: summed in another order (batched matmul vs mat-vec) and certified QP optima (KKT to 1e-9 relative) over a
#: stable closed loop
REL_TOL = 1e-9
ARRAYS = ("t", "y", "r", "u", "udot", "xhat", "x", "u_cmd")
#: the on-the-fly IAE is summed in time order, Trajectory.metrics() by numpy's pairwise sum
IAE_REL = 1e-10


def _single(spec):
    try:
        return run_spec(spec), None
    except SimulationError as exc:
        return exc.trajectory, exc


#: a per-sample entry that replaces the constant set-point by this schedule (an override cannot: r is given)
SCHEDULE = [{"t": 0.0, "r": [1.0, 1.0]}, {"t": 15.0, "r": [0.3, 1.7]}]


def _cfgs(name: str, per_sample: list[list[str]], common: list[str] = ()) -> list[dict]:
    out = []
    for o in per_sample:
        cfg = load_scenario(name, [*common, *(x for x in o if x != "SCHEDULE")])
        if "SCHEDULE" in o:
            cfg["simulation"] = {k: v for k, v in cfg["simulation"].items() if k != "r"}
            cfg["simulation"]["setpoint"] = SCHEDULE
        out.append(cfg)
    return out


def _specs(cfgs, x0s=None, tanks_linear=False):
    out = []
    for i, c in enumerate(cfgs):
        c = dict(c)
        if tanks_linear:
            c["plant"] = {"name": "tanks_linear", "design_level": 50.0}
        s = build(c)
        if x0s is not None:
            s.plant.x0 = np.asarray(x0s[i], dtype=float)
        out.append(s)
    return out


def _compare(single, batch_traj):
    assert batch_traj.n_samples == single.n_samples
    for a in ARRAYS:
        s, b = getattr(single, a), getattr(batch_traj, a)
        assert s.shape == b.shape, a
        assert np.max(np.abs(s - b), initial=0.0) <= REL_TOL * (1.0 + np.max(np.abs(s), initial=0.0)), a
    assert batch_traj.qp_status == single.qp_status
    assert np.array_equal(batch_traj.qp_solved, single.qp_solved)
    assert np.array_equal(batch_traj.qp_ok, single.qp_ok)
    assert batch_traj.meta.get("stopped") == single.meta.get("stopped")


def _run_both(cfgs, x0s=None, tanks_linear=False, **kw):
    singles = [_single(s) for s in _specs(cfgs, x0s, tanks_linear)]
    results = stack_specs(_specs(cfgs, x0s, tanks_linear), **kw).run()
    for (traj, exc), res in zip(singles, results, strict=True):
        _compare(traj, res.trajectory)
        if exc is None:
            assert res.status == "ok" and res.stop_reason is None
        else:
            assert res.status == "stopped"
            assert res.stop_reason == str(exc)
            assert res.stopped_at == pytest.approx(exc.time) and res.quantity == exc.quantity
    return results


PER_SAMPLE = [
    ["simulation.r=[1.0, 1.0]", "simulation.seed=0"],
    ["simulation.r=[0.5, 1.5]", "simulation.seed=7", "simulation.noise_std=0.01"],
    [
        "simulation.r=[1.2, 0.8]",
        "simulation.noise_std=[0.02, 0.005]",
        "simulation.seed=3",
        'simulation.disturbances=[{kind="output", magnitude=0.1, start=5.0}, '
        '{kind="input", magnitude=[0.001, -0.002], start=10.0, stop=20.0}]',
    ],
    ["SCHEDULE", "simulation.seed=5"],
]


def test_case2_unconstrained_matches_single_runs():
    cfgs = _cfgs("extruder_cmpc_case2", PER_SAMPLE, ["simulation.duration=40"])
    x0s = [np.zeros(9), 0.05 * np.ones(9), np.zeros(9), -0.02 * np.arange(9)]
    _run_both(cfgs, x0s)


@pytest.mark.parametrize("qp", ["batched", "per_sample"])
def test_case6_constrained_matches_single_runs(qp):
    cfgs = _cfgs("extruder_cmpc_case6", PER_SAMPLE, ["simulation.duration=40"])
    res = _run_both(cfgs, qp=qp)
    assert all(r.metrics["qp"]["qp_calls"] > 100 for r in res)  # the constraints are active


def test_tanks_impc_linear_constrained_and_reference_model():
    per = [
        ["simulation.r=[5.0, 4.0]"],
        ["simulation.r=[3.0, 6.0]", "simulation.noise_std=0.05", "simulation.seed=2"],
        ["simulation.reference_model.h1={omega=0.5}", "simulation.r=[4.0, 4.0]"],
    ]
    _run_both(_cfgs("tanks_impc_case8", per, ["simulation.duration=24"]), tanks_linear=True)
    _run_both(_cfgs("tanks_impc_case6", per, ["simulation.duration=24"]), tanks_linear=True)


def test_mixed_batch_divergence_keeps_the_others():
    per = [
        ["simulation.r=[1.0, 1.0]"],
        ['simulation.disturbances=[{kind="input", magnitude=[1e12, 0.0], start=2.0}]'],
        ["simulation.r=[0.5, 0.5]", "simulation.noise_std=0.01"],
    ]
    res = _run_both(_cfgs("extruder_cmpc_case2", per, ["simulation.duration=10"]))
    assert [r.status for r in res] == ["ok", "stopped", "ok"]
    assert "diverged" in res[1].stop_reason and res[1].trajectory.meta["stopped"] in res[1].stop_reason
    assert res[0].samples == res[2].samples == 101 and res[1].samples < 101


def test_mixed_batch_qp_raise_keeps_the_others():
    common = [
        'constraints.policy="raise"',
        "constraints.y_max=[0.5, 1000.0]",
        "constraints.output_instants=[0.1]",
        "simulation.duration=12",
    ]
    per = [
        ["simulation.r=[0.3, 1.0]"],
        ["simulation.r=[0.3, 1.0]", 'simulation.disturbances=[{kind="output", magnitude=[2.0, 0.0], start=5.0}]'],
        ["simulation.r=[0.2, 0.5]"],
    ]
    res = _run_both(_cfgs("extruder_cmpc_case6", per, common))
    assert [r.status for r in res] == ["ok", "stopped", "ok"]
    assert res[1].quantity == "QPFailure" and res[1].stopped_at == pytest.approx(5.0)


def test_metrics_on_the_fly():
    cfgs = _cfgs("extruder_cmpc_case6", PER_SAMPLE, ["simulation.duration=20"])
    kept = build_batch(cfgs).run()
    fly = build_batch(cfgs).run(keep_trajectories=False)
    for a, b in zip(kept, fly, strict=True):
        assert b.trajectory is None and b.samples == a.samples
        full = a.trajectory.metrics()
        for mo, mf in zip(full["outputs"], b.metrics["outputs"], strict=True):
            assert mf["iae"] == pytest.approx(mo["iae"], rel=IAE_REL)
            assert mf["final_error"] == mo["final_error"]
            e = a.trajectory.r - a.trajectory.y
            i = full["outputs"].index(mo)
            assert mf["ise"] == pytest.approx(float(np.sum(e[i, :-1] ** 2 * np.diff(a.trajectory.t))), rel=IAE_REL)
        assert b.metrics["constraints"] == full["constraints"]
        for key in ("solves", "qp_calls", "failures", "held", "softened", "mean_iterations"):
            assert b.metrics["qp"][key] == full["qp"][key], key


def test_not_batchable_is_named():
    a = load_scenario("extruder_cmpc_case2")
    b = load_scenario("extruder_cmpc_case2", ["simulation.dt=0.2"])
    with pytest.raises(AuvsimError, match=r"simulation\.dt"):
        build_batch([a, b])
    with pytest.raises(AuvsimError, match="rows"):
        build_batch([load_scenario("extruder_cmpc_case2"), load_scenario("extruder_cmpc_case6")])
    lin = load_scenario("tanks_impc_case1")
    lin["plant"] = {"name": "tanks_linear", "design_level": 50.0}
    cm = load_scenario("tanks_cmpc_baseline")
    cm["plant"] = dict(lin["plant"])
    with pytest.raises(AuvsimError, match="controller class"):
        build_batch([lin, cm])
    with pytest.raises(AuvsimError, match="neither a linear plant nor a REMUS vehicle"):
        build_batch([load_scenario("tanks_impc_case1")])
    s = build(a)
    with pytest.raises(AuvsimError, match="same plant object"):
        stack_specs([s, s])


@pytest.mark.slow
def test_ten_thousand_samples_fit_in_two_gigabytes():
    import tracemalloc

    B = 10_000
    base = load_scenario("extruder_cmpc_case6", ["simulation.duration=2"])
    tracemalloc.start()
    cfgs = []
    for i in range(B):
        c = dict(base)
        c["simulation"] = {**base["simulation"], "r": [1.0 + 1e-4 * i, 1.0]}
        cfgs.append(c)
    res = build_batch(cfgs).run(keep_trajectories=False)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(res) == B and all(r.status == "ok" for r in res)
    assert peak < 2 * 1024**3, f"peak {peak / 1024**2:.0f} MiB"


@pytest.mark.parametrize("module", ["auvsim.batch", "auvsim.batch.runner"])
@pytest.mark.parametrize("name", ["build_batch", "stack_specs", "BatchSpec"])
def test_moved_names_still_import_with_a_deprecation(module: str, name: str) -> None:
    import importlib

    import auvsim.build

    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=f"from auvsim.build import {name}"):
        obj = getattr(mod, name)
    assert obj is getattr(auvsim.build, name)
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018
