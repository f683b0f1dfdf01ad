"""Set-point reference models (auvsim.reference_model) against the LTI filter they reduce to, and as scenario keys."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from auvsim.build import build
from auvsim.errors import AuvsimError, ScenarioError
from auvsim.reference_model import ChannelModel, ReferenceModel
from auvsim.runner import Schedule
from auvsim.scenario import load_scenario

#: RK4 with substeps ≤ 0.01 s on poles ≤ 2 rad/s: local error ~(ωh)⁵ ≈ 3e-9 per step; scipy's lsim (exact ZOH
#: of a piecewise-constant input) is exact here, so the difference is RK4's global error, measured ≤ 1e-8
LTI_TOL = 1e-7
#: x_d's rate from first differences over one 0.01 s sample: exact for a rate-limited straight segment,
#: O(h·|ẍ_d|) at the joins
RATE_TOL = 1e-3


def _lti_step(omega: float, zeta: float, t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """ω³ / ((s + ω)(s² + 2ζωs + ω²)) driven by r, from rest at 0 (scipy's independent LTI simulation)."""
    den = np.polymul([1.0, omega], [1.0, 2 * zeta * omega, omega**2])
    _, y, _ = signal.lsim(signal.lti([omega**3], den), r, t, interp=False)  # ZOH: r is piecewise constant
    return y


@pytest.mark.parametrize("omega, zeta", [(0.5, 1.0), (1.0, 0.7), (2.0, 1.3)])
def test_unsaturated_model_is_the_lti_filter(omega: float, zeta: float) -> None:
    t = np.arange(0.0, 20.0 + 1e-9, 0.01)
    sched = Schedule([0.0, 3.0, 8.0], np.array([[1.0], [-2.0], [0.5]]))
    ref = ReferenceModel(sched, {0: ChannelModel(omega, zeta, start=0.0)})
    got = np.array([ref(tk)[0] for tk in t])
    want = _lti_step(omega, zeta, t, np.array([sched(tk)[0] for tk in t]))
    np.testing.assert_allclose(got, want, atol=LTI_TOL)


def test_rate_limit_start_and_untouched_channels() -> None:
    t = np.arange(0.0, 200.0 + 1e-9, 0.01)  # 67 s at the limit, then three poles at 0.15 rad/s settle
    sched = Schedule([0.0], np.array([[10.0, 3.0]]))
    ref = ReferenceModel(sched, {0: ChannelModel(0.15, 1.0, rate_max=0.15, start=0.0)})
    out = np.array([ref(tk) for tk in t])
    z = out[:, 0]
    rate = np.diff(z) / np.diff(t)
    assert rate.max() <= 0.15 + RATE_TOL and rate.min() >= -RATE_TOL
    assert np.isclose(rate.max(), 0.15, atol=RATE_TOL)  # the limit is reached: a 10 m dive at 0.15 m/s
    assert z[0] == 0.0 and abs(z[-1] - 10.0) < 1e-3  # starts at `start`, ends at the set-point
    assert np.all(out[:, 1] == 3.0)  # the other channel is the schedule itself
    # the state's velocity is the rate of x_d
    assert abs(ref.state()[1, 0]) < 1e-3


def test_default_start_is_the_first_setpoint_and_an_earlier_call_restarts() -> None:
    sched = Schedule([0.0, 1.0], np.array([[2.0], [5.0]]))
    ref = ReferenceModel(sched, {0: ChannelModel(1.0)})
    assert ref(0.0)[0] == 2.0  # at rest at r(0): no transient at the start
    late = [ref(tk)[0] for tk in np.arange(0.0, 5.0, 0.05)]
    again = [ref(tk)[0] for tk in np.arange(0.0, 5.0, 0.05)]  # t goes back to 0: the filter restarts
    assert late == again and 2.0 < late[-1] < 5.0


@pytest.mark.parametrize(
    "kw", [{"omega": 0.0}, {"omega": float("nan")}, {"omega": 1.0, "zeta": -1.0}, {"omega": 1.0, "rate_max": 0.0}]
)
def test_channel_model_refuses_bad_numbers(kw: dict) -> None:
    with pytest.raises(AuvsimError):
        ChannelModel(**kw)


def test_dive10_flies_the_smoothed_setpoint() -> None:
    spec = build(load_scenario("remus_impc_dive10"))
    r0 = spec.setpoint(0.0)
    assert r0[0] == 0.0  # the vehicle starts at the surface: so does x_d
    assert spec.setpoint.values[0, 0] == 10.0  # the scheduled target


@pytest.mark.parametrize(
    "override, key",
    [
        ("simulation.reference_model.depth.omega=1.0", "simulation.reference_model.depth"),
        ("simulation.reference_model.z.omega=-1.0", "simulation.reference_model.z.omega"),
        ("simulation.reference_model.z.rate_max=0.0", "simulation.reference_model.z.rate_max"),
        ('simulation.reference_model.z.start="2 deg"', "simulation.reference_model.z.start"),
        ("simulation.reference_model.z.speed=1.0", "simulation.reference_model.z"),
    ],
)
def test_bad_keys_are_named(override: str, key: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        build(load_scenario("remus_impc_dive10", [override]))
    assert key in str(exc.value)
