"""The cascaded PID autopilot of the REMUS 100: :class:`PIDAgent` (``pid``), :class:`EnvelopePIDAgent` (``pid30``),
its batched form :class:`BatchPIDAgent` and the pitch-profile variant :class:`PitchProfileAgent`.

``pid``
    Cascaded PID, :data:`PID_TUNING`: depth → pitch command (PI on the depth error, 0.4 rad/m and
    0.01 rad/(m·s), command clipped to ±30° about trim with conditional-integration anti-windup), pitch
    → stern plane (2 rad/rad on the pitch error, 1 rad/(rad/s) on q); heading → rudder (2 rad/rad on
    the wrapped heading error, 1 rad/(rad/s) on r). Both loops add the trim fin angles (feed-forward)
    and clip to the fin travel. Tuning: a grid over the gains on seeds 10–13 (not the bench seeds),
    best mean return kept.
``pid30``
    The same cascaded PID held to the MPC's pitch envelope, |θ| ≤ 30°: :data:`PID_ENVELOPE_GAINS` (pitch command
    limit ±28° about trim, pitch-rate gain 1.5 rad/(rad/s); the other gains those of ``pid``), the best mean return
    of the PID's gain grid (θ_max ∈ {26, 27, 28, 29}°, kz ∈ {0.4, 0.6}, kθ ∈ {2, 3}, kq ∈ {1, 1.5, 2}) on seeds
    10–13 among the gains whose true pitch stayed within 30° there.

The PID is written once, on a batch axis: :class:`BatchPIDAgent` flies B vehicles (its state arrays of shape (B,),
one per sub-environment of a vector environment), and :class:`PIDAgent` is its B = 1 case on one observation dict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from auvsim.autopilot.base import DEFAULT_CONTROL_TIMESTEP, DEPTH_TASKS, trim_point
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

__all__ = [
    "FLAT_SLICES",
    "OPTIMUM_K_Q",
    "OPTIMUM_K_THETA",
    "PID_ENVELOPE_GAINS",
    "PID_TASK_GAINS",
    "PID_TUNING",
    "BatchPIDAgent",
    "EnvelopePIDAgent",
    "PIDAgent",
    "PitchProfileAgent",
]

#: cascaded PID (gains in SI: rad per m, rad per rad, rad per rad/s)
PID_TUNING: dict = {
    "kz": 0.4,  # rad/m, depth error → pitch command
    "kiz": 0.01,  # rad/(m·s), integral of the depth error
    "theta_max": math.radians(30.0),  # rad, pitch command limit about trim
    "ktheta": 2.0,  # rad/rad, pitch error → stern plane
    "kq": 1.0,  # rad/(rad/s), pitch rate damping
    "kpsi": 2.0,  # rad/rad, heading error → rudder
    "kipsi": 0.0,  # rad/(rad·s), integral of the heading error
    "kr": 1.0,  # rad/(rad/s), yaw rate damping
}
#: per-task overrides of :data:`PID_TUNING` (the same gain-grid procedure on seeds 10–13, one task at a time)
PID_TASK_GAINS: dict[str, dict] = {"depth": {}, "heading": {}, "path": {"kpsi": 4.0, "kr": 0.5}, "depth_current": {}}
#: the PID held to |θ| ≤ 30° (agent ``pid30``, :class:`EnvelopePIDAgent`): overrides of :data:`PID_TUNING` from its
#: gain grid on seeds 10–13 with max |θ| ≤ 30° there (depth: 1055.7 at 29.8°; ``pid`` 1058.8 at 32.5°)
PID_ENVELOPE_GAINS: dict = {"theta_max": math.radians(28.0), "kq": 1.5}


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
    """The cascaded PID (module docstring) on B vehicles at once: arrays (B,) for its set-points and integrals.

    Parameters
    ----------
    task : str
        The task (picks :data:`PID_TASK_GAINS` and the set-points).
    num_envs : int
        B.
    params : RemusParams or FossenParams, optional
        The vehicle (default Prestero's): its trim fins and pitch are the loops' feed-forward.
    control_timestep : float
        s, the integrators' step.
    gains : mapping, optional
        Overrides of :data:`PID_TUNING` (after the task's :data:`PID_TASK_GAINS`).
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
        if self.task in DEPTH_TASKS:  # setpoints() on a batch
            z_ref, psi_ref = target, heading
        else:
            z_ref, psi_ref = depth, target
        self.z_ref[m], self.psi_ref[m] = z_ref[m], psi_ref[m]
        self.iz[m] = 0.0
        self.ipsi[m] = 0.0

    def _depth_loop(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The depth loop at depths z (B,): (the pitch offset command about trim (B,) rad, clipped to ±θ_max; the
        depth error's integral after this step (B,); the error (B,) m), with conditional-integration anti-windup
        (integrate, then undo the step that pushed into the limit). Changes nothing."""
        g, dt = self.g, self.dt
        ez = self.z_ref - z  # > 0: go deeper, nose down (θ < θ_trim)
        iz = self.iz + ez * dt
        dth = -(g["kz"] * ez + g["kiz"] * iz)
        tm = g["theta_max"]
        over = np.abs(dth) > tm
        return np.where(over, np.clip(dth, -tm, tm), dth), np.where(over, iz - ez * dt, iz), ez

    def pitch_command(self, obs: Any) -> np.ndarray:
        """The pitch command θ_trim + Δθ (B,) rad the depth loop would give at ``obs`` (its state unchanged)."""
        return float(self.trim.state[4]) + self._depth_loop(self._get(obs, "depth"))[0]

    def act(self, obs: Any) -> np.ndarray:
        """Fin commands (B, 2) rad, clipped to ±fin_max."""
        g, fm, dt = self.g, self.params.fin_max, self.dt
        th0, (dr0, ds0) = float(self.trim.state[4]), self.trim.fins
        z, theta, psi = self._get(obs, "depth"), self._get(obs, "pitch"), self._get(obs, "heading")
        q, r = self._get(obs, "velocity", 4), self._get(obs, "velocity", 5)
        if self.task == "path":
            self.psi_ref = self._get(obs, "target").copy()  # the LOS heading
        dth, self.iz, _ = self._depth_loop(z)
        ds = ds0 + g["ktheta"] * (theta - (th0 + dth)) + g["kq"] * q  # δs > 0 pitches the nose down
        d = psi - self.psi_ref
        epsi = d - _TWO_PI * np.rint(d / _TWO_PI)  # math.remainder(d, 2π) (ties to even, as np.rint)
        self.ipsi = self.ipsi + epsi * dt
        dr = dr0 + g["kpsi"] * epsi + g["kipsi"] * self.ipsi + g["kr"] * r  # δr > 0 turns to port
        return np.clip(np.stack([dr, ds], axis=1), -fm, fm)


class PIDAgent(BatchPIDAgent):
    """The cascaded PID (module docstring, :data:`PID_TUNING`) on one observation dict: :class:`BatchPIDAgent`
    with B = 1 (one code for both), its set-points and integrals arrays of shape (1,)."""

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        gains: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__(task, 1, params, control_timestep, gains)

    def reset(self, obs: Any, mask: np.ndarray | None = None) -> None:
        """Set-points from the first observation, integrals zero (``mask``: as :class:`BatchPIDAgent`, of one)."""
        super().reset(_one(obs), mask)

    def pitch_command(self, obs: Any) -> np.ndarray:
        return super().pitch_command(_one(obs))

    def act(self, obs: Any) -> np.ndarray:
        """Fin commands (2,) rad, clipped to ±fin_max."""
        return super().act(_one(obs))[0]


class EnvelopePIDAgent(PIDAgent):
    """The cascaded PID held to the MPC's pitch envelope, |θ| ≤ 30° (:data:`PID_ENVELOPE_GAINS`)."""

    name = "pid30"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        gains: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__(task, params, control_timestep, gains={**PID_ENVELOPE_GAINS, **(gains or {})})


def _one(obs: Any) -> Any:
    """One observation (a dict of (k,) arrays or a flat (n,) array) as a batch of one."""
    if isinstance(obs, Mapping):
        return {k: np.asarray(v, dtype=float)[None] for k, v in obs.items()}
    return np.asarray(obs, dtype=float)[None]


#: the pitch loop of :class:`PitchProfileAgent`: stern plane per rad of pitch error and per rad/s of pitch rate,
#: those of ``pid30`` (so that its own pitch command, the optimiser's start, flies as ``pid30`` does); the command
#: may go to ±1.2 rad, so the profile can drive the plane to its travel whenever it gains
OPTIMUM_K_THETA = 2.0
OPTIMUM_K_Q = 1.5


class PitchProfileAgent(PIDAgent):
    """The PID with its depth loop replaced by a given pitch-command profile until the profile's last knot.

    Until ``knots[-1]`` the stern plane is δs = δs_trim + K_θ (θ − θ_c(t)) + K_q q (clipped to the travel), with
    θ_c linear between the knots; the rudder is the PID's heading loop throughout. From ``knots[-1]`` on the PID
    cascade flies (its depth integrator starting from zero).

    Parameters
    ----------
    task : str
    params : RemusParams or FossenParams
    control_timestep : float
        s.
    knots : ndarray, shape (K,)
        Times of the profile, s, increasing from 0.
    commands : ndarray, shape (K,)
        Pitch command θ_c at the knots, rad.
    k_theta, k_q : float
        The pitch loop's gains (rad/rad, rad/(rad/s)).
    """

    name = "pitch_profile"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams,
        control_timestep: float,
        knots: np.ndarray,
        commands: np.ndarray,
        k_theta: float = OPTIMUM_K_THETA,
        k_q: float = OPTIMUM_K_Q,
    ) -> None:
        super().__init__(task, params, control_timestep)
        self.knots = np.asarray(knots, dtype=float)
        self.commands = np.asarray(commands, dtype=float)
        if self.knots.shape != self.commands.shape or self.knots.ndim != 1 or self.knots.size < 2:
            raise ValueError(
                f"knots and commands must be 1-D of one length ≥ 2, got {self.knots.shape} and {self.commands.shape}"
            )
        self.k_theta, self.k_q = float(k_theta), float(k_q)

    def reset(self, obs: Any, mask: np.ndarray | None = None) -> None:
        super().reset(obs, mask)
        self.t = 0.0

    def act(self, obs) -> np.ndarray:
        a = super().act(obs)
        if self.t < self.knots[-1]:
            ds0 = float(self.trim.fins[1])
            theta, q = float(obs["pitch"][0]), float(obs["velocity"][4])
            thc = float(np.interp(self.t, self.knots, self.commands))
            fm = self.params.fin_max
            a[1] = min(fm, max(-fm, ds0 + self.k_theta * (theta - thc) + self.k_q * q))
            self.iz[:] = 0.0
        self.t += self.dt
        return a
