"""dm_env conformance of every task in auvsim.envs.dmc.TASKS (the registry, so tasks added later are covered):
dm_env's own EnvironmentTestMixin, specs against what reset/step return, rewards and discounts in their specs,
and episodes that end as documented (ceil(time_limit / control_timestep) steps, LAST with discount 1, never
an early termination)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "disable")

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import specs, test_utils

from auvsim.envs.dmc import TASKS, load

TASK_NAMES = tuple(TASKS)
#: 1 s at 0.05 s: 20 control steps per episode keeps every test here short
SHORT = {"time_limit": 1.0}
SHORT_STEPS = 20


def _random_actions(env: dm_env.Environment, n: int, seed: int) -> list[np.ndarray]:
    spec = env.action_spec()
    rng = np.random.RandomState(seed)
    return [rng.uniform(spec.minimum, spec.maximum) for _ in range(n)]


# ---------------------------------------------------------------------------------------------------
# dm_env's own checks, one TestCase per task
# ---------------------------------------------------------------------------------------------------
def _conformance_case(task: str) -> type:
    class Conformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
        """dm_env's interface checks (reset/step contract, specs) on episodes that end."""

        def make_object_under_test(self):
            return load("remus", task, environment_kwargs=SHORT, random=0)

        def make_action_sequence(self):
            # 45 steps at 20 per episode: crosses two LAST → FIRST boundaries, with actions spread over the spec
            yield from _random_actions(self.environment, 45, seed=1)

    name = "Conformance" + "".join(p.capitalize() for p in task.split("_"))
    Conformance.__name__ = Conformance.__qualname__ = name
    return Conformance


for _task in TASK_NAMES:
    _case = _conformance_case(_task)
    globals()[_case.__name__] = _case
del _task, _case


def test_every_task_has_a_conformance_case() -> None:
    cases = {n for n, v in globals().items() if isinstance(v, type) and issubclass(v, test_utils.EnvironmentTestMixin)}
    assert len(cases) == len(TASK_NAMES) >= 2


# ---------------------------------------------------------------------------------------------------
# Specs against what the environment returns
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_observations_rewards_and_discounts_are_in_their_specs(task: str) -> None:
    env = load("remus", task, environment_kwargs=SHORT, random=2)
    ospec, aspec = env.observation_spec(), env.action_spec()
    rspec, dspec = env.reward_spec(), env.discount_spec()
    assert isinstance(aspec, specs.BoundedArray) and aspec.dtype == np.float64
    assert np.all(np.isfinite(aspec.minimum)) and np.all(np.isfinite(aspec.maximum))
    assert isinstance(dspec, specs.BoundedArray) and dspec.minimum == 0.0 and dspec.maximum == 1.0

    steps = [env.reset()]
    steps += [env.step(a) for a in _random_actions(env, SHORT_STEPS, seed=3)]
    for ts in steps:
        assert list(ts.observation) == list(ospec)  # same keys, same order
        for key, spec in ospec.items():
            value = ts.observation[key]
            assert isinstance(value, np.ndarray), key
            assert value.shape == spec.shape and value.dtype == spec.dtype, key
            spec.validate(value)
            assert np.all(np.isfinite(value)), key
    for ts in steps[1:]:
        rspec.validate(np.asarray(ts.reward, dtype=rspec.dtype))
        dspec.validate(np.asarray(ts.discount, dtype=dspec.dtype))
        assert isinstance(ts.reward, float) and 0.0 <= ts.reward <= 1.0  # the documented range of every task
    # the specs do not change with the episode
    env.reset()
    assert env.observation_spec() == ospec and env.action_spec() == aspec


# ---------------------------------------------------------------------------------------------------
# Episodes end as documented
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
@pytest.mark.parametrize(
    ("time_limit", "control_timestep", "n_steps"),
    [
        (1.0, 0.05, 20),
        (0.07, 0.01, 7),  # 0.07 / 0.01 = 7.000000000000001 in floating point: dm_control alone ran 8 steps
        (0.3, 0.1, 3),  # 0.3 / 0.1 = 2.9999999999999996
        (1.0, 0.3, 4),  # not a multiple: the step that crosses the limit is the last
    ],
)
def test_episode_lasts_the_time_limit_and_ends_truncated(
    task: str, time_limit: float, control_timestep: float, n_steps: int
) -> None:
    ek = {"time_limit": time_limit, "control_timestep": control_timestep}
    env = load("remus", task, environment_kwargs=ek, random=4)
    hold = env.action_spec().generate_value()
    for _episode in range(2):
        first = env.reset()
        assert first.first() and first.reward is None and first.discount is None
        steps = [env.step(hold) for _ in range(n_steps)]
        assert all(ts.mid() and ts.discount == 1.0 for ts in steps[:-1])
        # LAST with discount 1: the time limit cut the episode (a truncation), the task never terminates
        assert steps[-1].last() and steps[-1].discount == 1.0
        assert env.physics.data.time == pytest.approx(n_steps * control_timestep)
    # a step after LAST starts the next episode (dm_env's contract, which the Gymnasium adapter refuses)
    assert env.step(hold).first()


@pytest.mark.parametrize("task", TASK_NAMES)
def test_same_seed_same_episode(task: str) -> None:
    actions = _random_actions(load("remus", task, environment_kwargs=SHORT, random=0), SHORT_STEPS, seed=5)
    runs = []
    for seed in (11, 11, 12):
        env = load("remus", task, environment_kwargs=SHORT, random=seed)
        steps = [env.reset()] + [env.step(a) for a in actions]
        runs.append(steps)
    for a, b in zip(runs[0], runs[1], strict=True):
        assert a.reward == b.reward
        for key in a.observation:
            np.testing.assert_array_equal(a.observation[key], b.observation[key])
    first_11, first_12 = runs[0][0].observation, runs[2][0].observation
    assert any(not np.array_equal(first_11[k], first_12[k]) for k in first_11)
