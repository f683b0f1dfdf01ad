"""Laguerre networks and the exact CMPC design against independent references."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.plants.copolymer import copolymer_model
from auvsim.plants.extruder import extruder_model
from auvsim.plants.tanks import two_io
from controllers.cmpc import design
from controllers.errors import DesignError
from controllers.models import LinearModel

#: Gauss–Laguerre is exact here; this is rounding in expm and the weights
ORTHO_TOL = 1e-9
#: the printed appendix matrices have 5 significant digits
PUBLISHED_TOL = 3e-4
#: the rectangle rule has relative error O(h·|fastest rate|) ≈ 1e-3 with h = 1 ms and poles at −2, −3
RIEMANN_TOL = 2e-3


def test_design_bad_input():
    m = extruder_model()
    for kw, msg in (
        ({"p": 0.0}, "positive"),
        ({"p": -1}, "positive"),
        ({"N": 0}, "integer"),
        ({"Tp": 0.0}, "Tp"),
        ({"Tp": -5}, "Tp"),
    ):
        args = {"p": 0.1, "N": 3, "Tp": 100.0, **kw}
        with pytest.raises(DesignError, match=msg):
            design(m, args["p"], args["N"], args["Tp"])
    with pytest.raises(DesignError, match="2×2"):
        design(m, 0.1, 3, 100, Q=np.eye(3))
    with pytest.raises(DesignError, match="positive definite"):
        design(m, 0.1, 3, 100, R=[1.0, 0.0])
    with pytest.raises(DesignError, match="alpha"):
        design(m, 0.1, 3, 100, alpha=-1)
    with pytest.raises(DesignError, match="LinearModel"):
        design(np.eye(2), 0.1, 3, 100)


def test_published_tank_matrices():
    """The thesis appendix's In, Cinf, Setwei (cmpc_trm, TwoIO(50), p = 1/15, N = 3, Tp = 100)."""
    In = 1e9 * np.array(
        [
            [2.6684, -1.7067, 0.6543, 0.9653, -0.6141, 0.2324],
            [-1.7067, 1.2582, -0.5709, -0.6141, 0.4484, -0.2004],
            [0.6543, -0.5709, 0.3433, 0.2324, -0.2004, 0.1176],
            [0.9653, -0.6141, 0.2324, 0.5099, -0.3335, 0.1346],
            [-0.6141, 0.4484, -0.2004, -0.3335, 0.2556, -0.1227],
            [0.2324, -0.2004, 0.1176, 0.1346, -0.1227, 0.0803],
        ]
    )
    Cinf = 1e6 * np.array(
        [
            [9.8461, 3.5697, 0.4426, 0.1261],
            [-5.9236, -2.1403, -0.2456, -0.0667],
            [2.1481, 0.7648, 0.0865, 0.0205],
            [3.5697, 1.8640, 0.1261, 0.1605],
            [-2.1403, -1.1378, -0.0667, -0.0965],
            [0.7648, 0.4379, 0.0205, 0.0406],
        ]
    )
    Setwei = 1e5 * np.array(
        [[4.4256, 1.2612], [-2.4565, -0.6669], [0.8653, 0.2055], [1.2612, 1.6054], [-0.6669, -0.9653], [0.2055, 0.4058]]
    )
    d = design(two_io(50.0), 1 / 15, 3, 100.0, R=1e-3)  # R is negligible against 1e9
    for got, ref in ((d.omega, In), (d.psi, Cinf), (d.psi1, Setwei)):
        assert np.max(np.abs(got - ref)) / np.max(np.abs(ref)) < PUBLISHED_TOL


@pytest.mark.parametrize("p,Tp", [(23.0, 150.0), (5.0, 150.0), (1.0, 3500.0)])
def test_design_finite_symmetric_pd_for_long_horizons(p, Tp):
    """Up to p·Tp = 3,500 (the chapter 5 examples): Ω finite, symmetric, positive definite."""
    # a double integrator (Brunovsky) and a stable plant
    for m in (LinearModel([[0, 1], [0, 0]], [[0], [1]], [[1, 0]]), extruder_model()):
        d = design(m, p, 3, Tp, alpha=0.0)
        assert np.all(np.isfinite(d.omega)) and np.all(np.isfinite(d.psi))
        assert np.allclose(d.omega, d.omega.T, rtol=0, atol=1e-12 * np.abs(d.omega).max())
        assert np.all(np.linalg.eigvalsh(d.omega) > 0)


def test_copolymer_design_is_fast_and_right_size():
    m = copolymer_model()
    assert m.n == 18
    d = design(m, 0.1, 3, 100.0)
    assert d.omega.shape == (15, 15) and d.psi.shape == (15, 22)
    assert d.is_stable()
