"""dm_control environments on the REMUS 100: ``load(domain="remus", task=...)``, tasks :data:`TASKS`.

The environment is a :class:`dm_control.rl.control.Environment` over the same MJCF
(``assets/scene.xml`` = ``assets/remus100.xml`` plus a visual world) and the same hydrodynamics code
as the closed-loop runner's :class:`auvsim.remus.vehicle.RemusVehicle`: mass and inertia from
:class:`~auvsim.remus.params.RemusParams` (:func:`~auvsim.remus.vehicle.apply_params`), gravity off, and
at **every physics step** ``mj_step1 → HydroApplier.apply(fins) → mj_step2``
(:class:`~auvsim.remus.vehicle.HydroApplier`: Prestero's forces plus the implicit added mass). The
forces are recomputed at each physics substep, never held across a control step:
:meth:`RemusPhysics.step` replaces dm_control's ``Physics.step`` (dm_control 1.0.x has no
``Task.before_substep``), and ends with one ``mj_step1`` so that the kinematics the observations
read are those of the new state. The NED state comes from ``HydroApplier.get_state``.

Physics / Task / Environment are kept apart (dm_control's own split): :class:`RemusPhysics` knows the vehicle,
:class:`DepthTask` and :class:`HeadingTask` know set-points, observations and rewards, and
:func:`load` puts them into a ``control.Environment``.

Episodes
--------
Every episode starts in straight-and-level trim (:meth:`RemusVehicle.trim`: u ≈ 1.48 m/s, φ ≈ −5.3°,
θ ≈ −2.7°, fins at the trim angles δr ≈ −0.93°, δs ≈ −9.3°) at an initial depth and heading drawn
from the task's ``random`` (so a seed fixes the episode):

=========  ===================================  ===================================================
task       start                                target (drawn per episode)
=========  ===================================  ===================================================
depth      depth U(initial_depth), heading 0    depth U(target_depth) m, default U(5, 15)
heading    depth U(initial_depth), heading 0    heading U(target_heading) rad, default U(−π/2, π/2)
path       depth U(initial_depth), heading 0    a straight leg (:class:`PathTask`), the depth held
depth_cur  as depth, in a current drawn per      as depth (:class:`DepthCurrentTask`)
rent       episode from the same ``random``
=========  ===================================  ===================================================

``initial_depth`` defaults to U(8, 12) m (its low end must be ≥ 0: depth is positive down). Episodes
last ``time_limit`` (default 60 s; NaN or ≤ 0 is a ValueError, inf no limit), that is
``ceil(time_limit / control_timestep)`` control steps, ending in a dm_env ``LAST`` with discount 1 (a
truncation), and never terminate early;
a MuJoCo warning (a diverged state) raises dm_control's ``PhysicsError``.

Action space
------------
``BoundedArray(shape=(2,), dtype=float64)`` built from the model's actuators
(``dm_control.mujoco.action_spec``: their ``ctrlrange`` is the fin travel ±``fin_max``):

===  ===========  ==============================  =========  =========  ====
idx  actuator     meaning                         min        max        unit
===  ===========  ==============================  =========  =========  ====
0    rudder       rudder command δr               −0.2618    0.2618     rad
1    stern_plane  stern-plane command δs          −0.2618    0.2618     rad
===  ===========  ==============================  =========  =========  ====

Positive δr turns the vehicle to port (ψ decreases); positive δs pitches the nose down (depth
increases). An action must have shape (2,) and be finite (no broadcasting of a (1,) action to both
fins; :class:`~auvsim.errors.PlantError`, a ValueError, otherwise). The command is clipped to
``ctrlrange``; the fins then slew toward it at ``fin_rate_max`` (20 °/s) per physics step exactly as in
``RemusVehicle`` (``rate_limit=False`` applies the command at once). The actuators have zero gain: the
fin forces are in the hydrodynamics.

Observation space
-----------------
An ``OrderedDict`` of float64 arrays (``observation_spec()`` returns matching ``specs.Array``):

=========  =====  ==========================================================  ===============
key        shape  meaning                                                     unit
=========  =====  ==========================================================  ===============
depth      (1,)   depth of the CB below the surface (NED z, positive down)    m
pitch      (1,)   pitch angle θ (ZYX Euler, nose up positive)                 rad
heading    (1,)   heading ψ, wrapped to (−π, π]                               rad
velocity   (6,)   body velocities u, v, w (forward-starboard-down)            m/s
                  then p, q, r (roll, pitch, yaw rates)                       rad/s
fins       (2,)   fin angles actually applied (δr, δs) after the slew         rad
target     (1,)   the set-point: depth (depth task), heading (heading task)   m or rad
=========  =====  ==========================================================  ===============

Rewards
-------
In [0, 1], from ``dm_control.utils.rewards.tolerance`` (Gaussian sigmoid):

- depth: ``tolerance(depth − target, bounds=(−0.25, 0.25), margin=2.0)`` (m; 0.1 at 2.25 m off)
- heading: ``tolerance(wrap(ψ − target), bounds=(−2°, 2°), margin=30°)`` (0.1 at 32° off)
- path: ``tolerance(e, bounds=(−1, 1), margin=10)`` on the cross-track error e (m; 0.1 at 11 m off)
- depth_current: as depth

``path`` adds the observations ``cross_track`` (e, m) and ``leg_heading`` (π_p, rad), and its ``target`` is
the LOS heading (rad).

Time steps
----------
``environment_kwargs`` may hold ``physics_timestep`` (default 0.01 s, the MuJoCo step),
``control_timestep`` (default 0.05 s), ``time_limit`` (s, default 60) and ``flat_observation``. The
control step must be an integer multiple of the physics step, else ``ValueError`` naming both.

Example
-------
>>> from auvsim.envs.dmc import load
>>> env = load("remus", "depth", random=0)
>>> ts = env.reset()
>>> ts = env.step(env.action_spec().generate_value())
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco as mj
import numpy as np

# headless machines: no OpenGL backend (and no GLFW warning) unless the user chose one
os.environ.setdefault("MUJOCO_GL", "disable")

from dm_control import mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from auvsim.autopilot.base import (
    OBSERVATION_KEYS,
    REWARD_SHAPES,
    observation,
    tolerance_reward,
    trim_point,
    wrap_angle,
)
from auvsim.errors import PlantError
from auvsim.guidance import Guidance
from auvsim.remus.current import GaussMarkov, OceanCurrent, make_current, moving_with_water
from auvsim.remus.fins import FinActuator
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import ASSETS, HydroApplier, apply_params, load_model, vehicle_params
from controllers.base import integer_ratio

__all__ = [
    "DEFAULT_CONTROL_TIMESTEP",
    "DEFAULT_PHYSICS_TIMESTEP",
    "DEFAULT_TIME_LIMIT",
    "DOMAINS",
    "OBSERVATION_UNITS",
    "PATH_LEG_LENGTH",
    "TASKS",
    "DepthCurrentTask",
    "DepthTask",
    "Episode",
    "HeadingTask",
    "PathTask",
    "RemusPhysics",
    "load",
    "trim_point",
]

DOMAINS = ("remus",)
DEFAULT_PHYSICS_TIMESTEP = 0.01  # s
DEFAULT_CONTROL_TIMESTEP = 0.05  # s (the autopilots' default step, auvsim.autopilot.base, is the same)
DEFAULT_TIME_LIMIT = 60.0  # s
#: relative tolerance of "control step = n × physics step"
_MULTIPLE_TOL = 1e-9

#: units of each observation entry (the table in the module docstring)
OBSERVATION_UNITS: dict[str, tuple[str, ...]] = {
    "depth": ("m",),
    "pitch": ("rad",),
    "heading": ("rad",),
    "velocity": ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s"),
    "fins": ("rad", "rad"),
    "target": ("m or rad",),
}


# ---------------------------------------------------------------------------------------------------
# Physics
# ---------------------------------------------------------------------------------------------------
class RemusPhysics(mujoco.Physics):
    """dm_control Physics of the REMUS 100 with the hydrodynamics applied at every physics step.

    Build it with :meth:`from_params`. ``data.ctrl`` holds the fin command (set by the task's
    ``before_step``); :attr:`fins` are the angles actually applied (slewed at ``fin_rate_max``).
    ``legacy_step`` is ignored: every substep is ``mj_step1 → hydro → mj_step2``, and one ``mj_step1``
    after the last substep brings the kinematics up to date with the new qpos/qvel.
    """

    _params: RemusParams | FossenParams
    _actuator: FinActuator
    _applier: HydroApplier | None = None
    _current: OceanCurrent | None = None
    fins: np.ndarray

    @classmethod
    def from_params(
        cls,
        params: RemusParams | FossenParams | None = None,
        *,
        physics_timestep: float = DEFAULT_PHYSICS_TIMESTEP,
        rate_limit: bool = True,
        xml: str | None = None,
        current: OceanCurrent | Sequence[float] | Mapping | None = None,
    ) -> RemusPhysics:
        """Load the MJCF (default ``assets/scene.xml``), write ``params`` into it, gravity off.

        ``params``: Prestero's RemusParams (default) or Fossen's FossenParams; the type picks the force model.

        ``current``: an ocean current (:func:`~auvsim.remus.current.make_current`: 3 floats NED m/s, a mapping
        ``{current, current_variation}`` or an :class:`~auvsim.remus.current.OceanCurrent`); default still water.
        :meth:`set_current` changes it later (e.g. a new Gauss–Markov seed per episode).
        """
        params = RemusParams() if params is None else params
        m = load_model(ASSETS / "scene.xml" if xml is None else xml)
        apply_params(m, params)
        m.opt.timestep = float(physics_timestep)
        m.opt.gravity[:] = 0.0
        # set the vehicle's attributes before the base constructor (which calls _reload_from_data)
        obj = cls.__new__(cls)
        obj._params = params
        obj._actuator = FinActuator.from_params(params, float(physics_timestep), rate_limit)
        obj.fins = np.zeros(2)
        obj._current = make_current(current, float(physics_timestep))
        obj.__init__(wrapper.MjData(wrapper.MjModel(m)))  # type: ignore[misc]  # on purpose: attributes first
        return obj

    def _reload_from_data(self, data) -> None:
        super()._reload_from_data(data)
        self._applier = None  # bound to the old MjData; rebuilt on first use

    def copy(self, share_model: bool = False) -> RemusPhysics:
        new = super().copy(share_model=share_model)
        new._params, new.fins, new._current = self._params, self.fins.copy(), self._current
        new._actuator = FinActuator.from_params(self._params, float(new.model.opt.timestep), self.rate_limit)
        return new

    @property
    def params(self) -> RemusParams | FossenParams:
        """The vehicle parameters written into the model."""
        return self._params

    @property
    def rate_limit(self) -> bool:
        """True when the fins slew at ``params.fin_rate_max``."""
        return self._actuator.rate_limited

    @property
    def current(self) -> OceanCurrent | None:
        """The ocean current (None: still water), sampled at the physics step."""
        return self._current

    def set_current(self, current: OceanCurrent | Sequence[float] | Mapping | None) -> None:
        """Use ``current`` (as in :meth:`from_params`; None: still water) from the next step on. Its sample index
        is the physics time over the timestep, so after a reset (time 0) a varying current replays from its start;
        give a new :class:`~auvsim.remus.current.OceanCurrent` (another seed) for another path."""
        self._current = make_current(current, float(self.model.opt.timestep))
        if self._applier is not None:
            self._applier.set_current(self._current)

    @property
    def applier(self) -> HydroApplier:
        """The :class:`HydroApplier` bound to this Physics' MjModel/MjData."""
        if self._applier is None:
            self._applier = HydroApplier(self.model.ptr, self.data.ptr, self._params, current=self._current)
        return self._applier

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps with the fin command in ``data.ctrl`` held.

        Each step: the :class:`~auvsim.remus.fins.FinActuator` (the plant's own) slews the fins toward the
        command clipped to ±``fin_max`` (the actuators' ``ctrlrange``), ``mj_step1``, hydrodynamics and added
        mass (:meth:`HydroApplier.apply`), ``mj_step2``.
        """
        m, d = self.model.ptr, self.data.ptr
        ap = self.applier
        act = self._actuator
        act.reset(self.fins)
        cmd = act.clip(d.ctrl[:2])
        with self.check_invalid_state():
            for _ in range(int(nstep)):
                fins = act.step(cmd)
                mj.mj_step1(m, d)
                ap.apply(fins)
                mj.mj_step2(m, d)
            mj.mj_step1(m, d)  # kinematics of the new state for the observations
        self.fins = np.array(act.angles)

    # ------------------------------------------------------------------------------------------
    def ned_state(self) -> np.ndarray:
        """NED state [x y z φ θ ψ u v w p q r] (m, rad, m/s, rad/s; ψ wrapped), shape (12,)."""
        return self.applier.get_state()

    def set_ned_state(self, x: np.ndarray, fins: np.ndarray) -> None:
        """Set the NED state (12,) and the applied fin angles (2,) (rad); the command follows the fins."""
        self.applier.set_state(np.asarray(x, dtype=float))
        self.fins = np.asarray(fins, dtype=float).reshape(2).copy()
        self.data.ctrl[:2] = self.fins

    def depth(self) -> float:
        """Depth of the CB, m (positive down)."""
        return float(-self.named.data.qpos["root"][2])

    def body_velocity(self) -> np.ndarray:
        """(u, v, w, p, q, r), m/s and rad/s, forward-starboard-down, shape (6,)."""
        return self.ned_state()[6:]


# ---------------------------------------------------------------------------------------------------
# Tasks
# ---------------------------------------------------------------------------------------------------
def _range(name: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"{name} must be finite with low <= high, got ({lo}, {hi})")
    return lo, hi


def _action(action: Any) -> np.ndarray:
    """The fin command (δr, δs) rad as a float array of shape (2,); PlantError (a ValueError) otherwise.

    No broadcasting: a (1,)-shaped or scalar action is refused rather than copied to both fins, and NaN
    or inf is refused rather than handed to the clip. Values outside the travel are clipped by
    :meth:`RemusPhysics.step` (the spec's bounds are the ``ctrlrange``).
    """
    action = getattr(action, "continuous_actions", action)  # dm_control's legacy wrapper
    try:
        a = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise PlantError(f"action must be 2 numbers (delta_r, delta_s) rad, got {action!r}") from None
    if a.shape != (2,):
        raise PlantError(f"action must have shape (2,) (delta_r, delta_s) rad, got shape {a.shape}: {action!r}")
    if not np.all(np.isfinite(a)):
        raise PlantError(f"action must be finite (delta_r, delta_s) rad, got {a.tolist()}")
    return a


@dataclasses.dataclass
class Episode:
    """One episode's draws (:meth:`_RemusTask.draw`): the start state, the set-point, the leg, the current.

    Attributes
    ----------
    start : ndarray, shape (12,)
        The NED start state: trim at the drawn depth, moving with the water in a current.
    target : float
        The set-point (m or rad); NaN on the path task (its LOS heading follows the cross-track error).
    guidance : Guidance or None
        The path task's leg.
    current : OceanCurrent or None
        The current drawn for the episode (``depth_current``), else None (the environment's own current holds).
    """

    start: np.ndarray
    target: float
    guidance: Guidance | None = None
    current: OceanCurrent | None = None


class _RemusTask(base.Task):
    """Shared by the tasks: trim start, the episode draws, observations, rewards; subclasses set target and error.

    The task's definitions are written once on a leading batch axis (:meth:`draw` per episode, :meth:`observe`,
    :meth:`errors`, :meth:`rewards` on B vehicles): the dm_control methods (``initialize_episode``,
    ``get_observation``, ``get_reward``) are their B = 1 case, and :class:`auvsim.envs.vector.RemusVectorEnv`
    calls them on its B bodies.
    """

    target_name = ""

    def __init__(self, params: RemusParams | FossenParams, *, initial_depth=(8.0, 12.0), random=None) -> None:
        super().__init__(random=random)
        self.params = params
        self.initial_depth = _range("initial_depth", initial_depth)
        if self.initial_depth[0] < 0:
            raise PlantError(
                f"initial_depth must be at or below the surface (NED depth >= 0 m), got {self.initial_depth}"
            )
        self.trim = trim_point(params)
        self.target = float("nan")
        self.start_state = self.trim.state.copy()

    def _reward_shape(self, what: str, unit: str, bounds: float, margin: float) -> None:
        """Set the reward's ``tolerance`` bounds and margin (ValueError unless bounds ≥ 0 and margin > 0)."""
        if not (bounds >= 0 and margin > 0):
            raise ValueError(f"{what} reward: bounds must be >= 0 and margin > 0 ({unit}), got {bounds}, {margin}")
        self.bounds, self.margin = float(bounds), float(margin)

    # ---- the task's definitions, on a leading batch axis
    def _draw_target(self, rng: np.random.RandomState) -> float:
        raise NotImplementedError

    def _draw_more(self, rng: np.random.RandomState, episode: Episode, physics_timestep: float) -> None:
        """Further per-episode draws from ``rng`` (after the initial depth and the target; none here)."""

    def draw(self, rng: np.random.RandomState, physics_timestep: float, current: OceanCurrent | None = None) -> Episode:
        """One episode's draws from ``rng``, in their fixed order: initial depth, target, then the task's own (the
        leg, the current); ``current`` is the environment's (None: still water), which a drawn one replaces."""
        x = self.trim.state.copy()
        x[2] = rng.uniform(*self.initial_depth)
        episode = Episode(x, float(self._draw_target(rng)))
        self._draw_more(rng, episode, physics_timestep)
        episode.start = moving_with_water(x, current if episode.current is None else episode.current)
        return episode

    def errors(self, x: np.ndarray, target: np.ndarray, legs: Any = None) -> np.ndarray:
        """Signed errors (B,) of the tracked quantity (m or rad, heading wrapped) of the states ``x`` (B, 12) from
        the set-points ``target`` (B,); ``legs`` (the path task's leg origins (B, 2) and angles (B,)) unused here."""
        raise NotImplementedError

    def rewards(self, err: np.ndarray) -> np.ndarray:
        """Rewards (B,) in [0, 1] of the errors (B,): ``tolerance(err, bounds=(−bounds, bounds), margin)``."""
        b = self.bounds
        return np.asarray(tolerance_reward(err, b, self.margin), dtype=np.float64)

    def observe(
        self, x: np.ndarray, fins: np.ndarray, target: np.ndarray, legs: Any = None
    ) -> tuple[collections.OrderedDict[str, np.ndarray], np.ndarray]:
        """(The observation, every entry (B, k); the errors (B,)) of the states ``x`` (B, 12) with the applied fins
        (B, 2) and the set-points ``target`` (B,) (:func:`auvsim.autopilot.base.observation`)."""
        return observation(x, fins, target), self.errors(x, target, legs)

    # ---- dm_control's Task: the B = 1 case
    def initialize_episode(self, physics: RemusPhysics) -> None:
        episode = self.draw(self.random, float(physics.model.opt.timestep), physics.current)
        self._begin(episode, physics)
        physics.set_ned_state(episode.start, self.trim.fins)
        self.start_state = episode.start
        super().initialize_episode(physics)

    def _begin(self, episode: Episode, physics: RemusPhysics) -> None:
        """Take the episode's draws (the target; the leg or the current of the tasks that draw one)."""
        self.target = episode.target

    def _legs(self) -> Any:
        return None

    def before_step(self, action: Any, physics: RemusPhysics) -> None:
        """Write the fin command (shape (2,), rad, finite; else PlantError) into ``data.ctrl``."""
        physics.set_control(_action(action))

    def _observe_one(self, physics: RemusPhysics) -> tuple[collections.OrderedDict[str, np.ndarray], float]:
        obs, err = self.observe(physics.ned_state()[None], physics.fins[None], np.array([self.target]), self._legs())
        return collections.OrderedDict((k, v[0]) for k, v in obs.items()), float(err[0])

    def get_observation(self, physics: RemusPhysics) -> collections.OrderedDict:
        obs, _ = self._observe_one(physics)
        self.target = float(obs["target"][0])
        return obs

    def observation_spec(self, physics: RemusPhysics) -> collections.OrderedDict:
        return collections.OrderedDict((k, specs.Array((n,), np.float64, name=k)) for k, n in OBSERVATION_KEYS.items())

    def tracking_error(self, physics: RemusPhysics) -> float:
        """Signed error of the tracked quantity (m or rad, heading wrapped): :meth:`errors` of B = 1."""
        return float(self.errors(physics.ned_state()[None], np.array([self.target]), self._legs())[0])

    def get_reward(self, physics: RemusPhysics) -> float:
        return float(self.rewards(np.array([self.tracking_error(physics)]))[0])

    def get_termination(self, physics: RemusPhysics) -> None:
        return None


class DepthTask(_RemusTask):
    """Hold a commanded depth (m), drawn U(target_depth) per episode."""

    target_name = "depth"

    def __init__(
        self,
        params: RemusParams | FossenParams,
        *,
        target_depth=(5.0, 15.0),
        initial_depth=(8.0, 12.0),
        bounds: float = REWARD_SHAPES["depth"][0],
        margin: float = REWARD_SHAPES["depth"][1],
        random=None,
    ) -> None:
        super().__init__(params, initial_depth=initial_depth, random=random)
        self.target_depth = _range("target_depth", target_depth)
        self._reward_shape("depth", "m", bounds, margin)

    def _draw_target(self, rng: np.random.RandomState) -> float:
        return rng.uniform(*self.target_depth)

    def errors(self, x: np.ndarray, target: np.ndarray, legs: Any = None) -> np.ndarray:
        return x[:, 2] - target


class HeadingTask(_RemusTask):
    """Hold a commanded heading (rad), drawn U(target_heading) per episode; start heading 0."""

    target_name = "heading"

    def __init__(
        self,
        params: RemusParams | FossenParams,
        *,
        target_heading=(-math.pi / 2, math.pi / 2),
        initial_depth=(8.0, 12.0),
        bounds: float = REWARD_SHAPES["heading"][0],
        margin: float = REWARD_SHAPES["heading"][1],
        random=None,
    ) -> None:
        super().__init__(params, initial_depth=initial_depth, random=random)
        self.target_heading = _range("target_heading", target_heading)
        self._reward_shape("heading", "rad", bounds, margin)

    def _draw_target(self, rng: np.random.RandomState) -> float:
        return rng.uniform(*self.target_heading)

    def errors(self, x: np.ndarray, target: np.ndarray, legs: Any = None) -> np.ndarray:
        return wrap_angle(x[:, 5] - target)


class PathTask(_RemusTask):
    """Follow a straight leg drawn per episode (LOS guidance of :mod:`auvsim.guidance`), holding the start depth.

    The leg has the path-tangential angle π_p ~ U(leg_heading) (rad) and passes at a signed cross-track
    distance e_0 ~ U(cross_track) (m, > 0: the vehicle starts starboard of the leg) from the start position
    (x, y) = (0, 0); its first waypoint lies 20 m behind the start's projection on the leg and it is
    :data:`PATH_LEG_LENGTH` long (an episode covers ≈ 90 m, so it never switches). The cross-track error
    e = −Δx sin π_p + Δy cos π_p from the leg's first waypoint (:meth:`cross_track_errors`, as
    :meth:`~auvsim.guidance.Guidance.leg_coordinates`) and the LOS heading χ_d = wrap(π_p − atan(e / Δ))
    (:meth:`los_heading`, as :meth:`~auvsim.guidance.Guidance.course`) are written on a batch axis. The reward is
    ``tolerance(e, bounds=(−bounds, bounds), margin=margin)``. The observation adds ``cross_track`` (e, m) and
    ``leg_heading`` (π_p, rad) and its ``target`` is the LOS heading χ_d (rad, wrapped): a heading controller that
    tracks ``target`` follows the leg by LOS.
    """

    target_name = "los_heading"

    def __init__(
        self,
        params: RemusParams | FossenParams,
        *,
        leg_heading=(-math.pi / 4, math.pi / 4),
        cross_track=(-10.0, 10.0),
        lookahead: float = 20.0,
        initial_depth=(8.0, 12.0),
        bounds: float = REWARD_SHAPES["path"][0],
        margin: float = REWARD_SHAPES["path"][1],
        random=None,
    ) -> None:
        super().__init__(params, initial_depth=initial_depth, random=random)
        self.leg_heading = _range("leg_heading", leg_heading)
        self.cross_track = _range("cross_track", cross_track)
        if not (lookahead > 0 and math.isfinite(lookahead)):
            raise ValueError(f"path task: lookahead must be > 0 (m), got {lookahead!r}")
        self._reward_shape("path", "m", bounds, margin)
        self.lookahead = float(lookahead)
        self.guidance: Guidance | None = None
        self.leg_angle = float("nan")

    def _draw_target(self, rng: np.random.RandomState) -> float:
        return float("nan")  # the LOS heading, set once the leg is drawn

    @staticmethod
    def leg(angle: float, e0: float, lookahead: float) -> Guidance:
        """The episode's leg: heading ``angle`` (rad), :data:`PATH_LEG_LENGTH` long, with the start (0, 0) at
        cross-track ``e0`` (m) and 20 m along it; LOS with ``lookahead`` (m) on the heading output (index 0)."""
        c, s = math.cos(angle), math.sin(angle)
        p0 = np.array([e0 * s - 20.0 * c, -e0 * c - 20.0 * s])
        p1 = p0 + PATH_LEG_LENGTH * np.array([c, s])
        return Guidance(
            np.stack([p0, p1]),
            lookahead=lookahead,
            acceptance_radius=1.0,
            base=lambda t: np.zeros(1),
            psi_index=0,
            law="los",
        )

    def _draw_more(self, rng: np.random.RandomState, episode: Episode, physics_timestep: float) -> None:
        a = float(rng.uniform(*self.leg_heading))
        e0 = float(rng.uniform(*self.cross_track))
        episode.guidance = self.leg(a, e0, self.lookahead)
        episode.target = float(self.los_heading(episode.guidance.angles[:1], np.array([e0]))[0])

    @staticmethod
    def legs_of(guidance: Guidance) -> tuple[np.ndarray, float]:
        """The leg's first waypoint (2,) m and angle (rad) as ``legs`` of :meth:`errors` (origins, angles)."""
        return guidance.waypoints[0, :2].copy(), float(guidance.angles[0])

    @staticmethod
    def cross_track_errors(x: np.ndarray, origin: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """e (B,), m, > 0 starboard of the leg, of the states x (B, 12) from legs with first waypoints ``origin``
        (B, 2) and angles ``angle`` (B,), rad."""
        dx, dy = x[:, 0] - origin[:, 0], x[:, 1] - origin[:, 1]
        return -dx * np.sin(angle) + dy * np.cos(angle)

    def los_heading(self, angle: np.ndarray, e: np.ndarray) -> np.ndarray:
        """χ_d (B,) = wrap(π_p − atan(e / Δ)), rad, of the legs' angles (B,) at the cross-track errors e (B,)."""
        return wrap_angle(angle - np.arctan(e / self.lookahead))

    def errors(self, x: np.ndarray, target: np.ndarray, legs: Any = None) -> np.ndarray:
        origin, angle = legs
        return self.cross_track_errors(x, origin, angle)

    def observe(
        self, x: np.ndarray, fins: np.ndarray, target: np.ndarray, legs: Any = None
    ) -> tuple[collections.OrderedDict[str, np.ndarray], np.ndarray]:
        origin, angle = legs
        e = self.cross_track_errors(x, origin, angle)
        extra = {"cross_track": e, "leg_heading": angle}
        return observation(x, fins, self.los_heading(angle, e), extra), e

    def _begin(self, episode: Episode, physics: RemusPhysics) -> None:
        super()._begin(episode, physics)
        self.guidance = episode.guidance
        self.leg_angle = float(self.guidance.angles[0]) if self.guidance is not None else float("nan")

    def _legs(self) -> Any:
        assert self.guidance is not None  # set by initialize_episode
        o, a = self.legs_of(self.guidance)
        return o[None], np.array([a])

    def cross_track_error(self, physics: RemusPhysics) -> float:
        """e, m: the signed distance from the leg (> 0 starboard of it)."""
        return self.tracking_error(physics)

    def observation_spec(self, physics: RemusPhysics) -> collections.OrderedDict:
        out = super().observation_spec(physics)
        for k in ("cross_track", "leg_heading"):
            out[k] = specs.Array((1,), np.float64, name=k)
        return out


class DepthCurrentTask(DepthTask):
    """The depth task in an ocean current drawn per episode (Gauss–Markov variation, not observed).

    The mean current has horizontal speed V̄ ~ U(current_speed) (m/s) toward β̄ ~ U(−π, π) and a vertical
    component v̄_D ~ U(current_vertical) (m/s, > 0 down; the one part of a uniform current that moves the vehicle
    off its depth, since a horizontal one only carries it along); speed and direction vary as first-order
    Gauss–Markov processes (:class:`~auvsim.remus.current.GaussMarkov`: ``current_tau`` s,
    ``current_sigma`` m/s) whose seed is drawn from the task's ``random`` too, so the seed fixes the episode.
    The draws come after the depth task's (initial depth, target), so seed s has the depth task's depths.
    """

    def __init__(
        self,
        params: RemusParams | FossenParams,
        *,
        current_speed=(0.1, 0.5),
        current_vertical=(-0.05, 0.05),
        current_sigma: float = 0.05,
        current_tau: float = 30.0,
        target_depth=(5.0, 15.0),
        initial_depth=(8.0, 12.0),
        bounds: float = REWARD_SHAPES["depth"][0],
        margin: float = REWARD_SHAPES["depth"][1],
        random=None,
    ) -> None:
        super().__init__(
            params, target_depth=target_depth, initial_depth=initial_depth, bounds=bounds, margin=margin, random=random
        )
        self.current_speed = _range("current_speed", current_speed)
        self.current_vertical = _range("current_vertical", current_vertical)
        if not self.current_speed[0] > 0:
            raise ValueError(f"current_speed must be > 0 m/s (the variation turns its direction), got {current_speed}")
        GaussMarkov(current_tau, current_sigma)  # validates tau and sigma (PlantError, a ValueError)
        self.current_sigma, self.current_tau = float(current_sigma), float(current_tau)
        self.current: OceanCurrent | None = None

    def _draw_more(self, rng: np.random.RandomState, episode: Episode, physics_timestep: float) -> None:
        speed = float(rng.uniform(*self.current_speed))
        beta = float(rng.uniform(-math.pi, math.pi))
        down = float(rng.uniform(*self.current_vertical))
        seed = int(rng.randint(0, 2**31 - 1))
        mean = (speed * math.cos(beta), speed * math.sin(beta), down)
        variation = GaussMarkov(self.current_tau, self.current_sigma, seed)
        episode.current = OceanCurrent(mean, variation, float(physics_timestep))

    def _begin(self, episode: Episode, physics: RemusPhysics) -> None:
        super()._begin(episode, physics)
        self.current = episode.current
        physics.set_current(self.current)


#: length of the path task's leg, m
PATH_LEG_LENGTH = 1000.0

TASKS: dict[str, type[_RemusTask]] = {
    "depth": DepthTask,
    "heading": HeadingTask,
    "path": PathTask,
    "depth_current": DepthCurrentTask,
}


# ---------------------------------------------------------------------------------------------------
# load
# ---------------------------------------------------------------------------------------------------
def _n_sub_steps(control_timestep: float, physics_timestep: float) -> int:
    try:
        c, p = float(control_timestep), float(physics_timestep)
    except (TypeError, ValueError):
        raise ValueError(
            f"control_timestep and physics_timestep must be numbers, got {control_timestep!r} and {physics_timestep!r}"
        ) from None
    if not (p > 0 and math.isfinite(p)):
        raise ValueError(f"physics_timestep must be positive and finite, got {physics_timestep!r} s")
    if not (c > 0 and math.isfinite(c)):
        raise ValueError(f"control_timestep must be positive and finite, got {control_timestep!r} s")
    n = integer_ratio(c, p, _MULTIPLE_TOL * c)
    if n is None:
        raise ValueError(
            f"control_timestep = {c!r} s must be an integer multiple of the physics timestep "
            f"{p!r} s (ratio {c / p:.6g})"
        )
    return n


def load(
    domain: str = "remus",
    task: str = "depth",
    *,
    task_kwargs: Mapping[str, Any] | None = None,
    environment_kwargs: Mapping[str, Any] | None = None,
    random=None,
) -> control.Environment:
    """A dm_control Environment of the REMUS 100 (see the module docstring for specs and rewards).

    Parameters
    ----------
    domain : str
        ``"remus"`` (the only domain).
    task : {"depth", "heading"}
    task_kwargs : mapping, optional
        ``params`` (RemusParams, FossenParams or a mapping of overrides), ``hydrodynamics`` (``"prestero"``, the
        default, or ``"fossen"``: the force model, :class:`~auvsim.remus.vehicle.RemusVehicle`), ``rate_limit``
        (bool, default True), ``current`` (an ocean current for :meth:`RemusPhysics.from_params`, default still
        water; episodes start moving with the water), and the
        task's own keywords: ``target_depth`` / ``target_heading`` ((low, high)), ``initial_depth``
        ((low, high) m), ``bounds``, ``margin`` (reward shape, m or rad).
    environment_kwargs : mapping, optional
        ``physics_timestep`` (s, default 0.01), ``control_timestep`` (s, default 0.05), ``time_limit``
        (s, default 60), ``flat_observation`` (bool), ``legacy_step`` (ignored: see RemusPhysics).
    random : int, numpy.random.RandomState or None
        Seed of the task's episode draws (initial depth and target).

    Returns
    -------
    dm_control.rl.control.Environment

    Raises
    ------
    ValueError
        Unknown domain or task or keyword, a control step that is not an integer multiple of the
        physics step (the message gives both), a ``time_limit`` that is NaN or not positive, or an
        ``initial_depth`` above the surface (:class:`~auvsim.errors.PlantError`, a ValueError).
        ``env.step`` raises PlantError for an action that is not 2 finite numbers.
    """
    if domain not in DOMAINS:
        raise ValueError(f"unknown domain {domain!r}; available: {DOMAINS}")
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r} for domain {domain!r}; available: {tuple(TASKS)}")
    tk = dict(task_kwargs or {})
    ek = dict(environment_kwargs or {})
    params = tk.pop("params", None)
    hydrodynamics = tk.pop("hydrodynamics", None)
    if params is not None and not isinstance(params, RemusParams | FossenParams | Mapping):
        raise ValueError(
            f"task_kwargs['params'] must be RemusParams, FossenParams or a mapping, got {type(params).__name__}"
        )
    params, _ = vehicle_params(params, hydrodynamics)  # PlantError (a ValueError) naming plant.hydrodynamics
    rate_limit = bool(tk.pop("rate_limit", True))
    current = tk.pop("current", None)
    if current is not None and task == "depth_current":
        raise ValueError(
            "task 'depth_current' draws its own current per episode: give current_speed, "
            "current_vertical, current_sigma, current_tau instead of task_kwargs['current']"
        )
    physics_timestep = ek.pop("physics_timestep", DEFAULT_PHYSICS_TIMESTEP)
    control_timestep = ek.pop("control_timestep", DEFAULT_CONTROL_TIMESTEP)
    n_sub = _n_sub_steps(control_timestep, physics_timestep)
    if "n_sub_steps" in ek:
        raise ValueError("give control_timestep (an integer multiple of physics_timestep), not n_sub_steps")
    raw_limit = ek.pop("time_limit", DEFAULT_TIME_LIMIT)
    try:
        time_limit = float(raw_limit)
    except (TypeError, ValueError):
        raise ValueError(f"time_limit must be a positive number of seconds, got {raw_limit!r}") from None
    if not time_limit > 0:  # also NaN; inf is dm_control's "no limit"
        raise ValueError(f"time_limit must be positive (s; inf for no limit), got {raw_limit!r}")
    allowed = {"flat_observation", "legacy_step"}
    extra = set(ek) - allowed
    if extra:
        raise ValueError(
            f"unknown environment_kwargs {sorted(extra)}; available: physics_timestep, "
            f"control_timestep, time_limit, {', '.join(sorted(allowed))}"
        )
    physics = RemusPhysics.from_params(
        params, physics_timestep=float(physics_timestep), rate_limit=rate_limit, current=current
    )
    try:
        the_task = TASKS[task](params, random=random, **tk)
    except TypeError as exc:
        raise ValueError(f"bad task_kwargs for task {task!r}: {exc}") from None
    env = control.Environment(physics, the_task, time_limit=time_limit, n_sub_steps=n_sub, **ek)
    if math.isfinite(time_limit):
        # dm_control ends the episode once step_count >= time_limit / control_step in floating point, so
        # 0.07 s at 0.01 s (7.000000000000001) ran 8 steps; the documented count, with the round-off taken off
        env._step_limit = math.ceil(time_limit / env.control_timestep() * (1.0 - _MULTIPLE_TOL))
    return env
