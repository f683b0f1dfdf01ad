"""Rerun recordings read back with rerun's own reader (``rerun.chunk.RrdReader``, rerun-sdk 0.41)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from auvsim.build import run_config
from auvsim.errors import RecordingError, SimulationError
from auvsim.recording import (
    Recorder,
    check_writable,
    entity_paths,
    record_partial,
    record_trajectory,
)
from auvsim.registry import make_plant
from auvsim.runner import Schedule, run
from auvsim.scenario import load_scenario
from auvsim.trajectory import Trajectory
from controllers.base import Move

CONSTRAINED = [
    "simulation.duration=3",
    "constraints.udot_max=[0.05, 0.05]",
    "constraints.udot_min=[-0.05, -0.05]",
    "constraints.u_max=[0.9, 2.0]",
]


def _columns(chunk) -> dict[str, list]:
    """A chunk's columns as Python lists; time columns (durations, timestamps) as int64 nanoseconds."""
    batch = chunk.to_record_batch()
    out = {}
    for name, col in zip(batch.schema.names, batch.columns, strict=True):
        if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
            col = col.cast(pa.int64())
        out[name] = col.to_pylist()
    return out


def read_rrd(path: Path, store=None) -> dict[str, dict[str, list]]:
    """entity path (``#static`` appended for static chunks) -> column -> row values, over all chunks."""
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    for chunk in reader.stream(store=store):
        key = chunk.entity_path.lstrip("/") + ("#static" if chunk.is_static else "")
        for name, values in _columns(chunk).items():
            out[key][name].extend(values)
    return out


def scalar_series(data: dict, path: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time s, value) of a Scalars entity, sorted by time."""
    cols = data[path]
    t = np.array(cols["sim_time"], dtype=float) * 1e-9
    v = np.array([row[0] for row in cols["Scalars:scalars"]])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


@pytest.fixture(scope="module")
def constrained_run() -> Trajectory:
    return run_config(load_scenario("extruder_cmpc_case1", CONSTRAINED))


def expected_series(traj: Trajectory) -> dict[str, np.ndarray]:
    """What the recording must hold (series named by quantity), written out from the Trajectory's arrays."""
    exp = {}
    for i, ch in enumerate(("SME", "torque")):
        exp[f"outputs/{ch}/y"] = traj.y[i]
        exp[f"outputs/{ch}/r"] = traj.r[i]
    for i, ch in enumerate(("screw_speed", "pump_speed")):
        exp[f"inputs/{ch}/u"] = traj.u[i]
        exp[f"inputs/{ch}/udot"] = traj.udot[i]
    assert traj.xhat.shape[0] == 11  # the augmented state: the 9 model-state rates, then the 2 outputs
    for k in range(9):
        exp[f"observer/xhat/dxdt/x{k + 1}"] = traj.xhat[k]
    exp["observer/xhat/y/SME"] = traj.xhat[9]
    exp["observer/xhat/y/torque"] = traj.xhat[10]
    for k in range(traj.x.shape[0]):
        exp[f"plant/x/x{k + 1}"] = traj.x[k]
    exp["qp/iterations"] = traj.qp_iterations.astype(float)
    exp["qp/solve_time_us"] = traj.qp_time * 1e6
    exp["qp/active"] = traj.qp_active.astype(float)
    exp["qp/solved"] = traj.qp_solved.astype(float)
    return exp


def expected_limits(traj: Trajectory) -> dict[str, float]:
    out = {}
    for name in ("udot_min", "udot_max", "u_max"):
        for ch, v in zip(("screw_speed", "pump_speed"), traj.limits[name], strict=True):
            out[f"limits/{name}/{ch}"] = v
    return out


def test_recording_holds_every_documented_series(constrained_run: Trajectory, tmp_path: Path) -> None:
    traj = constrained_run
    path = record_trajectory(traj, tmp_path / "sub" / "run.rrd")
    assert path.exists() and path.stat().st_size > 0
    data = read_rrd(path)
    exp = expected_series(traj)
    lims = expected_limits(traj)
    assert sorted([*exp, *lims]) == entity_paths(traj)
    K = traj.n_samples
    assert K == 31
    assert traj.qp_solved.any() and traj.qp_active.any()  # the limits bind: QP statistics are not all zero
    for p, values in exp.items():
        assert p in data, f"missing entity {p}"
        t, v = scalar_series(data, p)
        assert v.size == K, p
        np.testing.assert_allclose(t, traj.t, atol=1e-9, err_msg=p)
        np.testing.assert_array_equal(v, values, err_msg=p)
        np.testing.assert_array_equal(np.sort(data[p]["sample"]), np.arange(K), err_msg=p)
    # a limit is a line over the run: two rows (first and last sample), not one per sample
    for p, v in lims.items():
        t, vals = scalar_series(data, p)
        np.testing.assert_allclose(t, [traj.t[0], traj.t[-1]], atol=1e-9, err_msg=p)
        np.testing.assert_array_equal(vals, [v, v], err_msg=p)
    # series styling and the run's metadata are static
    assert data["outputs/SME/y#static"]["SeriesLines:names"] == [["SME"]]
    info = data["run/info#static"]["TextDocument:text"][0][0]
    assert "extruder_cmpc_case1" in info
    assert not any(p.startswith("world") for p in data)  # no 3D scene for the extruder


def test_recording_has_the_blueprint(constrained_run: Trajectory, tmp_path: Path) -> None:
    with_bp = record_trajectory(constrained_run, tmp_path / "bp.rrd")
    without = record_trajectory(constrained_run, tmp_path / "nobp.rrd", blueprint=False)
    assert len(RrdReader(with_bp).blueprints()) == 1
    assert RrdReader(without).blueprints() == []
    bp = read_rrd(with_bp, store=RrdReader(with_bp).blueprints()[0])
    text = " ".join(str(v) for cols in bp.values() for k, vals in cols.items() if "name" in k.lower() for v in vals)
    for title in ("output SME", "input screw speed", "rate of pump speed [1/s]", "QP iterations"):
        assert title in text


def _rows(cols: dict, name: str) -> np.ndarray:
    """A component column with one instance per row as an array (rows, ...)."""
    return np.array([row[0] for row in cols[name]])


def _remus_trajectory(K: int = 40) -> Trajectory:
    t = np.arange(K) * 0.5
    x = np.zeros((12, K))
    x[0] = 1.5 * t  # north
    x[1] = 0.1 * t**1.5  # east
    x[2] = 2.0 * (1 - np.exp(-t / 5))  # depth
    x[4] = 0.1 * np.sin(t)  # pitch
    x[5] = 0.02 * t  # heading
    x[6] = 1.5
    y = x[[2, 4, 5]]
    r = np.vstack([np.full(K, 2.0), np.zeros(K), np.full(K, 0.5)])
    u = np.vstack([0.1 * np.sin(t), -0.05 * np.cos(t)])
    udot = np.gradient(u, t, axis=1)
    states = [
        "x [m]",
        "y [m]",
        "z [m]",
        "phi [rad]",
        "theta [rad]",
        "psi [rad]",
        "u [m/s]",
        "v [m/s]",
        "w [m/s]",
        "p [rad/s]",
        "q [rad/s]",
        "r [rad/s]",
    ]
    return Trajectory(
        t,
        y,
        r,
        u,
        udot,
        np.zeros((0, K)),
        x,
        np.ones(K, bool),
        np.full(K, 3),
        np.full(K, 1e-5),
        np.zeros(K, int),
        np.ones(K, bool),
        ["optimal"] * K,
        names={
            "outputs": ["z [m]", "theta [rad]", "psi [rad]"],
            "inputs": ["delta_r [rad]", "delta_s [rad]"],
            "states": states,
        },
        limits={"u_min": [-0.26, -0.26], "u_max": [0.26, 0.26]},
        meta={"scenario": "synthetic remus", "plant": "remus"},
    )


def test_remus_recording_has_the_vehicle_in_3d(tmp_path: Path) -> None:
    traj = _remus_trajectory()
    K = traj.n_samples
    data = read_rrd(record_trajectory(traj, tmp_path / "remus.rrd"))
    assert "world/vehicle/hull#static" in data and "Ellipsoids3D:half_sizes" in data["world/vehicle/hull#static"]
    assert "ViewCoordinates:xyz" in data["world#static"]
    pose = data["world/vehicle"]
    assert len(pose["sim_time"]) == K
    np.testing.assert_allclose(_rows(pose, "Transform3D:translation"), traj.x[:3].T, rtol=1e-6, atol=1e-6)
    quat = _rows(pose, "Transform3D:quaternion")
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-6)
    # yaw from the quaternion (x, y, z, w) equals ψ for the small pitch here (level roll)
    psi = np.arctan2(
        2 * (quat[:, 3] * quat[:, 2] + quat[:, 0] * quat[:, 1]), 1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
    )
    np.testing.assert_allclose(psi, traj.x[5], atol=1e-6)
    rudder = _rows(data["world/vehicle/rudder"], "Transform3D:quaternion")
    np.testing.assert_allclose(2 * np.arctan2(rudder[:, 2], rudder[:, 3]), traj.u[0], atol=1e-6)
    stern = _rows(data["world/vehicle/sternplane"], "Transform3D:quaternion")
    np.testing.assert_allclose(2 * np.arctan2(stern[:, 1], stern[:, 3]), traj.u[1], atol=1e-6)
    depth = _rows(data["world/setpoint/depth"], "Boxes3D:centers")
    np.testing.assert_allclose(depth[:, 2], 2.0)
    assert len(data["world/setpoint/heading"]["Arrows3D:vectors"]) == K
    strips = data["world/trail"]["LineStrips3D:strips"]
    assert len(strips) >= 2
    last = np.array(strips[-1][0])
    np.testing.assert_allclose(last[-1], traj.x[:3, -1], rtol=1e-6)
    for p in entity_paths(traj, degrees=True):
        assert scalar_series(data, p)[1].size == (2 if p.startswith("limits/") else K), p
    # angles: SI in the data, degrees in the ``_deg`` siblings the views plot
    np.testing.assert_allclose(scalar_series(data, "outputs/theta/y_deg")[1], np.degrees(traj.y[1]))
    np.testing.assert_allclose(scalar_series(data, "limits/u_max/delta_r_deg")[1], [np.degrees(0.26)] * 2)


def test_unwritable_path_is_a_clear_error_before_anything_runs(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    with pytest.raises(RecordingError, match="a_file"):
        check_writable(blocker / "run.rrd")
    with pytest.raises(RecordingError, match="directory"):
        check_writable(tmp_path)
    with pytest.raises(RecordingError):
        Recorder(blocker / "x" / "run.rrd", names={"outputs": ["y"], "inputs": ["u"]})
    ok = check_writable(tmp_path / "new" / "run.rrd")
    assert ok.parent.is_dir() and not ok.exists()  # the probe leaves no file behind


class _InterruptAt:
    """A controller holding u̇ = 0.01 that is "interrupted" (Ctrl-C) at sample ``k_stop``."""

    def __init__(self, k_stop: int) -> None:
        self.k_stop = k_stop
        self.k = 0

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self.k = 0
        self.r = u0.size

    def step(self, meas, r) -> Move:
        if self.k == self.k_stop:
            raise KeyboardInterrupt
        self.k += 1
        return Move(
            udot=np.full(self.r, 0.01),
            xhat=np.concatenate([meas.y, [self.k]]),
            solved=True,
            status="optimal",
            iterations=self.k,
            solve_time=1e-6 * self.k,
            active=self.k % 2,
        )


def test_interrupted_run_leaves_a_readable_recording(tmp_path: Path) -> None:
    plant = make_plant("extruder")
    names = {
        "outputs": list(plant.output_names),
        "inputs": list(plant.input_names),
        "states": list(plant.state_names),
    }
    with pytest.raises(SimulationError) as info:
        run(
            plant,
            _InterruptAt(7),
            duration=5.0,
            dt=0.1,
            setpoint=Schedule([0.0], [[1.0, 1.0]]),
            names=names,
            meta={"scenario": "fake"},
        )
    err = info.value
    assert err.quantity == "interrupt" and err.trajectory.n_samples == 7
    path = record_partial(err, tmp_path / "partial.rrd")
    data = read_rrd(path)
    traj = err.trajectory
    for p, values in (
        ("outputs/torque/y", traj.y[1]),
        ("inputs/screw_speed/u", traj.u[0]),
        ("observer/xhat/y/torque", traj.xhat[2]),  # [dx/dt[x1], y[SME], y[torque]]
        ("qp/iterations", np.arange(1, 8.0)),
    ):
        t, v = scalar_series(data, p)
        np.testing.assert_array_equal(v, values)
        np.testing.assert_allclose(t, np.arange(7) * 0.1, atol=1e-9)
    assert "interrupted" in data["run/info#static"]["TextDocument:text"][0][0]


def test_streaming_recorder_survives_an_exception(tmp_path: Path) -> None:
    path = tmp_path / "stream.rrd"
    names = {"outputs": ["y1", "y2"], "inputs": ["u1"]}
    with (
        pytest.raises(RuntimeError, match="boom"),
        Recorder(path, names=names, flush_every=4, limits={"u_max": [1.0]}) as rec,
    ):
        for k in range(11):
            rec.log_sample(
                k,
                0.25 * k,
                y=[k, -k],
                r=[1.0, 2.0],
                u=[0.1 * k],
                udot=[0.4],
                x=[k, 2 * k, 3 * k],
                qp_iterations=k,
                qp_solved=True,
            )
        raise RuntimeError("boom")
    data = read_rrd(path)
    t, v = scalar_series(data, "outputs/y2/y")
    np.testing.assert_allclose(t, 0.25 * np.arange(11))
    np.testing.assert_array_equal(v, -np.arange(11.0))
    # the limit: a row at the first sample and at the end of each of the 3 batches, not 11
    t_lim, v_lim = scalar_series(data, "limits/u_max/u1")
    np.testing.assert_allclose(t_lim, [0.0, 0.75, 1.75, 2.5])
    np.testing.assert_array_equal(v_lim, np.ones(4))
    # states without names are numbered x1, x2, ...
    np.testing.assert_array_equal(scalar_series(data, "plant/x/x3")[1], 3.0 * np.arange(11))
    with pytest.raises(RecordingError, match="needs 2 values"):
        Recorder(tmp_path / "bad.rrd", names=names).log_sample(0, 0.0, y=[1.0], r=[1, 2], u=[0], udot=[0])


class _FinRamp:
    """Ramp the rudder and the stern plane for 1 s, then hold."""

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        pass

    def step(self, meas, r) -> Move:
        return Move(udot=np.array([0.02, -0.02]) if meas.t < 1.0 else np.zeros(2))


def test_mujoco_remus_run_is_recognised_and_drawn(tmp_path: Path) -> None:
    plant = make_plant("remus")
    names = {
        "outputs": list(plant.output_names),
        "inputs": list(plant.input_names),
        "states": list(plant.state_names),
    }
    traj = run(plant, _FinRamp(), duration=3.0, dt=0.1, setpoint=Schedule([0.0], [[2.0, 0.0, 0.5]]), names=names)
    data = read_rrd(record_trajectory(traj, tmp_path / "remus.rrd"))
    pose = _rows(data["world/vehicle"], "Transform3D:translation")
    np.testing.assert_allclose(pose, traj.x[:3].T, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(_rows(data["world/setpoint/depth"], "Boxes3D:centers")[:, 2], 2.0)
    heading = _rows(data["world/setpoint/heading"], "Arrows3D:vectors")
    np.testing.assert_allclose(np.arctan2(heading[:, 1], heading[:, 0]), 0.5, atol=1e-6)


def test_a_stopped_runs_recording_keeps_every_array() -> None:
    """The trajectory a stopped run records is the partial one with every field (u_cmd included) and the reason."""
    from auvsim.recording import _with_stop

    K = 4
    z = np.zeros((1, K))
    traj = Trajectory(
        np.arange(K) * 0.1,
        z + 1.0,
        z,
        z + 0.5,
        z,
        np.zeros((0, K)),
        z,
        *(np.zeros(K, dtype=b) for b in (bool, int)),
        np.zeros(K),
        np.zeros(K, dtype=int),
        np.ones(K, dtype=bool),
        ["ok"] * K,
        u_cmd=z + 0.7,
    )
    out = _with_stop(SimulationError("diverged", time=0.3, quantity="y[0]", trajectory=traj))
    np.testing.assert_array_equal(out.u_cmd, traj.u_cmd)
    np.testing.assert_array_equal(out.u, traj.u)
    assert out.meta["stopped"] == "diverged"
