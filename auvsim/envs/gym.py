"""Gymnasium environments on the REMUS 100 dm_control tasks: ``import auvsim.envs.gym`` registers them.

Importing this module registers one Gymnasium id per task of :data:`auvsim.envs.dmc.TASKS`
(:func:`env_id`: ``depth`` → ``auvsim/RemusDepth-v0``, ``heading`` → ``auvsim/RemusHeading-v0``, a task
added later such as ``depth_current`` → ``auvsim/RemusDepthCurrent-v0``), each made by :class:`RemusEnv`,
a thin :class:`gymnasium.Env` over :func:`auvsim.envs.dmc.load`:

>>> import gymnasium
>>> import auvsim.envs.gym
>>> env = gymnasium.make("auvsim/RemusDepth-v0", time_limit=5.0)
>>> obs, info = env.reset(seed=0)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

``gymnasium.make_vec(id, num_envs=B)`` builds one batched :class:`auvsim.envs.vector.RemusVectorEnv` (the ids'
``vector_entry_point``); ``vectorization_mode="sync"`` gives Gymnasium's ``SyncVectorEnv`` of B of these instead.

Spaces
------
- **Observation**: by default one flat ``Box`` of dtype float64 (the physics' own precision, and the dm_env
  spec's dtype), the dm_control observation's entries concatenated in the spec's order (depth and heading
  tasks: depth, pitch, heading, u, v, w, p, q, r, δr, δs, target: 12 entries in m, rad, m/s, rad/s;
  :attr:`RemusEnv.observation_slices` gives each key's slice). Bounds come from the dm_env specs: a
  ``BoundedArray`` gives its bounds, an ``Array`` ±inf (depth and body velocities have no bound; so
  ``check_env`` warns that the box is infinite, and that is the truth). ``flatten=False`` gives a ``Dict``
  of one ``Box`` per key instead (what Shimmy gives).
- **Action**: ``Box(-1, 1, (2,), float64)`` by default, the fin command (δr, δs) normalised by the action
  spec: δ = c + a·h with c, h the centre and half-range of the spec's bounds (±``fin_max`` = ±0.2618 rad,
  so δ = 0.2618·a rad). Values outside [−1, 1] are clipped by the plant (to the fin travel), a non-finite
  action or one of another shape is a :class:`~auvsim.errors.PlantError` (a ValueError, nothing applied).
  ``normalize_action=False`` takes the command in rad within the spec's bounds instead.

Episodes
--------
The dm_control environment's time limit is the only one (``time_limit``, s, default 60 at 0.05 s per
control step: 1200 steps; ``inf`` for none; the ids register no ``max_episode_steps``, so no second
limit is wrapped around it). Its end is ``truncated=True`` (dm_env ``LAST`` with discount 1); a dm_env
``LAST`` with discount 0 (a task's termination; the depth and heading tasks have none) is
``terminated=True``. ``info["discount"]`` is the dm_env discount. A step after the end, or before the
first reset, raises :class:`ResetNeeded` (dm_control would silently start a new episode).

Seeding
-------
``reset(seed=s)`` reseeds the task's ``numpy.random.RandomState`` with ``s``, so the episode (initial
depth and target) is that of ``load(..., random=s)`` — the bench's seed ``s``; a later ``reset()``
draws the next episode from the same stream. The physics has no other randomness.
"""

from __future__ import annotations

import collections
from collections.abc import Mapping
from typing import Any, SupportsFloat, TypedDict

import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces

from auvsim.envs.dmc import DEFAULT_CONTROL_TIMESTEP, DEFAULT_PHYSICS_TIMESTEP, DEFAULT_TIME_LIMIT, TASKS, load
from auvsim.errors import AuvsimError, PlantError

__all__ = ["ENV_IDS", "RemusEnv", "RemusEnvOptions", "ResetNeeded", "env_id", "register_envs", "spec_to_box"]

#: Gymnasium namespace and version of the registered ids
NAMESPACE = "auvsim"
VERSION = 0


class ResetNeeded(AuvsimError, gymnasium.error.ResetNeeded):
    """``step`` was called before ``reset`` or after the episode ended (catchable as Gymnasium's ResetNeeded)."""


class RemusEnvOptions(TypedDict, total=False):
    """The keywords of :class:`RemusEnv` after the task, shared by :class:`auvsim.envs.vector.RemusVectorEnv`
    (defaults and meaning: :class:`RemusEnv`)."""

    time_limit: float
    control_timestep: float
    physics_timestep: float
    task_kwargs: Mapping[str, Any] | None
    flatten: bool
    normalize_action: bool
    render_mode: str | None


def env_id(task: str) -> str:
    """The Gymnasium id of a dm_control task: ``"depth_current"`` → ``"auvsim/RemusDepthCurrent-v0"``."""
    name = "".join(part.capitalize() for part in task.split("_"))
    return f"{NAMESPACE}/Remus{name}-v{VERSION}"


def spec_to_box(spec: specs.Array) -> spaces.Box:
    """The ``Box`` of a dm_env array spec: a ``BoundedArray``'s bounds, ±inf for a plain ``Array``, same dtype.

    Raises
    ------
    TypeError
        For a spec whose dtype is not floating point (the REMUS tasks have none).
    """
    dtype = np.dtype(spec.dtype)
    if not np.issubdtype(dtype, np.floating):
        raise TypeError(f"observation/action spec {spec.name!r} has dtype {dtype}; only floating point is supported")
    if isinstance(spec, specs.BoundedArray):
        low = np.broadcast_to(np.asarray(spec.minimum, dtype=dtype), spec.shape)
        high = np.broadcast_to(np.asarray(spec.maximum, dtype=dtype), spec.shape)
    else:
        low = np.full(spec.shape, -np.inf, dtype=dtype)
        high = np.full(spec.shape, np.inf, dtype=dtype)
    return spaces.Box(low=low.copy(), high=high.copy(), shape=spec.shape, dtype=dtype)  # type: ignore[arg-type]


class RemusEnv(gymnasium.Env[Any, np.ndarray]):
    """A dm_control REMUS task (:func:`auvsim.envs.dmc.load`) as a Gymnasium environment.

    Parameters
    ----------
    task : str
        A key of :data:`auvsim.envs.dmc.TASKS` (``"depth"``, ``"heading"``, …).
    time_limit : float
        Episode length, s (default 60; ``inf``: none). The episode lasts ``ceil(time_limit /
        control_timestep)`` steps and ends truncated.
    control_timestep, physics_timestep : float
        s (defaults 0.05 and 0.01; the control step an integer multiple of the physics step).
    task_kwargs : mapping, optional
        Passed to :func:`~auvsim.envs.dmc.load` (``params``, ``target_depth``, ``initial_depth``, …).
    flatten : bool
        True (default): one flat float64 ``Box`` observation; False: a ``Dict`` of the dm_control keys.
    normalize_action : bool
        True (default): actions in [−1, 1] scaled to the fin travel; False: in rad.
    render_mode : None
        No rendering (the environment runs headless, ``MUJOCO_GL=disable``); anything else is a ValueError.

    Raises
    ------
    ValueError
        What :func:`~auvsim.envs.dmc.load` refuses (unknown task, bad time steps or limit, bad task keywords),
        or a render mode.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012  (gymnasium's class attribute)

    def __init__(
        self,
        task: str = "depth",
        *,
        time_limit: float = DEFAULT_TIME_LIMIT,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        physics_timestep: float = DEFAULT_PHYSICS_TIMESTEP,
        task_kwargs: Mapping[str, Any] | None = None,
        flatten: bool = True,
        normalize_action: bool = True,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (the REMUS environments do not render), got {render_mode!r}")
        self.task_name = task
        self.dm_env = load(
            "remus",
            task,
            task_kwargs=task_kwargs,
            environment_kwargs={
                "time_limit": time_limit,
                "control_timestep": control_timestep,
                "physics_timestep": physics_timestep,
            },
        )
        self.flatten = bool(flatten)
        self.normalize_action = bool(normalize_action)

        ospec = self.dm_env.observation_spec()
        boxes = {key: spec_to_box(s) for key, s in ospec.items()}
        # the keys in the spec's order (an OrderedDict: Gymnasium's Dict sorts a plain dict's keys), flattened
        self._spec_order = spaces.Dict(collections.OrderedDict(boxes))
        self.observation_keys: tuple[str, ...] = tuple(ospec)
        #: key → slice of the flat observation vector
        self.observation_slices: dict[str, slice] = {}
        start = 0
        for key, box in boxes.items():
            n = int(np.prod(box.shape))
            self.observation_slices[key] = slice(start, start + n)
            start += n
        self.observation_space: spaces.Space[Any]
        if self.flatten:  # Gymnasium's own flattening (what FlattenObservation does): the keys concatenated
            self.observation_space = spaces.flatten_space(self._spec_order)
        else:  # a plain dict: Gymnasium sorts the keys
            sub: dict[str, spaces.Space[Any]] = dict(boxes)
            self.observation_space = spaces.Dict(sub)

        aspec = self.dm_env.action_spec()
        abox = spec_to_box(aspec)
        if not (np.all(np.isfinite(abox.low)) and np.all(np.isfinite(abox.high))):
            raise ValueError(f"task {task!r}: the action spec must be bounded to be normalised, got {aspec}")
        self._action_centre = (abox.high + abox.low) / 2.0
        self._action_half = (abox.high - abox.low) / 2.0
        self._physical_action_space = abox
        if self.normalize_action:
            self.action_space = spaces.Box(-1.0, 1.0, shape=abox.shape, dtype=abox.dtype)  # type: ignore[arg-type]
        else:
            self.action_space = abox
        self._running = False

    # ------------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """The control step, s (one ``step``)."""
        return float(self.dm_env.control_timestep())

    def physical_action(self, action: Any) -> np.ndarray:
        """The fin command in rad that ``action`` stands for, shape of the action space (not yet clipped).

        Raises
        ------
        PlantError
            An action of another shape (no broadcasting) or with a non-finite entry.
        """
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            unit = "in [-1, 1] (normalised fin travel)" if self.normalize_action else "rad"
            raise PlantError(
                f"action must have shape {self.action_space.shape} {unit}, got shape {a.shape}: {action!r}"
            )
        if not np.all(np.isfinite(a)):
            raise PlantError(f"action must be finite, got {a.tolist()}")
        return self.to_physical(a)

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """The fin command in rad of a checked action of the action space's shape, or of a batch of them (..., 2):
        δ = c + a·h with c, h the centre and half-range of the action spec (``normalize_action``), else ``action``.

        Not Gymnasium's ``RescaleAction``: its inverse map, (a − intercept) / gradient with the gradient formed in
        extended precision, rounds differently from c + a·h and so would move every trajectory by round-off."""
        if self.normalize_action:
            return self._action_centre + action * self._action_half
        return action

    def _observation(self, obs: Mapping[str, np.ndarray]) -> Any:
        if self.flatten:
            return spaces.flatten(self._spec_order, obs)
        return {k: np.array(obs[k]) for k in self.observation_keys}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode; ``seed`` reseeds the task's episode draws (see the module docstring).

        Raises
        ------
        ValueError
            Non-empty ``options`` (the environment takes none).
        """
        if options:
            raise ValueError(f"reset options are not supported, got {sorted(options)}")
        super().reset(seed=seed)
        if seed is not None:
            # dm_control's Task keeps its RandomState in ``_random`` (base.Task.random has no setter): the same
            # stream as load(random=seed)
            self.dm_env.task._random = np.random.RandomState(seed)
        ts = self.dm_env.reset()
        self._running = True
        return self._observation(ts.observation), {}

    def step(self, action: np.ndarray) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """One control step. ``truncated`` at the time limit, ``terminated`` on a task's termination.

        Raises
        ------
        ResetNeeded
            Before the first ``reset`` or after the episode ended.
        PlantError
            A malformed action (:meth:`physical_action`); the episode goes on.
        """
        if not self._running:
            raise ResetNeeded("call reset() first: the episode has not started or has ended")
        ts = self.dm_env.step(self.physical_action(action))
        if ts.first():  # pragma: no cover - only after LAST, which _running excludes
            raise RuntimeError("the dm_control environment started a new episode inside step()")
        discount = float(ts.discount)
        terminated = bool(ts.last() and discount == 0.0)
        truncated = bool(ts.last() and discount > 0.0)
        if ts.last():
            self._running = False
        return self._observation(ts.observation), float(ts.reward), terminated, truncated, {"discount": discount}

    def close(self) -> None:
        """Release the dm_control environment (safe to call twice)."""
        self._running = False
        self.dm_env.close()


#: task → registered Gymnasium id (filled by :func:`register_envs`)
ENV_IDS: dict[str, str] = {}


def register_envs() -> dict[str, str]:
    """Register one id per task of :data:`~auvsim.envs.dmc.TASKS` (again safe: known ids are skipped).

    Returns
    -------
    dict
        task → id, also in :data:`ENV_IDS`.
    """
    for task in TASKS:
        eid = env_id(task)
        if eid not in gymnasium.registry:
            gymnasium.register(
                id=eid,
                entry_point=f"{__name__}:RemusEnv",
                vector_entry_point="auvsim.envs.vector:RemusVectorEnv",  # make_vec: one batched env
                kwargs={"task": task},
            )
        ENV_IDS[task] = eid
    return dict(ENV_IDS)


register_envs()
