"""BatchReferenceModel against B single ReferenceModel: the same operations in the same order, so bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from auvsim.batch.reference import BatchReferenceModel
from auvsim.batch.runner import _setpoint_source
from auvsim.reference_model import ChannelModel, ReferenceModel
from auvsim.runner import Schedule

channel = st.builds(
    ChannelModel,
    omega=st.floats(0.05, 3.0),
    zeta=st.floats(0.3, 2.0),
    rate_max=st.one_of(st.none(), st.floats(0.01, 2.0)),
    start=st.one_of(st.none(), st.floats(-5.0, 5.0)),
)


@st.composite
def model(draw) -> ReferenceModel:
    S = draw(st.integers(1, 4))
    times = sorted(draw(st.lists(st.floats(0.0, 20.0), min_size=S, max_size=S)))
    times[0] = 0.0
    values = draw(st.lists(st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=2), min_size=S, max_size=S))
    return ReferenceModel(Schedule(times, np.array(values)), {0: draw(channel)})


@settings(max_examples=15, deadline=None)
@given(models=st.lists(model(), min_size=1, max_size=5), dt=st.sampled_from([0.05, 0.1, 0.013]))
def test_batch_equals_single_models_bit_for_bit(models: list[ReferenceModel], dt: float) -> None:
    batch = BatchReferenceModel.from_models(models)
    twins = [ReferenceModel(m.schedule, m.channels) for m in models]
    for k in range(int(15.0 / dt)):
        got = batch(k * dt)
        want = np.stack([m(k * dt) for m in twins])
        assert np.array_equal(got, want), k


def test_differing_channels_are_called_one_by_one() -> None:
    s = Schedule([0.0], np.array([[1.0, 2.0]]))
    a = ReferenceModel(s, {0: ChannelModel(0.5)})
    b = ReferenceModel(s, {1: ChannelModel(0.5)})
    assert isinstance(_setpoint_source([a, a]), BatchReferenceModel)
    src = _setpoint_source([a, b])
    assert not isinstance(src, BatchReferenceModel)
    np.testing.assert_array_equal(src(1.0), np.stack([a(1.0), b(1.0)]))
