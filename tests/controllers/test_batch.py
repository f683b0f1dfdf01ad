"""Batched CMPC/IMPC and observer (controllers.batch) against B single controllers stepped one by one.

The reference is B independent single controllers fed the same measurements, set-points and previous inputs
(random sequences, so the constraints are active at some samples and not at others); the batch must give the
same moves, estimates and statuses per sample.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.base import Measurement
from controllers.batch import BatchCMPC, BatchIMPC, BatchObserver
from controllers.cmpc import CMPCController, design
from controllers.constraints import Limits, build_constraints
from controllers.errors import QPFailure
from controllers.impc import IMPCController
from controllers.models import LinearModel
from controllers.observer import Observer, default_poles, discrete_gain

#: relative agreement of batch and single moves: the same arithmetic in another summation order (matmul over
#: the batch vs mat-vec), and a certified QP optimum (KKT to 1e-9 relative) whose η is unique (E ≻ 0)
REL_TOL = 1e-9
DT = 0.1


def _model() -> LinearModel:
    A = np.array([[-0.5, 0.2, 0.0], [0.0, -0.3, 0.1], [0.0, 0.0, -0.8]])
    B = np.array([[1.0, 0.0], [0.0, 0.5], [0.3, 1.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    return LinearModel(A, B, C)


def _limits(tight: float = 1.0) -> Limits:
    return Limits(udot_min=[-0.5 * tight, -0.5], udot_max=[0.5 * tight, 0.5], u_min=[-1.0, -1.0], u_max=[1.0, 1.0])


def _cmpc(
    p: float = 0.5, policy: str = "hold", constrained: bool = True, lim: Limits | None = None, method: str | None = None
):
    d = design(_model(), p, 3, 10.0, 1.0, 0.1)
    L = discrete_gain(d.augmented, DT, default_poles(p, d.augmented.n), plant_model=d.model)
    cm = build_constraints(d, lim or _limits(), DT, [0.0]) if constrained else None
    return CMPCController(d, DT, L, cm, policy=policy, method=method)


def _impc(p: float = 0.5, constrained: bool = True):
    d = design(_model(), p, 3, 10.0, 1.0, 0.1)
    L = discrete_gain(d.augmented, DT, default_poles(p, d.augmented.n), plant_model=d.model)
    return IMPCController(d, DT, L, open_loop_interval=4 * DT, limits=_limits() if constrained else None)


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.max(np.abs(a - b), initial=0.0) <= REL_TOL * (1.0 + np.max(np.abs(b), initial=0.0)))


def _drive(make, B: int, K: int, seed: int, u_scale: float = 0.6, qp: str = "batched"):
    """Step B singles and a batch of B twins with the same random inputs; returns (#QP samples, #shortcuts)."""
    rng = np.random.default_rng(seed)
    ref = [make(i) for i in range(B)]
    batch = BatchCMPC if isinstance(ref[0], CMPCController) and not isinstance(ref[0], IMPCController) else BatchIMPC
    bc = batch.from_controllers([make(i) for i in range(B)], qp=qp)
    Y0 = rng.normal(size=(B, 2))
    U0 = np.zeros((B, 2))
    for i, c in enumerate(ref):
        c.reset(Y0[i], U0[i])
    bc.reset(Y0, U0)
    alive = np.ones(B, dtype=bool)
    qps = shortcuts = 0
    for k in range(K):
        Y = Y0 + 0.3 * rng.normal(size=(B, 2))
        R = rng.normal(size=(B, 2))
        Up = u_scale * rng.uniform(-1, 1, size=(B, 2))
        mv = bc.step(k * DT, Y, Up, R)
        for i in np.flatnonzero(alive):
            try:
                m = ref[i].step(Measurement(t=k * DT, y=Y[i], u_prev=Up[i]), R[i])
            except QPFailure:
                assert i in mv.errors, f"sample {i}: the single raised, the batch did not"
                alive[i] = False
                continue
            assert i not in mv.errors
            assert _close(mv.udot[i], m.udot), (k, i, mv.udot[i], m.udot)
            assert _close(mv.xhat[i], m.xhat)
            assert mv.logged_status(i) == m.logged_status(), (k, i)
            assert bool(mv.solved[i]) == m.solved and bool(mv.ok[i]) == m.ok
            if m.solve_time > 0:
                qps += 1
            elif m.solved:
                shortcuts += 1
        # a raised sample's row is not used again (the batch runner drops it): keep comparing the others
        if mv.errors:
            bc.udot[list(mv.errors)] = 0.0
    return qps, shortcuts


def test_observer_matches_single():
    c = [_cmpc(p) for p in (0.5, 0.5, 0.7)]
    bo = BatchObserver.from_observers([x.observer for x in c])
    assert bo.A.ndim == 3  # the third gain differs: stacked
    rng = np.random.default_rng(1)
    Y0 = rng.normal(size=(3, 2))
    bo.reset_at_rest(Y0)
    singles: list[Observer] = [x.observer for x in _cmpc_list((0.5, 0.5, 0.7))]
    for i, o in enumerate(singles):
        o.reset_at_rest(Y0[i])
    for _ in range(50):
        ud, Y = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
        X = bo.update(ud, Y)
        for i, o in enumerate(singles):
            assert _close(X[i], o.update(ud[i], Y[i]))


def _cmpc_list(ps):
    return [_cmpc(p) for p in ps]


def test_unconstrained_cmpc_shared_and_stacked():
    _drive(lambda i: _cmpc(constrained=False), 5, 60, 0)
    _drive(lambda i: _cmpc(p=0.4 + 0.1 * i, constrained=False), 4, 60, 1)
    bc = BatchCMPC.from_controllers([_cmpc(constrained=False) for _ in range(3)])
    assert bc.Kx.ndim == 2  # identical designs: shared


@pytest.mark.parametrize("qp", ["batched", "per_sample"])
def test_constrained_cmpc_mixes_qp_and_shortcut(qp):
    qps, shortcuts = _drive(lambda i: _cmpc(), 8, 80, 2, qp=qp)
    assert qps > 20 and shortcuts > 20  # both paths exercised


def test_constrained_cmpc_stacked_designs():
    qps, shortcuts = _drive(lambda i: _cmpc(p=0.4 + 0.1 * (i % 3)), 6, 60, 3, u_scale=0.3)
    assert qps > 10 and shortcuts > 3


@pytest.mark.parametrize("policy", ["hold", "soft", "raise"])
def test_policies_on_infeasible_samples(policy):
    # u_prev far outside [-1, 1] with |u̇| ≤ 0.5: u(τ = 0) cannot come back inside in one Δt, the QP is
    # infeasible on those samples; the others stay feasible
    qps, _ = _drive(lambda i: _cmpc(policy=policy), 6, 40, 4, u_scale=1.06)
    assert qps > 0


def test_impc_matches_single():
    _drive(lambda i: _impc(), 5, 41, 5)
    _drive(lambda i: _impc(constrained=False), 3, 41, 6)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), B=st.integers(1, 6), tight=st.floats(0.2, 2.0))
def test_property_batch_equals_singles(seed, B, tight):
    _drive(lambda i: _cmpc(lim=_limits(tight)), B, 25, seed)


def test_impc_past_63_rows_takes_the_batched_qp():
    # 10 samples per open-loop interval × 8 limits: 80 rows, past what an int64 working-set code can hold (the
    # REMUS missions' IMPC has exactly this shape); the batched QP must still agree with the singles
    def make(i: int) -> IMPCController:
        d = design(_model(), 0.5, 3, 10.0, 1.0, 0.1)
        L = discrete_gain(d.augmented, DT, default_poles(0.5, d.augmented.n), plant_model=d.model)
        return IMPCController(d, DT, L, open_loop_interval=10 * DT, limits=_limits(0.5))

    bc = BatchIMPC.from_controllers([make(0), make(1)])
    assert bc.m == 80 and bc._batched_qp
    qps, _ = _drive(make, 6, 81, 7)
    assert qps > 0


@pytest.mark.parametrize("methods", [("hildreth",), ("active_set",), ("pdip",), ("daqp", "hildreth", "pdip")])
def test_a_named_qp_method_is_each_runs_own(methods):
    # the batched iteration stands in for DAQP only; a run that names another method (a sweep over qp.method
    # compares them) must get that method's answers, iterations and failures, as its single run does
    def make(i: int) -> CMPCController:
        return _cmpc(method=methods[i % len(methods)])

    bc = BatchCMPC.from_controllers([make(i) for i in range(len(methods) * 2)])
    assert not bc._batched_qp
    qps, _ = _drive(make, len(methods) * 2, 40, 8)
    assert qps > 0


def test_daqp_runs_take_the_batched_qp():
    assert BatchCMPC.from_controllers([_cmpc(method="daqp") for _ in range(3)])._batched_qp
    # DAQP with options (an iteration limit, a tolerance) is the run's own: the options must act
    with_options = [_cmpc(method="daqp") for _ in range(3)]
    for c in with_options:
        c.qp_options = {"iter_limit": 5}
    assert not BatchCMPC.from_controllers(with_options)._batched_qp
