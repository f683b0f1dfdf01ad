"""tf → ss against frequency response; observers; plants."""

from __future__ import annotations

import pytest

from controllers.errors import ModelError, ObserverError
from controllers.models import LinearModel, augment, tf2ss
from controllers.observer import discrete_gain

#: relative to the largest |G(jω)| of the matrix: a realisation is exact up to rounding
FREQ_TOL = 1e-9


def test_tf2ss_removes_shared_modes():
    # two outputs seeing the same first-order lag from one input: one state suffices
    m = tf2ss([[([1.0], [1.0, 1.0])], [([2.0], [1.0, 1.0])]])
    assert m.n == 1


def test_tf2ss_bad_input():
    with pytest.raises(ModelError, match="strictly proper"):
        tf2ss([[([1.0, 0.0], [1.0, 1.0])]])
    with pytest.raises(ModelError, match="row 1"):
        tf2ss([[([1.0], [1.0, 1.0]), None], [None]])
    with pytest.raises(ModelError, match="every element is zero"):
        tf2ss([[None]])


def test_unobservable_pair_is_reported():
    # the second state never reaches the output
    m = LinearModel([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[1.0, 0.0]])
    aug = augment(m)
    with pytest.raises(ObserverError, match=r"not observable.*-2"):
        discrete_gain(aug, 0.1, [-1, -2, -3])
