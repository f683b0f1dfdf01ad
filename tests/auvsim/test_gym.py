"""The dm_control REMUS tasks from Gymnasium: the registered ids (auvsim.envs.gym) and Shimmy's dm_control wrapper.

Every task of auvsim.envs.dmc.TASKS (the registry, so tasks added later are covered) passes
gymnasium.utils.env_checker.check_env; the warnings it gives are recorded and compared with the ones the spaces
explain (an infinite bound), never silenced. The references are the dm_control environment itself
(auvsim.envs.dmc.load with the same seed and the action scaled by the fin travel of RemusParams)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "disable")  # before gymnasium/shimmy import a renderer

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import auvsim.envs.gym as agym
from auvsim.envs.dmc import TASKS, load
from auvsim.errors import PlantError
from auvsim.remus.params import RemusParams

TASK_NAMES = tuple(TASKS)
#: 1 s at 0.05 s: 20 steps per episode keeps check_env and the rollouts short
SHORT_S = 1.0
SHORT_STEPS = 20
FIN_MAX = RemusParams().fin_max  # rad, the physical scale of a normalised action

# check_env's advice about a Box with an infinite bound (gymnasium.utils.env_checker.check_space_limit)
INF_LOW = "A Box observation space minimum value is -infinity"
INF_HIGH = "A Box observation space maximum value is infinity"
# check_env on an environment built without gymnasium.make (Shimmy's wrapper used directly)
NO_SPEC = "Not able to test alternative render modes due to the environment not having a spec"


def _checked(env: gymnasium.Env) -> set[str]:
    """Run check_env, return the distinct messages of the warnings it gave (none is filtered)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    found = set()
    for w in caught:
        text = str(w.message)
        known = [m for m in (INF_LOW, INF_HIGH, NO_SPEC) if m in text]
        found.add(known[0] if known else text)
    return found


def _has_infinite_bound(space: gymnasium.spaces.Space) -> tuple[bool, bool]:
    boxes = list(space.spaces.values()) if isinstance(space, gymnasium.spaces.Dict) else [space]
    return (
        any(np.any(np.isneginf(b.low)) for b in boxes),
        any(np.any(np.isposinf(b.high)) for b in boxes),
    )


def _expected_warnings(space: gymnasium.spaces.Space) -> set[str]:
    low, high = _has_infinite_bound(space)
    return ({INF_LOW} if low else set()) | ({INF_HIGH} if high else set())


def _dm_flat(obs) -> np.ndarray:
    return np.concatenate([np.asarray(v, dtype=np.float64).ravel() for v in obs.values()])


# ---------------------------------------------------------------------------------------------------
# Registration
# ---------------------------------------------------------------------------------------------------
def test_every_task_has_a_registered_id() -> None:
    assert agym.ENV_IDS == {task: agym.env_id(task) for task in TASK_NAMES}
    assert agym.ENV_IDS["depth"] == "auvsim/RemusDepth-v0"
    assert agym.ENV_IDS["heading"] == "auvsim/RemusHeading-v0"
    assert agym.env_id("depth_current") == "auvsim/RemusDepthCurrent-v0"
    for task, eid in agym.ENV_IDS.items():
        spec = gymnasium.spec(eid)
        assert spec.kwargs == {"task": task}
        assert spec.max_episode_steps is None  # one time limit: dm_control's, in seconds
    assert agym.register_envs() == agym.ENV_IDS  # importing twice / registering again is harmless


# ---------------------------------------------------------------------------------------------------
# check_env
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("flatten", [True, False])
@pytest.mark.parametrize("task", TASK_NAMES)
def test_check_env_passes(task: str, flatten: bool) -> None:
    env = gymnasium.make(agym.ENV_IDS[task], time_limit=SHORT_S, flatten=flatten)
    # check_env(env.unwrapped): the spec is set (so render modes and close are checked too), no wrapper warning
    assert _checked(env.unwrapped) == _expected_warnings(env.observation_space)
    env.close()


def test_infinite_bounds_are_the_unbounded_quantities() -> None:
    """The only check_env warnings on the depth and heading tasks come from depth and velocity, which have none."""
    env = gymnasium.make(agym.ENV_IDS["depth"]).unwrapped
    box = env.observation_space
    assert isinstance(box, gymnasium.spaces.Box)
    for key in ("depth", "velocity"):
        sl = env.observation_slices[key]
        assert np.all(np.isneginf(box.low[sl])) and np.all(np.isposinf(box.high[sl]))


@pytest.mark.parametrize("task", TASK_NAMES)
def test_make_reset_step_give_no_warning(task: str) -> None:
    """gymnasium.make wraps PassiveEnvChecker around the env: its checks of reset/step must find nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gymnasium.make(agym.ENV_IDS[task], time_limit=SHORT_S)
        env.reset(seed=0)
        env.action_space.seed(0)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            done = terminated or truncated
        env.close()
        env.close()


# ---------------------------------------------------------------------------------------------------
# Spaces and the observation against the dm_control environment
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_spaces_and_episode_equal_the_dm_control_env(task: str) -> None:
    env = gymnasium.make(agym.ENV_IDS[task], time_limit=SHORT_S)
    raw = env.unwrapped
    ref = load("remus", task, environment_kwargs={"time_limit": SHORT_S}, random=5)
    ospec = ref.observation_spec()
    n_obs = sum(int(np.prod(s.shape)) for s in ospec.values())

    obs_space, act_space = env.observation_space, env.action_space
    assert isinstance(obs_space, gymnasium.spaces.Box) and obs_space.dtype == np.float64
    assert obs_space.shape == (n_obs,)
    assert list(raw.observation_slices) == list(ospec)
    for key, spec in ospec.items():
        box = agym.spec_to_box(spec)
        sl = raw.observation_slices[key]
        np.testing.assert_array_equal(obs_space.low[sl], box.low.ravel())
        np.testing.assert_array_equal(obs_space.high[sl], box.high.ravel())
    assert isinstance(act_space, gymnasium.spaces.Box) and act_space.dtype == np.float64
    np.testing.assert_array_equal(act_space.low, [-1.0, -1.0])
    np.testing.assert_array_equal(act_space.high, [1.0, 1.0])
    assert raw.dt == pytest.approx(0.05)

    # the same episode: reset(seed=5) is load(random=5), action a is the fin command FIN_MAX * a rad
    rng = np.random.default_rng(6)
    actions = rng.uniform(-1.0, 1.0, size=(SHORT_STEPS, 2))
    obs, info = env.reset(seed=5)
    assert info == {}
    ts = ref.reset()
    np.testing.assert_array_equal(obs, _dm_flat(ts.observation))
    assert obs in obs_space
    for i, a in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(a)
        ts = ref.step(FIN_MAX * a)
        np.testing.assert_array_equal(obs, _dm_flat(ts.observation))
        assert obs in obs_space and obs.dtype == np.float64
        assert type(reward) is float and reward == ts.reward
        assert terminated is False and truncated is (i == SHORT_STEPS - 1)
        assert info == {"discount": 1.0}
    for key in ospec:
        np.testing.assert_array_equal(obs[raw.observation_slices[key]], ts.observation[key].ravel())


@pytest.mark.parametrize("task", TASK_NAMES)
def test_dict_observation_and_physical_action(task: str) -> None:
    env = gymnasium.make(agym.ENV_IDS[task], time_limit=SHORT_S, flatten=False, normalize_action=False)
    ref = load("remus", task, environment_kwargs={"time_limit": SHORT_S}, random=8)
    assert isinstance(env.observation_space, gymnasium.spaces.Dict)
    assert set(env.observation_space.spaces) == set(ref.observation_spec())
    np.testing.assert_allclose(env.action_space.high, [FIN_MAX, FIN_MAX], rtol=1e-15)
    np.testing.assert_allclose(env.action_space.low, [-FIN_MAX, -FIN_MAX], rtol=1e-15)
    obs, _ = env.reset(seed=8)
    ts = ref.reset()
    action = np.array([0.1, -0.05])  # rad
    for _ in range(3):
        obs, reward, *_ = env.step(action)
        ts = ref.step(action)
    assert obs.keys() == ts.observation.keys() and obs in env.observation_space
    for key in obs:
        np.testing.assert_array_equal(obs[key], ts.observation[key])
    assert reward == ts.reward


def test_spec_to_box_keeps_declared_bounds() -> None:
    """A task whose spec is bounded gets those bounds in the Box (none of today's observations declares any)."""
    from dm_env import specs

    box = agym.spec_to_box(specs.BoundedArray((2,), np.float64, minimum=-np.pi, maximum=[np.pi, 1.0], name="x"))
    np.testing.assert_array_equal(box.low, [-np.pi, -np.pi])
    np.testing.assert_array_equal(box.high, [np.pi, 1.0])
    assert box.dtype == np.float64
    box = agym.spec_to_box(specs.Array((3,), np.float32, name="y"))
    assert box.dtype == np.float32 and np.all(np.isinf(box.low)) and np.all(np.isinf(box.high))
    with pytest.raises(TypeError, match="floating"):
        agym.spec_to_box(specs.Array((1,), np.int64, name="z"))


# ---------------------------------------------------------------------------------------------------
# Episodes: truncation, termination, order
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_time_limit_is_truncation_and_the_end_needs_a_reset(task: str) -> None:
    env = agym.RemusEnv(task, time_limit=0.2)  # 4 steps of 0.05 s; no gymnasium.make wrappers
    zero = np.zeros(env.action_space.shape)
    with pytest.raises(agym.ResetNeeded):
        env.step(zero)  # before the first reset
    for _episode in range(2):
        env.reset()
        flags = [env.step(zero)[2:4] for _ in range(4)]
        assert flags == [(False, False)] * 3 + [(False, True)]
        # dm_control would silently start a new episode here; the adapter refuses
        with pytest.raises(gymnasium.error.ResetNeeded, match="reset"):
            env.step(zero)


def test_a_task_termination_is_terminated_not_truncated(monkeypatch) -> None:
    env = agym.RemusEnv("depth", time_limit=SHORT_S)
    env.reset(seed=0)
    env.step(np.zeros(2))
    # a task that ends its episode: dm_env LAST with discount 0
    monkeypatch.setattr(env.dm_env.task, "get_termination", lambda physics: 0.0)
    _, _, terminated, truncated, info = env.step(np.zeros(2))
    assert (terminated, truncated) == (True, False) and info == {"discount": 0.0}
    with pytest.raises(agym.ResetNeeded):
        env.step(np.zeros(2))


@pytest.mark.parametrize("task", TASK_NAMES)
def test_reset_seed_makes_episodes_reproducible(task: str) -> None:
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.0, 1.0, size=(10, 2))

    def run(env: gymnasium.Env, seed: int | None) -> list[np.ndarray]:
        out = [env.reset(seed=seed)[0]]
        for a in actions:
            obs, reward, *_ = env.step(a)
            out += [obs, np.array([reward])]
        return out

    a_env = gymnasium.make(agym.ENV_IDS[task], time_limit=SHORT_S)
    b_env = gymnasium.make(agym.ENV_IDS[task], time_limit=SHORT_S)
    first_a, first_b = run(a_env, 7), run(b_env, 7)
    for x, y in zip(first_a, first_b, strict=True):
        np.testing.assert_array_equal(x, y)
    # the next (unseeded) episodes continue the same stream: equal to each other, different from the first
    second_a, second_b = run(a_env, None), run(b_env, None)
    for x, y in zip(second_a, second_b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(second_a[0], first_a[0])
    # reseeding goes back to the first episode; another seed draws another one
    for x, y in zip(run(a_env, 7), first_a, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(run(b_env, 8)[0], first_a[0])


# ---------------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("action", [np.array([0.1]), 0.1, np.zeros(3), np.zeros((2, 1))])
def test_action_of_the_wrong_shape_is_refused_not_broadcast(action) -> None:
    env = agym.RemusEnv("depth", time_limit=SHORT_S)
    env.reset(seed=0)
    before = env.dm_env.physics.data.ctrl.copy()
    with pytest.raises(PlantError, match=r"shape \(2,\)"):
        env.step(action)
    np.testing.assert_array_equal(env.dm_env.physics.data.ctrl, before)
    env.step(np.zeros(2))  # the episode goes on


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_action_is_refused(bad: float) -> None:
    env = agym.RemusEnv("heading", time_limit=SHORT_S)
    env.reset(seed=0)
    with pytest.raises(PlantError, match="finite"):
        env.step(np.array([0.0, bad]))


def test_action_beyond_the_box_is_clipped_to_the_fin_travel() -> None:
    runs = []
    for action in (np.array([5.0, -3.0]), np.array([1.0, -1.0])):
        env = agym.RemusEnv("depth", time_limit=SHORT_S)
        env.reset(seed=2)
        runs.append([env.step(action)[0] for _ in range(5)])
    for x, y in zip(*runs, strict=True):
        np.testing.assert_array_equal(x, y)


def test_bad_constructor_arguments_and_options() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        agym.RemusEnv("depth", render_mode="rgb_array")
    with pytest.raises(ValueError, match="unknown task"):
        agym.RemusEnv("roll")
    with pytest.raises(ValueError, match="time_limit"):
        gymnasium.make(agym.ENV_IDS["depth"], time_limit=0.0)
    with pytest.raises(ValueError, match="integer multiple"):
        agym.RemusEnv("depth", control_timestep=0.025)
    env = agym.RemusEnv("depth", task_kwargs={"target_depth": (6.0, 6.0)}, time_limit=SHORT_S)
    obs, _ = env.reset(seed=0, options={})
    assert obs[env.observation_slices["target"]][0] == 6.0  # task_kwargs reach the task
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"target": 3.0})


def test_vector_env() -> None:
    envs = gymnasium.make_vec(agym.ENV_IDS["depth"], num_envs=2, vectorization_mode="sync", time_limit=SHORT_S)
    obs, _ = envs.reset(seed=[3, 4])
    ref = [_dm_flat(load("remus", "depth", random=s).reset().observation) for s in (3, 4)]
    np.testing.assert_array_equal(obs, np.stack(ref))
    obs, reward, terminated, truncated, _ = envs.step(np.zeros((2, 2)))
    assert obs.shape == (2, 12) and reward.shape == (2,) and not terminated.any() and not truncated.any()
    envs.close()


# ---------------------------------------------------------------------------------------------------
# The Shimmy route
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_shimmy_wrapper_passes_check_env(task: str) -> None:
    from shimmy import DmControlCompatibilityV0

    env = DmControlCompatibilityV0(load("remus", task, environment_kwargs={"time_limit": SHORT_S}))
    assert isinstance(env.observation_space, gymnasium.spaces.Dict)
    np.testing.assert_allclose(env.action_space.high, [FIN_MAX, FIN_MAX], rtol=1e-15)  # rad, not normalised
    # built without gymnasium.make, the wrapper has no spec (so check_env says so)
    assert _checked(env) == _expected_warnings(env.observation_space) | {NO_SPEC}
    zero = np.zeros(env.action_space.shape)

    # reset(seed=s) is load(random=s) there too, and the time limit is a truncation
    ref = load("remus", task, environment_kwargs={"time_limit": SHORT_S}, random=9)
    obs, _ = env.reset(seed=9)
    ts = ref.reset()
    for key in ts.observation:
        np.testing.assert_array_equal(obs[key], ts.observation[key])
    flags = [env.step(zero)[2:4] for _ in range(SHORT_STEPS)]
    assert flags == [(False, False)] * (SHORT_STEPS - 1) + [(False, True)]
    env.close()
