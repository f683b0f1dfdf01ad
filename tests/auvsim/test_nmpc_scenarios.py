"""The chapter 5 NMPC scenarios (``nmpcfl``, ``nmpctaylor``) through the scenario system.

Every shipped NMPC scenario runs through :func:`auvsim.build.run_config` without NaN (each
once per session, cached); the linear-QP constraint (5.10) lets u exceed its limits where
the nonlinear constraints (5.11)–(5.12) keep it inside; the CSTR output limits hold; the
ball and beam as printed reports its singular β; the factories reject bad options.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from auvsim.bench.nmpc import bench_nmpc
from auvsim.build import build, run_config
from auvsim.cli import main
from auvsim.errors import ScenarioError
from auvsim.scenario import list_scenarios, load_scenario
from auvsim.trajectory import Trajectory
from controllers.base import Measurement
from controllers.nmpc.feedback_linearization import FeedbackLinearizationNMPC
from controllers.nmpc.taylor import TaylorNMPC

#: the scenario-name contracts of the NMPC issue
NAMES = [
    "mimo515_nmpcfl_unconstrained",
    "mimo515_nmpcfl_constrained",
    "mimo515_nmpcfl_constrainednonlinear",
    "mimo515_nmpcfl_constrainedshor",
    "mimo515_nmpcfl_inputdist",
    "mimo515_nmpcfl_outputdist",
    "mimo517_nmpcfl_constrained",
    "ballbeamthesis_nmpcfl_constrained",
    "ballbeam_nmpcfl_constrained",
    "cstr_nmpctaylor_inputlimits",
    "cstr_nmpctaylor_outputlimits",
    "remusdiveturn_nmpcfl_case1",
]
#: final set-point error allowed where the scenario tracks (r reachable)
TRACK = {
    "mimo515_nmpcfl_unconstrained": 0.01,
    "mimo515_nmpcfl_constrained": 0.1,
    "mimo515_nmpcfl_constrainednonlinear": 0.1,
    "mimo515_nmpcfl_constrainedshor": 0.1,
    "mimo515_nmpcfl_inputdist": 0.05,
    "mimo515_nmpcfl_outputdist": 0.01,
    "mimo517_nmpcfl_constrained": 0.02,
    "ballbeam_nmpcfl_constrained": 0.01,
    "cstr_nmpctaylor_inputlimits": 0.01,
    "remusdiveturn_nmpcfl_case1": 0.05,
}
#: output limits hold to the QP's feasibility tolerance plus the Taylor truncation error
Y_TOL = 1e-6


@functools.cache
def _run(name: str) -> Trajectory:
    return run_config(load_scenario(name))


def _peak(traj: Trajectory) -> float:
    v = traj.violations()
    return max(v.get("u_min", 0.0), v.get("u_max", 0.0))


def test_names_follow_the_contract_and_are_shipped():
    shipped = set(list_scenarios())
    for name in NAMES:
        assert name in shipped, name
        plant, ctype, case = name.split("_")  # the plant part has no underscore of its own
        assert ctype in {"nmpcfl", "nmpctaylor"} and plant and case
        cfg = load_scenario(name)
        assert cfg["controller"]["type"] == ctype
        assert len(cfg["description"]) > 80


@pytest.mark.parametrize("name", NAMES)
def test_scenario_runs_without_nan(name):
    tr = _run(name)
    assert tr.n_samples == round(tr.meta["duration"] / tr.meta["dt"]) + 1
    assert "stopped" not in tr.meta
    for arr in (tr.y, tr.u, tr.x):
        assert np.all(np.isfinite(arr)), name
    m = tr.metrics()
    json.dumps(m)  # the --json body is serialisable
    if name in TRACK:
        err = np.abs(tr.r[:, -1] - tr.y[:, -1]).max()
        assert err < TRACK[name], (name, err)


def _law_excess(traj: Trajectory) -> float:
    """Largest excess of the control law's own u (``Trajectory.command``: u_cmd where the controller saturated
    it, else u) over [constraints] u_min/u_max, computed here from the limits (not from violations())."""
    cmd = traj.command
    worst = 0.0
    for key, sign in (("u_min", -1.0), ("u_max", 1.0)):
        lim = np.array([np.nan if v is None else v for v in traj.limits.get(key) or []], dtype=float)
        for i, v in enumerate(lim):
            if np.isfinite(v):
                worst = max(worst, float(np.max(sign * (cmd[i] - v))))
    return worst


@pytest.mark.parametrize("variant", ["mimo515_nmpcfl_constrainednonlinear", "mimo515_nmpcfl_constrainedshor"])
def test_linear_qp_lets_the_law_exceed_limits_where_nonlinear_constraints_hold(variant):
    # the thesis's linear QP (5.10) constrains u at the solve instant only: between solves the law's u leaves
    # the limits (clipped before it reaches the plant); the nonlinear constraints (5.11)-(5.12) keep it inside
    lin, nl = _run("mimo515_nmpcfl_constrained"), _run(variant)
    p_lin, p_nl = _law_excess(lin), _law_excess(nl)
    assert p_lin > 0.05, p_lin
    assert p_nl < 0.002 and p_nl < p_lin / 10, (p_lin, p_nl)
    for tr in (lin, nl):
        assert _peak(tr) == 0.0  # applied: never outside
        # where the controller clipped, the trajectory says so: the law's u is kept as u_cmd
        assert tr.metrics()["input_applied"]["max_difference"] == pytest.approx(_law_excess(tr), abs=1e-15)


def _constrained_nmpc_scenarios() -> list:
    """Every shipped scenario with an NMPC controller and [constraints] u_min or u_max (found, not listed);
    those outside NAMES (the MuJoCo vehicle runs, 150 s and more of physics) in the slow set."""
    out = []
    for name in list_scenarios():
        cfg = load_scenario(name)
        lim = cfg.get("constraints") or {}
        if cfg["controller"]["type"] in {"nmpcfl", "nmpctaylor"} and (
            lim.get("u_min") is not None or lim.get("u_max") is not None
        ):
            out.append(name if name in NAMES else pytest.param(name, marks=pytest.mark.slow))
    return out


@pytest.mark.parametrize("name", _constrained_nmpc_scenarios())
def test_the_applied_input_never_leaves_its_limits(name):
    """What the plant received (Trajectory.u) is inside [u_min, u_max] at every sample, exactly (the controller
    saturates its law), whatever the constraint method; checked against the scenario's own limits."""
    tr = _run(name)
    cfg = load_scenario(name)
    for key, inside in (("u_min", np.greater_equal), ("u_max", np.less_equal)):
        lim = cfg["constraints"].get(key)
        if lim is None:
            continue
        lim = np.array([np.nan if v is None else v for v in np.atleast_1d(lim)], float)
        lim = np.broadcast_to(lim, (tr.u.shape[0],))
        for i, v in enumerate(lim):
            if np.isfinite(v):
                assert np.all(inside(tr.u[i], v)), (name, key, i, float(tr.u[i].min()), float(tr.u[i].max()))


def test_cstr_output_limits_hold_and_bind():
    lim, free = _run("cstr_nmpctaylor_outputlimits"), _run("cstr_nmpctaylor_inputlimits")
    assert lim.y.max() <= 1.0 + Y_TOL, lim.y.max()
    assert lim.violations()["y_max"] <= Y_TOL
    np.testing.assert_allclose(lim.y[:, -1], [1.0, 1.0], atol=1e-2)  # pushed onto the limits
    assert free.y.max() > 1.1  # without them y goes past 1
    for tr in (lim, free):
        assert tr.violations()["u_min"] <= 1e-9 and tr.violations()["u_max"] <= 1e-9


def test_ballbeam_thesis_reports_singular_beta_without_nan():
    tr = _run("ballbeamthesis_nmpcfl_constrained")
    assert tr.qp_status.count("singular_beta") > 0.9 * tr.n_samples
    assert np.all(np.isfinite(tr.u)) and np.all((tr.u >= -3) & (tr.u <= 5))
    np.testing.assert_array_equal(tr.u, 0.0)  # policy "hold" keeps u0
    spec = build(load_scenario("ballbeamthesis_nmpcfl_constrained"))
    c = spec.controller
    assert spec.state_feedback and c.policy == "hold"
    c.reset(np.zeros(1), np.zeros(1))
    mv = c.step(Measurement(1.0, np.zeros(1), np.zeros(1), np.zeros(4)), np.array([0.5]))
    rep = mv.info["singular"]
    assert mv.status == "singular_beta" and rep.outputs == [0] and rep.states["x3"] == 0.0
    assert rep.states["theta"] == pytest.approx(np.sin(1.0))  # the plant's θ(t) reached the controller
    assert len(c.events) == 1


def test_factories_build_the_designs_with_the_scenario_values():
    spec = build(load_scenario("mimo515_nmpcfl_constrainednonlinear"))
    c = spec.controller
    assert isinstance(c, FeedbackLinearizationNMPC) and spec.state_feedback
    assert c.constraint_method == "nonlinear_slsqp" and c.solve_every == 10 and c.dt == 1e-3
    np.testing.assert_array_equal(c.u_min, [-7, -8])
    np.testing.assert_array_equal(c.u_max, [50, 10])
    assert c.lin.relative_degrees == (2, 1)
    spec = build(load_scenario("ballbeam_nmpcfl_constrained"))
    assert spec.controller.lin.relative_degrees == (4,)  # HSK's approximate design model
    spec = build(load_scenario("cstr_nmpctaylor_outputlimits"))
    t = spec.controller
    assert isinstance(t, TaylorNMPC) and spec.state_feedback
    assert (t.order, t.Np, t.tau, t.dt) == (6, 6, 0.02, 0.02)
    np.testing.assert_array_equal(t.y_max, [1, 1])
    np.testing.assert_array_equal(t.u_max, [0.2, 5])
    spec = build(load_scenario("remusdiveturn_nmpcfl_case1"))
    assert spec.controller.lin.relative_degrees == (3, 3)


@pytest.mark.parametrize(
    ("name", "override", "match"),
    [
        (
            "mimo515_nmpcfl_constrained",
            "controller.options.foo=1",
            r"\[controller\.options\.foo\] unknown option 'foo'.*valid options: constraint_method",
        ),
        (
            "cstr_nmpctaylor_outputlimits",
            "controller.options.solve_every=2",
            r"\[controller\.options\.solve_every\] unknown option.*valid options: order.*Np.*tau",
        ),
        (
            "mimo515_nmpcfl_constrained",
            'controller.options.constraint_method="qp"',
            r"\[controller\.options\.constraint_method\] expected one of 'linear_qp'",
        ),
        (
            "mimo515_nmpcfl_constrained",
            "controller.options.solve_every=0",
            r"\[controller\.options\.solve_every\] expected an integer ≥ 1",
        ),
        (
            "mimo515_nmpcfl_constrained",
            "controller.options.solve_every=2.5",
            r"\[controller\.options\.solve_every\] expected an integer",
        ),
        (
            "mimo515_nmpcfl_constrained",
            'controller.options.policy="ignore"',
            r"\[controller\.options\.policy\] expected one of 'hold', 'saturate', 'raise'",
        ),
        # the applied input is always saturated now: the old switch is refused, not silently ignored
        ("mimo515_nmpcfl_constrained", "controller.options.clip=true", r"options\.clip\] unknown option 'clip'"),
        (
            "mimo515_nmpcfl_constrained",
            'controller.options.design_model="approximate"',
            r"options\.design_model\] .*only its exact model",
        ),
        ("mimo515_nmpcfl_constrained", "controller.options.optimizer=3", r"options\.optimizer\] expected a table"),
        (
            "ballbeamthesis_nmpcfl_constrained",
            "controller.options.theta=[1, 2]",
            r"options\.theta\] the model has 1 θ symbol",
        ),
        ("cstr_nmpctaylor_outputlimits", "controller.options.order=0", r"options\.order\] expected an integer ≥ 1"),
        ("cstr_nmpctaylor_outputlimits", "controller.options.tau=-0.1", r"options\.tau\] expected a finite number >"),
        (
            "mimo515_nmpcfl_constrained",
            "constraints.y_max=[1, 1]",
            r"\[constraints\.y_max\] 'y_max' is not used by controller type 'nmpcfl'.*u_max, u_min",
        ),
        ("mimo515_nmpcfl_constrained", 'constraints.policy="hold"', r"controller\.options\.policy"),
        ("cstr_nmpctaylor_outputlimits", "controller.p=1", r"\[controller\.p\] 'p' is not used.*'nmpctaylor'"),
        ("mimo515_nmpcfl_constrained", 'controller.observer="kalman"', r"\[controller\.observer\] 'observer' is not"),
    ],
)
def test_bad_options_are_scenario_errors(name, override, match):
    # most are found when the scenario is loaded (the typed schema), the rest when the design is built
    with pytest.raises(ScenarioError, match=match) as exc:
        build(load_scenario(name, [override]))
    assert exc.value.source and exc.value.source.endswith(f"{name}.toml")


def test_missing_laguerre_tuning_is_a_scenario_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[plant]\nname = "mimo515"\n[controller]\ntype = "nmpcfl"\np = 5\nN = 3\n'
        "[simulation]\nduration = 0.01\ndt = 1e-3\nr = [1, 1]\n"
    )
    with pytest.raises(ScenarioError, match=r"bad\.toml.*\[controller\.Tp\] missing"):
        build(load_scenario(str(bad)))


def test_cli_run_json(capsys):
    assert main(["run", "mimo515_nmpcfl_constrained", "--json", "--set", "simulation.duration=0.1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "mimo515_nmpcfl_constrained"
    assert out["qp"]["solves"] == 11 and set(out["constraints"]) == {"u_min", "u_max"}


def test_bench_rows_agree_with_the_runs_they_time():
    names = ["mimo515_nmpcfl_constrained", "cstr_nmpctaylor_outputlimits"]
    rows = bench_nmpc(1, scenarios=names)
    assert [r["scenario"] for r in rows] == names
    for r in rows:
        tr = run_config(load_scenario(r["scenario"]))  # the same run, untimed
        assert r["samples"] == tr.n_samples and r["solves"] == int(tr.qp_solved.sum())
        assert r["max_violation"] == pytest.approx(max(tr.violations().values(), default=0.0), abs=1e-12)
        # one controller time, charged per step and per solve
        assert r["us_per_solve"] * r["solves"] == pytest.approx(r["us_per_step"] * r["samples"], rel=1e-9)
        assert r["us_per_step_runs"] == [r["us_per_step"]]
    assert rows[1]["ratio"] == pytest.approx(rows[1]["us_per_step"] / rows[0]["us_per_step"], rel=1e-9)


@pytest.mark.slow
def test_bench_nmpc_default_rows():
    rows = bench_nmpc(1)
    assert [r["variant"] for r in rows] == ["fl linear_qp", "fl nonlinear_slsqp", "fl nonlinear_shor", "taylor"]
    assert all(r["us_per_step"] > 0 and np.isfinite(r["us_per_step"]) for r in rows)
    # applied: inside for every FL variant (the Taylor row's is its output limit's 3e-14); the linear QP's law
    # leaves the limits between solves and is clipped
    assert all(r["max_violation"] == 0.0 for r in rows[:3]), rows
    assert rows[0]["max_clipped"] > 0.05 and rows[1]["max_clipped"] < 0.002


@pytest.mark.slow
def test_faster_pole_recovers_faster_from_the_input_disturbance():
    def late_error(p):
        tr = run_config(load_scenario("mimo515_nmpcfl_inputdist", [f"controller.p={p}"]))
        return float(np.abs(tr.r - tr.y)[:, tr.t >= 1.5].max())

    assert late_error(15) < late_error(6) / 5
