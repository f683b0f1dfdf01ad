"""Chapter 3 in closed loop: every converging method gives the same loop; failure policies."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.build import run_config
from auvsim.errors import SimulationError
from auvsim.scenario import load_scenario
from controllers.qp import available_methods

#: outputs of loops whose every QP was solved to ≤1e-6 KKT agree to this (relative to the output size 1)
SAME_LOOP_TOL = 1e-6
METHODS = [m for m in available_methods() if m not in ("osqp",)]  # osqp: first-order, 1e-9 needs 1e5 iterations
SHORT = ["simulation.duration=40", "qp.shortcut=false"]


def _loop(name, method):
    return run_config(load_scenario(name, [*SHORT, f"qp.method={method}"]))


@pytest.mark.parametrize("case", ["extruder_cmpc_qpcase1", "extruder_cmpc_qpcase3", "extrudersiso_cmpc_qpcase1"])
def test_every_converging_method_gives_the_same_loop(case):
    ref = _loop(case, "daqp")
    assert ref.metrics()["qp"]["failures"] == 0
    compared = 0
    for m in METHODS:
        tr = _loop(case, m)
        if tr.metrics()["qp"]["failures"]:
            continue  # a method that did not converge at some sample is reported, not compared
        compared += 1
        assert np.max(np.abs(tr.y - ref.y)) < SAME_LOOP_TOL, m
        assert np.max(np.abs(tr.u - ref.u)) < SAME_LOOP_TOL * max(1.0, np.max(np.abs(ref.u))), m
    assert compared >= 4


def test_in_house_methods_converge_on_case1_mimo():
    for m in ("active_set", "pdip"):
        assert _loop("extruder_cmpc_qpcase1", m).metrics()["qp"]["failures"] == 0, m


def _infeasible_cfg(policy):
    # amplitude limits that exclude the current input: every QP is infeasible
    return load_scenario(
        "extruder_cmpc_qpcase1",
        [
            "simulation.duration=5",
            "qp.shortcut=false",
            "constraints.u_min=[0.5, 0.5]",
            "constraints.u_max=[0.6, 0.6]",
            f'constraints.policy="{policy}"',
        ],
    )


def test_policy_hold_never_feeds_nan():
    tr = run_config(_infeasible_cfg("hold"))
    assert np.all(np.isfinite(tr.u))
    assert tr.metrics()["qp"]["held"] == tr.n_samples
    assert np.allclose(tr.u, 0.0)  # nothing feasible was ever found: u stays put


def test_policy_soft_moves_towards_the_limits():
    tr = run_config(_infeasible_cfg("soft"))
    assert np.all(np.isfinite(tr.u))
    assert tr.metrics()["qp"]["softened"] == tr.n_samples
    assert np.all(tr.u[:, -1] > 0.0)  # pushed towards u_min = 0.5 at the rate limits


def test_policy_raise_stops_with_partial_trajectory():
    with pytest.raises(SimulationError, match="QP infeasible") as exc:
        run_config(_infeasible_cfg("raise"))
    assert exc.value.trajectory is not None and exc.value.trajectory.n_samples == 0


def test_unconstrained_shortcut_changes_nothing():
    a = run_config(load_scenario("extruder_cmpc_qpcase1", ["simulation.duration=60"]))
    b = run_config(load_scenario("extruder_cmpc_qpcase1", ["simulation.duration=60", "qp.shortcut=false"]))
    assert np.max(np.abs(a.y - b.y)) < SAME_LOOP_TOL


def _impc_case8(monkeypatch, shortcut: bool):
    """tanks_impc_case8 with IMPCController(shortcut=...) forced, counting the QPs actually solved (through
    the controller's QPSolver observer hook)."""
    from controllers.impc import IMPCController

    calls = {"qp": 0}
    orig_init = IMPCController.__init__

    def count(qp, res):
        calls["qp"] += 1

    def init(self, *args, **kwargs):
        kwargs["shortcut"] = shortcut
        orig_init(self, *args, **kwargs)
        self.qp.observers.append(count)

    with monkeypatch.context() as mp:
        mp.setattr(IMPCController, "__init__", init)
        tr = run_config(load_scenario("tanks_impc_case8", ["simulation.duration=60"]))
    return tr, calls["qp"]


def test_impc_shortcut_false_solves_every_qp_same_loop(monkeypatch):
    """IMPC's shortcut=False solves the QP at every optimisation instant; the loop is unchanged, since
    where the unconstrained optimum is feasible it is the constrained one."""
    on, n_on = _impc_case8(monkeypatch, True)
    off, n_off = _impc_case8(monkeypatch, False)
    instants = int(np.count_nonzero(off.qp_solved))
    assert n_off == instants  # every optimisation instant solved a QP
    assert n_on < n_off  # the shortcut skipped the constraint-inactive ones
    for name in ("y", "u", "udot"):
        np.testing.assert_allclose(getattr(off, name), getattr(on, name), rtol=0, atol=1e-9, err_msg=name)
