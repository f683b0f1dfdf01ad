"""Shipped scenarios: validation, closed-loop stability, zero offset, limits held; bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvsim.build import build, run_config
from auvsim.cli import main
from auvsim.errors import ScenarioError
from auvsim.scenario import list_scenarios, load_scenario

CH2_ALL = [n for n in list_scenarios() if n.startswith(("extruder_cmpc", "copolymer_cmpc"))]
#: copolymer cases b/c/d are the a-runs shown through another panel of the thesis: checked equal, run once
CH2 = [n for n in CH2_ALL if not (n.startswith("copolymer") and n[-1] in "bcd")]
#: constrained runs are checked over their first 40 s (limits are active from the start)
CONSTRAINED_CHECK_S = 40.0
#: steady-state error allowed at the end of an unconstrained run, relative to the set-point step
OFFSET_TOL = 5e-3
#: limits hold to QP tolerance (daqp's primal feasibility ~1e-9; slack for accumulation in u)
LIMIT_TOL = 1e-7


@pytest.mark.parametrize("name", list_scenarios())
def test_every_shipped_scenario_validates(name):
    cfg = load_scenario(name)
    assert cfg["name"] == name
    assert "_" in name and name.split("_")[1] in {
        "cmpc",
        "impc",
        "nmpcfl",
        "nmpctaylor",
        "linear",
        "diveturn",
        "python",
    }


@pytest.mark.parametrize("name", [n for n in CH2_ALL if n not in CH2])
def test_panel_variants_are_the_same_runs(name):
    def strip(c):
        return {k: v for k, v in c.items() if k not in ("name", "source", "description", "sweep")}

    assert strip(load_scenario(name)) == strip(load_scenario(name[:-1] + "a"))


@pytest.mark.parametrize("name", CH2)
def test_chapter2_closed_loops(name):
    cfg = load_scenario(name, ["qp.method=daqp"])
    if cfg.get("constraints"):
        cfg["simulation"]["duration"] = min(cfg["simulation"]["duration"], CONSTRAINED_CHECK_S)
    spec = build(cfg)
    assert spec.design.is_stable()
    traj = run_config(cfg)
    m = traj.metrics()
    assert np.all(np.isfinite(traj.y))
    constrained = bool(cfg.get("constraints"))
    if constrained:
        for key, v in m["constraints"].items():
            assert v <= LIMIT_TOL * max(1.0, max(abs(x) for x in traj.limits[key] if x is not None)), (key, v)
    else:
        for o in m["outputs"]:
            assert abs(o["final_error"]) < OFFSET_TOL, o


def test_disturbance_rejected_after_pulse():
    traj = run_config(load_scenario("extruder_cmpc_case4"))
    during = (traj.t > 100) & (traj.t < 150)
    assert np.max(np.abs(traj.r - traj.y)[:, during]) > 1e-3  # the pulse is felt
    assert np.max(np.abs(traj.r[:, -1] - traj.y[:, -1])) < OFFSET_TOL  # and rejected


def test_larger_p_rejects_disturbance_better():
    def peak(p):
        tr = run_config(load_scenario("extruder_cmpc_case4", [f'controller.p="{p}"']))
        sel = (tr.t > 100) & (tr.t < 250)
        return np.max(np.abs(tr.r - tr.y)[:, sel])

    assert peak("1/15") < peak("1/50")


def test_unknown_key_and_bad_values(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[plant]\nname = "extruder"\n[controller]\np = 0.1\nN = 3\nTp = 100\nfoo = 1\n'
        "[simulation]\nduration = 1\ndt = 0.1\nr = [1, 1]\n"
    )
    with pytest.raises(ScenarioError, match=r"bad.toml.*controller.foo.*valid keys"):
        load_scenario(str(bad))
    bad.write_text(
        '[plant]\nname = "extruder"\n[controller]\np = "fast"\nN = 3\nTp = 100\n'
        "[simulation]\nduration = 1\ndt = 0.1\nr = [1, 1]\n"
    )
    with pytest.raises(ScenarioError, match=r"controller.p.*expected a number.*'fast'"):
        load_scenario(str(bad))
    with pytest.raises(ScenarioError, match="unknown key 'pp' in \\[controller\\]"):
        load_scenario("extruder_cmpc_case1", ["controller.pp=1"])
    with pytest.raises(ScenarioError, match="unknown scenario"):
        load_scenario("no_such_scenario")
    bad.write_text("[plant\nname=")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(str(bad))
    cfg = load_scenario("extruder_cmpc_case1", ["simulation.r=[1, 1, 1]"])
    with pytest.raises(ScenarioError, match="needs 2 values"):
        build(cfg)
    # caught when the scenario is loaded now, before anything is built
    with pytest.raises(
        ScenarioError, match=r"extruder_cmpc_case1.toml: \[controller.p\] expected a finite number > 0, got -1"
    ):
        load_scenario("extruder_cmpc_case1", ["controller.p=-1"])


def test_fraction_and_degree_values():
    cfg = load_scenario("extruder_cmpc_case1", ['controller.p="1/15"', 'constraints.u_max="15 deg"'])
    assert cfg["controller"]["p"] == pytest.approx(1 / 15)
    assert cfg["constraints"]["u_max"] == pytest.approx(np.radians(15))


def test_cli_run_json(capsys):
    rc = main(["run", "extruder_cmpc_case2", "--json", "--set", "simulation.duration=50"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "extruder_cmpc_case2"
    assert {"rise_time", "settling_time", "overshoot", "iae", "final_error"} <= set(out["outputs"][0])
    assert "constraints" in out and "qp" in out


def test_cli_design_and_errors(capsys):
    assert main(["design", "extruder_cmpc_case6", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["stable"] and d["constraints"]["rows"] == 8
    assert main(["run", "extruder_cmpc_case1", "--set", "controller.nope=1"]) == 2
    assert "unknown key" in capsys.readouterr().err


def test_trajectory_roundtrip(tmp_path):
    tr = run_config(load_scenario("extruder_cmpc_case6", ["simulation.duration=20"]))
    p = tr.save(tmp_path / "t.npz")
    from auvsim.trajectory import Trajectory

    back = Trajectory.load(p)
    assert np.array_equal(back.y, tr.y) and back.qp_status == tr.qp_status
    assert back.metrics() == tr.metrics()


def test_tank_setpoint_outside_range_is_rejected():
    cfg = load_scenario("tanks_impc_case1", ["simulation.r=[120, 40]"])
    with pytest.raises(ScenarioError, match=r"must lie in \[0, 100\]"):
        build(cfg)


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_scenarios_round_trip_through_toml(name, tmp_path):
    from auvsim.scenario import dump_scenario

    cfg = load_scenario(name)
    path = tmp_path / f"{name}.toml"
    path.write_text(dump_scenario(cfg))
    back = load_scenario(str(path))

    def strip(c):
        return {k: v for k, v in c.items() if k not in ("name", "source")}

    assert strip(back) == strip(cfg)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    p=st.floats(1e-3, 10.0),
    N=st.integers(1, 9),
    Tp=st.floats(1.0, 500.0),
    r=st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2),
    desc=st.text(max_size=30),
    policy=st.sampled_from(["hold", "soft", "raise"]),
)
def test_scenario_round_trip_property(tmp_path, p, N, Tp, r, desc, policy):
    """Any valid set of values survives dump → load unchanged (numbers, strings, lists, booleans)."""
    from auvsim.scenario import dump_scenario, validate

    raw = {
        "description": desc,
        "plant": {"name": "extruder"},
        "controller": {"type": "cmpc", "p": p, "N": N, "Tp": Tp, "R": [0.1, 0.2]},
        "constraints": {"u_max": [1.0, 2.0], "policy": policy, "shrink_relative": True},
        "simulation": {
            "duration": 10.0,
            "dt": 0.1,
            "r": r,
            "disturbances": [{"kind": "input", "magnitude": 0.5, "start": 1.0, "stop": 2.0}],
        },
    }
    cfg = validate(raw)
    path = tmp_path / "rt.toml"
    path.write_text(dump_scenario(cfg))
    back = load_scenario(str(path))
    assert {k: v for k, v in back.items() if k not in ("name", "source")} == cfg


def test_diverging_vehicle_saves_partial_trajectory(tmp_path):
    """A plant's own divergence error (REMUS speed bound) reaches the user with time, quantity and the run so far."""
    from auvsim.errors import SimulationError

    cfg = load_scenario("remus_impc_dive10", ["simulation.duration=20"])
    spec = build(cfg)
    spec.plant.speed_bound = 1.0  # trim speed is ≈ 1.48 m/s: the first step "diverges"
    from auvsim.runner import run

    with pytest.raises(SimulationError) as exc:
        run(
            spec.plant,
            spec.controller,
            duration=20.0,
            dt=cfg["simulation"]["dt"],
            setpoint=spec.setpoint,
            partial_dir=tmp_path,
        )
    err = exc.value
    assert err.quantity == "speed" and np.isfinite(err.time)
    assert err.trajectory is not None and err.partial_path is not None
    # no scenario name in meta: the runner's partial is run.partial.npz (never a complete <name>.npz)
    assert (tmp_path / "run.partial.npz").exists() and err.partial_path == str(tmp_path / "run.partial.npz")


@pytest.mark.parametrize("name", ["extruder_cmpc_case6", "tanks_impc_case8"])
def test_a_cached_design_gives_the_same_run_as_a_fresh_one(name):
    """Runs that differ only in simulation keys reuse the design and observer gain (build._DESIGN_CACHE):
    the trajectory is the one a fresh design gives, bit for bit, and a changed tuning is not served stale."""
    import auvsim.build as b

    over = ["simulation.duration=20", "simulation.noise_std=0.001"]
    b._DESIGN_CACHE.clear()
    fresh = run_config(load_scenario(name, over))
    assert len(b._DESIGN_CACHE) == 1
    cached = run_config(load_scenario(name, over))
    for a in ("y", "u", "udot", "xhat", "qp_iterations", "qp_active"):
        np.testing.assert_array_equal(getattr(cached, a), getattr(fresh, a))
    other = run_config(load_scenario(name, [*over, "controller.Tp=60"]))
    assert len(b._DESIGN_CACHE) == 2 and not np.array_equal(other.y, fresh.y)
