"""Chapter 5 NMPC: feedback linearisation (5.1–5.18) and Taylor-series prediction (5.19–5.32)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from controllers.errors import DesignError, ModelError
from controllers.nmpc.lie import linearize, linearize_callables

# ---------------------------------------------------------------- hand-derived Lie algebra


def test_linearize_callables_and_bad_models():
    lin = linearize_callables(
        lambda x, th: [x[1], -sp.sin(x[0])], lambda x, th: [0, 1 + x[0] ** 2], lambda x, th: [x[0]], n=2
    )
    assert lin.relative_degrees == (2,)
    with pytest.raises(ModelError, match="traced"):
        linearize_callables(
            lambda x, th: np.sin(np.asarray(x, dtype=float)), lambda x, th: [0, 1], lambda x, th: [x[0]], n=2
        )
    x1, x2 = sp.symbols("x1 x2")
    with pytest.raises(DesignError, match="no relative degree"):
        linearize((x1, x2), [x2, 0], [[0], [1]], [x1 * 0 + 3])
    with pytest.raises(ModelError, match="neither states"):
        linearize((x1, x2), [x2, sp.Symbol("k")], [[0], [1]], [x1])
