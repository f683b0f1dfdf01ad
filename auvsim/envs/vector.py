"""A batched Gymnasium vector environment on the REMUS 100 dm_control tasks: :class:`RemusVectorEnv`.

One :class:`gymnasium.vector.VectorEnv` steps B REMUS vehicles at once (one batched physics backend, no
per-environment Python objects on the hot path), and gives per sample what B single environments
:class:`auvsim.envs.gym.RemusEnv` (``auvsim/Remus*-v0``) give:

- the same episode start per seed: ``reset(seed=s)`` seeds sub-environment i with ``s + i`` (a list of B seeds
  seeds each one), and sub-environment i draws its initial depth and target (and on ``path`` the leg, on
  ``depth_current`` the current) from its own ``numpy.random.RandomState`` in the order of
  ``_RemusTask.initialize_episode``; a later reset continues that stream, as ``RemusEnv.reset()`` does;
- the same flat observation (``RemusEnv.observation_slices``: depth, pitch, heading, u v w p q r, δr δs, target,
  and on ``path`` cross_track, leg_heading; float64) and the same rewards, from the task's own definitions on a
  batch axis (:meth:`~auvsim.envs.dmc._RemusTask.observe`, ``errors``, ``rewards``, ``draw``: written once, in
  :mod:`auvsim.envs.dmc`), the same actions (``Box(-1, 1)`` normalised to the fin travel, or rad
  with ``normalize_action=False``) and the same time limit (``ceil(time_limit / control_timestep)`` steps, then
  ``truncated``; no task terminates);
- the same ``info``: ``{"discount": (B,), "_discount": (B,) bool}`` as :class:`gymnasium.vector.SyncVectorEnv`
  over B ``RemusEnv`` builds it, and in ``SAME_STEP`` mode ``final_obs`` / ``final_info`` as it does.

>>> import gymnasium
>>> import auvsim.envs.gym  # registers the ids, with this class as their vector entry point
>>> envs = gymnasium.make_vec("auvsim/RemusDepth-v0", num_envs=8, vectorization_mode="vector_entry_point")
>>> obs, info = envs.reset(seed=0)                               # obs (8, 12)
>>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())

Autoreset
---------
``autoreset_mode`` (``metadata["autoreset_mode"]``) is Gymnasium's default ``NEXT_STEP`` unless chosen
otherwise: the step after a sub-environment's last one ignores its action and returns its reset observation
with reward 0 and neither flag. ``SAME_STEP``: the last step returns the reset observation at once and the last
one in ``info["final_obs"]`` (an object array, ``None`` for the others) with ``info["final_info"]``.
``DISABLED``: ``reset(options={"reset_mask": mask})`` resets the chosen sub-environments (every mode
accepts it); stepping one that has ended raises :class:`~auvsim.envs.gym.ResetNeeded`.

Backend
-------
``backend="batch"``: :class:`auvsim.remus.batch_vehicle.BatchVehicle` (B free bodies in one MuJoCo model, vectorised
hydrodynamics); ``"loop"``: :class:`LoopBatchVehicle`, the same interface over B
:class:`~auvsim.remus.vehicle.RemusVehicle` (exact, slow: the reference); ``"auto"`` (default): the batch one
when it is installed. Either way each body starts from its episode's state with the fins at the trim angles
(the backend's ``reset(x0, mask, u0=trim fins)``: its rate limiter slews from them), and the control step holds the
clipped command for ``control_timestep / physics_timestep`` physics steps, each with the hydrodynamics
recomputed, as ``RemusPhysics.step`` does.

A body whose state diverges raises :class:`~auvsim.errors.SimulationError` naming the sub-environments (the
single environment raises dm_control's ``PhysicsError``); call ``reset()`` after it. ``depth_current`` (a
current drawn per episode) and a time-varying ``task_kwargs["current"]`` use the backend's per-body currents
and per-body time (``set_current``; both backends have them).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Unpack

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from auvsim.envs.dmc import (
    DEFAULT_PHYSICS_TIMESTEP,
    DepthCurrentTask,
    DepthTask,
    HeadingTask,
    PathTask,
)
from auvsim.envs.gym import RemusEnv, RemusEnvOptions, ResetNeeded
from auvsim.errors import PlantError, SimulationError
from auvsim.remus.current import OceanCurrent, make_current
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import ASSETS, STATE_NAMES, RemusVehicle

try:  # the vectorised backend (auvsim.batch); the loop backend below stands in for it when it is absent
    from auvsim.remus.batch_vehicle import BatchVehicle  # type: ignore[import-not-found,unused-ignore]
except ImportError:  # pragma: no cover - depends on the installed tree
    BatchVehicle = None  # type: ignore[assignment,misc,unused-ignore]

__all__ = ["BACKENDS", "LoopBatchVehicle", "RemusVectorEnv", "make_backend"]

#: the ``backend=`` choices of :class:`RemusVectorEnv`
BACKENDS = ("auto", "batch", "loop")


# ---------------------------------------------------------------------------------------------------
# The reference backend
# ---------------------------------------------------------------------------------------------------
def _per_body(value: Any, B: int, scalar_types: tuple[type, ...]) -> list[Any]:
    """``value`` as B entries: a list/tuple of B non-scalar entries is taken per body, anything else repeated."""
    if isinstance(value, list | tuple) and len(value) == B and not all(isinstance(v, scalar_types) for v in value):
        return list(value)
    return [value] * B


class LoopBatchVehicle:
    """The batched-vehicle interface over B single :class:`~auvsim.remus.vehicle.RemusVehicle` (exact, slow).

    The reference backend of :class:`RemusVectorEnv` (and of tests of a faster one): body i is a
    ``RemusVehicle`` of its own, so the bodies are independent by construction.

    Parameters
    ----------
    B : int
        Number of bodies (≥ 1).
    params : RemusParams, FossenParams, None or a sequence of B of them
    physics_dt : float
        MuJoCo step, s.
    rate_limit : bool
        Slew the fins at ``fin_rate_max``.
    x0 : array_like, shape (12,) or (B, 12), optional
        Initial NED states (default: ``RemusVehicle``'s).
    current : an ocean current, None, or a sequence of B of them (per body)
    hydrodynamics : {"prestero", "fossen"}
    outputs : sequence of str
        State names :meth:`step` and :meth:`reset` return.
    xml : path, optional
        MJCF (default ``assets/scene.xml``, the dm_control tasks' model).

    Attributes
    ----------
    fins : ndarray, shape (B, 2)
        Actual fin angles, rad; the rate limiter slews from them (writing them sets the fins).
    applied_input : ndarray, shape (B, 2)
        The clipped command held over the last step, rad.
    diverged : ndarray, shape (B,), bool
        Bodies whose state diverged (frozen: no longer stepped); :attr:`stop_reason` says why.
    """

    def __init__(
        self,
        B: int,
        params: RemusParams | FossenParams | Sequence[RemusParams | FossenParams] | None = None,
        *,
        physics_dt: float = DEFAULT_PHYSICS_TIMESTEP,
        rate_limit: bool = True,
        x0: np.ndarray | Sequence[float] | None = None,
        current: Any = None,
        hydrodynamics: str = "prestero",
        outputs: Sequence[str] = ("z", "theta", "psi"),
        xml: str | Path | None = None,
    ) -> None:
        if not (isinstance(B, int | np.integer) and B >= 1):
            raise PlantError(f"LoopBatchVehicle: B must be an integer >= 1, got {B!r}")
        self.B = int(B)
        self.physics_dt = float(physics_dt)
        ps = _per_body(params, self.B, ())
        cs = _per_body(current, self.B, (int, float))
        x = None if x0 is None else np.broadcast_to(np.asarray(x0, dtype=float), (self.B, 12))
        path = ASSETS / "scene.xml" if xml is None else xml
        self.vehicles = [
            RemusVehicle(
                ps[i],
                physics_dt=self.physics_dt,
                rate_limit=rate_limit,
                x0=None if x is None else x[i],
                current=cs[i],
                hydrodynamics=hydrodynamics,
                outputs=outputs,
                xml=path,
            )
            for i in range(self.B)
        ]
        self._out_idx = [STATE_NAMES.index(o) for o in outputs]
        self.mj_model = [v.mj_model for v in self.vehicles]
        self.mj_data = [v.mj_data for v in self.vehicles]
        self.fins = np.zeros((self.B, 2))
        self.applied_input = np.zeros((self.B, 2))
        self.diverged = np.zeros(self.B, dtype=bool)
        self.stop_reason: list[str | None] = [None] * self.B

    @classmethod
    def from_vehicles(cls, vehicles: Sequence[RemusVehicle]) -> LoopBatchVehicle:
        """The bodies of ``vehicles`` (their params, currents, x0; the first one's step, outputs, model)."""
        v0 = vehicles[0]
        return cls(
            len(vehicles),
            [v.params for v in vehicles],
            physics_dt=v0.physics_dt,
            rate_limit=v0.rate_limit,
            x0=np.stack([v.x0 for v in vehicles]),
            current=[v.current for v in vehicles],
            hydrodynamics=v0.hydrodynamics,
            outputs=v0.outputs,
            xml=v0._xml,
        )

    @property
    def input_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Fin travel per input, rad (body 0's; ``RemusVehicle.input_range``)."""
        return self.vehicles[0].input_range

    def _mask(self, mask: np.ndarray | None) -> np.ndarray:
        if mask is None:
            return np.ones(self.B, dtype=bool)
        m = np.asarray(mask)
        if m.shape != (self.B,) or m.dtype != np.bool_:
            raise PlantError(f"mask must be a bool array of shape ({self.B},), got {m.dtype} {m.shape}")
        return m

    def reset(
        self,
        x0: np.ndarray | Sequence[float] | None = None,
        mask: np.ndarray | None = None,
        u0: np.ndarray | Sequence[float] | None = None,
    ) -> np.ndarray:
        """Reset the masked bodies (all by default) to ``x0`` ((12,) or (B, 12); None: their own) with the fins at
        ``u0`` ((2,) or (B, 2), rad; default neutral).

        Returns
        -------
        ndarray, shape (B, q)
            The outputs of every body.
        """
        m = self._mask(mask)
        x = None if x0 is None else np.broadcast_to(np.asarray(x0, dtype=float), (self.B, 12))
        f = np.zeros((self.B, 2)) if u0 is None else np.broadcast_to(np.asarray(u0, dtype=float), (self.B, 2))
        for i in np.flatnonzero(m):
            self.vehicles[i].reset(None if x is None else x[i])
            self.fins[i] = f[i]
            self.applied_input[i] = f[i]
            self.diverged[i] = False
            self.stop_reason[i] = None
        return self.state[:, self._out_idx]

    def set_current(self, index: int, current: Any) -> None:
        """Body ``index`` in ``current`` (as ``RemusVehicle``'s ``current``; None: still water) from its next step;
        its sample index counts from that body's last :meth:`reset` (its own time)."""
        v = self.vehicles[index]
        v.current = make_current(current, self.physics_dt)
        v.applier.set_current(v.current)

    def _freeze(self, i: int, why: str) -> None:
        self.diverged[i] = True
        self.stop_reason[i] = why
        d = self.vehicles[i].mj_data
        d.qvel[:] = 0.0
        d.qfrc_applied[:] = 0.0

    def physics_step(self, cmd: np.ndarray) -> None:
        """One physics step of every live body with the (already clipped) commands ``cmd`` (B, 2), rad."""
        c = np.asarray(cmd, dtype=float).reshape(self.B, 2)
        for i, v in enumerate(self.vehicles):
            if self.diverged[i]:
                continue
            v.fin_actuator.reset(self.fins[i])
            v.physics_step(c[i])
            self.fins[i] = v.fin_actuator.angles

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold the commands ``u`` (B, 2), rad (clipped to ±fin_max), for ``dt`` s on every live body.

        Returns
        -------
        ndarray, shape (B, q)
        """
        uu = np.asarray(u, dtype=float)
        if uu.shape != (self.B, 2):
            raise PlantError(f"u must have shape ({self.B}, 2) (delta_r, delta_s) rad, got {uu.shape}")
        for i, v in enumerate(self.vehicles):
            if self.diverged[i]:
                continue
            v.fin_actuator.reset(self.fins[i])
            try:
                v.step(uu[i], dt)
            except SimulationError as exc:
                self._freeze(i, str(exc))
            finally:  # RemusVehicle keeps its whole history; a vector env runs for millions of steps
                del v.history_t[:-1], v.history_x[:-1]
            self.fins[i] = v.fin_actuator.angles
            self.applied_input[i] = v.applied_input
        return self.state[:, self._out_idx]

    @property
    def state(self) -> np.ndarray:
        """(B, 12) NED states [x y z φ θ ψ u v w p q r], ψ continuous per body."""
        return np.stack([v.state for v in self.vehicles])

    def forces(self) -> np.ndarray:
        """(B, 6) ``qfrc_applied`` of each body after the last physics step."""
        return np.stack([np.array(d.qfrc_applied) for d in self.mj_data])


def make_backend(backend: str, B: int, **kwargs: Any) -> Any:
    """The batched vehicle for ``backend`` (:data:`BACKENDS`), built with ``kwargs`` (the interface's).

    Raises
    ------
    ValueError
        An unknown backend, or ``"batch"`` when :mod:`auvsim.remus.batch_vehicle` is not installed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "batch" and BatchVehicle is None:
        raise ValueError("backend 'batch' needs auvsim.remus.batch_vehicle.BatchVehicle, which is not installed")
    if backend == "loop" or BatchVehicle is None:
        return LoopBatchVehicle(B, **kwargs)
    return BatchVehicle(B, **kwargs)


# ---------------------------------------------------------------------------------------------------
# The vector environment
# ---------------------------------------------------------------------------------------------------
class RemusVectorEnv(VectorEnv):
    """B REMUS dm_control tasks stepped as one batch (module docstring).

    Parameters
    ----------
    num_envs : int
        B, the number of sub-environments (≥ 1).
    task : str
        ``"depth"``, ``"heading"``, ``"path"`` or ``"depth_current"``.
    **options
        ``time_limit``, ``control_timestep``, ``physics_timestep``, ``task_kwargs``, ``flatten``,
        ``normalize_action``, ``render_mode``: :class:`~auvsim.envs.gym.RemusEnvOptions`, passed to one
        :class:`auvsim.envs.gym.RemusEnv` (its defaults and validation), which gives the single spaces.
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
    backend : {"auto", "batch", "loop"}
        The batched physics (module docstring).

    Raises
    ------
    ValueError
        What ``RemusEnv`` refuses, a bad ``num_envs``, ``autoreset_mode`` or ``backend``, or a per-episode
        current on a backend without per-body currents.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "depth",
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        backend: str = "auto",
        **options: Unpack[RemusEnvOptions],
    ) -> None:
        if not (isinstance(num_envs, int | np.integer) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        try:
            mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {autoreset_mode!r}"
            ) from None
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        # one single environment: the same options, validation, spaces, task parameters and step limit
        proto = RemusEnv(task, **options)
        dm = proto.dm_env
        self._task = dm.task
        if not isinstance(self._task, DepthTask | HeadingTask | PathTask):
            raise ValueError(f"task {task!r} has no batched implementation (depth, heading, path, depth_current)")
        physics = dm.physics
        self.task_name = task
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.flatten = proto.flatten
        self.normalize_action = proto.normalize_action
        self.observation_keys = proto.observation_keys
        self.observation_slices = dict(proto.observation_slices)
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._to_physical = proto.to_physical
        self.dt = float(dm.control_timestep())
        self._step_limit: float = dm._step_limit  # ceil(time_limit / control step), inf for no limit
        self._params = physics.params
        self._trim = self._task.trim
        self._current: OceanCurrent | None = physics.current  # task_kwargs["current"] (None: still water)
        self._per_episode_current = isinstance(self._task, DepthCurrentTask)
        dm.close()

        hydro = "fossen" if isinstance(self._params, FossenParams) else "prestero"
        self.backend = make_backend(
            backend,
            self.num_envs,
            params=self._params,
            physics_dt=float(physics.model.opt.timestep),
            rate_limit=physics.rate_limit,
            current=self._current,
            hydrodynamics=hydro,
            outputs=("z",),
        )
        varying = self._current is not None and not self._current.constant
        if (self._per_episode_current or varying) and not hasattr(self.backend, "set_current"):
            raise ValueError(
                f"task {task!r}: a per-episode or time-varying current needs a backend with per-body currents "
                f"and time (set_current); {type(self.backend).__name__} has none: use backend='loop'"
            )

        B = self.num_envs
        self._rngs = [np.random.RandomState() for _ in range(B)]  # reseeded by reset(seed=...)
        self._x0 = np.tile(self._trim.state, (B, 1))
        self._target = np.full(B, np.nan)
        self._steps = np.zeros(B, dtype=np.int64)
        self._autoreset = np.zeros(B, dtype=bool)  # NEXT_STEP: reset at the next step
        self._ended = np.zeros(B, dtype=bool)  # DISABLED: ended, waiting for a reset_mask
        self._running = False
        self._leg_origin = np.zeros((B, 2))  # the path task's legs (unused by the others)
        self._leg_angle = np.full(B, np.nan)

    # ------------------------------------------------------------------------------------------ episodes
    def _draw(self, i: int) -> None:
        """Episode draws of sub-environment i from its stream: the task's own :meth:`~auvsim.envs.dmc._RemusTask.draw`
        (the order of the single environment's ``initialize_episode``)."""
        episode = self._task.draw(self._rngs[i], self.backend.physics_dt, self._current)
        self._target[i] = episode.target
        if episode.guidance is not None:
            self._leg_origin[i], self._leg_angle[i] = PathTask.legs_of(episode.guidance)
        if episode.current is not None:
            self.backend.set_current(i, episode.current)
        self._x0[i] = episode.start

    def _restart(self, mask: np.ndarray) -> None:
        """Put the masked bodies at their drawn start states with the fins at trim."""
        self.backend.reset(self._x0, mask, u0=self._trim.fins)

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        """(observation (B, n), the tracking error (B,)) of the current states: the task's
        :meth:`~auvsim.envs.dmc._RemusTask.observe` on the batch, flattened in the observation's key order."""
        legs = (self._leg_origin, self._leg_angle) if isinstance(self._task, PathTask) else None
        obs, err = self._task.observe(self.backend.state, self.backend.fins, self._target, legs)
        self._target = obs["target"][:, 0].copy()
        return np.concatenate([obs[k] for k in self.observation_slices], axis=1), err

    def _reward(self, err: np.ndarray) -> np.ndarray:
        return self._task.rewards(err)

    def _out(self, flat: np.ndarray) -> Any:
        if self.flatten:
            return flat
        return {k: flat[:, s].copy() for k, s in self.observation_slices.items()}

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, int | np.integer):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed as a list must have num_envs = {self.num_envs} entries, got {len(seeds)}")
        return seeds

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start episodes: every sub-environment, or those of ``options["reset_mask"]`` ((B,) bool ndarray).

        ``seed``: an int s seeds sub-environment i with s + i, a list one seed each (None: go on with its stream).

        Raises
        ------
        ValueError
            Other options, a bad mask, a seed list of another length, or a mask before the first full reset.
        """
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if opts:
            raise ValueError(f"reset options other than reset_mask are not supported, got {sorted(opts)}")
        seeds = self._seeds(seed)
        if mask is None:
            m = np.ones(self.num_envs, dtype=bool)
        else:
            if not isinstance(mask, np.ndarray) or mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool ndarray of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one sub-environment")
            if not self._running and not mask.all():
                raise ValueError("the first reset must reset every sub-environment (no reset_mask)")
            m = mask
        if isinstance(seed, int | np.integer):
            super().reset(seed=int(seed))
        for i in np.flatnonzero(m):
            if seeds[i] is not None:
                self._rngs[i] = np.random.RandomState(seeds[i])
            self._draw(int(i))
        self._restart(m)
        self._steps[m] = 0
        self._autoreset[m] = False
        self._ended[m] = False
        self._running = True
        obs, _ = self._observe()
        return self._out(obs), {}

    def _actions(self, actions: Any, live: np.ndarray) -> np.ndarray:
        a = np.asarray(actions, dtype=float)
        if a.shape != (self.num_envs, 2):
            unit = "in [-1, 1] (normalised fin travel)" if self.normalize_action else "rad"
            raise PlantError(f"actions must have shape ({self.num_envs}, 2) {unit}, got shape {a.shape}")
        if not np.all(np.isfinite(a[live])):
            bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1) & live).tolist()
            raise PlantError(f"actions must be finite; sub-environments {bad} got NaN or inf")
        a = self._to_physical(a)
        return np.where(live[:, None], a, self._trim.fins)  # rows being reset hold the trim fins

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step of every sub-environment (module docstring for the autoreset).

        Raises
        ------
        ResetNeeded
            Before the first reset, after a divergence, or (DISABLED mode) stepping an ended sub-environment.
        PlantError
            Actions of another shape than (B, 2) or non-finite (nothing is applied).
        SimulationError
            A body diverged (the message names the sub-environments).
        """
        if not self._running:
            raise ResetNeeded("call reset() first: the vector environment has not started or has diverged")
        if self._ended.any():
            raise ResetNeeded(
                f"sub-environments {np.flatnonzero(self._ended).tolist()} have ended: reset them "
                "(reset(options={'reset_mask': mask})) before the next step"
            )
        resetting = self._autoreset
        live = ~resetting
        cmd = self._actions(actions, live)
        if resetting.any():
            # NEXT_STEP: the drawn start, stepped for nothing (the interface steps every body) and put back
            for i in np.flatnonzero(resetting):
                self._draw(int(i))
            self._restart(resetting)
        self.backend.step(cmd, self.dt)
        if self.backend.diverged.any():
            bad = np.flatnonzero(self.backend.diverged)
            self._running = False
            why = "; ".join(f"{i}: {self.backend.stop_reason[i]}" for i in bad[:5])
            raise SimulationError(f"sub-environments {bad.tolist()} diverged ({why}): call reset()")
        if resetting.any():
            self._restart(resetting)
        obs, err = self._observe()
        reward = self._reward(err)
        reward[resetting] = 0.0
        self._steps[live] += 1
        self._steps[resetting] = 0
        truncated = live & (self._steps >= self._step_limit)
        terminated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {"discount": np.where(live, 1.0, 0.0), "_discount": live.copy()}
        done = terminated | truncated
        if not live.any():  # SyncVectorEnv adds a key only when some sub-environment reported it
            del infos["discount"], infos["_discount"]
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done
        elif self.autoreset_mode == AutoresetMode.DISABLED:
            self._ended = done
        elif done.any():  # SAME_STEP
            final_obs = np.full(self.num_envs, None, dtype=object)
            out = self._out(obs)
            for i in np.flatnonzero(done):
                final_obs[i] = out[i].copy() if self.flatten else {k: v[i].copy() for k, v in out.items()}
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"] = {"discount": np.where(done, 1.0, 0.0), "_discount": done.copy()}
            infos["_final_info"] = done.copy()
            if "discount" in infos:  # SyncVectorEnv: the reset's (empty) info replaces the step's
                infos["discount"][done] = 0.0
                infos["_discount"][done] = False
                if not infos["_discount"].any():
                    del infos["discount"], infos["_discount"]
            for i in np.flatnonzero(done):
                self._draw(int(i))
            self._restart(done)
            self._steps[done] = 0
            obs, _ = self._observe()
        return self._out(obs), reward, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release but the backend."""
        self._running = False
