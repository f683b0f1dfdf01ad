"""Sensors (``[sensors]``, :mod:`auvsim.sensors`): noise statistics, the hold, seeding, what the controller sees,
what the trajectory keeps, and bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from bad_input import exit2 as _exit2
from bad_input import scenario_file as _file
from hypothesis import given, settings
from hypothesis import strategies as st

from auvsim.build import build, run_config, run_spec
from auvsim.errors import ScenarioError
from auvsim.registry import make_plant
from auvsim.scenario import SCENARIO_DIR, _read, load_scenario, validate
from auvsim.sensors import SensorChannel, SensorSuite
from auvsim.trajectory import Trajectory

SISO = "extrudersiso_cmpc_qpcase1"  # one output "SME", dt = 0.1 s, builds in milliseconds
MIMO = "extruder_cmpc_case1"  # outputs "SME", "torque"
#: samples of the statistics tests
N_STAT = 40_000
#: a mean, a standard deviation and a lag-1 autocorrelation estimated from N independent normal samples have standard
#: errors σ/√N, σ/√(2N) and 1/√N; 5 standard errors is a false alarm once in ~1.7 million runs (and the seeds are fixed)
Z = 5.0


def _suite(sigma=0.0, bias=0.0, every=1, q=1, index=0, seed=0, dt=0.1) -> SensorSuite:
    return SensorSuite([SensorChannel(index, "y [m]", "sensors.y", sigma, bias, every, None)], q, dt, seed)


def _series(suite: SensorSuite, y: np.ndarray, dt: float) -> np.ndarray:
    """measure() at t_k = kΔt of y (q, K), as the runner calls it."""
    suite.reset()
    return np.stack([suite.measure(k * dt, y[:, k]) for k in range(y.shape[1])], axis=1)


def _lag1(e: np.ndarray) -> float:
    e = e - e.mean()
    return float(np.dot(e[:-1], e[1:]) / np.dot(e, e))


# ------------------------------------------------------------------------------------------ the noise model
@pytest.mark.parametrize(("sigma", "bias"), [(0.02, 0.05), (math.radians(0.3), -0.01), (1.5, 0.0)])
def test_noise_has_the_mean_bias_the_std_sigma_and_is_white(sigma: float, bias: float) -> None:
    y = np.linspace(-3.0, 7.0, N_STAT)[None, :]  # a moving output: the error must not depend on it
    err = (_series(_suite(sigma, bias, seed=11), y, 0.1) - y)[0]
    assert abs(err.mean() - bias) < Z * sigma / math.sqrt(N_STAT)
    assert abs(err.std() - sigma) < Z * sigma / math.sqrt(2 * N_STAT)
    assert abs(_lag1(err)) < Z / math.sqrt(N_STAT)


def test_a_slow_sensor_holds_each_sample_and_its_samples_are_white() -> None:
    dt, every = 0.05, 20  # a 1 Hz position fix in a 20 Hz loop
    K = 20 * 4000
    y = np.zeros((1, K))
    meas = _series(_suite(0.7, 0.2, every=every, seed=5, dt=dt), y, dt)[0]
    changes = np.flatnonzero(np.diff(meas)) + 1
    np.testing.assert_array_equal(changes, np.arange(every, K, every))  # new values only at t = 0, 1, 2, … s
    samples = meas[::every]
    n = samples.size
    assert abs(samples.mean() - 0.2) < Z * 0.7 / math.sqrt(n)
    assert abs(samples.std() - 0.7) < Z * 0.7 / math.sqrt(2 * n)
    assert abs(_lag1(samples)) < Z / math.sqrt(n)


def test_the_hold_delivers_the_output_at_the_last_sample_instant() -> None:
    """Noise-free, the measurement of a ramp y = t is the zero-order hold of the ramp at the sensor's instants
    (written out: t_s = ⌊t/T⌋·T with T = 1/rate), plus the bias."""
    dt, rate = 0.05, 4.0  # T = 0.25 s = 5 control steps
    K = 101
    t = np.arange(K) * dt
    suite = SensorSuite.from_config({"seed": 0, "y": {"bias": 0.5, "rate": rate}}, ["y [m]"], dt)
    meas = _series(suite, t[None, :], dt)[0]
    hold = np.array([int(k // 5) * 5 * dt for k in range(K)])
    np.testing.assert_allclose(meas, hold + 0.5, rtol=0, atol=1e-12)
    assert meas[0] == 0.5  # the first sample at t = 0


def test_a_sensor_faster_than_the_loop_samples_at_every_control_instant() -> None:
    suite = SensorSuite.from_config({"y": {"sigma": 0.1, "rate": 50.0}}, ["y [m]"], 0.1)
    meas = _series(suite, np.zeros((1, 200)), 0.1)[0]
    assert np.all(np.diff(meas) != 0)


def test_same_seed_same_noise_different_seed_different_and_channels_independent() -> None:
    names = ["a [m]", "b [m]"]
    y = np.zeros((2, 500))

    def meas(table: dict) -> np.ndarray:
        return _series(SensorSuite.from_config(table, names, 0.1), y, 0.1)

    one = meas({"seed": 3, "a": {"sigma": 1.0}})
    assert np.array_equal(one, meas({"seed": 3, "a": {"sigma": 1.0}}))
    assert not np.array_equal(one[0], meas({"seed": 4, "a": {"sigma": 1.0}})[0])
    # a sensor on another output leaves this one's noise as it was (one stream per output)
    both = meas({"seed": 3, "a": {"sigma": 1.0}, "b": {"sigma": 1.0}})
    np.testing.assert_array_equal(both[0], one[0])
    assert not np.array_equal(both[0], both[1])
    np.testing.assert_array_equal(one[1], 0.0)  # no sensor: measured exactly


# ------------------------------------------------------------------------------------------ the closed loop
class _Spy:
    """Delegates to a controller and keeps every ``meas.y`` it is given."""

    def __init__(self, inner) -> None:
        self.inner, self.seen = inner, []

    def reset(self, y0, u0) -> None:
        self.inner.reset(y0, u0)

    def step(self, meas, r):
        self.seen.append(np.array(meas.y, copy=True))
        return self.inner.step(meas, r)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _spied(name: str, overrides: list[str]) -> tuple[Trajectory, np.ndarray]:
    spec = build(load_scenario(name, overrides))
    spy = _Spy(spec.controller)
    spec.controller = spy
    traj = run_spec(spec)
    return traj, np.stack(spy.seen, axis=1)


NOISY = ["simulation.duration=3.0", "sensors.SME={sigma = 0.05, bias = 0.02, rate = 5}", "sensors.seed=2"]


def test_the_controller_sees_the_measurement_and_the_trajectory_keeps_the_truth() -> None:
    traj, seen = _spied(SISO, NOISY)
    np.testing.assert_array_equal(seen, traj.y_meas)  # what the controller got is what y_meas records
    assert not np.allclose(traj.y_meas, traj.y)
    np.testing.assert_array_equal(np.flatnonzero(np.diff(traj.y_meas[0])) + 1, np.arange(2, traj.n_samples, 2))
    # y is the plant's own output: the plant alone, driven by the recorded inputs, reproduces it
    plant = make_plant("extruder_siso")
    y = [np.asarray(plant.reset(), dtype=float)]
    for k in range(traj.n_samples - 1):
        y.append(np.asarray(plant.step(traj.u[:, k], 0.1), dtype=float))
    np.testing.assert_array_equal(np.stack(y, axis=1), traj.y)
    m = traj.metrics()
    assert [s["name"] for s in m["sensors"]] == ["SME"] and m["sensors"][0]["key"] == "sensors.SME"
    assert traj.meta["sensors"]["SME"] == {"key": "sensors.SME", "sigma": 0.05, "bias": 0.02, "rate": 5.0, "every": 2}


def test_without_sensors_nothing_changes_and_an_ideal_sensor_changes_no_result() -> None:
    plain, seen = _spied(SISO, ["simulation.duration=3.0"])
    assert plain.y_meas.shape == (0, plain.n_samples) and "sensors" not in plain.metrics()
    np.testing.assert_array_equal(seen, plain.y)
    ideal = run_config(load_scenario(SISO, ["simulation.duration=3.0", "sensors.SME={}"]))
    for a in ("y", "u", "udot", "xhat", "x"):
        np.testing.assert_array_equal(getattr(ideal, a), getattr(plain, a), err_msg=a)
    np.testing.assert_array_equal(ideal.y_meas, plain.y)


def test_noise_std_keeps_its_meaning_and_sensors_measure_on_top_of_it() -> None:
    """``simulation.noise_std`` is noise the trajectory's y has always carried; a sensor adds to that y."""
    base = ["simulation.duration=2.0", "simulation.noise_std=0.01"]
    old, seen = _spied(SISO, base)
    np.testing.assert_array_equal(seen, old.y)  # as before sensors: the controller sees y (noise included)
    both, seen2 = _spied(SISO, [*base, "sensors.SME={bias = 0.3}"])
    np.testing.assert_array_equal(both.y_meas, both.y + 0.3)
    np.testing.assert_array_equal(seen2, both.y_meas)


def test_npz_round_trip_keeps_the_measurement(tmp_path: Path) -> None:
    traj = run_config(load_scenario(MIMO, ["simulation.duration=1.0", "sensors.torque={sigma = 0.1}"]))
    back = Trajectory.load(traj.save(tmp_path / "a.npz"))
    np.testing.assert_array_equal(back.y_meas, traj.y_meas)
    np.testing.assert_array_equal(back.y, traj.y)
    np.testing.assert_array_equal(back.y_meas[0], traj.y[0])  # SME has no sensor
    assert back.meta["sensors"] == traj.meta["sensors"]
    assert back.metrics() == traj.metrics()
    plain = run_config(load_scenario(MIMO, ["simulation.duration=1.0"]))
    with np.load(plain.save(tmp_path / "b.npz")) as z:
        assert "y_meas" not in z.files  # a run without sensors writes the file it wrote before them
    assert Trajectory.load(tmp_path / "b.npz").y_meas.shape == (0, plain.n_samples)


def test_the_recording_has_the_measurement_beside_the_truth(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    from auvsim.recording import entity_paths, record_trajectory

    traj = run_config(load_scenario(MIMO, ["simulation.duration=1.0", "sensors.SME={sigma = 0.1, rate = 5}"]))
    paths = entity_paths(traj)
    assert {"outputs/SME/y", "outputs/SME/y_meas", "outputs/torque/y_meas"} <= set(paths)
    path = record_trajectory(traj, tmp_path / "run.rrd")
    got: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            got.setdefault(chunk.entity_path.lstrip("/"), []).extend(
                zip(batch.column("sample").to_pylist(), batch.column("Scalars:scalars").to_pylist(), strict=True)
            )
    ym = np.array([v[0] for _, v in sorted(got["outputs/SME/y_meas"])])
    y = np.array([v[0] for _, v in sorted(got["outputs/SME/y"])])
    np.testing.assert_array_equal(ym, traj.y_meas[0])
    np.testing.assert_array_equal(y, traj.y[0])
    plain = run_config(load_scenario(MIMO, ["simulation.duration=1.0"]))
    assert not any(p.endswith("y_meas") for p in entity_paths(plain))


# ------------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("name", "doc", "needles"),
    [
        (SISO, {"sensors.SME.sigma": -0.1}, ("[sensors.SME.sigma]", "≥ 0")),
        (SISO, {"sensors.SME.bias": float("nan")}, ("[sensors.SME.bias]", "NaN")),
        (SISO, {"sensors.SME.bias": float("inf")}, ("[sensors.SME.bias]", "finite")),
        (SISO, {"sensors.SME.rate": 0.0}, ("[sensors.SME.rate]", "> 0")),
        (SISO, {"sensors.SME.rate": -2.0}, ("[sensors.SME.rate]", "> 0")),
        (SISO, {"sensors.SME.rate": 3.0}, ("[sensors.SME.rate]", "whole number of control steps")),
        (SISO, {"sensors.SME.noise": 0.1}, ("[sensors.SME.noise]", "unknown key")),
        (SISO, {"sensors.SME.sigma": "0.1 deg"}, ("[sensors.SME.sigma]", "'deg'")),
        (SISO, {"sensors.SME.sigma": [0.1, 0.2]}, ("[sensors.SME.sigma]", "expected 1 value (", "got 2")),
        (SISO, {"sensors.torque.sigma": 0.1}, ("[sensors.torque]", "no output named 'torque'", "SME")),
        (SISO, {"sensors.depth.sigma": 0.1}, ("[sensors.depth]", "REMUS instrument")),
        (SISO, {"sensors.seed": 2}, ("[sensors]", "at least one sensor")),
        (SISO, {"sensors.seed": -1, "sensors.SME.sigma": 0.1}, ("[sensors.seed]", "≥ 0")),
        ("cstr_nmpctaylor_inputlimits", {"sensors.h.sigma": 0.1}, ("[sensors]", "nmpctaylor")),
        ("remus_impc_dive10", {"sensors.dvl.sigma": 0.01}, ("[sensors.dvl]", "none of them", "z, theta, psi")),
        (
            "remus_impc_dive10",
            {"sensors.depth.sigma": 0.02, "sensors.z.sigma": 0.01},
            ("[sensors.z]", "already measured by [sensors.depth]"),
        ),
        ("remus_impc_dive10", {"sensors.ahrs.sigma": [0.1, 0.2, 0.3]}, ("[sensors.ahrs.sigma]", "1 or 2 values")),
        ("remus_impc_dive10", {"sensors.depth.sigma": "0.1 deg"}, ("[sensors.depth.sigma]", "angle unit 'deg'")),
        ("remus_impc_dive10", {"sensors.position.rate": 1.0}, ("[sensors.position]", "x, y")),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_bad_sensor_input_exits_2_naming_the_key(tmp_path: Path, capsys, name: str, doc: dict, needles) -> None:
    path = _file(tmp_path, name, doc)
    _exit2(["run", str(path)], capsys, *needles)


def test_bad_sensor_override_exits_2(capsys) -> None:
    _exit2(["run", SISO, "--set", "sensors.SME.sigma=-1"], capsys, "[sensors.SME.sigma]", "≥ 0")
    _exit2(["run", SISO, "--set", "sensors.nope={sigma = 0.1}"], capsys, "[sensors.nope]", "no output named")


# ------------------------------------------------------------------------------------------ schema property
_SIGMA = st.floats(0.0, 10.0, allow_nan=False)
_BIAS = st.floats(-100.0, 100.0, allow_nan=False)
#: rates valid at dt = 0.1 s: the loop's rate and faster, or 1/(n·dt)
_RATE = st.one_of(st.floats(10.0, 1e3), st.integers(2, 50).map(lambda n: 1.0 / (n * 0.1)))


def _raw(table: dict) -> dict:
    raw = _read(SCENARIO_DIR / f"{MIMO}.toml")
    raw["sensors"] = table
    return raw


@settings(max_examples=60, deadline=None)
@given(
    sme=st.fixed_dictionaries({}, optional={"sigma": _SIGMA, "bias": _BIAS, "rate": _RATE}),
    torque=st.one_of(st.none(), st.fixed_dictionaries({"sigma": _SIGMA})),
    seed=st.integers(0, 2**31),
)
def test_valid_sensor_tables_round_trip(sme: dict, torque: dict | None, seed: int) -> None:
    table = {"seed": seed, "SME": sme, **({"torque": torque} if torque is not None else {})}
    cfg = validate(_raw(table))
    suite = SensorSuite.from_config(cfg["sensors"], ["SME", "torque"], 0.1)
    assert suite is not None and suite.seed == seed
    got = suite.describe()
    assert set(got) == {"SME", *(["torque"] if torque is not None else [])}
    assert got["SME"]["sigma"] == sme.get("sigma", 0.0) and got["SME"]["bias"] == sme.get("bias", 0.0)
    rate = sme.get("rate")
    assert got["SME"]["rate"] == rate
    assert got["SME"]["every"] == (1 if rate is None or rate >= 10.0 else round(1.0 / (rate * 0.1)))


@settings(max_examples=60, deadline=None)
@given(
    key=st.sampled_from(["sigma", "bias", "rate"]),
    value=st.one_of(
        st.floats(max_value=-1e-9), st.just(float("nan")), st.just(float("inf")), st.just(0.0), st.just("x")
    ),
)
def test_invalid_sensor_values_name_their_key(key: str, value) -> None:
    valid = (key == "bias" and isinstance(value, float) and math.isfinite(value)) or (key == "sigma" and value == 0.0)
    try:
        validate(_raw({"SME": {key: value}}))
    except ScenarioError as exc:
        assert not valid
        assert exc.key == f"sensors.SME.{key}"
    else:
        assert valid
