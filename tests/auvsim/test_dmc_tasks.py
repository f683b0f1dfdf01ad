"""The dm_control tasks ``path`` and ``depth_current`` and the bench's MPC agent.

The registry-wide conformance (dm_env and Gymnasium) covers both tasks in test_dmc_conformance.py and
test_gym.py; here: the path task's geometry and reward against an independent line-distance computation, the
current drawn from the seed, and the MPC agent's pitch constraint on a 10 m depth change.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "disable")

import numpy as np
import pytest

pytest.importorskip("dm_control")

from auvsim.bench.envs import MPC_PITCH_MAX, MPCAgent, run_episode
from auvsim.envs.dmc import PATH_LEG_LENGTH, load

#: round-off of the cross-track geometry (m) on positions of O(100 m)
GEOMETRY_TOL = 1e-9
#: rewards.tolerance's value at bounds + margin (its value_at_margin default), to round-off
MARGIN_VALUE = 0.1
REWARD_TOL = 1e-9


def _line_distance(p0: np.ndarray, p1: np.ndarray, p: np.ndarray) -> float:
    """Signed distance of p from the line p0 → p1, > 0 to starboard (right of the direction), by the 2-D cross
    product of NED (north, east) vectors: an independent formula from the guidance's rotation."""
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    v = p - p0
    return float(d[0] * v[1] - d[1] * v[0])


def test_path_reward_reflects_the_cross_track_error() -> None:
    env = load("remus", "path", random=3)
    ts = env.reset()
    task, physics = env.task, env.physics
    p0, p1 = task.guidance.waypoints[0], task.guidance.waypoints[1]
    assert np.linalg.norm(p1 - p0) == pytest.approx(PATH_LEG_LENGTH)
    x0 = physics.ned_state()
    # the start's observation: e from the independent line distance, the LOS heading π_p − atan(e/Δ)
    e0 = _line_distance(p0, p1, x0[:2])
    assert ts.observation["cross_track"][0] == pytest.approx(e0, abs=GEOMETRY_TOL)
    pi_p = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    assert ts.observation["leg_heading"][0] == pytest.approx(pi_p, abs=1e-12)
    assert ts.observation["target"][0] == pytest.approx(pi_p - math.atan(e0 / task.lookahead), abs=1e-12)
    # place the vehicle at known offsets from the leg: reward 1 inside the bounds, 0.1 at bounds + margin,
    # decreasing with |e| and symmetric
    t = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-t[1], t[0]])  # starboard normal of a NED direction
    rewards_at = {}
    for e in (0.0, 0.5, -0.9, 3.0, -3.0, 6.0, task.bounds + task.margin, 30.0):
        x = x0.copy()
        x[:2] = p0 + 40.0 * t + e * n
        physics.set_ned_state(x, physics.fins)
        physics.forward()
        assert task.tracking_error(physics) == pytest.approx(_line_distance(p0, p1, x[:2]), abs=GEOMETRY_TOL)
        assert task.tracking_error(physics) == pytest.approx(e, abs=GEOMETRY_TOL)
        rewards_at[e] = task.get_reward(physics)
        assert env.task.get_observation(physics)["cross_track"][0] == pytest.approx(e, abs=GEOMETRY_TOL)
    assert rewards_at[0.0] == rewards_at[0.5] == rewards_at[-0.9] == 1.0
    assert rewards_at[3.0] == pytest.approx(rewards_at[-3.0], abs=REWARD_TOL)
    assert 1.0 > rewards_at[3.0] > rewards_at[6.0] > rewards_at[task.bounds + task.margin] > rewards_at[30.0]
    assert rewards_at[task.bounds + task.margin] == pytest.approx(MARGIN_VALUE, abs=REWARD_TOL)


def test_depth_current_comes_from_the_seed() -> None:
    currents = []
    for seed in (5, 5, 6):
        env = load("remus", "depth_current", random=seed)
        env.reset()
        currents.append(env.task.current.describe())
        assert env.physics.current is env.task.current
    assert currents[0] == currents[1] != currents[2]
    # the depth task's episode on the same seed: the current is drawn after its depths
    a, b = load("remus", "depth", random=5).reset(), load("remus", "depth_current", random=5).reset()
    assert a.observation["depth"][0] == b.observation["depth"][0]
    assert a.observation["target"][0] == b.observation["target"][0]
    with pytest.raises(ValueError, match="draws its own current"):
        load("remus", "depth_current", task_kwargs={"current": (0.1, 0.0, 0.0)})


@pytest.mark.parametrize(("z0", "z1"), [(5.0, 15.0), (15.0, 5.0)])
def test_mpc_agent_holds_the_pitch_by_its_constraint(z0: float, z1: float) -> None:
    """A 10 m depth step (no reference ramp): |θ| ≤ 30° with the constraint; without it the same MPC
    pitches past 50° (measured 51° and 60°), so the constraint is what holds it."""
    kw = {"initial_depth": (z0, z0), "target_depth": (z1, z1)}
    ek = {"time_limit": 20.0}
    res = run_episode(load("remus", "depth", task_kwargs=kw, environment_kwargs=ek, random=0), MPCAgent("depth"))
    assert res["max_abs_pitch"] <= MPC_PITCH_MAX
    assert res["errors"][-1] < res["errors"][0] - 3.0  # it does change depth (≥ 3 m in 20 s)
    free = MPCAgent("depth", tuning={"pitch_limit": math.inf})
    res_free = run_episode(load("remus", "depth", task_kwargs=kw, environment_kwargs=ek, random=0), free)
    assert res_free["max_abs_pitch"] > math.radians(45.0)


#: rudder travel from its trim that the depth MPC may use in a dive, rad: measured 5.7° on seed 1 and ≤ 8.9° on
#: depth seeds 0–2, 10–15 (15 s); the rudder at its stop (14.1°) marks a dive whose pitch rows the stern plane alone
#: could not meet (seed 1 with the earlier Tp = 6 s tuning, at 30.4°; with the pitch rows from τ = 0.25 s)
MPC_DIVE_RUDDER_MAX = math.radians(7.0)


def test_mpc_agent_leaves_the_rudder_alone_in_a_dive() -> None:
    """Depth seed 1 (a 2.5 m dive): the pitch stays within ±30° and the rudder near its trim, i.e. the pitch
    constraint's fallback does not trade heading for pitch (bench seed, 15 s)."""
    env = load("remus", "depth", environment_kwargs={"time_limit": 15.0}, random=1)
    agent = MPCAgent("depth")
    ts = env.reset()
    agent.reset(ts.observation)
    dr0 = float(ts.observation["fins"][0])
    rudder, pitch = 0.0, 0.0
    while not ts.last():
        ts = env.step(agent.act(ts.observation))
        rudder = max(rudder, abs(float(ts.observation["fins"][0]) - dr0))
        pitch = max(pitch, abs(float(ts.observation["pitch"][0])))
    assert pitch <= MPC_PITCH_MAX
    assert rudder < MPC_DIVE_RUDDER_MAX


@pytest.mark.parametrize("task", ["depth", "heading", "path", "depth_current"])
def test_the_task_definitions_on_a_batch_are_the_single_environments(task: str) -> None:
    """observe / errors / rewards on B states give, row by row, what the dm_control environment gives (B = 1)."""
    envs = [load("remus", task, random=s) for s in (3, 4, 5)]
    rows = []
    for env in envs:
        ts = env.reset()
        for _ in range(5):
            ts = env.step(np.array([0.1, -0.05]))
        t = env.task
        legs = None if task != "path" else tuple(np.array([v]) for v in t.legs_of(t.guidance))
        rows.append((ts, env.physics.ned_state(), env.physics.fins.copy(), t.target, legs))
    x = np.stack([r[1] for r in rows])
    fins = np.stack([r[2] for r in rows])
    target = np.array([r[3] for r in rows])
    legs = None if task != "path" else tuple(np.concatenate([r[4][i] for r in rows]) for i in range(2))
    obs, err = envs[0].task.observe(x, fins, target, legs)
    for i, (ts, *_) in enumerate(rows):
        assert list(obs) == list(ts.observation)
        for k, v in ts.observation.items():
            np.testing.assert_array_equal(obs[k][i], v, err_msg=k)
        assert envs[i].task.rewards(err)[i] == ts.reward
        assert err[i] == envs[i].task.tracking_error(envs[i].physics)
