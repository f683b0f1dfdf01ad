"""The batched PID agent and the vector environment's throughput: :class:`BatchPIDAgent`, :func:`bench_vector_env`.

:class:`BatchPIDAgent` is :class:`auvsim.bench.envs.PIDAgent` (the tuned cascaded PID, :data:`PID_TUNING` with
:data:`PID_TASK_GAINS`) with its state held as arrays of shape (B,): the same actions as B single agents,
one per sub-environment of a :class:`~auvsim.envs.vector.RemusVectorEnv`.

:func:`bench_vector_env` runs the agent on the depth task at several B and reports environment steps per
second (B per vector step) against one ``RemusEnv`` plus one ``PIDAgent`` measured in the same call.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from auvsim.bench.envs import PID_TASK_GAINS, PID_TUNING, PIDAgent
from auvsim.bench.timing import stopwatch
from auvsim.envs.dmc import DEFAULT_CONTROL_TIMESTEP, trim_point
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

__all__ = ["FLAT_SLICES", "BatchPIDAgent", "bench_vector_env"]

#: the flat observation's layout of the depth, heading and depth_current tasks (``RemusEnv.observation_slices``)
FLAT_SLICES: dict[str, slice] = {
    "depth": slice(0, 1),
    "pitch": slice(1, 2),
    "heading": slice(2, 3),
    "velocity": slice(3, 9),
    "fins": slice(9, 11),
    "target": slice(11, 12),
}

_TWO_PI = 2.0 * np.pi


class BatchPIDAgent:
    """:class:`~auvsim.bench.envs.PIDAgent` over B sub-environments (arrays (B,) for its set-points and integrals).

    Parameters
    ----------
    task : str
        As ``PIDAgent`` (picks :data:`PID_TASK_GAINS` and the set-points).
    num_envs : int
        B.
    params, control_timestep, gains
        As ``PIDAgent``.
    observation_slices : mapping, optional
        Key → slice of a flat observation (default :data:`FLAT_SLICES`; pass the env's ``observation_slices``).

    Notes
    -----
    :meth:`act` takes the batched observation — a flat (B, n) array or a dict of (B, k) arrays — and returns the
    fin commands (B, 2) in rad (an env with ``normalize_action=True`` wants them divided by ``fin_max``).
    After an autoreset call :meth:`reset` with the mask of the sub-environments whose observation is a
    reset one (``SAME_STEP``: those that ended in this step; ``NEXT_STEP``: those that ended in the previous).
    """

    name = "pid"

    def __init__(
        self,
        task: str,
        num_envs: int,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        gains: Mapping[str, float] | None = None,
        observation_slices: Mapping[str, slice] | None = None,
    ) -> None:
        self.task = task
        self.num_envs = int(num_envs)
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.trim = trim_point(self.params)
        self.g = {**PID_TUNING, **PID_TASK_GAINS.get(task, {}), **(gains or {})}
        self.slices = dict(FLAT_SLICES if observation_slices is None else observation_slices)
        B = self.num_envs
        self.z_ref, self.psi_ref = np.full(B, np.nan), np.full(B, np.nan)
        self.iz, self.ipsi = np.zeros(B), np.zeros(B)

    def _get(self, obs: Any, key: str, col: int = 0) -> np.ndarray:
        if isinstance(obs, Mapping):
            return np.asarray(obs[key], dtype=float)[:, col]
        return np.asarray(obs, dtype=float)[:, self.slices[key].start + col]

    def reset(self, obs: Any, mask: np.ndarray | None = None) -> None:
        """Set-points from the (reset) observation and zero integrals, for the masked sub-environments (all)."""
        m = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        target, depth, heading = self._get(obs, "target"), self._get(obs, "depth"), self._get(obs, "heading")
        if self.task in ("depth", "depth_current"):  # PIDAgent's _setpoints
            z_ref, psi_ref = target, heading
        else:
            z_ref, psi_ref = depth, target
        self.z_ref[m], self.psi_ref[m] = z_ref[m], psi_ref[m]
        self.iz[m] = 0.0
        self.ipsi[m] = 0.0

    def act(self, obs: Any) -> np.ndarray:
        """Fin commands (B, 2) rad, clipped to ±fin_max: ``PIDAgent.act`` elementwise."""
        g, fm, dt = self.g, self.params.fin_max, self.dt
        th0, (dr0, ds0) = float(self.trim.state[4]), self.trim.fins
        z, theta, psi = self._get(obs, "depth"), self._get(obs, "pitch"), self._get(obs, "heading")
        q, r = self._get(obs, "velocity", 4), self._get(obs, "velocity", 5)
        if self.task == "path":
            self.psi_ref = self._get(obs, "target").copy()
        ez = self.z_ref - z
        iz = self.iz + ez * dt
        dth = -(g["kz"] * ez + g["kiz"] * iz)
        tm = g["theta_max"]
        over = np.abs(dth) > tm
        self.iz = np.where(over, iz - ez * dt, iz)  # PIDAgent: integrate, then undo the step into the limit
        dth = np.where(over, np.clip(dth, -tm, tm), dth)
        ds = ds0 + g["ktheta"] * (theta - (th0 + dth)) + g["kq"] * q
        d = psi - self.psi_ref
        epsi = d - _TWO_PI * np.rint(d / _TWO_PI)  # math.remainder(d, 2π) (ties to even, as np.rint)
        self.ipsi = self.ipsi + epsi * dt
        dr = dr0 + g["kpsi"] * epsi + g["kipsi"] * self.ipsi + g["kr"] * r
        return np.clip(np.stack([dr, ds], axis=1), -fm, fm)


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
