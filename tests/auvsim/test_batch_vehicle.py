"""BatchVehicle: B REMUS bodies in one MuJoCo model against B single RemusVehicle runs (the scalar reference)."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.batch.vehicle import BatchVehicle
from auvsim.bench.batch_vehicle import _resident_mb
from auvsim.build import build
from auvsim.errors import PlantError, SimulationError
from auvsim.remus.current import GaussMarkov, OceanCurrent
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import RemusVehicle
from auvsim.runner import _input_bounds, run
from auvsim.scenario import load_scenario
from controllers.base import Measurement

#: forces against the scalar code: the same operations in the same order on arrays; what may differ is MuJoCo's
#: qfrc_bias of a body away from the origin (rounding of its grid offset) and numpy's transcendental functions
#: against libm's (Fossen's exp, atan2, sin, cos: an ulp) — far below 1e-12 of the force scale
FORCE_RTOL = 1e-12
#: a 10 s open-loop run: the same per-step arithmetic, differences of rounding only (measured ≈ 1e-14)
OPEN_LOOP_TOL = 1e-9
#: a 60 s closed loop: rounding differences pass through the controller's QP and observer (measured ≈ 1e-11)
CLOSED_LOOP_TOL = 1e-6

GM = OceanCurrent((0.2, 0.4, 0.0), GaussMarkov(5.0, 0.1, 3), 0.01)
CURRENTS = {"none": None, "constant": (0.3, -0.2, 0.05), "gauss_markov": GM}


def _random_states(rng: np.random.Generator, B: int) -> np.ndarray:
    x = np.zeros((B, 12))
    x[:, :3] = rng.uniform(-50, 50, (B, 3))
    x[:, 2] = rng.uniform(0, 30, B)
    x[:, 3:5] = rng.uniform(-0.6, 0.6, (B, 2))
    x[:, 5] = rng.uniform(-np.pi, np.pi, B)
    x[:, 6] = rng.uniform(0.3, 2.0, B)
    x[:, 7:9] = rng.uniform(-0.4, 0.4, (B, 2))
    x[:, 9:12] = rng.uniform(-0.8, 0.8, (B, 3))
    return x


def _singles(hd: str, B: int, current, scales=None, rate_limit=True) -> list[RemusVehicle]:
    return [
        RemusVehicle(
            hydrodynamics=hd,
            current=current,
            hydro_scale=None if scales is None else scales[i],
            rate_limit=rate_limit,
        )
        for i in range(B)
    ]


SCALES = [None, {"added_mass": 1.2}, {"crossflow_drag": 0.7, "buoyancy_offset": 3.0}, {"fin_lift": 0.8}, None]


@pytest.mark.parametrize("hd", ["prestero", "fossen"])
@pytest.mark.parametrize("cur", list(CURRENTS))
def test_forces_equal_single_vehicle(hd, cur):
    """qfrc_applied of every body after each of 3 physics steps = the single HydroApplier's at that body's state."""
    B = 5
    rng = np.random.default_rng(11)
    scales = SCALES if hd == "prestero" else None
    singles = _singles(hd, B, CURRENTS[cur], scales, rate_limit=False)
    bv = BatchVehicle.from_vehicles(singles)
    X = _random_states(rng, B)
    fins = rng.uniform(-0.25, 0.25, (B, 2))
    bv.reset(X)
    for i, v in enumerate(singles):
        v.reset(X[i])
    for _ in range(3):
        bv.physics_step(fins)
        F = bv.forces()
        for i, v in enumerate(singles):
            v.physics_step(fins[i])
            f1 = v.mj_data.qfrc_applied
            scale = max(1.0, float(np.abs(f1).max()))
            assert np.abs(F[i] - f1).max() <= FORCE_RTOL * scale, (i, F[i], f1)
    assert not bv.diverged.any()


@pytest.mark.parametrize("hd", ["prestero", "fossen"])
def test_open_loop_equals_single_runs(hd):
    """B bodies with different fins, x0, currents and perturbations held for 10 s = B single runs (rate limit on)."""
    B = 4
    rng = np.random.default_rng(5)
    currents = [None, (0.3, -0.2, 0.0), GM, None]
    singles = [
        RemusVehicle(hydrodynamics=hd, current=currents[i], hydro_scale=SCALES[i] if hd == "prestero" else None)
        for i in range(B)
    ]
    x0 = np.array([v.x0 for v in singles])
    x0[:, 2] = rng.uniform(0, 10, B)
    x0[:, 5] = rng.uniform(-3, 3, B)
    for i, v in enumerate(singles):
        v.reset(x0[i])
    bv = BatchVehicle.from_vehicles(singles)
    U = np.array([[0.05, 0.02], [0.0, 0.0], [-0.2, 0.1], [0.26, -0.26]])  # the last beyond the travel: clipped
    for _ in range(100):
        yb = bv.step(U, 0.1)
        ys = np.array([v.step(U[i], 0.1) for i, v in enumerate(singles)])
        assert np.abs(yb - ys).max() <= OPEN_LOOP_TOL
    X = np.array([v.state for v in singles])
    assert np.abs(bv.state - X).max() <= OPEN_LOOP_TOL
    assert np.array_equal(bv.fins, np.array([v.fins for v in singles]))
    assert np.array_equal(bv.applied_input, np.array([v.applied_input for v in singles]))
    assert np.abs(X[:, 5]).max() > np.pi  # the turning bodies' ψ went around: unwrapped like the single's


def _batch_closed_loop(bv: BatchVehicle, specs, duration: float, dt: float) -> np.ndarray:
    """The runner's loop (no disturbances, noise or sensors) for B bodies driven by B single controllers."""
    K = round(duration / dt) + 1
    y = bv.reset()
    u_prev = bv.u0.copy()
    lo, hi = zip(*[_input_bounds(s.plant, 2) for s in specs], strict=True)
    lo, hi = np.array(lo), np.array(hi)
    for i, s in enumerate(specs):
        s.controller.reset(y[i], u_prev[i])
    Y = np.zeros((bv.B, y.shape[1], K))
    for k in range(K):
        t = k * dt
        Y[:, :, k] = y
        u = np.empty((bv.B, 2))
        for i, s in enumerate(specs):
            move = s.controller.step(Measurement(t=t, y=y[i].copy(), u_prev=u_prev[i], x=None), s.setpoint(t))
            u[i] = move.u if move.u is not None else u_prev[i] + dt * np.asarray(move.udot)
        u_prev = np.minimum(np.maximum(u, lo), hi)
        if k < K - 1:
            y = bv.step(u, dt)
    return Y


def test_closed_loop_mission_equals_single_runs():
    """A 60 s IMPC dive of 3 differently perturbed bodies (one in a current) = 3 runs of auvsim.runner.run."""
    overrides = [
        [],
        ["plant.hydro_scale.added_mass=1.15", "plant.hydro_scale.crossflow_drag=0.8"],
        ["environment.current=[0.2, 0.1, 0.0]", "simulation.reference_model.z.rate_max=0.1"],
    ]
    cfgs = [load_scenario("remus_impc_dive10", ["simulation.duration=60", *ov]) for ov in overrides]
    dt = cfgs[0]["simulation"]["dt"]
    refs = []
    for cfg in cfgs:
        spec = build(cfg)
        assert not spec.disturbances and spec.sensors is None and spec.guidance is None
        refs.append(run(spec.plant, spec.controller, duration=60.0, dt=dt, setpoint=spec.setpoint).y)
    specs = [build(cfg) for cfg in cfgs]  # fresh controllers and reference models for the batch
    bv = BatchVehicle.from_vehicles([s.plant for s in specs])
    Y = _batch_closed_loop(bv, specs, 60.0, dt)
    for i in range(3):
        assert np.abs(Y[i] - refs[i]).max() <= CLOSED_LOOP_TOL
    assert Y[0, 0, -1] > 5.0  # the dive happened
    assert not bv.diverged.any()


def test_diverging_bodies_are_frozen_and_the_others_run_on():
    """Four bodies: healthy, too fast a rate at reset, crossing a speed bound mid-run, and an acceleration that would
    make MuJoCo reset the whole data. The healthy one equals its single run; each other one stops with its reason."""
    p = RemusParams()
    wild = p.replace(K_pp=-1e12)  # roll drag so strong that p = 19 rad/s accelerates beyond MuJoCo's limit
    x_spin = np.array([0, 0, 0, 0, 0, 0, p.trim_speed, 0, 0, 30.0, 0, 0])  # |ω| = 30 > 20 rad/s
    x_slow = np.array([0, 0, 0, 0, 0, 0, 1.2, 0, 0, 0, 0, 0])  # speeds up at first, crossing its bound 1.21 m/s
    x_roll = np.array([0, 0, 0, 0, 0, 0, p.trim_speed, 0, 0, 19.0, 0, 0])
    bv = BatchVehicle(
        4, [p, p, p, wild], x0=np.array([np.r_[np.zeros(6), p.trim_speed, np.zeros(5)], x_spin, x_slow, x_roll]),
        speed_bound=[10.0, 10.0, 1.21, 10.0],
    )  # fmt: skip
    assert bv.diverged.tolist() == [False, True, False, False] and bv.stop_reason[1] == "angular_rate"
    assert bv.stop_time[1] == 0.0
    healthy = RemusVehicle()
    slow = RemusVehicle(x0=x_slow, speed_bound=1.21)
    U = np.tile([0.05, 0.02], (4, 1))
    t_slow = None
    for _ in range(50):
        bv.step(U, 0.1)
        healthy.step(U[0], 0.1)
        if t_slow is None:
            try:
                slow.step(U[2], 0.1)
            except SimulationError as exc:
                t_slow = exc.time
                assert exc.quantity == "speed"
        assert np.abs(bv.state[0] - healthy.state).max() <= OPEN_LOOP_TOL
    assert bv.diverged.tolist() == [False, True, True, True]
    assert bv.stop_reason[2:] == ["speed", "acceleration"]
    assert t_slow is not None and bv.stop_time[2] == pytest.approx(t_slow, abs=1e-9)
    assert bv.stop_time[3] == 0.0 and "body 3" in (bv.stop_message[3] or "")
    x = bv.state
    assert np.all(np.isfinite(x)) and np.all(x[1:, 6:] == 0.0)  # frozen: zero velocity, finite position
    frozen = x[1:].copy()
    bv.step(U, 0.5)
    assert np.array_equal(bv.state[1:, :3], frozen[:, :3]) and np.all(bv.forces()[1:] == 0.0)
    assert int(bv.mj_data.warning.number.sum()) == 0  # MuJoCo never saw a bad state
    # a reset brings them back
    bv.reset(mask=[False, False, True, False])
    assert bv.diverged.tolist() == [False, True, False, True] and bv.stop_reason[2] is None


def test_nonfinite_command_freezes_only_its_body():
    bv = BatchVehicle(3)
    U = np.array([[0.05, 0.02], [np.nan, 0.0], [0.0, 0.1]])
    bv.step(U, 0.1)
    assert bv.diverged.tolist() == [False, True, False] and bv.stop_reason[1] == "input"
    assert np.all(np.isfinite(bv.state))


def test_masked_reset_leaves_the_other_bodies_alone():
    bv = BatchVehicle(3, spacing=0.0)
    U = np.array([[0.05, 0.02], [0.1, -0.1], [0.0, 0.1]])
    for _ in range(20):
        bv.step(U, 0.1)
    before = bv.state
    x0 = np.zeros(12)
    x0[6] = 1.0
    bv.reset(x0, mask=[False, True, False])
    after = bv.state
    assert np.array_equal(after[[0, 2]], before[[0, 2]])
    assert np.abs(after[1] - x0).max() < 1e-15 and np.all(bv.fins[1] == 0.0) and bv.time[1] == 0.0
    assert bv.time[0] == pytest.approx(2.0)


def test_set_current_acts_from_the_next_physics_step():
    # bodies given their currents one by one (as the vector env's autoreset does) move as bodies built with them;
    # the tables are rebuilt once, before the next step, and the step in between already sees the new currents
    gm = OceanCurrent((0.1, 0.2, 0.0), GaussMarkov(20.0, 0.05, 3), 0.01)
    x0 = np.r_[np.zeros(6), RemusParams().trim_speed, np.zeros(5)]  # one start for both (not moving with the water)
    built = BatchVehicle(3, current=[None, (0.0, 0.3, 0.0), gm], x0=x0)
    later = BatchVehicle(3, x0=x0)
    later.set_current(1, (0.0, 0.3, 0.0))
    later.set_current(2, gm)
    for _ in range(50):
        u = np.full((3, 2), 0.05)
        np.testing.assert_array_equal(later.step(u, 0.1), built.step(u, 0.1))
    np.testing.assert_array_equal(later.state, built.state)


def test_bad_arguments_are_refused():
    with pytest.raises(PlantError, match="B must be"):
        BatchVehicle(0)
    with pytest.raises(PlantError, match="x0 must have shape"):
        BatchVehicle(2, x0=np.zeros((3, 12)))
    with pytest.raises(PlantError, match="sequence of B"):
        BatchVehicle(2, params=[RemusParams()] * 3)
    with pytest.raises(PlantError, match="hydro_scale"):
        BatchVehicle(2, hydrodynamics="fossen", hydro_scale={"added_mass": 1.1})
    bv = BatchVehicle(2)
    with pytest.raises(PlantError, match="shape"):
        bv.step(np.zeros(2), 0.1)
    with pytest.raises(PlantError, match="multiple"):
        bv.step(np.zeros((2, 2)), 0.015)
    with pytest.raises(PlantError, match="differ in physics_dt"):
        BatchVehicle.from_vehicles([RemusVehicle(), RemusVehicle(physics_dt=0.005)])


def test_thousand_vehicles_fit_in_memory():
    """1000 bodies: model, data and buffers well within 2 GB of resident memory (measured ≈ 85 MB)."""
    # resident memory now, with the batch alive (the growth of the process's peak would read 0 after any
    # earlier, larger test)
    before = _resident_mb()
    bv = BatchVehicle(1000)
    U = np.tile([0.05, 0.02], (1000, 1))
    bv.step(U, 0.05)
    growth_mb = _resident_mb() - before
    assert growth_mb < 2048
    assert not bv.diverged.any() and np.all(np.isfinite(bv.state))
