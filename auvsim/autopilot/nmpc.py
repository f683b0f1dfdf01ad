"""The shooting NMPC autopilot: agent ``nmpc`` (:class:`NMPCAgent`, :data:`NMPC_TUNING`), on every dm_control task.

A nonlinear MPC on the vehicle's own equations: every ``replan`` seconds it predicts, with the 12-state ODE of the
parameter set (:class:`~auvsim.remus.batch_dynamics.BatchDynamics`, classical RK4 at step ``h``), the next
``horizon`` seconds under every candidate of a parametrised feedback policy, scores each prediction with the task's
own reward and the pitch envelope, and flies the best candidate until the next solve. All candidates are predicted
in one batched rollout, so the search is exhaustive over the grid (no local minimum, no iteration count) and
deterministic.

The policy family, a candidate being ``(a, k₁, k₂, t_s, k₃, k₄)``. On the depth tasks, the stern plane::

    t < t_s:   δs = δs₀ + k₁ (θ − (θ₀ ∓ θ_h)) + k₂ q             pitch-over toward ∓θ_h = a (the sign toward the target)
    t ≥ t_s:   δs = δs₀ + k₃ (θ − (θ₀ + θ_cmd)) + k₄ q,           θ_cmd = −sat(k_z e_z + k_iz ∫e_z, ±28°)

the second line being ``pid30``'s depth loop (its k_z, k_iz, anti-windup and limit) with the pitch loop's gains
from ``tail_gains``; the rudder holds the initial heading on the ``pid30`` heading loop. On ``heading`` and
``path``, the rudder::

    t < t_s:   δr = δr₀ + k₁ (r ∓ r_h)                             a turn at the yaw rate r_h = a toward the set-point
    t ≥ t_s:   δr = δr₀ + k₃ wrap(ψ − ψ_ref) + k₄ r                the PID's heading loop (``tail_gains``)

with ψ_ref the target (``heading``) or the LOS heading χ_d = π_p − atan(e/Δ) of the predicted cross-track error
(``path``; the look-ahead Δ is the one the observation implies), and the stern plane holding the initial depth on
``pid30``'s depth loop. The targets run over ``holds_deg`` (pitch) or ``rate_holds_deg`` (yaw rate), their loop
gains over ``hold_gains`` or ``rate_gains``, t_s over 0 … ``switch_max`` in steps of ``switch_step``. t_s = 0 with
the first tail gains is the PID itself (``pid30`` on the depth tasks, ``pid``'s heading loop on the others), so the
NMPC flies the PID whenever no manoeuvre predicts better. The previous solve's candidate, its switch time shifted
by the elapsed time, is always among them.

The cost of a candidate over the horizon, in reward-steps (the reward's own scale)::

    J = Σ_k h (1 − r(x_k)) + w_θ Σ_k h max(0, |θ_k| − θ_c)²

with r the task's reward (:func:`~auvsim.autopilot.base.tolerance_reward`, the tasks' shapes)
and θ_c = ``pitch_limit``, inside the 30° goal
by the prediction's error (the loops close at the model step, 0.1 s, not at the 0.05 s control step). The weight
w_θ makes any candidate past θ_c lose to every one within it.

The state the prediction starts from is the observation: depth, pitch, heading, body velocities and the fin
angles applied (x = y = 0; on ``path`` the measured cross-track error); the roll, which is not observed, is
dead-reckoned from the measured rates (φ̇ = p + tan θ (q sin φ + r cos φ)) from the trim roll the episode starts in.

The current (``depth_current``; not observed): the episode starts in trim through the water, so the first measured
velocity over the ground minus the trim velocity is the current at t = 0 (a DVL's bottom track minus its water
track). The prediction runs in that current, held constant over the horizon; at every solve one damped
Gauss–Newton step (``current_gain``) corrects the estimate so that the model, replaying the last replan interval
from its measured start with the measured fins, ends at the measured state. In still water the first estimate is
zero and the prediction is the still-water one.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from auvsim.autopilot.base import DEFAULT_CONTROL_TIMESTEP, REWARD_SHAPES, setpoints, tolerance_reward, trim_point
from auvsim.autopilot.pid import PID_ENVELOPE_GAINS, PID_TASK_GAINS, PID_TUNING
from auvsim.remus.batch_dynamics import BatchDynamics, rk4_step
from auvsim.remus.fossen import FossenParams
from auvsim.remus.kinematics import rotation_ned
from auvsim.remus.params import RemusParams

__all__ = ["NMPC_TUNING", "PATH_LOOKAHEAD", "NMPCAgent"]

#: the LOS look-ahead of the path task, m (PathTask's default), until an observation implies another
PATH_LOOKAHEAD = 20.0


def _wrap(a):
    """Angle(s) wrapped to [−π, π], on floats or arrays."""
    return a - 2 * math.pi * np.round(a / (2 * math.pi))


_COMMON: dict = {
    "switch_step": 0.25,  # s, grid of the switch time t_s
    "h": 0.1,  # s, RK4 step of the prediction
    "replan": 0.25,  # s, between solves (a multiple of the control step)
    "pitch_limit": math.radians(29.7),  # rad, θ_c: |θ| ≤ 30° held with the prediction's error (see NMPCAgent)
    "pitch_weight": 1.0e4,  # w_θ, per rad² s
}
_DEPTH: dict = {
    **_COMMON,
    "holds_deg": tuple(float(d) for d in range(24, 35)),  # pitch-over targets θ_h about trim, degrees
    "hold_gains": ((2.0, 1.5), (4.0, 3.0)),  # (k_θ rad/rad, k_q rad/(rad/s)) of the pitch-over: pid30's, and stiffer
    "tail_gains": ((2.0, 1.5), (4.0, 3.0)),  # (k_θ, k_q) of the pitch loop after the switch: pid30's, and stiffer
    "switch_max": 10.0,  # s
    "horizon": 15.0,  # s, the prediction (≥ switch_max + the settling of the depth loop)
    "current_estimate": True,  # predict in the current measured at the start, else in still water
    "current_gain": 0.3,  # per solve: the share of the Gauss–Newton step on the current estimate taken (0: held)
}
_TURN: dict = {
    **_COMMON,
    "rate_holds_deg": (4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0),  # yaw-rate targets r_h of the turn, degrees/s
    "rate_gains": (1.0, 3.0),  # k_r of the turn's yaw-rate loop, rad of rudder per rad/s
    "switch_max": 8.0,  # s
    "current_estimate": False,
    "current_gain": 0.0,
}

#: the NMPC's settings per task (module docstring); chosen on seeds 10–13 (not the bench seeds). Depth tasks:
#: ``pitch_limit`` 29.85° reached 30.09° there (29.7°: 29.88°); the stiffer ``tail_gains`` row 1060.4 against 1059.9;
#: ``current_gain`` on ``depth_current`` 0.3 against 0 (held): see README. Heading and path (not tuned): the tail
#: gains are the PID's heading loop for the task and one other pair
NMPC_TUNING: dict[str, dict] = {
    "depth": dict(_DEPTH),
    "depth_current": dict(_DEPTH),
    "heading": {**_TURN, "tail_gains": ((2.0, 1.0), (4.0, 2.0)), "horizon": 12.0},
    "path": {**_TURN, "tail_gains": ((4.0, 0.5), (2.0, 0.5)), "horizon": 15.0},
}


class NMPCAgent:
    """Shooting NMPC over a parametrised manoeuvre policy on the vehicle's own ODE (module docstring).

    Parameters
    ----------
    task : {"depth", "heading", "path", "depth_current"}
    params : RemusParams or FossenParams, optional
        The vehicle (default Prestero's); the prediction model and the trim follow it.
    control_timestep : float
        s, the environment's control step.
    tuning : dict, optional
        Overrides of :data:`NMPC_TUNING` ``[task]`` (an unknown key is a ValueError).

    Attributes
    ----------
    solves : int
        Solves so far (one batched rollout each).
    candidate : tuple of 6 floats
        The candidate flown now: (a = θ_h rad or r_h rad/s, k₁, k₂, t_s s from the last solve, k₃, k₄).
    current : ndarray, shape (3,), or None
        The current estimate, NED m/s (None in still water).
    """

    name = "nmpc"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        tuning: dict | None = None,
    ) -> None:
        if task not in NMPC_TUNING:
            raise ValueError(f"the nmpc agent is defined on {', '.join(NMPC_TUNING)}, got task {task!r}")
        unknown = sorted(set(tuning or {}) - set(NMPC_TUNING[task]))
        if unknown:
            raise ValueError(f"unknown NMPC tuning key(s) {unknown}; available: {', '.join(NMPC_TUNING[task])}")
        self.task = task
        self.depth_task = task in ("depth", "depth_current")
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.tuning = tu = {**NMPC_TUNING[task], **(tuning or {})}
        self.trim = trim_point(self.params)
        self.th0, self.ds0, self.dr0 = float(self.trim.state[4]), float(self.trim.fins[1]), float(self.trim.fins[0])
        self.model = BatchDynamics(self.params)
        self.g = {**PID_TUNING, **PID_TASK_GAINS.get(task, {}), **PID_ENVELOPE_GAINS}
        self.fin_max, self.fin_rate = float(self.params.fin_max), float(self.params.fin_rate_max)
        self.h = float(tu["h"])
        self.n_pred = round(float(tu["horizon"]) / self.h)
        ratio = float(tu["replan"]) / self.dt
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"replan ({tu['replan']} s) must be a positive multiple of the control step ({self.dt} s)")
        self.replan_steps = round(ratio)
        switch = np.arange(0.0, float(tu["switch_max"]) + 1e-9, float(tu["switch_step"]))
        if self.depth_task:
            gains = np.asarray(tu["hold_gains"], dtype=float).reshape(-1, 2)
            targets = np.radians(tu["holds_deg"])
        else:  # the turn: a yaw-rate target and its loop gain (the second gain unused)
            gains = np.stack([np.asarray(tu["rate_gains"], dtype=float), np.zeros(len(tu["rate_gains"]))], axis=1)
            targets = np.radians(tu["rate_holds_deg"])
        tail = np.asarray(tu["tail_gains"], dtype=float).reshape(-1, 2)
        G, H, T, L = np.meshgrid(np.arange(len(gains)), targets, switch, np.arange(len(tail)), indexing="ij")
        G, H, T, L = G.ravel(), H.ravel(), T.ravel(), L.ravel()
        #: the candidates, (6, n): the target (θ_h rad or r_h rad/s), its loop's two gains, t_s, the tail's two gains
        self.grid = np.stack([H, gains[G, 0], gains[G, 1], T, tail[L, 0], tail[L, 1]])
        self.solves = 0

    # ---- the policy, on arrays (prediction) and on floats (the plant)
    def _depth_loop(self, ez, iz, h):
        """The pid30 depth loop: (pitch offset command rad, the integral after this step)."""
        g = self.g
        raw = g["kz"] * ez + g["kiz"] * (iz + ez * h)
        iz = np.where(np.abs(raw) <= g["theta_max"], iz + ez * h, iz)  # conditional integration (anti-windup)
        return -np.clip(g["kz"] * ez + g["kiz"] * iz, -g["theta_max"], g["theta_max"]), iz

    def _rudder(self, psi, r):
        """The pid30 heading loop (the initial heading held), on floats or arrays."""
        return self.dr0 + self.g["kpsi"] * _wrap(psi - self.psi_ref) + self.g["kr"] * r

    def _law(self, cand, late, z, th, psi, q, r, iz, h: float, psi_ref):
        """The candidate's fin commands (δr, δs) before the travel limit and the depth loop's integral after a step
        of h s, on floats (the plant) or arrays (the prediction): the one policy both fly (module docstring).

        ``late`` is t ≥ t_s; ``psi_ref`` the heading set-point of the turn tasks (unused on the depth tasks)."""
        target, k1, k2, _, k3, k4 = cand
        g = self.g
        dth, iz_next = self._depth_loop(self.z_ref - z, iz, h)
        if self.depth_task:  # the candidate on the stern plane, pid30's heading hold on the rudder
            cmd_s = np.where(
                late,
                self.ds0 + k3 * (th - (self.th0 + dth)) + k4 * q,
                self.ds0 + k1 * (th - (self.th0 + self.sign * target)) + k2 * q,
            )
            return self._rudder(psi, r), cmd_s, np.where(late, iz_next, iz)
        # pid30's depth hold on the stern plane, the candidate on the rudder
        cmd_s = self.ds0 + g["ktheta"] * (th - (self.th0 + dth)) + g["kq"] * q
        cmd_r = np.where(late, self.dr0 + k3 * _wrap(psi - psi_ref) + k4 * r, self.dr0 + k1 * (r - self.sign * target))
        return cmd_r, cmd_s, iz_next

    def _heading_target(self, S: np.ndarray):
        """The heading set-point of the turn tasks along a prediction S (12, B): the target (heading) or the LOS
        heading χ_d = π_p − atan(e / Δ) of the predicted cross-track error (path)."""
        if self.task == "heading":
            return self.psi_ref
        return self.leg - np.arctan(self._cross_track(S) / self.lookahead)

    def _cross_track(self, S: np.ndarray):
        """e (m, > 0 starboard) along a prediction whose start is x = y = 0 at the measured cross-track e₀."""
        return self.e0 - math.sin(self.leg) * S[0] + math.cos(self.leg) * S[1]

    def _reward(self, S: np.ndarray) -> np.ndarray:
        """The task's reward at the predicted states S (12, B): :func:`~auvsim.autopilot.base.tolerance_reward` of the
        task's error with its :data:`~auvsim.autopilot.base.REWARD_SHAPES` (the dm_control tasks' defaults)."""
        if self.depth_task:
            return tolerance_reward(S[2] - self.z_ref, *REWARD_SHAPES[self.task])
        if self.task == "heading":
            return tolerance_reward(_wrap(S[5] - self.psi_ref), *REWARD_SHAPES["heading"])
        return tolerance_reward(self._cross_track(S), *REWARD_SHAPES["path"])

    def cost(self, cand: np.ndarray, S0: np.ndarray, fins0: np.ndarray) -> np.ndarray:
        """Predicted cost J of each candidate, shape (B,), for candidates (6, B) (rows as :attr:`grid`) from the
        state S0 (12,) (:data:`~auvsim.remus.reference.STATE_NAMES`) with the fins fins0 (2,) rad applied."""
        return self.rollout(cand, S0, fins0)[0]

    def rollout(
        self, cand: np.ndarray, S0: np.ndarray, fins0: np.ndarray, keep: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The prediction behind :meth:`cost`: (J of shape (B,), the states of shape (B, 12, n) at t = h … n h,
        or None unless ``keep``), n = horizon / h."""
        tu, h = self.tuning, self.h
        B = cand.shape[1]
        ts = cand[3]
        S = np.repeat(np.asarray(S0, dtype=float)[:, None], B, axis=1)
        dr, ds = np.full(B, float(fins0[0])), np.full(B, float(fins0[1]))
        iz = np.full(B, self.iz)
        step = self.fin_rate * h
        limit, weight = float(tu["pitch_limit"]), float(tu["pitch_weight"])
        J = np.zeros(B)
        traj = np.empty((B, 12, self.n_pred)) if keep else None
        for k in range(self.n_pred):
            psi_ref = None if self.depth_task else self._heading_target(S)
            cmd_r, cmd_s, iz = self._law(cand, k * h >= ts, S[2], S[4], S[5], S[10], S[11], iz, h, psi_ref)
            ds = ds + np.clip(np.clip(cmd_s, -self.fin_max, self.fin_max) - ds, -step, step)
            dr = dr + np.clip(np.clip(cmd_r, -self.fin_max, self.fin_max) - dr, -step, step)
            S = rk4_step(self.model, S, dr, ds, h, self.current)
            over = np.maximum(np.abs(S[4]) - limit, 0.0)
            J += h * (1.0 - self._reward(S) + weight * over * over)
            if traj is not None:
                traj[:, :, k] = S.T
        return J, traj

    def reset(self, obs) -> None:
        self.z_ref, self.psi_ref = setpoints(self.task, obs)
        self.phi = float(self.trim.state[3])
        self.current = self._current_at_start(obs) if self.tuning["current_estimate"] else None
        self.iz = 0.0
        self._last: tuple[np.ndarray, list[np.ndarray]] | None = None
        self.k = 0
        g = self.g
        self.candidate: tuple[float, ...]
        if self.depth_task:
            self.candidate = (0.0, g["ktheta"], g["kq"], 0.0, g["ktheta"], g["kq"])  # pid30
        else:
            self.candidate = (0.0, 1.0, 0.0, 0.0, g["kpsi"], g["kr"])  # the PID's heading loop
        self.lookahead = PATH_LOOKAHEAD
        self._observe_leg(obs)
        self.sign = self._direction(self._state(obs))
        self.solves = 0

    def _observe_leg(self, obs) -> None:
        """On ``path``: the leg's heading π_p, the cross-track error e₀ and the LOS look-ahead Δ the observation
        implies (χ_d = π_p − atan(e₀/Δ), when e₀ is not ≈ 0; else the last one)."""
        if self.task != "path":
            return
        self.leg = float(obs["leg_heading"][0])
        self.e0 = float(obs["cross_track"][0])
        t = math.tan(_wrap(self.leg - float(obs["target"][0])))
        if abs(self.e0) > 1e-3 and abs(t) > 1e-9 and self.e0 / t > 0:
            self.lookahead = self.e0 / t

    def _direction(self, S0: np.ndarray) -> float:
        """The candidates' sign from the state S0 (12,): nose down (−1) to go deeper; on the turn tasks the sign of
        the yaw rate toward the heading set-point (δr > 0 turns to port, ψ decreasing)."""
        if self.depth_task:
            return -1.0 if self.z_ref > S0[2] else 1.0
        return -1.0 if float(_wrap(S0[5] - self._heading_target(S0))) > 0 else 1.0

    def _state(self, obs) -> np.ndarray:
        """The prediction's start (12,): x = y = 0, the measured depth, attitude (roll dead-reckoned), velocities."""
        return np.array(
            [
                0.0,
                0.0,
                float(obs["depth"][0]),
                self.phi,
                float(obs["pitch"][0]),
                float(obs["heading"][0]),
                *np.asarray(obs["velocity"], dtype=float),
            ]
        )

    def _current_at_start(self, obs) -> np.ndarray | None:
        """The current (3,) NED m/s from the first observation: the episode starts in trim through the water, so the
        measured velocity over the ground minus the trim velocity is the current in body axes (a DVL's bottom track
        minus its water track); None in still water."""
        nu = np.asarray(obs["velocity"], dtype=float)[:3] - self.trim.state[6:9]
        if not np.any(np.abs(nu) > 1e-9):
            return None
        R = rotation_ned(self.phi, float(obs["pitch"][0]), float(obs["heading"][0]))
        return R @ nu

    def _refine_current(self, S_now: np.ndarray) -> None:
        """One Gauss–Newton step on the current estimate: the model replays the last replan interval from its
        measured start with the fins measured at each control step, in v̂ and in v̂ + ε e_i, against the measured
        state now (depth, attitude, body velocities)."""
        if self._last is None or self.current is None:
            return
        S_prev, fins_seq = self._last
        eps = 1e-3
        V = np.repeat(self.current[:, None], 4, axis=1)
        V[0, 1] += eps
        V[1, 2] += eps
        V[2, 3] += eps
        S = np.repeat(S_prev[:, None], 4, axis=1)
        for a, b in itertools.pairwise(fins_seq):
            m = 0.5 * (a + b)
            S = rk4_step(self.model, S, np.full(4, m[0]), np.full(4, m[1]), self.dt, V)
        rows = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
        r0 = S[rows, 0] - S_now[rows]
        Jac = (S[rows, 1:] - S[rows, :1]) / eps
        step = np.linalg.lstsq(Jac, -r0, rcond=None)[0]
        self.current = self.current + float(self.tuning["current_gain"]) * step

    def _solve(self, S0: np.ndarray, fins: np.ndarray) -> None:
        self.sign = self._direction(S0)
        cand = np.concatenate([self.grid, np.array(self.candidate, dtype=float)[:, None]], axis=1)
        J = self.cost(cand, S0, fins)
        self.candidate = tuple(float(c) for c in cand[:, int(np.argmin(J))])
        self.solves += 1

    def act(self, obs) -> np.ndarray:
        z, th, psi = float(obs["depth"][0]), float(obs["pitch"][0]), float(obs["heading"][0])
        vel = np.asarray(obs["velocity"], dtype=float)
        fins = np.asarray(obs["fins"], dtype=float)
        j = self.k % self.replan_steps
        if j == 0:
            if self.k > 0:  # the candidate's switch time, shifted by the time since its solve
                a, k1, k2, ts, k3, k4 = self.candidate
                self.candidate = (a, k1, k2, max(ts - self.replan_steps * self.dt, 0.0), k3, k4)
            self._observe_leg(obs)
            S0 = self._state(obs)
            last = self._last
            if last is not None:  # the fins measured along the last interval, its end included
                last[1].append(fins.copy())
                if self.tuning["current_gain"]:
                    self._refine_current(S0)
            self._last = (S0, [fins.copy()])
            self._solve(S0, fins)
        elif self._last is not None:
            self._last[1].append(fins.copy())
        if self.depth_task:
            ref = None
        else:  # path: the task's LOS heading of the measured cross-track error
            ref = self.psi_ref if self.task == "heading" else float(obs["target"][0])
        late = j * self.dt >= self.candidate[3]
        cmd_r, cmd_s, iz = self._law(self.candidate, late, z, th, psi, vel[4], vel[5], self.iz, self.dt, ref)
        self.iz = float(iz)
        dr, ds = float(cmd_r), float(cmd_s)
        p, q, r = vel[3:]
        self.phi += self.dt * (p + math.tan(th) * (math.sin(self.phi) * q + math.cos(self.phi) * r))
        self.k += 1
        return np.clip(np.array([dr, ds]), -self.fin_max, self.fin_max)
