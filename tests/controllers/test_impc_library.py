"""Intermittent MPC (chapter 4) as a library, on a small linear model from :mod:`controllers.models`.

The loop is written here as the runner runs it: u(t_i) = u(t_i − Δt) + Δt·u̇(t_i) held over
[t_i, t_i + Δt), the plant stepped by its exact zero-order-hold discretisation.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers.base import Measurement, MoveStatus
from controllers.cmpc import CMPCController, design
from controllers.constraints import Limits, build_constraints
from controllers.impc import IMPCController
from controllers.models import LinearModel, tf2ss
from controllers.observer import default_poles, discrete_gain

DT = 0.05
#: two inputs, two outputs, coupled first-order lags: G = [[1/(s+1), 0.5/(2s+1)], [0.3/(s+2), 1/(3s+1)]]
MODEL = tf2ss([[([1.0], [1.0, 1.0]), ([0.5], [2.0, 1.0])], [([0.3], [1.0, 2.0]), ([1.0], [3.0, 1.0])]])
LIMITS = {"udot_min": [-0.6, -0.6], "udot_max": [0.6, 0.6], "u_min": [-1.0, -1.0], "u_max": [1.2, 1.2]}
SETPOINT = np.array([1.0, 0.5])


def _design():
    d = design(MODEL, 1.0, 3, 8.0, [1.0, 1.0], [0.1, 0.1])
    return d, discrete_gain(d.augmented, DT, default_poles(1.0, d.augmented.n))


def _loop(ctrl, model: LinearModel, r: np.ndarray, steps: int):
    """Closed loop; returns the applied u (k, r), the played u̇ (k, r), the output y (k, q), the moves."""
    Phi, Gam = model.discretize(DT)
    x, u = np.zeros(model.n), np.zeros(model.r)
    ctrl.reset(model.C @ x, u)
    us, uds, ys, moves = [], [], [], []
    for i in range(steps):
        y = model.C @ x
        mv = ctrl.step(Measurement(t=i * DT, y=y, u_prev=u.copy()), r)
        u = u + DT * mv.udot
        us.append(u.copy()), uds.append(mv.udot.copy()), ys.append(y), moves.append(mv)
        x = Phi @ x + Gam @ u
    return np.array(us), np.array(uds), np.array(ys), moves


def test_model_is_the_transfer_matrix():
    assert MODEL.n == 4
    np.testing.assert_allclose(MODEL.dc_gain(), [[1.0, 0.5], [0.15, 1.0]], atol=1e-12)


def test_unconstrained_impc_with_open_loop_interval_dt_is_cmpc():
    d, L = _design()
    cm = _loop(CMPCController(d, DT, L), MODEL, SETPOINT, 300)
    im = _loop(IMPCController(d, DT, L, open_loop_interval=DT), MODEL, SETPOINT, 300)
    for a, b in zip(cm[:3], im[:3], strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    assert all(mv.solved and mv.status == MoveStatus.OPTIMAL for mv in im[3])  # an optimisation every sample
    np.testing.assert_allclose(cm[2][-1], SETPOINT, atol=1e-3)  # and it tracks


def test_constrained_impc_with_open_loop_interval_dt_is_cmpc():
    d, L = _design()
    lim = Limits(**LIMITS)
    cmpc = CMPCController(d, DT, L, build_constraints(d, lim, DT, [0.0], amplitude="sampled"))
    cm = _loop(cmpc, MODEL, SETPOINT, 300)
    im = _loop(IMPCController(d, DT, L, open_loop_interval=DT, limits=lim), MODEL, SETPOINT, 300)
    assert np.isclose(cm[1].max(), 0.6, atol=1e-9)  # the rate limit binds
    for a, b in zip(cm[:3], im[:3], strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


@pytest.mark.parametrize("n_ol", [4, 10])
def test_limits_hold_at_every_fast_sample(n_ol):
    d, L = _design()
    lim = Limits(**LIMITS)
    ctrl = IMPCController(d, DT, L, open_loop_interval=n_ol * DT, limits=lim)
    u, udot, y, moves = _loop(ctrl, MODEL, SETPOINT, 400)
    tol = 1e-9
    assert np.all(udot <= 0.6 + tol) and np.all(udot >= -0.6 - tol)
    assert np.all(u <= 1.2 + tol) and np.all(u >= -1.0 - tol)
    assert udot.max() > 0.6 - 1e-6  # binding, not vacuous
    assert [mv.solved for mv in moves[: 2 * n_ol]] == ([True] + [False] * (n_ol - 1)) * 2
    np.testing.assert_allclose(y[-1], SETPOINT, atol=1e-2)
    # imposed only at the optimisation instants, the played trajectory breaks them in between
    loose = IMPCController(d, DT, L, open_loop_interval=n_ol * DT, limits=lim, instants=[0.0])
    _, udot_l, _, _ = _loop(loose, MODEL, SETPOINT, 400)
    assert udot_l.max() > 0.6 + 1e-3
