"""What the runner records as the input: what the plant applied (``u``), the command (``u_cmd``) where they
differ, violations on the applied input, and the controllers' ``u_prev`` = the saturated command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.remus.diveturn_vehicle import RemusVehicleDiveTurn
from auvsim.remus.missions import RemusMission
from auvsim.runner import Disturbance, Schedule, run
from auvsim.trajectory import Trajectory
from controllers.base import Measurement, Move
from controllers.models import LinearModel

FIN_MAX = math.radians(15.0)
DT = 0.1


class Fixed:
    """A controller that commands the same u (or u̇) at every sample and remembers its u_prev."""

    def __init__(self, u=None, udot=None) -> None:
        self.u = None if u is None else np.asarray(u, dtype=float)
        self.udot = None if udot is None else np.asarray(udot, dtype=float)
        self.u_prev: list[np.ndarray] = []

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self.u_prev = []

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        self.u_prev.append(np.array(meas.u_prev, dtype=float))
        if self.u is not None:
            return Move(u=self.u.copy())
        return Move(udot=self.udot.copy())


@pytest.fixture(scope="module")
def mission() -> RemusMission:
    return RemusMission(outputs=("z", "psi"))


def _run(plant, ctrl, duration=1.0, limits=None, disturbances=()) -> Trajectory:
    q = plant.reset().size
    return run(
        plant,
        ctrl,
        duration=duration,
        dt=DT,
        setpoint=Schedule([0.0], np.zeros((1, q))),
        limits=limits,
        disturbances=disturbances,
    )


def test_vehicle_protocol(mission: RemusMission) -> None:
    assert mission.input_range == ((-FIN_MAX, FIN_MAX), (-FIN_MAX, FIN_MAX))
    mission.reset()
    np.testing.assert_array_equal(mission.applied_input, mission.u0)
    mission.step(np.array([0.5, -0.01]), DT)
    np.testing.assert_array_equal(mission.applied_input, [FIN_MAX, -0.01])
    # the slewed fins lag the clipped command: 20 °/s for 0.1 s from the trim rudder angle
    assert mission.fins[0] == pytest.approx(mission.u0[0] + math.radians(20.0) * DT)


def test_command_beyond_the_fin_travel_is_recorded_as_applied(mission: RemusMission) -> None:
    cmd = np.array([0.5, -0.4])  # 28.6°, −22.9°: beyond ±15°
    limits = {"u_min": [-0.2, -0.2], "u_max": [0.2, 0.2]}
    ctrl = Fixed(u=cmd)
    tr = _run(mission, ctrl, limits=limits)
    assert np.all(np.abs(tr.u) <= FIN_MAX)
    np.testing.assert_array_equal(tr.u, np.tile([[FIN_MAX], [-FIN_MAX]], tr.n_samples))
    np.testing.assert_array_equal(tr.u_cmd, np.tile(cmd[:, None], tr.n_samples))
    np.testing.assert_array_equal(tr.command, tr.u_cmd)
    # violations on what the fins were told after the clip (15° − 0.2 rad), not on the 0.5 rad command
    v = tr.violations()
    assert v["u_max"] == pytest.approx(FIN_MAX - 0.2)
    assert v["u_min"] == pytest.approx(FIN_MAX - 0.2)
    # udot is the rate of the applied input: one jump from the trim fins, then 0
    np.testing.assert_allclose(tr.udot[:, 0], (tr.u[:, 0] - mission.u0) / DT)
    np.testing.assert_array_equal(tr.udot[:, 1:], 0.0)
    # the controller sees the saturated command as u_prev
    np.testing.assert_array_equal(ctrl.u_prev[0], mission.u0)
    for up in ctrl.u_prev[1:]:
        np.testing.assert_array_equal(up, [FIN_MAX, -FIN_MAX])
    m = tr.metrics()["input_applied"]
    assert m["samples_differing"] == tr.n_samples
    assert m["max_difference"] == pytest.approx(0.5 - FIN_MAX)


def test_integrated_command_does_not_wind_up_beyond_the_fins(mission: RemusMission) -> None:
    ctrl = Fixed(udot=[1.0, 0.0])  # 1 rad/s on the rudder: hits 15° within 3 samples
    tr = _run(mission, ctrl, duration=2.0)
    assert np.max(tr.u[0]) == FIN_MAX
    # the command is the saturated previous input plus one step: at most fin_max + Δt·u̇
    assert np.max(tr.command[0]) == pytest.approx(FIN_MAX + DT * 1.0)
    assert np.all(np.asarray(ctrl.u_prev)[:, 0] <= FIN_MAX)
    sat = tr.u[0] == FIN_MAX
    np.testing.assert_array_equal(tr.udot[0, np.flatnonzero(sat)[1:]], 0.0)


def test_commands_inside_the_travel_store_no_u_cmd(mission: RemusMission) -> None:
    ctrl = Fixed(udot=[0.01, -0.02])
    tr = _run(mission, ctrl)
    assert tr.u_cmd.shape == (0, tr.n_samples)
    np.testing.assert_array_equal(tr.command, tr.u)
    np.testing.assert_array_equal(tr.udot, np.tile([[0.01], [-0.02]], tr.n_samples))  # the controller's own
    assert tr.metrics()["input_applied"] == {"samples_differing": 0, "max_difference": 0.0}


def test_diveturn_reports_deflections_about_trim() -> None:
    plant = RemusVehicleDiveTurn()
    trim = plant.fins_trim
    (lo0, hi0), (lo1, hi1) = plant.input_range
    assert (lo0, hi0) == pytest.approx((-FIN_MAX - trim[0], FIN_MAX - trim[0]))
    assert (lo1, hi1) == pytest.approx((-FIN_MAX - trim[1], FIN_MAX - trim[1]))
    plant.reset()
    np.testing.assert_array_equal(plant.applied_input, [0.0, 0.0])
    plant.step(np.array([0.01, -1.0]), DT)
    np.testing.assert_array_equal(plant.applied_input, [0.01, lo1])  # exact when not clipped
    np.testing.assert_allclose(plant.vehicle.applied_input, [trim[0] + 0.01, -FIN_MAX])


def _linear_plant():
    from auvsim.plants.linear import LinearPlant

    return LinearPlant(LinearModel(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]])))


def test_input_disturbance_is_part_of_the_recorded_input() -> None:
    plant = _linear_plant()
    assert getattr(plant, "input_range", None) is None
    ctrl = Fixed(udot=[0.5])
    dist = Disturbance("input", np.array([2.0]), start=0.5)
    tr = _run(plant, ctrl, disturbances=[dist])
    on = tr.t >= 0.5 - 1e-9
    np.testing.assert_allclose(tr.u[0], tr.u_cmd[0] + 2.0 * on)
    np.testing.assert_allclose(tr.u_cmd[0], 0.5 * DT * (np.arange(tr.n_samples) + 1))
    # the disturbance is unmeasured: u_prev (the controller's base) stays the command
    np.testing.assert_allclose(np.asarray(ctrl.u_prev)[1:, 0], tr.u_cmd[0, :-1])
    k = int(np.flatnonzero(on)[0])
    assert tr.udot[0, k] == pytest.approx(0.5 + 2.0 / DT)  # the plant's input jumped
    np.testing.assert_array_equal(tr.udot[0, :k], 0.5)


def test_u_cmd_round_trips_and_old_files_load(mission: RemusMission, tmp_path) -> None:
    tr = _run(mission, Fixed(u=[0.5, -0.4]), limits={"u_max": [0.2, 0.2]})
    back = Trajectory.load(tr.save(tmp_path / "run.npz"))
    np.testing.assert_array_equal(back.u_cmd, tr.u_cmd)
    np.testing.assert_array_equal(back.u, tr.u)
    assert back.violations() == tr.violations()
    part = tr.truncated(4)
    assert part.u_cmd.shape == (2, 4) and part.u.shape == (2, 4)
    # a file written before u_cmd existed: every array but u_cmd
    with np.load(tmp_path / "run.npz") as z:
        old = {k: z[k] for k in z.files if k != "u_cmd"}
    np.savez_compressed(tmp_path / "old.npz", **old)
    legacy = Trajectory.load(tmp_path / "old.npz")
    assert legacy.u_cmd.shape == (0, tr.n_samples)
    np.testing.assert_array_equal(legacy.command, tr.u)
    np.testing.assert_array_equal(legacy.truncated(3).u_cmd, np.zeros((0, 3)))
    # a trajectory with no u_cmd rows round-trips as such
    same = _run(mission, Fixed(udot=[0.0, 0.0]))
    assert Trajectory.load(same.save(tmp_path / "same.npz")).u_cmd.shape == (0, same.n_samples)


def test_u_cmd_of_the_wrong_shape_is_refused() -> None:
    from auvsim.errors import AuvsimError

    tr = _run(_linear_plant(), Fixed(udot=[0.0]))
    with pytest.raises(AuvsimError, match="u_cmd"):
        Trajectory(
            **{
                a: getattr(tr, a)
                for a in (
                    "t",
                    "y",
                    "r",
                    "u",
                    "udot",
                    "xhat",
                    "x",
                    "qp_solved",
                    "qp_iterations",
                    "qp_time",
                    "qp_active",
                    "qp_ok",
                )
            },
            u_cmd=np.zeros((2, 3)),
        )
