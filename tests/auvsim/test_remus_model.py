"""Each force model written once (:mod:`auvsim.remus.model`): one ``wrench`` on floats and on (B,) arrays."""

from __future__ import annotations

import ast
import inspect

import numpy as np
import pytest

import auvsim.remus.batch_dynamics
import auvsim.remus.fossen
import auvsim.remus.model
from auvsim.remus.fossen import FossenModel, FossenParams
from auvsim.remus.hydro import HydroModel, gravity_direction, hydro_model
from auvsim.remus.model import ARRAY, SCALAR, VehicleModel
from auvsim.remus.params import RemusParams


def _states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 11)) * np.array([0.3, 0.3, 0.3, 0.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.2, 0.2])
    X[:, 0] += 1.5
    g = X[:, 6:9]
    X[:, 6:9] = g / np.linalg.norm(g, axis=1, keepdims=True)
    return X


@pytest.mark.parametrize("params", [RemusParams(), FossenParams()], ids=["prestero", "fossen"])
def test_one_wrench_serves_floats_and_arrays(params: RemusParams | FossenParams) -> None:
    model = hydro_model(params)
    assert VehicleModel in type(model).__mro__
    X = _states(64)
    batch = np.array(model.wrench(type(model).stack([model]), ARRAY, *X.T))
    single = np.array([model.scalar(*row) for row in X]).T
    scale = np.max(np.abs(single), axis=1, keepdims=True)
    if isinstance(model, HydroModel):
        np.testing.assert_array_equal(batch, single)  # + − × and abs only: the same bits
    else:  # numpy's and math's sqrt/exp/atan2/cos/sin may differ in the last bit
        np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12 * float(scale.max()))
    assert model.wrench(model.coefficients, SCALAR, *X[0]) == model.scalar(*X[0])


def test_stacked_coefficients_of_different_vehicles() -> None:
    """Per-body coefficients as (B,) arrays, Fossen's strips padded with a mask: each body its own vehicle."""
    models = [FossenModel(FossenParams()), FossenModel(FossenParams(crossflow_strips=7, rpm=0.0))]
    X = _states(2, seed=3)
    batch = np.array(FossenModel.wrench(FossenModel.stack(models), ARRAY, *X.T))
    for i, m in enumerate(models):
        np.testing.assert_allclose(batch[:, i], m.scalar(*X[i]), rtol=1e-13, atol=1e-12)
    p = [HydroModel(RemusParams()), HydroModel(RemusParams(X_uu=-2.0))]
    c = HydroModel.stack(p)
    assert isinstance(c[0], np.ndarray) and isinstance(c[1], float)
    out = np.array(HydroModel.wrench(c, ARRAY, *X.T))
    for i, m in enumerate(p):
        np.testing.assert_array_equal(out[:, i], m.scalar(*X[i]))


def test_front_end_and_gravity_direction() -> None:
    m = HydroModel(RemusParams())
    att = np.array([0.1, -0.2, 0.3])
    g = gravity_direction(att)
    nu = np.array([1.5, 0.1, -0.05, 0.01, 0.02, -0.03])
    np.testing.assert_array_equal(m(nu, att, np.array([0.05, -0.02])), m.scalar(*nu, *g, 0.05, -0.02))
    assert gravity_direction is auvsim.remus.model.gravity_direction


def _imports(module: object) -> set[str]:
    tree = ast.parse(inspect.getsource(module))  # type: ignore[arg-type]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_no_import_runs_back_up_from_the_model() -> None:
    """fossen does not import hydro (the old cycle), the model layer imports nothing of the batch layer."""
    assert "auvsim.remus.hydro" not in _imports(auvsim.remus.fossen)
    assert not {m for m in _imports(auvsim.remus.model) if m.startswith("auvsim.remus.")}
    assert not {m for m in _imports(auvsim.remus.batch_dynamics) if m.startswith("auvsim.batch")}
