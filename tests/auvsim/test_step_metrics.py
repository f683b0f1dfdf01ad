"""Rise time, settling time and overshoot against python-control's ``step_info`` on the same responses.

``control.step_info`` measures a step from 0 to ``yfinal``: rise 10–90 % of ``yfinal``, settling into a 2 % band
of ``yfinal``, overshoot in % of ``yfinal``. :func:`auvsim.trajectory.step_metrics` measures the step from y at the
last set-point change to the set-point, so on a response that starts at 0 with a set-point step at t = 0 (and
``yfinal`` = the set-point) the two definitions coincide and must give the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvsim.api import run
from auvsim.trajectory import step_metrics

control = pytest.importorskip("control", reason="python-control is the reference (extra 'peers')")

#: the two implementations are compared on the same samples; only float rounding separates them
TOL = 1e-9


def _reference(t: np.ndarray, y: np.ndarray, target: float) -> dict[str, float]:
    info = control.step_info(y, T=t, yfinal=target, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    return {"rise_time": info["RiseTime"], "settling_time": info["SettlingTime"], "overshoot": info["Overshoot"]}


def _same(ours: float | None, ref: float) -> bool:
    if ours is None:
        return math.isnan(ref)
    return math.isclose(ours, ref, rel_tol=TOL, abs_tol=TOL)


def _check(t: np.ndarray, y: np.ndarray, target: float) -> None:
    ours = step_metrics(t, y, np.full_like(y, target))
    ref = _reference(t, y, target)
    for key in ("rise_time", "settling_time", "overshoot"):
        assert _same(ours[key], ref[key]), f"{key}: auvsim {ours[key]!r}, control.step_info {ref[key]!r}"


@settings(max_examples=60, deadline=None)
@given(
    zeta=st.floats(0.05, 2.0),
    wn=st.floats(0.2, 5.0),
    gain=st.floats(0.1, 10.0) | st.floats(-10.0, -0.1),
)
def test_second_order_steps_agree_with_step_info(zeta: float, wn: float, gain: float) -> None:
    """Under- and over-damped, positive and negative steps of gain·wn²/(s² + 2ζwn s + wn²)."""
    sys = control.tf([gain * wn**2], [1.0, 2 * zeta * wn, wn**2])
    t = np.linspace(0.0, 60.0 / (zeta * wn), 4001)
    resp = control.step_response(sys, T=t)
    _check(resp.time, np.asarray(resp.outputs, dtype=float).reshape(-1), gain)


def test_a_response_that_never_settles_has_no_settling_time_in_either() -> None:
    t = np.linspace(0.0, 20.0, 2001)
    y = 1.0 - np.cos(t)  # oscillates between 0 and 2 around 1 forever
    _check(t, y, 1.0)
    assert step_metrics(t, y, np.ones_like(y))["settling_time"] is None


@pytest.mark.parametrize("name", ["extruder_cmpc_case2", "extruder_cmpc_case1", "extruder_cmpc_case3"])
def test_closed_loops_agree_with_step_info(name: str) -> None:
    """The shipped loops that start at rest with set-point steps at t = 0: every output, as the metrics report."""
    tr = run(name)
    assert np.all(tr.r[:, 0] == tr.r[:, -1]), "the comparison needs one set-point from t = 0"
    for i in range(tr.y.shape[0]):
        assert tr.y[i, 0] == 0.0
        _check(tr.t, tr.y[i], float(tr.r[i, -1]))
    # and the trajectory's metrics are these numbers
    m = tr.metrics()["outputs"]
    for i, out in enumerate(m):
        ref = _reference(tr.t, tr.y[i], float(tr.r[i, -1]))
        assert _same(out["rise_time"], ref["rise_time"]) and _same(out["overshoot"], ref["overshoot"])
