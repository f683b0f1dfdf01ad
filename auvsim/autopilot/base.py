"""What every autopilot shares: the agent protocol, the observation it reads, the trim point, the set-points.

The agent protocol
------------------
An autopilot (:class:`Agent`) flies the REMUS 100 from an **observation dict** and returns the fin commands:

``reset(obs)``
    Start an episode from its first observation (set-points, integrators, observers).
``act(obs) -> ndarray``
    The fin command (δr, δs), rad, shape (2,), within ±``fin_max``, for the next control step.

The observation is the one of the dm_control tasks (:func:`observation`: ``depth`` m, ``pitch`` rad, ``heading``
rad wrapped, ``velocity`` (u, v, w, p, q, r) m/s and rad/s, ``fins`` (δr, δs) rad applied, ``target`` m or rad;
on the path task also ``cross_track`` m and ``leg_heading`` rad), each entry an array of shape (1,), (6,) or (2,).
An agent is built for one task (``"depth"``, ``"heading"``, ``"path"``, ``"depth_current"``: which channel its
``target`` sets), one parameter set (Prestero's :class:`~auvsim.remus.params.RemusParams` or Fossen's
:class:`~auvsim.remus.fossen.FossenParams`: the trim and any model follow it) and one control step ``dt`` (s; a
parameter: the agents assume nothing of the environment that calls them). Nothing here imports :mod:`auvsim.envs`:
an env, a bench or a scenario's controller wrapper calls the agent, not the other way round.

A scenario controller wrapping an agent needs: the observation dict of :func:`observation` from the plant's NED
state (12,), its applied fins (2,) and the task's target (the set-point of the task's channel), one
``agent.act`` per control step, and the agent's fins as the plant input (see :mod:`auvsim.autopilot`).
"""

from __future__ import annotations

import collections
import functools
import math
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from dm_control.utils import rewards

from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import RemusVehicle, Trim

__all__ = [
    "DEFAULT_CONTROL_TIMESTEP",
    "DEPTH_TASKS",
    "OBSERVATION_KEYS",
    "REWARD_SHAPES",
    "Agent",
    "HeadingUnwrap",
    "RandomAgent",
    "observation",
    "setpoints",
    "tolerance_reward",
    "trim_point",
    "wrap_angle",
]

#: s, the control step the agents were tuned at (the dm_control tasks' default control step)
DEFAULT_CONTROL_TIMESTEP = 0.05
#: the tasks whose target is a depth (the others' target is a heading)
DEPTH_TASKS = ("depth", "depth_current")
#: the observation's keys, in order, and their sizes (the path task adds ``cross_track`` and ``leg_heading``)
OBSERVATION_KEYS: dict[str, int] = {"depth": 1, "pitch": 1, "heading": 1, "velocity": 6, "fins": 2, "target": 1}

#: the tasks' reward shapes (bounds, margin) of ``tolerance`` on their error: m for the depth tasks and the path's
#: cross-track error, rad for the heading (the dm_control tasks' defaults; the NMPC scores its predictions on them)
REWARD_SHAPES: dict[str, tuple[float, float]] = {
    "depth": (0.25, 2.0),
    "heading": (math.radians(2.0), math.radians(30.0)),
    "path": (1.0, 10.0),
    "depth_current": (0.25, 2.0),
}


def tolerance_reward(err: Any, bounds: float, margin: float) -> Any:
    """The tasks' reward of errors ``err`` (any shape; a leading batch axis): ``dm_control.utils.rewards.tolerance``
    with bounds (−bounds, bounds) and ``margin`` (Gaussian sigmoid, 1 inside the bounds, 0.1 at bounds + margin)."""
    return rewards.tolerance(err, bounds=(-bounds, bounds), margin=margin)


@runtime_checkable
class Agent(Protocol):
    """An autopilot: fin commands (rad) from observation dicts (module docstring)."""

    name: str

    def reset(self, obs: Mapping[str, np.ndarray]) -> None:
        """Start an episode from its first observation."""
        ...

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The fin command (δr, δs) rad, shape (2,), for the next control step."""
        ...


@functools.lru_cache(maxsize=8)
def trim_point(params: RemusParams | FossenParams) -> Trim:
    """Straight-and-level trim of the MuJoCo vehicle (:meth:`RemusVehicle.trim`), cached per parameter set."""
    return RemusVehicle(params).trim()


def wrap_angle(a: Any) -> Any:
    """Angle(s) wrapped to (−π, π]: ``atan2(sin a, cos a)``, on arrays of any shape (a leading batch axis)."""
    return np.arctan2(np.sin(a), np.cos(a))


def observation(
    x: np.ndarray, fins: np.ndarray, target: np.ndarray, extra: Mapping[str, np.ndarray] | None = None
) -> collections.OrderedDict[str, np.ndarray]:
    """The observation of B vehicles, every entry with a leading batch axis.

    Parameters
    ----------
    x : ndarray, shape (B, 12)
        NED states [x y z φ θ ψ u v w p q r] (m, rad, m/s, rad/s).
    fins : ndarray, shape (B, 2)
        The fin angles applied (δr, δs), rad.
    target : ndarray, shape (B,)
        The task's set-point (m or rad).
    extra : mapping of str to ndarray of shape (B,), optional
        Further entries (the path task's ``cross_track``, ``leg_heading``), each given shape (B, 1).

    Returns
    -------
    OrderedDict
        ``depth`` (B, 1) m, ``pitch`` (B, 1) rad, ``heading`` (B, 1) rad wrapped to (−π, π], ``velocity`` (B, 6),
        ``fins`` (B, 2), ``target`` (B, 1), then ``extra``'s keys; float64 arrays of their own.
    """
    x = np.asarray(x, dtype=float)
    obs: collections.OrderedDict[str, np.ndarray] = collections.OrderedDict()
    obs["depth"] = x[:, 2:3].copy()
    obs["pitch"] = x[:, 4:5].copy()
    obs["heading"] = wrap_angle(x[:, 5:6])
    obs["velocity"] = x[:, 6:12].copy()
    obs["fins"] = np.array(fins, dtype=float).reshape(-1, 2)
    obs["target"] = np.asarray(target, dtype=float).reshape(-1, 1).copy()
    for k, v in (extra or {}).items():
        obs[k] = np.asarray(v, dtype=float).reshape(-1, 1).copy()
    return obs


class HeadingUnwrap:
    """Continuous heading from the wrapped observation."""

    def __init__(self, psi0: float) -> None:
        self.prev = float(psi0)

    def __call__(self, psi: float) -> float:
        k = round((self.prev - psi) / (2 * math.pi))
        psi = psi + 2 * math.pi * k
        self.prev = psi
        return psi


def setpoints(task: str, obs: Mapping[str, np.ndarray]) -> tuple[float, float]:
    """(depth, heading) set-points: the target for the task's channel, the current value for the other.

    On the path task the heading set-point is the target, the LOS heading; the depth is held.
    """
    if task in DEPTH_TASKS:
        return float(obs["target"][0]), float(obs["heading"][0])
    return float(obs["depth"][0]), float(obs["target"][0])


class RandomAgent:
    """Uniform random fin commands within an action spec (``minimum``, ``maximum``), a new one every step."""

    name = "random"

    def __init__(self, task: str, spec: Any, seed: int) -> None:
        self.spec = spec
        self.rng = np.random.RandomState(seed)

    def reset(self, obs: Mapping[str, np.ndarray]) -> None:
        pass

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.rng.uniform(self.spec.minimum, self.spec.maximum)
