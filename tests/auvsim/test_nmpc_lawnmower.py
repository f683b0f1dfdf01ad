"""The FL-NMPC lawnmower (``remus_nmpcfl_lawnmower``): (6.16) with the heading and depth outputs (ψ, z).

The (y, z) outputs of the thesis cannot fly an east leg: det β = −7.27 cos ψ cos θ. With (ψ, z) the relative
degrees are 2 and 3 and β = diag(b_r / cos θ, −U cos θ b_s) (derived by hand below, from the model's equations
ψ̇ = r / cos θ, ż = −U sin θ, ṙ = … + b_r δr, q̇ = … + b_s δs), so det β = −U b_r b_s at every heading. The
scenario flies remus_impc_lawnmower's survey on the MuJoCo vehicle (measured: cross-track RMS 3.94 m, max
9.99 m, completed at 207.2 s; the IMPC: 4.19 m, 9.98 m, 211.2 s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.build import run_config
from auvsim.errors import ScenarioError
from auvsim.remus.diveturn import RemusDiveTurnNonlinear
from auvsim.remus.diveturn_vehicle import RemusVehicleDiveTurn
from auvsim.scenario import load_scenario
from controllers.nmpc.lie import linearize_model

NAME = "remus_nmpcfl_lawnmower"
#: (6.16)'s coefficients as the model's docstring prints them (appendix A.2.2)
U, IZ, NRD, NDR, IY, MQD, MDS = 1.54, 3.45, -4.88, -6.15, 3.45, -4.88, -6.15
B_R, B_S = NDR * U**2 / (IZ - NRD), MDS * U**2 / (IY - MQD)
#: β from lie.linearize against the hand-derived one: both are closed forms of the same few products
BETA_RTOL = 1e-12
#: cross-track RMS bound: measured 3.94 m (p = 3); the bound leaves 14 % for another BLAS or CPU and fails a loop
#: that flies the corners as wide as p = 1 does (5.13 m measured) — the IMPC flies it at 4.19 m
CROSS_TRACK_RMS_MAX = 4.5
#: the largest cross-track error is the leg switch itself (≈ acceptance radius 10 m): measured 9.99 m
CROSS_TRACK_MAX = 10.5
#: depth at the end, m: measured 2.5e-4 m off 5 m
DEPTH_TOL = 0.02


def _states():
    rng = np.random.default_rng(3)
    # a spread of pitch (|θ| < 60°), every heading including the east and west legs, rates
    xs = [np.array([0.0, 5.0, 0.0, math.pi / 2, 0.0, 0.0]), np.array([3.0, 5.0, 0.2, -math.pi / 2, 0.05, -0.02])]
    xs += [np.r_[rng.normal(size=2), rng.uniform(-1.0, 1.0), rng.uniform(-4, 4), rng.normal(scale=0.1, size=2)]]
    return xs


def test_heading_outputs_have_a_regular_decoupling_matrix_at_every_heading() -> None:
    lin = linearize_model(RemusDiveTurnNonlinear(outputs=("psi", "z")).symbolic())
    assert tuple(lin.relative_degrees) == (2, 3)
    thesis = linearize_model(RemusDiveTurnNonlinear().symbolic())
    for x in _states():
        th = x[2]
        _, beta = lin.alpha_beta(x, np.zeros(0))
        hand = np.diag([B_R / math.cos(th), -U * math.cos(th) * B_S])
        np.testing.assert_allclose(beta, hand, rtol=BETA_RTOL, atol=0.0)
        assert np.linalg.det(beta) == pytest.approx(-U * B_R * B_S, rel=1e-12)
        _, beta_yz = thesis.alpha_beta(x, np.zeros(0))
        # the thesis's (y, z): det β ∝ cos ψ cos θ, zero on the east/west legs
        assert np.linalg.det(beta_yz) == pytest.approx(-7.2708 * math.cos(x[3]) * math.cos(th), rel=1e-4, abs=1e-6)


def test_heading_output_is_the_ned_heading_and_the_models_h() -> None:
    p = RemusVehicleDiveTurn(outputs=("psi", "z"))
    assert p.output_names == ("psi [rad]", "z [m]")
    for _ in range(40):  # a turn (to port: ∂ṙ/∂δr < 0) and a dive: 2 s with 5° rudder and 3° stern plane about trim
        y = p.step(np.radians([5.0, 3.0]), 0.05)
    ned = p.ned_state
    assert ned[5] < -math.radians(3)  # it turned
    np.testing.assert_array_equal(y, [ned[5], ned[2] - p.origin[1]])  # the NED heading itself, the depth
    x = p.state
    h = np.array([x[3], x[1]])  # (6.16)'s h = (ψ, z) at the mapped state
    np.testing.assert_array_equal(y, h)
    assert x[2] == pytest.approx(ned[4] - p.trim_point.state[4], abs=1e-15)  # θ still about trim


def test_guidance_needs_the_heading_outputs() -> None:
    with pytest.raises(ScenarioError, match=r"plant\.outputs.*must include 'psi'"):
        load_scenario(NAME, ['plant.outputs=["y", "z"]'])
    with pytest.raises(ScenarioError, match=r'plant\.outputs\] expected \["y", "z"\] or \["psi", "z"\]'):
        load_scenario(NAME, ['plant.outputs=["z", "psi"]'])
    assert load_scenario(NAME)["plant"]["outputs"] == ["psi", "z"]


@pytest.mark.slow
def test_the_nmpc_lawnmower_completes_the_survey() -> None:
    tr = run_config(load_scenario(NAME))
    path = tr.path_metrics()
    assert path["completed"], path
    assert path["cross_track_rms"] < CROSS_TRACK_RMS_MAX, path
    assert path["cross_track_max"] < CROSS_TRACK_MAX, path
    assert abs(tr.y[1, -1] - 5.0) < DEPTH_TOL
    lim = load_scenario(NAME)["constraints"]
    assert np.all(tr.u >= np.asarray(lim["u_min"])[:, None]) and np.all(tr.u <= np.asarray(lim["u_max"])[:, None])
    assert tr.qp_ok.all() and "singular_beta" not in tr.qp_status
