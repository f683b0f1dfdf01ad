"""The closed loop's shared pieces (auvsim.loop): one run and B runs read disturbances and noise the same way."""

from __future__ import annotations

import numpy as np

from auvsim.loop import (
    NOISE_CHUNK,
    Disturbance,
    Disturbances,
    MeasurementNoise,
    diverged,
    divergence_stop,
    input_rate,
    saturate,
)


def test_old_import_paths_name_the_same_objects() -> None:
    import auvsim.batch.runner as br
    import auvsim.loop as loop
    import auvsim.runner as runner
    import auvsim.schedule as schedule
    from auvsim.plants.bounds import input_bounds

    assert runner.Disturbance is loop.Disturbance and runner.DIVERGENCE_BOUND == loop.DIVERGENCE_BOUND
    assert runner.Schedule is schedule.Schedule and br.BatchSchedule is schedule.BatchSchedule
    assert runner._input_bounds is input_bounds


def test_disturbances_of_one_run_are_the_batch_rows() -> None:
    runs = [
        [Disturbance("output", np.array([1.0, 2.0]), 0.5, 1.5), Disturbance("input", np.array([3.0]), 0.0)],
        [Disturbance("output", np.array([-1.0, 0.25]), 1.0)],
    ]
    batch = Disturbances(runs, "output", 2)
    singles = [Disturbances([ds], "output", 2, single=True) for ds in runs]
    y = np.array([[0.1, 0.2], [0.3, 0.4]])
    for t in (0.0, 0.5 - 1e-13, 0.5, 1.0, 1.5 - 2e-12, 1.5, 9.0):
        got = batch.add(t, y)
        for i, one in enumerate(singles):
            want = y[i] + sum((d.value(t) for d in runs[i] if d.kind == "output" and d.value(t) is not None), 0.0)
            np.testing.assert_array_equal(one.add(t, y[i]), want)
            np.testing.assert_array_equal(got[i], want)


def test_noise_is_one_draw_per_sample_time_of_each_runs_stream() -> None:
    q, K = 3, NOISE_CHUNK + 5
    noise = MeasurementNoise([0.5, None, np.array([0.0, 1.0, 2.0])], [7, 8, 9], q)
    rngs = {0: np.random.default_rng(7), 2: np.random.default_rng(9)}
    std = {0: np.full(q, 0.5), 2: np.array([0.0, 1.0, 2.0])}
    for k in range(K):
        got = noise.add(k, np.zeros((3, q)), slice(None))
        for i in (0, 2):
            np.testing.assert_array_equal(got[i], std[i] * rngs[i].standard_normal(q))
        np.testing.assert_array_equal(got[1], np.zeros(q))


def test_input_rate_is_the_controllers_own_unless_clipped() -> None:
    udot = np.array([[1.0, 2.0], [3.0, 4.0]])
    u = np.array([[0.1, 0.2], [0.3, 0.4]])
    u_sat = saturate(u, (np.full(2, -1.0), np.array([1.0, 0.35])))
    rate, same = input_rate(u_sat, u, udot, np.zeros((2, 2)), np.array([True, True]), 0.1)
    assert same.tolist() == [True, False]
    np.testing.assert_array_equal(rate[0], udot[0])
    np.testing.assert_array_equal(rate[1], u_sat[1] / 0.1)
    one, one_same = input_rate(u_sat[1], u[1], udot[1], np.zeros(2), True, 0.1)
    np.testing.assert_array_equal(one, rate[1])
    assert not one_same


def test_divergence_names_the_first_offending_output() -> None:
    y = np.array([[0.0, 1.0], [np.nan, 2e9]])
    assert diverged(y).tolist() == [False, True]
    msg, t, quantity = divergence_stop(y[1], 2.5, ["depth", "pitch"])
    assert quantity == "y[0]" and t == 2.5 and msg.startswith("the simulation diverged at t = 2.5 s: depth = ")
    assert msg.endswith("depth = nan")  # a plain number, not numpy's repr (np.float64(nan))
    msg, _, quantity = divergence_stop(np.array([0.0, 3661215937.79]), 1.0, ["depth", "pitch"])
    assert quantity == "y[1]" and msg.endswith("pitch = 3661215937.79") and "np." not in msg
