"""The reference ODE on arrays (:mod:`auvsim.remus.batch_dynamics`): the NMPC's prediction model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvsim.envs.dmc import trim_point
from auvsim.remus.batch_dynamics import BatchDynamics, rk4_step
from auvsim.remus.current import OceanCurrent
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams
from auvsim.remus.reference import dynamics, simulate

MODELS = {"prestero": RemusParams, "fossen": FossenParams}
#: the batch right-hand side against the scalar reference ODE, relative to 1 + |Ẋ|: the same equations in another
#: order of operations (measured ≤ 4e-15, in a current too)
RHS_TOL = 1e-12
#: RK4 at 0.05 s over 8 s of held fins against DOP853 at rtol 1e-9: measured 1.5e-7 m and 1.8e-8 rad on Prestero's
#: open-loop unstable pitch-over (to −32°), 4e-10 on Fossen's; RK4's error is O(h⁴), so a wrong term shows far above
RK4_TOL_Z, RK4_TOL_TH = 1e-5, 1e-6


def _states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    X = np.zeros((n, 12))
    X[:, :3] = rng.normal(0.0, 5.0, (n, 3))
    X[:, 3:6] = rng.uniform(-0.6, 0.6, (n, 3))
    X[:, 6] = rng.uniform(0.5, 2.0, n)
    X[:, 7:9] = rng.normal(0.0, 0.2, (n, 2))
    X[:, 9:] = rng.normal(0.0, 0.3, (n, 3))
    return X, rng.uniform(-0.26, 0.26, (n, 2))


@pytest.mark.parametrize("model", sorted(MODELS))
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_batch_rhs_is_the_reference_ode(model, seed):
    params = MODELS[model]()
    X, fins = _states(np.random.default_rng(seed), 16)
    got = BatchDynamics(params)(X, fins)
    ref = dynamics(params)
    want = np.array([ref(X[i], fins[i]) for i in range(len(X))])
    np.testing.assert_array_less(np.abs(got - want) / (1.0 + np.abs(want)), RHS_TOL)


@pytest.mark.parametrize("model", sorted(MODELS))
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), current=st.tuples(*[st.floats(-0.5, 0.5)] * 2, st.floats(-0.1, 0.1)))
def test_batch_rhs_in_a_current_is_the_reference_ode(model, seed, current):
    params = MODELS[model]()
    X, fins = _states(np.random.default_rng(seed), 8)
    got = BatchDynamics(params)(X, fins, np.array(current))
    ref = dynamics(params, OceanCurrent(current))
    want = np.array([ref(X[i], fins[i]) for i in range(len(X))])
    np.testing.assert_array_less(np.abs(got - want) / (1.0 + np.abs(want)), RHS_TOL)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_rk4_follows_the_reference_integrator(model):
    params = MODELS[model]()
    trim = trim_point(params)
    fins = np.array(trim.fins) + np.array([0.0, 0.1])  # a stern-plane step from trim: a pitch-over
    f = BatchDynamics(params)
    S = trim.state.copy()[:, None]
    for _ in range(160):
        S = rk4_step(f, S, np.array([fins[0]]), np.array([fins[1]]), 0.05)
    _, X = simulate(params, lambda t: fins, 8.0, trim.state, t_eval=np.array([8.0]))
    assert abs(S[2, 0] - X[2, -1]) < RK4_TOL_Z
    assert abs(S[4, 0] - X[4, -1]) < RK4_TOL_TH


def test_batch_dynamics_rejects_a_bad_shape():
    from auvsim.errors import PlantError

    with pytest.raises(PlantError, match=r"\(B, 12\)"):
        BatchDynamics(RemusParams())(np.zeros(12), np.zeros(2))
