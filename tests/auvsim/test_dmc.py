"""The dm_control REMUS environment (auvsim.envs.dmc): dm_env conformance, seeding, rewards, time steps,
and hydrodynamics equal to the runner's RemusVehicle."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco
import numpy as np
import pytest

dm_env = pytest.importorskip("dm_env")
pytest.importorskip("dm_control")

from dm_control.rl import control  # noqa: E402

from auvsim.envs.dmc import OBSERVATION_UNITS, load, trim_point  # noqa: E402
from auvsim.remus.params import RemusParams  # noqa: E402
from auvsim.remus.reference import Dynamics  # noqa: E402
from auvsim.remus.vehicle import RemusVehicle  # noqa: E402

TASKS = ("depth", "heading")
SHORT = {"time_limit": 2.0}  # 40 control steps of 0.05 s


def _rollout(env, actions):
    ts = env.reset()
    out = [ts]
    for a in actions:
        ts = env.step(a)
        out.append(ts)
    return out


# dm_env conformance (dm_env.test_utils on every registered task): tests/auvsim/test_dmc_conformance.py


@pytest.mark.parametrize("task", TASKS)
def test_specs_match_what_step_returns(task):
    env = load("remus", task, environment_kwargs=SHORT, random=3)
    assert isinstance(env, control.Environment)
    aspec, ospec = env.action_spec(), env.observation_spec()
    assert aspec.shape == (2,) and aspec.dtype == np.float64
    fm = RemusParams().fin_max
    np.testing.assert_allclose(aspec.minimum, [-fm, -fm])
    np.testing.assert_allclose(aspec.maximum, [fm, fm])
    assert list(ospec) == ["depth", "pitch", "heading", "velocity", "fins", "target"]
    assert set(ospec) == set(OBSERVATION_UNITS)
    rng = np.random.RandomState(0)
    steps = _rollout(env, [rng.uniform(aspec.minimum, aspec.maximum) for _ in range(40)])
    assert steps[0].first() and steps[-1].last()
    assert all(ts.mid() for ts in steps[1:-1])
    for ts in steps:
        assert list(ts.observation) == list(ospec)
        for k, spec in ospec.items():
            v = ts.observation[k]
            assert isinstance(v, np.ndarray) and v.shape == spec.shape and v.dtype == spec.dtype, k
            spec.validate(v)
            assert np.all(np.isfinite(v)), k
        assert ts.observation["target"].shape == (1,)
    for ts in steps[1:]:
        env.reward_spec().validate(np.asarray(ts.reward))
        env.discount_spec().validate(np.asarray(ts.discount))
    # observations are the NED state of the physics
    x = env.physics.ned_state()
    obs = steps[-1].observation
    assert obs["depth"][0] == x[2] and obs["pitch"][0] == x[4]
    np.testing.assert_array_equal(obs["velocity"], x[6:])
    assert -math.pi < obs["heading"][0] <= math.pi


@pytest.mark.parametrize("task", TASKS)
def test_deterministic_under_a_seed(task):
    rng = np.random.RandomState(1)
    spec = load("remus", task, environment_kwargs=SHORT, random=0).action_spec()
    actions = [rng.uniform(spec.minimum, spec.maximum) for _ in range(40)]
    a = _rollout(load("remus", task, environment_kwargs=SHORT, random=7), actions)
    b = _rollout(load("remus", task, environment_kwargs=SHORT, random=7), actions)
    c = _rollout(load("remus", task, environment_kwargs=SHORT, random=8), actions)
    for sa, sb in zip(a, b, strict=True):
        assert sa.reward == sb.reward
        for k in sa.observation:
            np.testing.assert_array_equal(sa.observation[k], sb.observation[k])
    assert a[0].observation["target"][0] != c[0].observation["target"][0]
    # a second episode on the same env differs (the task's RandomState moves on) but is reproducible too
    env = load("remus", task, environment_kwargs=SHORT, random=7)
    t1 = env.reset().observation["target"][0]
    t2 = env.reset().observation["target"][0]
    assert t1 == a[0].observation["target"][0] and t2 != t1


@pytest.mark.parametrize("task", TASKS)
def test_rewards_in_unit_interval(task):
    env = load("remus", task, environment_kwargs={"time_limit": 5.0}, random=2)
    spec = env.action_spec()
    rng = np.random.RandomState(5)
    steps = _rollout(env, [rng.uniform(spec.minimum, spec.maximum) for _ in range(100)])
    r = np.array([ts.reward for ts in steps[1:]])
    assert r.dtype == np.float64 and np.all((r >= 0.0) & (r <= 1.0))
    # on target the reward is 1, far off it is ~0 (dm_control's tolerance with the documented shape)
    task_ = env.task
    phys = env.physics
    x = phys.ned_state()
    if task == "depth":
        x[2] = task_.target
    else:
        x[5] = task_.target
    phys.set_ned_state(x, phys.fins)
    assert task_.get_reward(phys) == 1.0
    if task == "depth":
        x[2] = task_.target + 20.0
    else:
        x[5] = task_.target + math.pi / 2
    phys.set_ned_state(x, phys.fins)
    assert 0.0 <= task_.get_reward(phys) < 1e-6


def test_control_step_must_be_a_multiple_of_the_physics_step():
    with pytest.raises(ValueError, match=r"0\.025.*integer multiple.*0\.01"):
        load("remus", "depth", environment_kwargs={"control_timestep": 0.025, "physics_timestep": 0.01})
    with pytest.raises(ValueError, match=r"0\.005.*0\.01"):
        load("remus", "depth", environment_kwargs={"control_timestep": 0.005})
    env = load("remus", "heading", environment_kwargs={"control_timestep": 0.1, "physics_timestep": 0.005})
    assert env.physics.timestep() == 0.005
    assert env.control_timestep() == pytest.approx(0.1)
    with pytest.raises(ValueError, match="unknown task"):
        load("remus", "roll")
    with pytest.raises(ValueError, match="unknown domain"):
        load("cartpole", "depth")
    with pytest.raises(ValueError, match="unknown environment_kwargs"):
        load("remus", "depth", environment_kwargs={"n_steps": 3})


@pytest.mark.parametrize("action", [np.array([0.1]), 0.1, np.zeros(3), np.zeros((2, 1)), [[0.1, 0.0]]])
def test_action_of_the_wrong_shape_is_refused_not_broadcast(action):
    env = load("remus", "depth", environment_kwargs=SHORT, random=0)
    env.reset()
    before = env.physics.data.ctrl.copy()
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(action)
    np.testing.assert_array_equal(env.physics.data.ctrl, before)  # nothing was written


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_is_refused(bad):
    from auvsim.errors import PlantError

    env = load("remus", "heading", environment_kwargs=SHORT, random=0)
    env.reset()
    with pytest.raises(PlantError, match="finite"):
        env.step(np.array([0.0, bad]))
    ts = env.step(np.array([0.01, -0.02]))  # a good action still works afterwards
    assert np.all(np.isfinite(ts.observation["depth"]))


@pytest.mark.parametrize("limit", [float("nan"), 0.0, -1.0, "soon", None])
def test_time_limit_must_be_positive(limit):
    with pytest.raises(ValueError, match="time_limit"):
        load("remus", "depth", environment_kwargs={"time_limit": limit})


def test_time_limit_inf_means_no_limit():
    env = load("remus", "depth", environment_kwargs={"time_limit": float("inf")}, random=0)
    env.reset()
    assert env.step(np.zeros(2)).mid()


@pytest.mark.parametrize("depth", [(-1.0, 2.0), (-5.0, -1.0)])
def test_initial_depth_above_the_surface_is_refused(depth):
    with pytest.raises(ValueError, match=r"initial_depth.*surface"):
        load("remus", "depth", task_kwargs={"initial_depth": depth})
    with pytest.raises(ValueError, match=r"initial_depth.*surface"):
        load("remus", "heading", task_kwargs={"initial_depth": depth})


def test_initial_depth_at_the_surface_is_allowed():
    env = load("remus", "depth", task_kwargs={"initial_depth": (0.0, 0.0)}, environment_kwargs=SHORT, random=0)
    assert env.reset().observation["depth"][0] == pytest.approx(0.0)


# ---------------------------------------------------------------------------------------------------
# The environment's hydrodynamics are the runner's
# ---------------------------------------------------------------------------------------------------
def _perturbed_state() -> tuple[np.ndarray, np.ndarray]:
    tr = trim_point(RemusParams())
    x = tr.state.copy()
    x[2] = 7.5
    x[3:6] += (0.05, -0.1, 0.4)
    x[6:] += (0.1, 0.05, -0.08, 0.2, 0.15, -0.25)
    fins = tr.fins + np.array([0.03, -0.04])
    return x, fins


def test_forces_and_next_state_equal_the_runners_vehicle():
    x, fins = _perturbed_state()
    env = load("remus", "depth", environment_kwargs={"control_timestep": 0.05}, random=0)
    env.reset()
    veh = RemusVehicle(physics_dt=0.01)  # the runner's plant on assets/remus100.xml, rate limit on
    ph = env.physics
    m_e, d_e = ph.model.ptr, ph.data.ptr
    m_v, d_v = veh.mj_model, veh.mj_data

    # the same state in both
    ph.set_ned_state(x, fins)
    veh.reset(x)
    veh.fin_actuator.reset(fins)
    np.testing.assert_allclose(d_e.qpos, d_v.qpos, rtol=0, atol=1e-15)
    np.testing.assert_allclose(d_e.qvel, d_v.qvel, rtol=0, atol=1e-15)

    # the same applied generalised forces (hydro + implicit added mass) after mj_step1
    mujoco.mj_step1(m_e, d_e)
    ph.applier.apply(fins)
    mujoco.mj_step1(m_v, d_v)
    veh.applier.apply(fins)
    f_e, f_v = d_e.qfrc_applied.copy(), d_v.qfrc_applied.copy()
    assert np.max(np.abs(f_v)) > 1.0  # a real force, not zeros on both sides
    np.testing.assert_allclose(f_e, f_v, rtol=0, atol=1e-12)

    # one control step (5 physics steps, fins slewing toward the command) from the same state
    ph.set_ned_state(x, fins)
    veh.reset(x)
    veh.fin_actuator.reset(fins)
    cmd = np.array([-0.2, 0.2])  # far from the fins: the 20°/s slew limit binds
    env.step(cmd)
    veh.step(cmd, 0.05)
    np.testing.assert_allclose(d_e.qpos, d_v.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d_e.qvel, d_v.qvel, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ph.fins, veh.fins, rtol=0, atol=1e-15)
    assert abs(ph.fins[1] - fins[1]) == pytest.approx(RemusParams().fin_rate_max * 0.05)
    # the same NED state (the vehicle's kinematics brought up to date with its qpos first)
    mujoco.mj_kinematics(m_v, d_v)
    np.testing.assert_allclose(ph.ned_state(), veh.applier.get_state(), rtol=0, atol=1e-12)
    assert not np.allclose(ph.ned_state(), x)  # it moved


def test_forces_are_recomputed_at_every_physics_step():
    """Holding the first substep's forces over the control step would give a different state."""
    x, fins = _perturbed_state()
    env = load("remus", "depth", environment_kwargs={"control_timestep": 0.1}, random=0)
    env.reset()
    ph = env.physics
    m, d = ph.model.ptr, ph.data.ptr
    ph.set_ned_state(x, fins)
    env.step(fins)
    qvel_env = d.qvel.copy()
    # the same 10 physics steps with qfrc_applied frozen at the first one
    ph.set_ned_state(x, fins)
    mujoco.mj_step1(m, d)
    ph.applier.apply(fins)
    frozen = d.qfrc_applied.copy()
    mujoco.mj_step2(m, d)
    for _ in range(9):
        mujoco.mj_step1(m, d)
        d.qfrc_applied[:] = frozen
        mujoco.mj_step2(m, d)
    assert np.max(np.abs(qvel_env - d.qvel)) > 1e-4


def test_dynamics_match_the_independent_ode():
    """The env's MuJoCo acceleration equals reference.Dynamics (no MuJoCo, written separately)."""
    x, fins = _perturbed_state()
    env = load("remus", "heading", random=0)
    env.reset()
    xd_env = env.physics.applier.state_derivative(x, fins)
    xd_ref = Dynamics(RemusParams())(x, fins)
    np.testing.assert_allclose(xd_env, xd_ref, rtol=1e-9, atol=1e-9)


def test_physics_copy_steps_identically():
    env = load("remus", "depth", random=4)
    env.reset()
    env.step(np.array([0.1, -0.1]))
    twin = env.physics.copy()
    env.physics.data.ctrl[:] = twin.data.ctrl[:] = (-0.1, 0.2)
    env.physics.step(5)
    twin.step(5)
    # equal to round-off: the copy's HydroApplier factors M_b + M_A at another pose
    np.testing.assert_allclose(twin.data.qpos, env.physics.data.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(twin.data.qvel, env.physics.data.qvel, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(twin.fins, env.physics.fins)
    assert twin.applier is not env.physics.applier


def test_env_bench_smoke():
    from auvsim.bench.envs import AGENTS, bench_envs
    from auvsim.envs.dmc import TASKS as ALL_TASKS

    assert AGENTS == ("mpc", "nmpc", "pid", "pid30", "impc", "random")
    res = bench_envs(seeds=(0,), episode_seconds=2.0)
    rows = res["envs"]
    # every agent on every registered task
    assert [(r["task"], r["agent"]) for r in rows] == [(t, a) for t in ALL_TASKS for a in AGENTS]
    assert {r["task"]: r["error_unit"] for r in rows} == {
        "depth": "m",
        "heading": "rad",
        "path": "m",
        "depth_current": "m",
    }
    for r in rows:
        assert 0.0 <= r["seed_mean_return"] <= 2.0 / 0.05
        assert np.isfinite(r["mean_abs_tracking_error"]) and r["mean_abs_tracking_error"] >= 0
        assert r["returns"] == [r["seed_mean_return"]]
    with pytest.raises(ValueError, match="unknown agent"):
        bench_envs(agents=("sac",))
