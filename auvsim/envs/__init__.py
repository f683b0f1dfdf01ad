"""The REMUS 100 as reinforcement-learning environments, one task definition for all.

:mod:`.dmc`
    The dm_control tasks (``load("remus", task)``): physics, tasks, rewards. Each task's draws, observation,
    error and reward are written once on a leading batch axis (B = 1 for dm_control).
:mod:`.gym`
    Gymnasium ids ``auvsim/Remus*-v0`` over the dm_control tasks (:class:`~.gym.RemusEnv`).
:mod:`.vector`
    One batched Gymnasium vector env (:class:`~.vector.RemusVectorEnv`) on the same task definitions.

The agents that fly them are in :mod:`auvsim.autopilot` (below this package: they read observation dicts and
import nothing of it).
"""
