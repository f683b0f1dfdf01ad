"""The vector environment's throughput with the batched PID agent: :func:`bench_vector_env`.

The agent, :class:`~auvsim.autopilot.pid.BatchPIDAgent` (re-exported here with ``FLAT_SLICES``), is the tuned
cascaded PID with its state held as arrays of shape (B,), one per sub-environment of a
:class:`~auvsim.envs.vector.RemusVectorEnv`.

:func:`bench_vector_env` runs the agent on the depth task at several B and reports environment steps per
second (B per vector step) against one ``RemusEnv`` plus one ``PIDAgent`` measured in the same call.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auvsim.autopilot.pid import FLAT_SLICES, BatchPIDAgent, PIDAgent
from auvsim.bench.timing import stopwatch

__all__ = ["FLAT_SLICES", "BatchPIDAgent", "bench_vector_env"]


def _single_rate(steps: int, time_limit: float) -> float:
    """Steps per second of one RemusEnv (rad actions) with one PIDAgent on the depth task."""
    from auvsim.envs.gym import RemusEnv

    env = RemusEnv("depth", time_limit=time_limit, normalize_action=False)
    agent = PIDAgent("depth")
    sl = env.observation_slices

    def as_dict(o: np.ndarray) -> dict[str, np.ndarray]:
        return {k: o[s] for k, s in sl.items()}

    obs, _ = env.reset(seed=0)
    agent.reset(as_dict(obs))
    with stopwatch() as sw:
        for _ in range(steps):
            obs, _, term, trunc, _ = env.step(agent.act(as_dict(obs)))
            if term or trunc:
                obs, _ = env.reset()
                agent.reset(as_dict(obs))
    env.close()
    return steps / sw.seconds


def _vector_rate(B: int, steps: int, time_limit: float, backend: str) -> tuple[float, str]:
    """Environment steps per second (B per vector step) of a RemusVectorEnv with a BatchPIDAgent, and the
    backend's class name."""
    from auvsim.envs.vector import RemusVectorEnv

    env = RemusVectorEnv(
        B, "depth", time_limit=time_limit, normalize_action=False, autoreset_mode="SameStep", backend=backend
    )
    agent = BatchPIDAgent("depth", B, observation_slices=env.observation_slices)
    obs, _ = env.reset(seed=0)
    agent.reset(obs)
    with stopwatch() as sw:
        for _ in range(steps):
            obs, _, term, trunc, _ = env.step(agent.act(obs))
            done = term | trunc
            if done.any():
                agent.reset(obs, done)
    name = type(env.backend).__name__
    env.close()
    return B * steps / sw.seconds, name


def bench_vector_env(
    Bs: Sequence[int] = (1, 10, 100, 1000),
    steps: int = 100,
    *,
    single_steps: int = 1000,
    time_limit: float = 60.0,
    backend: str = "auto",
) -> list[dict]:
    """Throughput of the vector environment with the batched PID on the depth task, against one single env.

    Parameters
    ----------
    Bs : sequence of int
        Numbers of sub-environments.
    steps : int
        Vector steps timed per B (each is B environment steps; construction and the first reset not timed).
    single_steps : int
        Steps of the single baseline (one ``RemusEnv`` with rad actions plus one ``PIDAgent``).
    time_limit : float
        Episode length, s (episodes autoreset, ``SAME_STEP``, inside the timed loop).
    backend : str
        :class:`~auvsim.envs.vector.RemusVectorEnv`'s ``backend``.

    Returns
    -------
    list of dict
        One row per B: ``B``, ``vector_env_steps_per_s``, ``single_env_steps_per_s`` (the same baseline in every
        row), ``ratio`` (vector over single), ``backend`` (the class that stepped the bodies: ``BatchVehicle`` or
        the reference ``LoopBatchVehicle``, whose rate is about the single env's).
    """
    single = _single_rate(int(single_steps), time_limit)
    rows = []
    for B in Bs:
        rate, used = _vector_rate(int(B), int(steps), time_limit, backend)
        rows.append(
            {
                "B": int(B),
                "vector_env_steps_per_s": rate,
                "single_env_steps_per_s": single,
                "ratio": rate / single,
                "backend": used,
            }
        )
    return rows
