"""The batched vector environment (auvsim.envs.vector.RemusVectorEnv) and the batched PID (auvsim.bench.vector_env).

The reference is Gymnasium's own vectoriser over the single environments: gymnasium.vector.SyncVectorEnv of B
auvsim.envs.gym.RemusEnv (each a dm_control environment of auvsim.envs.dmc.load, stepped by RemusPhysics), in the
same autoreset mode, with the same seeds and actions. It shares no code with RemusVectorEnv's episode draws,
observations, rewards, time limit or autoreset, nor with its physics backend (a BatchVehicle or B RemusVehicle).
Gymnasium 1.x has no checker for vector environments (gymnasium.utils.env_checker checks single ones), so the
checks it would make are written out: spaces, shapes and dtypes, seeding, autoreset per metadata["autoreset_mode"].
No test depends on which backend "auto" picks.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "disable")

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space
from hypothesis import given, settings
from hypothesis import strategies as st

import auvsim.envs.gym as agym
from auvsim.bench.envs import PIDAgent
from auvsim.bench.vector_env import FLAT_SLICES, BatchPIDAgent, bench_vector_env
from auvsim.envs import vector
from auvsim.envs.vector import LoopBatchVehicle, RemusVectorEnv, make_backend
from auvsim.errors import PlantError, SimulationError
from auvsim.remus.vehicle import RemusVehicle

TASKS = ("depth", "heading", "path", "depth_current")
#: observations and rewards of the vector env against the single envs. The loop backend gives them bit for bit
#: (measured: 0 to 1.1e-16, the wrap of ψ through numpy's atan2 instead of math's); a batched backend sums the
#: same forces in another order and over a B-body MuJoCo model, ~1e-15 per step, far below this over a short
#: episode, while a wrong start, fin slew, force or reward shows up at 1e-4 or more.
MATCH_TOL = 1e-9
#: BatchPIDAgent against PIDAgent, rad: the vectorised IEEE remainder d − 2π·rint(d/2π) is rounded once more than
#: math.remainder (an ulp of 2π, 9e-16); everything else is the same float64 operations elementwise.
ACTION_TOL = 1e-12
#: episodes of 0.3 s at 0.05 s: 6 steps, so 15 steps cover two autoresets
SHORT_S = 0.3
SHORT_STEPS = 6
B = 3


def _pair(task: str, mode: AutoresetMode, backend: str = "auto", **kw) -> tuple[RemusVectorEnv, SyncVectorEnv]:
    venv = RemusVectorEnv(B, task, time_limit=SHORT_S, autoreset_mode=mode, backend=backend, **kw)
    ref = SyncVectorEnv([lambda: agym.RemusEnv(task, time_limit=SHORT_S, **kw) for _ in range(B)], autoreset_mode=mode)
    return venv, ref


def _close(a, b, what: str) -> None:
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), what
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{what}[{k}]")
        return
    if isinstance(a, dict):
        assert a.keys() == b.keys(), what
        for k in a:
            _close(a[k], b[k], f"{what}[{k}]")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (what, a.shape, b.shape, a.dtype, b.dtype)
    if a.dtype == object:
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert (x is None) == (y is None), (what, i)
            if x is not None:
                _close(x, y, f"{what}[{i}]")
    elif a.dtype == np.bool_:
        np.testing.assert_array_equal(a, b, err_msg=what)
    else:
        np.testing.assert_allclose(a, b, rtol=0, atol=MATCH_TOL, err_msg=what)


# ---------------------------------------------------------------------------------------------------
# Spaces, shapes, dtypes
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASKS)
def test_spaces_are_the_single_envs_batched(task: str) -> None:
    single = agym.RemusEnv(task, time_limit=SHORT_S)
    env = RemusVectorEnv(4, task, time_limit=SHORT_S)
    assert env.num_envs == 4
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space == batch_space(single.observation_space, 4)
    assert env.action_space == batch_space(single.action_space, 4)
    assert env.observation_slices == single.observation_slices
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=0)
    assert info == {}
    assert obs.shape == (4, single.observation_space.shape[0]) and obs.dtype == np.float64
    assert obs in env.observation_space
    obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs2 in env.observation_space and obs2 is not obs
    assert reward.shape == (4,) and reward.dtype == np.float64 and np.all((reward >= 0) & (reward <= 1))
    assert terminated.shape == truncated.shape == (4,)
    assert terminated.dtype == truncated.dtype == np.bool_
    assert set(info) == {"discount", "_discount"}


def test_dict_observations_and_rad_actions() -> None:
    env = RemusVectorEnv(2, "depth", time_limit=SHORT_S, flatten=False, normalize_action=False)
    flat = RemusVectorEnv(2, "depth", time_limit=SHORT_S)
    obs, _ = env.reset(seed=1)
    fobs, _ = flat.reset(seed=1)
    assert isinstance(env.observation_space, gymnasium.spaces.Dict) and obs in env.observation_space
    for k, s in flat.observation_slices.items():
        np.testing.assert_array_equal(obs[k], fobs[:, s])
    fin_max = float(env.single_action_space.high[0])  # rad
    a = np.array([[0.1, -0.2], [-0.05, 0.15]])  # rad
    obs, *_ = env.step(a)
    fobs, *_ = flat.step(a / fin_max)
    for k, s in flat.observation_slices.items():
        np.testing.assert_allclose(obs[k], fobs[:, s], rtol=0, atol=MATCH_TOL)


# ---------------------------------------------------------------------------------------------------
# Seeding
# ---------------------------------------------------------------------------------------------------
def test_seeding_determinism_and_streams() -> None:
    env = RemusVectorEnv(B, "depth", time_limit=SHORT_S)
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    np.testing.assert_array_equal(a, b)
    c, _ = env.reset(seed=[7, 8, 9])  # an int s seeds sub-environment i with s + i
    np.testing.assert_array_equal(a, c)
    assert len({tuple(row) for row in a}) == B  # three different episodes
    # reset() without a seed goes on with each stream, as RemusEnv.reset() does
    nxt, _ = env.reset()
    singles = [agym.RemusEnv("depth", time_limit=SHORT_S) for _ in range(B)]
    for i, s in enumerate(singles):
        s.reset(seed=7 + i)
        np.testing.assert_array_equal(nxt[i], s.reset()[0])
    with pytest.raises(ValueError, match="num_envs"):
        env.reset(seed=[1, 2])


# ---------------------------------------------------------------------------------------------------
# Per sample the single envs, through autoresets
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["batch", "loop"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("task", TASKS)
def test_matches_single_envs_through_autoresets(task: str, mode: AutoresetMode, backend: str) -> None:
    venv, ref = _pair(task, mode, backend)
    rng = np.random.default_rng(3)
    _close(venv.reset(seed=11), ref.reset(seed=11), "reset")
    ends = 0
    for k in range(2 * SHORT_STEPS + 3):
        a = rng.uniform(-1.3, 1.3, (B, 2))  # beyond ±1: clipped to the fin travel
        got, want = venv.step(a), ref.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), got, want, strict=True):
            _close(x, y, f"{task} {mode.value} step {k}: {name}")
        ends += int(want[3].sum())
    assert ends == 2 * B  # two time limits per sub-environment were crossed (and autoreset)


def test_disabled_mode_and_reset_mask() -> None:
    venv, ref = _pair("heading", AutoresetMode.DISABLED)
    _close(venv.reset(seed=2), ref.reset(seed=2), "reset")
    a = np.full((B, 2), 0.3)
    for _ in range(SHORT_STEPS):
        got, want = venv.step(a), ref.step(a)
    assert want[3].all() and got[3].all()
    with pytest.raises(agym.ResetNeeded, match="reset_mask"):
        venv.step(a)
    mask = np.array([True, False, True])
    _close(venv.reset(options={"reset_mask": mask}), ref.reset(options={"reset_mask": mask}), "masked reset")
    with pytest.raises(agym.ResetNeeded, match=r"\[1\]"):  # sub-environment 1 still ended
        venv.step(a)
    mask = np.array([False, True, False])
    _close(venv.reset(options={"reset_mask": mask}), ref.reset(options={"reset_mask": mask}), "masked reset")
    _close(venv.step(a), ref.step(a), "step after masked resets")


# ---------------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------------
def test_bad_calls_are_refused() -> None:
    env = RemusVectorEnv(2, "depth", time_limit=SHORT_S)
    with pytest.raises(agym.ResetNeeded):
        env.step(np.zeros((2, 2)))
    env.reset(seed=0)
    with pytest.raises(PlantError, match=r"shape \(2, 2\)"):
        env.step(np.zeros(2))
    with pytest.raises(PlantError, match="finite"):
        env.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"target": 3.0})
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": [True, False]})  # a list, not a bool ndarray
    with pytest.raises(ValueError, match="num_envs"):
        RemusVectorEnv(0, "depth")
    with pytest.raises(ValueError, match="backend"):
        RemusVectorEnv(2, "depth", backend="gpu")
    with pytest.raises(ValueError, match="autoreset_mode"):
        RemusVectorEnv(2, "depth", autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="unknown task"):
        RemusVectorEnv(2, "roll")
    if vector.BatchVehicle is None:
        with pytest.raises(ValueError, match="not installed"):
            RemusVectorEnv(2, "depth", backend="batch")


def test_a_diverged_body_raises_naming_it() -> None:
    env = RemusVectorEnv(3, "depth", time_limit=SHORT_S, backend="loop")
    env.reset(seed=0)
    env.backend._freeze(1, "test: NaN in the state")
    with pytest.raises(SimulationError, match=r"\[1\] diverged.*NaN"):
        env.step(np.zeros((3, 2)))
    with pytest.raises(agym.ResetNeeded):
        env.step(np.zeros((3, 2)))
    env.reset(seed=0)
    env.step(np.zeros((3, 2)))


# ---------------------------------------------------------------------------------------------------
# Registration
# ---------------------------------------------------------------------------------------------------
def test_make_vec_uses_the_vector_entry_point() -> None:
    envs = gymnasium.make_vec(agym.ENV_IDS["heading"], num_envs=2, time_limit=SHORT_S)
    assert isinstance(envs.unwrapped, RemusVectorEnv) and envs.unwrapped.task_name == "heading"
    assert isinstance(envs.metadata["autoreset_mode"], AutoresetMode)
    envs = gymnasium.make_vec(
        agym.ENV_IDS["depth"], num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="SameStep"
    )
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert envs.reset(seed=0)[0].shape == (2, 12)


# ---------------------------------------------------------------------------------------------------
# The backend: independent bodies, each one a RemusVehicle
# ---------------------------------------------------------------------------------------------------
def test_backend_bodies_are_single_vehicles() -> None:
    rng = np.random.default_rng(0)
    x0 = np.tile(RemusVehicle().x0, (3, 1))
    x0[:, 2] = (4.0, 8.0, 12.0)
    x0[:, 5] = (0.0, 3.0, -3.0)  # headings near ±π: ψ continuous per body
    x0[1, 10] = 0.2  # a pitch rate
    batch = make_backend("auto", 3, x0=x0, outputs=("z", "psi"))
    singles = [RemusVehicle(x0=x0[i], outputs=("z", "psi")) for i in range(3)]
    batch.reset()
    for v in singles:
        v.reset()
    for _ in range(8):
        u = rng.uniform(-0.4, 0.4, (3, 2))  # rad, beyond the travel: clipped
        y = batch.step(u, 0.05)
        ys = np.stack([v.step(u[i], 0.05) for i, v in enumerate(singles)])
        np.testing.assert_allclose(y, ys, rtol=0, atol=MATCH_TOL)
        np.testing.assert_allclose(batch.state, np.stack([v.state for v in singles]), rtol=0, atol=MATCH_TOL)
        np.testing.assert_allclose(batch.fins, np.stack([v.fins for v in singles]), rtol=0, atol=MATCH_TOL)
        np.testing.assert_array_equal(batch.applied_input, np.stack([v.applied_input for v in singles]))
    assert not batch.diverged.any()
    # a reset of one body leaves the others where they are
    before = batch.state
    batch.reset(mask=np.array([False, True, False]))
    after = batch.state
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    np.testing.assert_allclose(after[1], x0[1], rtol=0, atol=MATCH_TOL)


def test_loop_backend_from_vehicles() -> None:
    vs = [RemusVehicle(x0=np.r_[0, 0, d, 0, 0, 0, 1.5, 0, 0, 0, 0, 0]) for d in (3.0, 6.0)]
    lb = LoopBatchVehicle.from_vehicles(vs)
    assert lb.B == 2 and lb.physics_dt == vs[0].physics_dt
    np.testing.assert_array_equal(lb.state[:, 2], [3.0, 6.0])


# ---------------------------------------------------------------------------------------------------
# The batched PID
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", ("depth", "heading", "path"))
def test_batch_pid_closed_loop_equals_single_pid_loops(task: str) -> None:
    """B single (RemusEnv, PIDAgent) loops against one vector env with one BatchPIDAgent, through an autoreset."""
    venv = RemusVectorEnv(B, task, time_limit=SHORT_S, normalize_action=False, autoreset_mode="SameStep")
    agent = BatchPIDAgent(task, B, observation_slices=venv.observation_slices)
    singles = [agym.RemusEnv(task, time_limit=SHORT_S, normalize_action=False) for _ in range(B)]
    sl = venv.observation_slices
    pids = [PIDAgent(task) for _ in range(B)]

    def d(o):
        return {k: o[s] for k, s in sl.items()}

    obs, _ = venv.reset(seed=20)
    agent.reset(obs)
    sobs = []
    for i, (e, p) in enumerate(zip(singles, pids, strict=True)):
        o, _ = e.reset(seed=20 + i)
        p.reset(d(o))
        sobs.append(o)
    for k in range(SHORT_STEPS + 3):
        act = agent.act(obs)
        sact = np.stack([p.act(d(o)) for p, o in zip(pids, sobs, strict=True)])
        np.testing.assert_allclose(act, sact, rtol=0, atol=ACTION_TOL, err_msg=f"step {k}")
        obs, _, term, trunc, _ = venv.step(act)
        done = term | trunc
        agent.reset(obs, done)
        for i, (e, p) in enumerate(zip(singles, pids, strict=True)):
            o, _, te, tr, _ = e.step(sact[i])
            if te or tr:
                o, _ = e.reset()
                p.reset(d(o))
            sobs[i] = o
        np.testing.assert_allclose(obs, np.stack(sobs), rtol=0, atol=MATCH_TOL, err_msg=f"step {k}")


_finite = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    obs=st.lists(st.lists(_finite, min_size=12, max_size=12), min_size=1, max_size=6),
    ref=st.lists(st.tuples(st.floats(0.0, 30.0), st.floats(-math.pi, math.pi)), min_size=6, max_size=6),
    task=st.sampled_from(("depth", "heading", "path")),
)
def test_batch_pid_equals_pid_agents_on_any_observations(obs, ref, task) -> None:
    """Arbitrary observations (depth errors past the anti-windup limit, headings across ±π), three steps."""
    o = np.array(obs)
    o[:, 2] = np.remainder(o[:, 2] + math.pi, 2 * math.pi) - math.pi  # a wrapped heading
    n = o.shape[0]
    reset_obs = o.copy()
    reset_obs[:, 11] = [r[0] if task == "depth" else r[1] for r in ref[:n]]
    agent = BatchPIDAgent(task, n)
    agent.reset(reset_obs)
    pids = [PIDAgent(task) for _ in range(n)]
    for i, p in enumerate(pids):
        p.reset({k: reset_obs[i, s] for k, s in FLAT_SLICES.items()})
    for step in range(3):
        oo = o + 0.3 * step
        act = agent.act(oo)
        want = np.stack([p.act({k: oo[i, s] for k, s in FLAT_SLICES.items()}) for i, p in enumerate(pids)])
        np.testing.assert_allclose(act, want, rtol=0, atol=ACTION_TOL)


# ---------------------------------------------------------------------------------------------------
# The bench
# ---------------------------------------------------------------------------------------------------
def test_bench_vector_env_rows() -> None:
    rows = bench_vector_env(Bs=(1, 3), steps=4, single_steps=10, time_limit=0.1)  # autoresets inside the loop
    assert [r["B"] for r in rows] == [1, 3]
    for r in rows:
        assert set(r) == {"B", "vector_env_steps_per_s", "single_env_steps_per_s", "ratio", "backend"}
        assert r["backend"] in ("BatchVehicle", "LoopBatchVehicle")
        assert r["vector_env_steps_per_s"] > 0 and r["single_env_steps_per_s"] > 0
        assert r["ratio"] == pytest.approx(r["vector_env_steps_per_s"] / r["single_env_steps_per_s"])
