"""tf → ss against frequency response; observers; plants."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.errors import PlantError
from auvsim.plants.copolymer import COPOLYMER_TF
from auvsim.plants.extruder import EXTRUDER_TF, extruder_model
from auvsim.plants.tanks import CoupledTanks, steady_inflows, tanks_linear_model
from controllers.errors import ObserverError
from controllers.models import augment, element_response, sampled_augmented, tf2ss
from controllers.observer import Observer, default_poles, discrete_gain, discrete_kalman_gain

#: relative to the largest |G(jω)| of the matrix: a realisation is exact up to rounding
FREQ_TOL = 1e-9


@pytest.mark.parametrize("tf,n", [(EXTRUDER_TF, 9), (COPOLYMER_TF, 18)])
def test_tf2ss_matches_frequency_response(tf, n):
    m = tf2ss(tf)
    assert m.n == n  # the McMillan degree (distinct element poles)
    w = np.logspace(-3, 3, 80)
    F = m.frequency_response(w)
    ref = np.array([[element_response(el, 1j * w) for el in row] for row in tf])
    assert np.max(np.abs(F - ref)) / np.max(np.abs(ref)) < FREQ_TOL


def test_observer_poles_and_convergence():
    m = extruder_model()
    aug = augment(m)
    dt = 0.1
    poles = default_poles(1 / 15, aug.n)
    L = discrete_gain(aug, dt, poles, plant_model=m)
    obs = Observer(aug, L, dt, plant_model=m)
    assert np.allclose(np.sort(obs.poles.real), np.sort(poles), atol=1e-6)
    # estimation error of the exact sampled model decays from any start
    Pa, Ga = sampled_augmented(m, dt)
    rng = np.random.default_rng(0)
    X = rng.standard_normal(aug.n)
    obs.reset(np.zeros(aug.n))
    for _ in range(2000):
        ud = rng.standard_normal(2) * 0.01
        X = Pa @ X + Ga @ ud
        obs.update(ud, aug.C @ X)
    assert np.linalg.norm(obs.xhat - X) < 1e-8 * max(1.0, np.linalg.norm(X))


def test_kalman_observer_is_stable():
    m = extruder_model()
    aug = augment(m)
    L = discrete_kalman_gain(aug, 0.1, 1e-2, 1e-4, plant_model=m)
    obs = Observer(aug, L, 0.1, plant_model=m)
    assert np.all(obs.poles.real < 0)


def test_observer_bad_poles():
    aug = augment(extruder_model())
    with pytest.raises(ObserverError, match=r"needs 11 poles"):
        discrete_gain(aug, 0.1, [-1.0, -2.0])
    with pytest.raises(ObserverError, match="negative real"):
        discrete_gain(aug, 0.1, np.linspace(-1, 0.5, 11))


def test_tanks_steady_state_and_clamp():
    q = steady_inflows(45.0, 40.0)
    p = CoupledTanks(levels0=(45.0, 40.0), u0=tuple(q))
    p.reset()
    for _ in range(200):
        y = p.step(q, 0.1)
    assert np.allclose(y, [45.0, 40.0], atol=1e-9)
    # an empty tank stays at 0 (physical clamp), no NaN from the square roots
    p = CoupledTanks(levels0=(0.0, 0.0), u0=(0.0, 0.0))
    p.reset()
    y = p.step([0.0, 0.0], 1.0)
    assert np.all(y == 0.0)
    with pytest.raises(PlantError, match="0–100"):
        CoupledTanks(levels0=(120.0, 10.0))
    p = CoupledTanks(levels0=(99.0, 10.0))
    p.reset()
    with pytest.raises(PlantError, match="overflowed"):
        for _ in range(100):
            p.step([5.0, 0.0], 1.0)


def test_tanks_linearisations():
    thesis = tanks_linear_model(50.0)
    op = tanks_linear_model(linearization="operating_point", levels=(45.0, 40.0))
    # the consistent linearisation matches finite differences of the nonlinear plant
    p = CoupledTanks(levels0=(45.0, 40.0))
    q = steady_inflows(45.0, 40.0)
    eps = 1e-4
    J = np.zeros((2, 2))
    for j in range(2):
        hp = np.array([45.0, 40.0])
        hp[j] += eps
        hm = np.array([45.0, 40.0])
        hm[j] -= eps
        fp = np.array(p._rhs(*(hp / 200), *(q * 1e-3))) * 200
        fm = np.array(p._rhs(*(hm / 200), *(q * 1e-3))) * 200
        J[:, j] = (fp - fm) / (2 * eps)
    assert np.allclose(op.A, J, rtol=1e-5)
    assert not np.allclose(thesis.A, J, rtol=0.1)  # TwoIO(H) uses H and h0, not the operating point
    assert np.allclose(thesis.B, op.B)
