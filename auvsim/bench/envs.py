"""``auvsim bench envs``: an MPC, a shooting NMPC, a tuned PID (free, and held to 30° of pitch), the earlier IMPC
and a random policy on the dm_control REMUS tasks.

:func:`bench_envs` runs each agent (:data:`AGENTS`) on every task of :mod:`auvsim.envs.dmc` (``depth``,
``heading``, ``path``, ``depth_current``) and on the same seeds (the seed fixes the episode: initial depth,
target, leg, current), and returns one row per (task, agent) with the figures side by side.

Agents
------
Every agent sees only the observation dict (plus the trim point, which a controller designer has) and
returns fin commands (rad) within the action spec. Every agent controls both fins: on the depth task
it holds the initial heading, on the heading task the initial depth.

``mpc``
    Laguerre CMPC (:class:`controllers.impc.IMPCController` with Δ_ol = Δt = 0.05 s, i.e. one QP per control
    step), :class:`MPCAgent`, :data:`MPC_TUNING` per task, on the trim linearisation with outputs
    (z, θ, ψ, v, w, p, q, r): z, θ, ψ tracked (set-points: depth, trim pitch, heading), the body velocities
    measured with weight 0 so that the observer (poles −2p − 0.5k) sees them. The pitch is held by an output
    constraint in the QP, θ ∈ ±:data:`MPC_PITCH_CONSTRAINT` (27°, inside the 30° goal by the linear
    prediction's error at large pitch) at τ = :data:`MPC_PITCH_INSTANTS` (on the depth tasks τ = 1 … 6 s, with
    observer poles 2× the default: see ``pitch_instants`` in :data:`MPC_TUNING`), with the fin travel and rate
    limits at τ = 0 ("soft" policy on an infeasible QP). The depth set-point is the target, a step (no ramp, no
    reference model: Fossen's reference model, ``depth_omega``, made the return lower in the tuning). On
    ``path`` the model has the NED y as a further output, written in the leg's frame: ψ − π_p and the
    cross-track error e, both with set-point 0, so the MPC steers e to 0 itself rather than through the LOS
    heading. Tuning on seeds 10–13 (not the bench seeds): grids over p ∈ {0.5, 1}, N ∈ {3, 5}, Tp ∈ {4 … 15} s,
    Q, R, observer pole scale {0.5, 1, 2}, Δ_ol ∈ {0.05, 0.25} s, the outputs measured, and the reference
    model (ω ∈ {0.7, 1.5}, rate limit none or 0.75 m/s); the best mean return was kept.
``nmpc``
    Shooting NMPC on the vehicle's own 12-state ODE (:class:`auvsim.bench.nmpc_agent.NMPCAgent`,
    :data:`~auvsim.bench.nmpc_agent.NMPC_TUNING`): every 0.25 s it predicts 12–15 s ahead, in one batched RK4
    rollout, every candidate of a manoeuvre policy (on the depth tasks a pitch-over: a pitch target about trim, two
    pitch-loop stiffnesses, a switch time to ``pid30``'s depth loop; on ``heading`` and ``path`` a turn at a held yaw
    rate, then the PID's heading loop), scores each with the task's reward and the pitch envelope (|θ| ≤ 29.7°
    predicted), and flies the best until the next solve. Depth settings chosen on seeds 10–13.
``impc`` (the earlier agent, kept for comparison; superseded by ``mpc``)
    Laguerre IMPC (:class:`controllers.impc.IMPCController`, thesis ch. 4) designed on the
    linearisation of the MuJoCo vehicle about straight-and-level trim
    (:meth:`RemusVehicle.linearize` at :meth:`RemusVehicle.trim`, states: all but x, y), MIMO with
    inputs (δr, δs) and outputs (z, θ, ψ). Set-points: (depth, trim pitch, heading); level flight at any
    depth has the trim pitch, so all three are reachable. :data:`IMPC_TUNING`: p = 1 /s, N = 3 per
    input, Tp = 6 s, Q = diag(1, 1, 10), R = diag(1, 1), α = 0, Δ_ol = 0.25 s, Δt = the control step
    (0.05 s), the thesis's default observer poles −2p − 0.5k, limits ``|δ| ≤ fin_max`` and
    ``|δ̇| ≤ fin_rate_max`` at every fast sample of the open-loop interval (QP by daqp, "hold" on failure).
    The agent integrates u = u_prev + Δt·u̇ and sends u. The depth set-point is not stepped: it moves
    toward the target at ``depth_rate`` = 0.4 m/s (a reference governor) — with a step the linear
    design drives the pitch-unstable vehicle past 70° on the 4.5 m climb of seed 2 and loses it.
    Tuning: a grid over p ∈ {0.2 … 2}, N ∈ {3, 5}, Tp ∈ {6 … 40}, α ∈ {0, 1.2}, Q, R and the
    ramp rate on depth seeds 0–7 (Tp ≥ 40 without α leaves Ω numerically indefinite: the model has unstable poles
    0.91, 0.23 ± 0.22j, 0.12 /s); the best mean return with no seed below 900 was kept.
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
    10–13 among the gains whose true pitch stayed within 30° there. It is the baseline at equal envelope: ``pid``
    may pitch past 30° (its command limit is on the command, and the pitch overshoots it), the MPC may not.
``random``
    Uniform in the action spec (``numpy.random.RandomState(seed)``), a new command every control step.

Figures
-------
Per (task, agent): ``seed_mean_return`` (mean over seeds of the episode's summed reward; at most
``episode_seconds / control_timestep``), ``return_std``, ``mean_abs_tracking_error`` (mean over
seeds and control steps of ``|depth − target|`` in m, of ``|wrap(ψ − target)|`` in rad, or of the
cross-track error in m on ``path``), ``final_abs_error``
(mean over seeds at the last step), ``max_abs_pitch_deg`` (over all seeds and steps),
``wall_s_per_episode`` (agent plus environment; median over ``repeats``, mean over seeds) and
``returns`` (one per seed).
"""

from __future__ import annotations

import functools
import math
import statistics
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from auvsim.bench.timing import stopwatch
from auvsim.envs.dmc import DEFAULT_CONTROL_TIMESTEP, load, trim_point
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

if TYPE_CHECKING:
    from auvsim.bench.nmpc_agent import NMPCAgent

__all__ = [
    "AGENTS",
    "IMPC_TUNING",
    "MPC_PITCH_CONSTRAINT",
    "MPC_PITCH_MAX",
    "MPC_TUNING",
    "PID_ENVELOPE_GAINS",
    "PID_TASK_GAINS",
    "PID_TUNING",
    "EnvelopePIDAgent",
    "IMPCAgent",
    "MPCAgent",
    "PIDAgent",
    "RandomAgent",
    "bench_envs",
    "make_agent",
    "run_episode",
]

#: the agents of the bench, in its row order
AGENTS = ("mpc", "nmpc", "pid", "pid30", "impc", "random")

#: IMPC design (inputs δr, δs rad; outputs z m, θ rad, ψ rad)
IMPC_TUNING: dict = {
    "outputs": ("z", "theta", "psi"),
    "p": 1.0,  # 1/s, Laguerre pole (both inputs)
    "N": 3,  # Laguerre terms per input
    "Tp": 6.0,  # s, prediction horizon
    "Q": (1.0, 1.0, 10.0),  # output weights (z, θ, ψ)
    "R": (1.0, 1.0),  # input-rate weights (δr, δs)
    "alpha": 0.0,  # 1/s, exponential data weighting
    "open_loop_interval": 0.25,  # s, Δ_ol
    "depth_rate": 0.4,  # m/s, the depth set-point moves toward the target at this rate (None: a step)
    "method": "daqp",
}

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


class _HeadingUnwrap:
    """Continuous heading from the wrapped observation."""

    def __init__(self, psi0: float) -> None:
        self.prev = float(psi0)

    def __call__(self, psi: float) -> float:
        k = round((self.prev - psi) / (2 * math.pi))
        psi = psi + 2 * math.pi * k
        self.prev = psi
        return psi


def _setpoints(task: str, obs) -> tuple[float, float]:
    """(depth, heading) set-points: the target for the task's channel, the current value for the other.

    On the path task the heading set-point is the target, the LOS heading; the depth is held.
    """
    if task in ("depth", "depth_current"):
        return float(obs["target"][0]), float(obs["heading"][0])
    return float(obs["depth"][0]), float(obs["target"][0])


class IMPCAgent:
    """Laguerre IMPC on the trim linearisation (module docstring, :data:`IMPC_TUNING`)."""

    name = "impc"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    ) -> None:
        from controllers.constraints import Limits
        from controllers.impc import IMPCController

        self.task = task
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.trim = trim_point(self.params)
        d, K = _laguerre_design(self.params, self.dt, _design_key(IMPC_TUNING))
        fm, fr = self.params.fin_max, self.params.fin_rate_max
        lim = Limits(udot_min=[-fr, -fr], udot_max=[fr, fr], u_min=[-fm, -fm], u_max=[fm, fm])
        self.controller = IMPCController(
            d,
            self.dt,
            K,
            open_loop_interval=IMPC_TUNING["open_loop_interval"],
            limits=lim,
            method=IMPC_TUNING["method"],
            policy="hold",
        )
        self.fin_max = fm

    def _y(self, obs) -> np.ndarray:
        return np.array([obs["depth"][0], obs["pitch"][0], self._psi(float(obs["heading"][0]))])

    def reset(self, obs) -> None:
        self._psi = _HeadingUnwrap(float(obs["heading"][0]))
        z_ref, psi_ref = _setpoints(self.task, obs)
        psi_ref = self._psi.prev + math.remainder(psi_ref - self._psi.prev, 2 * math.pi)
        self.z_goal = z_ref
        rate = IMPC_TUNING["depth_rate"]
        self.r = np.array([z_ref if rate is None else float(obs["depth"][0]), float(self.trim.state[4]), psi_ref])
        self.u = np.asarray(obs["fins"], dtype=float).copy()
        self.controller.reset(self._y(obs), self.u)

    def act(self, obs) -> np.ndarray:
        from controllers.base import Measurement

        rate = IMPC_TUNING["depth_rate"]
        if self.task == "path":  # the LOS heading, as the PID
            self.r[2] = self._psi.prev + math.remainder(float(obs["target"][0]) - self._psi.prev, 2 * math.pi)
        if rate is not None:
            step = rate * self.dt
            self.r[0] += max(-step, min(step, self.z_goal - self.r[0]))
        move = self.controller.step(Measurement(t=0.0, y=self._y(obs), u_prev=self.u), self.r)
        self.u = np.clip(self.u + self.dt * np.asarray(move.udot, dtype=float), -self.fin_max, self.fin_max)
        return self.u.copy()


#: MPC agent (:class:`MPCAgent`): Laguerre CMPC/IMPC with the pitch held by an output constraint in the QP.
#: One entry per task; ``outputs`` names the linearisation's outputs (``y`` on the path task is the cross-track
#: error in the leg's frame), Q their weights, R the input-rate weights (δr, δs).
_MPC_OUTPUTS = ("z", "theta", "psi", "v", "w", "p", "q", "r")
MPC_TUNING: dict[str, dict] = {
    "depth": {
        "outputs": _MPC_OUTPUTS,  # z, θ, ψ tracked; v, w, p, q, r measured (weight 0) for the observer
        "p": 1.0,  # 1/s, Laguerre pole (both inputs)
        "N": 3,  # Laguerre terms per input
        # s, prediction horizon, and the output weights: Tp 8 s and θ weight 7 hold |θ| ≤ 30° on seeds 10–15 of
        # both depth tasks (max 28.0°, 29.7°) with the closed-form observer gain; Tp 6 s and 5 reached 30.6° and
        # 31.3° (seed 14, the rudder at its stop) and the nearest grid points (Tp 7 s; θ weight 6) 28.6–30.2°
        "Tp": 8.0,
        "Q": (1.0, 7.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        "R": (10.0, 1.0),  # input-rate weights (δr, δs): a calm rudder during the dive
        "open_loop_interval": 0.05,  # s: Δ_ol = Δt, i.e. CMPC
        "pole_scale": 2.0,  # observer poles: the thesis's −2p − 0.5k times this (1.0: 1055.5 on seeds 10–13)
        "depth_omega": None,  # rad/s, Fossen's reference model on the depth set-point (None: the step)
        # the pitch constraint from τ = 1 s on: the pitch's momentum makes rows at τ < 1 s infeasible at the end
        # of the pitch-over, and the soft fallback then brakes at full plane and steers the rudder to full travel
        # (the trim roll φ ≈ −5° couples yaw rate into pitch, θ̇ = q cos φ − r sin φ); 1057.8 against 1055.7
        "pitch_instants": (1.0, 1.5, 2.0, 3.0, 4.0, 6.0),
    },
    "heading": {
        "outputs": _MPC_OUTPUTS,
        "p": 1.0,
        "N": 3,
        "Tp": 2.0,  # s: a short horizon for the minimum-time turn (6 s: 1119.9 against 1121.9 on seeds 10–13)
        "Q": (1.0, 5.0, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        "R": (0.03, 0.3),  # a free rudder (0.3: 1121.0 at Tp = 3 s)
        "open_loop_interval": 0.05,
        "pole_scale": 1.0,
        "depth_omega": None,
    },
    "path": {
        # ψ relative to the leg and y = the cross-track error e in the leg's frame: the MPC steers e to 0 itself
        "outputs": ("z", "theta", "psi", "y", "v", "w", "p", "q", "r"),
        "p": 1.0,
        "N": 3,
        "Tp": 6.0,
        "Q": (1.0, 5.0, 1.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
        "R": (1.0, 1.0),
        "open_loop_interval": 0.05,
        "pole_scale": 1.0,
        "depth_omega": None,
    },
}
MPC_TUNING["depth_current"] = dict(MPC_TUNING["depth"])
#: the pitch the MPC must hold, rad (|θ| ≤ 30°)
MPC_PITCH_MAX = math.radians(30.0)
#: the output constraint in the QP, rad: 3° inside MPC_PITCH_MAX for the linear prediction's error at large
#: pitch (measured with the depth tuning above on seeds 10–15, 15 s: at 27.5° depth_current seed 14 reached
#: 30.2°, at 27° 29.7°; with the constraint at 30° the vehicle reached 31.2° on a 10 m dive)
MPC_PITCH_CONSTRAINT = math.radians(27.0)
#: the future instants (s) where the pitch constraint is imposed (a task's ``pitch_instants`` overrides them)
MPC_PITCH_INSTANTS: tuple[float, ...] = (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)


@functools.lru_cache(maxsize=16)
def _laguerre_design(params: RemusParams | FossenParams, dt: float, key: tuple):
    """The Laguerre design and observer gain of one tuning (:func:`_design_key` of an agent's tuning dict), on
    the linearisation at trim; ``alpha`` (default 0) and ``pole_scale`` (default 1) are optional in the key."""
    from auvsim.remus.missions import design_states
    from auvsim.remus.vehicle import RemusVehicle
    from controllers.cmpc import design
    from controllers.observer import default_poles, discrete_gain

    tu = dict(key)
    trim = trim_point(params)
    veh = RemusVehicle(params)
    model = veh.linearize(trim, outputs=tu["outputs"], states=design_states(tu["outputs"]))
    Q, R = (np.asarray(tu[k], dtype=float) for k in ("Q", "R"))
    d = design(model, tu["p"], tu["N"], tu["Tp"], Q, R, alpha=float(tu.get("alpha", 0.0)))
    poles = default_poles(tu["p"], d.augmented.n) * float(tu.get("pole_scale", 1.0))
    K = discrete_gain(d.augmented, dt, poles, plant_model=model)
    return d, K


_DESIGN_KEYS = ("outputs", "p", "N", "Tp", "Q", "R", "alpha", "pole_scale")


def _design_key(tuning: dict) -> tuple:
    """The hashable part of a tuning dict that :func:`_laguerre_design` reads."""
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in tuning.items() if k in _DESIGN_KEYS))


_VELOCITIES = ("u", "v", "w", "p", "q", "r")


class MPCAgent:
    """Laguerre MPC on the trim linearisation with |θ| ≤ 30° as an output constraint (:data:`MPC_TUNING`)."""

    name = "mpc"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        tuning: dict | None = None,
    ) -> None:
        from controllers.constraints import Limits
        from controllers.impc import IMPCController

        self.task = task
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.trim = trim_point(self.params)
        self.tuning = {**MPC_TUNING[task], **(tuning or {})}
        tu = self.tuning
        d, K = _laguerre_design(self.params, self.dt, _design_key(tu))
        fm, fr = self.params.fin_max, self.params.fin_rate_max
        q = len(tu["outputs"])
        y_lo, y_hi = np.full(q, -np.inf), np.full(q, np.inf)
        it = list(tu["outputs"]).index("theta")
        pm = float(tu.get("pitch_limit", MPC_PITCH_CONSTRAINT))
        y_lo[it], y_hi[it] = -pm, pm
        lim = Limits(udot_min=[-fr, -fr], udot_max=[fr, fr], u_min=[-fm, -fm], u_max=[fm, fm], y_min=y_lo, y_max=y_hi)
        self.controller = IMPCController(
            d,
            self.dt,
            K,
            open_loop_interval=tu["open_loop_interval"],
            limits=lim,
            output_instants=tuple(tu.get("pitch_instants", MPC_PITCH_INSTANTS)),
            method="daqp",
            policy="soft",
        )
        self.fin_max = fm
        self.path = "y" in tu["outputs"]

    def _y(self, obs) -> np.ndarray:
        psi = self._psi(float(obs["heading"][0]))
        vals = {"z": float(obs["depth"][0]), "theta": float(obs["pitch"][0]), "psi": psi}
        if self.path:  # the leg's frame: heading relative to the leg, y = the cross-track error
            vals["psi"] = psi - self.leg
            vals["y"] = float(obs["cross_track"][0])
        vals.update(zip(_VELOCITIES, (float(v) for v in obs["velocity"]), strict=True))
        return np.array([vals[k] for k in self.tuning["outputs"]])

    def _psi_ref(self, obs) -> float:
        """Heading set-point (continuous): the target (heading task) or the initial heading."""
        _, psi_ref = _setpoints(self.task, obs)
        return self._psi.prev + math.remainder(psi_ref - self._psi.prev, 2 * math.pi)

    def reset(self, obs) -> None:
        self._psi = _HeadingUnwrap(float(obs["heading"][0]))
        self.t = 0.0
        z_ref, _ = _setpoints(self.task, obs)
        th0 = float(self.trim.state[4])
        ref = {"z": z_ref, "theta": th0, "psi": self._psi_ref(obs), "y": 0.0}
        if self.path:
            self.leg = self._psi.prev + math.remainder(float(obs["leg_heading"][0]) - self._psi.prev, 2 * math.pi)
            ref["psi"] = 0.0
        ref.update(zip(_VELOCITIES, (float(v) for v in self.trim.state[6:12]), strict=True))
        self.r = np.array([ref[k] for k in self.tuning["outputs"]])
        self.z_model = None
        om = self.tuning.get("depth_omega")
        if om is not None:
            from auvsim.reference_model import ChannelModel, ReferenceModel

            goal = np.array([z_ref])
            vmax = self.tuning.get("depth_rate_max")
            channel = ChannelModel(float(om), float(self.tuning.get("depth_zeta", 1.0)), vmax, float(obs["depth"][0]))
            self.z_model = ReferenceModel(lambda t: goal, {0: channel})
        self.u = np.asarray(obs["fins"], dtype=float).copy()
        self.controller.reset(self._y(obs), self.u)

    def act(self, obs) -> np.ndarray:
        from controllers.base import Measurement

        y = self._y(obs)
        if self.z_model is not None:
            self.r[0] = float(self.z_model(self.t)[0])
        move = self.controller.step(Measurement(t=self.t, y=y, u_prev=self.u), self.r)
        self.t += self.dt
        self.u = np.clip(self.u + self.dt * np.asarray(move.udot, dtype=float), -self.fin_max, self.fin_max)
        return self.u.copy()


class PIDAgent:
    """Cascaded PID (module docstring, :data:`PID_TUNING`)."""

    name = "pid"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        gains: dict | None = None,
    ) -> None:
        self.task = task
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.trim = trim_point(self.params)
        self.g = {**PID_TUNING, **PID_TASK_GAINS.get(task, {}), **(gains or {})}

    def reset(self, obs) -> None:
        self.z_ref, self.psi_ref = _setpoints(self.task, obs)
        self.iz = 0.0
        self.ipsi = 0.0

    def act(self, obs) -> np.ndarray:
        g, fm = self.g, self.params.fin_max
        th0, (dr0, ds0) = float(self.trim.state[4]), self.trim.fins
        z, theta, psi = float(obs["depth"][0]), float(obs["pitch"][0]), float(obs["heading"][0])
        q, r = float(obs["velocity"][4]), float(obs["velocity"][5])
        if self.task == "path":
            self.psi_ref = float(obs["target"][0])  # the LOS heading
        ez = self.z_ref - z  # > 0: go deeper, nose down (θ < θ_trim)
        self.iz += ez * self.dt
        dth = -(g["kz"] * ez + g["kiz"] * self.iz)
        tm = g["theta_max"]
        if abs(dth) > tm:  # anti-windup: undo the integration that pushed into the limit
            self.iz -= ez * self.dt
            dth = max(-tm, min(tm, dth))
        ds = ds0 + g["ktheta"] * (theta - (th0 + dth)) + g["kq"] * q  # δs > 0 pitches the nose down
        epsi = math.remainder(psi - self.psi_ref, 2 * math.pi)
        self.ipsi += epsi * self.dt
        dr = dr0 + g["kpsi"] * epsi + g["kipsi"] * self.ipsi + g["kr"] * r  # δr > 0 turns to port
        return np.clip(np.array([dr, ds]), -fm, fm)


class EnvelopePIDAgent(PIDAgent):
    """The cascaded PID held to the MPC's pitch envelope, |θ| ≤ 30° (:data:`PID_ENVELOPE_GAINS`)."""

    name = "pid30"

    def __init__(
        self,
        task: str,
        params: RemusParams | FossenParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        gains: dict | None = None,
    ) -> None:
        super().__init__(task, params, control_timestep, gains={**PID_ENVELOPE_GAINS, **(gains or {})})


class RandomAgent:
    """Uniform random fin commands within the action spec."""

    name = "random"

    def __init__(self, task: str, spec, seed: int) -> None:
        self.spec = spec
        self.rng = np.random.RandomState(seed)

    def reset(self, obs) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        return self.rng.uniform(self.spec.minimum, self.spec.maximum)


def make_agent(
    name: str,
    task: str,
    params: RemusParams | FossenParams,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    env=None,
    seed: int = 0,
) -> MPCAgent | IMPCAgent | PIDAgent | RandomAgent | NMPCAgent:
    """The bench's agent ``name`` (one of :data:`AGENTS`) for ``task``; ``random`` needs ``env`` (its action spec)."""
    if name == "mpc":
        return MPCAgent(task, params, control_timestep)
    if name == "nmpc":
        from auvsim.bench.nmpc_agent import NMPCAgent

        return NMPCAgent(task, params, control_timestep)
    if name == "impc":
        return IMPCAgent(task, params, control_timestep)
    if name == "pid":
        return PIDAgent(task, params, control_timestep)
    if name == "pid30":
        return EnvelopePIDAgent(task, params, control_timestep)
    if name == "random":
        if env is None:
            raise ValueError("make_agent('random', ...) needs env (the random agent samples its action spec)")
        return RandomAgent(task, env.action_spec(), int(seed))
    raise ValueError(f"unknown agent {name!r}; available: {', '.join(AGENTS)}")


def run_episode(env, agent) -> dict:
    """One episode; returns return, |error| per step (task units), max |pitch| and wall time (s)."""
    with stopwatch() as sw:
        ts = env.reset()
        agent.reset(ts.observation)
        ret, errs, pitch = 0.0, [], 0.0
        while not ts.last():
            ts = env.step(agent.act(ts.observation))
            ret += float(ts.reward)
            errs.append(abs(env.task.tracking_error(env.physics)))
            pitch = max(pitch, abs(float(ts.observation["pitch"][0])))
    return {"return": ret, "errors": np.array(errs), "max_abs_pitch": pitch, "wall_s": sw.seconds}


def bench_envs(
    repeats: int = 1,
    seeds: Sequence[int] = (0, 1, 2),
    episode_seconds: float = 60.0,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    agents: Sequence[str] = AGENTS,
    tasks: Sequence[str] = ("depth", "heading", "path", "depth_current"),
    hydrodynamics: str = "prestero",
) -> dict:
    """Every agent on every task and seed (module docstring).

    Parameters
    ----------
    repeats : int
        Runs of each episode (the figures are deterministic; ``wall_s_per_episode`` is the median).
    seeds : sequence of int
        Episode seeds (the environment's ``random``; the random agent uses the same seed).
    episode_seconds : float
        Episode length, s (the environment's ``time_limit``).
    control_timestep : float
        s, an integer multiple of the 0.01 s physics step.
    hydrodynamics : {"prestero", "fossen"}
        The vehicle's force model. The environment and every agent's design (trim, linearisation, feed-forward)
        use it; the gains and weights are those tuned on Prestero's model.

    Returns
    -------
    dict
        ``{"envs": [row, ...]}``, one row per (task, agent) with the keys of the module docstring,
        plus ``error_unit``, ``seeds``, ``episode_seconds``, ``control_timestep``.
    """
    if int(repeats) < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    if not seeds:
        raise ValueError("seeds must not be empty")
    bad = [a for a in agents if a not in AGENTS]
    if bad:
        raise ValueError(f"unknown agent(s) {bad}; available: {', '.join(AGENTS)}")
    from auvsim.remus.vehicle import vehicle_params

    params, hydrodynamics = vehicle_params(None, hydrodynamics)
    rows = []
    ek = {"time_limit": float(episode_seconds), "control_timestep": float(control_timestep)}
    for task in tasks:
        for name in agents:
            rets, errs, finals, pitch, walls = [], [], [], [], []
            for seed in seeds:
                env = load("remus", task, environment_kwargs=ek, task_kwargs={"params": params}, random=int(seed))
                runs = []
                for _ in range(int(repeats)):
                    env.task.random.seed(int(seed))  # the same episode on every repeat
                    agent = make_agent(name, task, params, control_timestep, env, int(seed))
                    runs.append(run_episode(env, agent))
                res = runs[0]
                rets.append(res["return"])
                errs.append(float(np.mean(res["errors"])))
                finals.append(float(res["errors"][-1]))
                pitch.append(res["max_abs_pitch"])
                walls.append(statistics.median(r["wall_s"] for r in runs))
            rows.append(
                {
                    "task": task,
                    "agent": name,
                    "seed_mean_return": float(np.mean(rets)),
                    "return_std": float(np.std(rets)),
                    "mean_abs_tracking_error": float(np.mean(errs)),
                    "final_abs_error": float(np.mean(finals)),
                    "error_unit": "rad" if task == "heading" else "m",
                    "max_abs_pitch_deg": float(math.degrees(max(pitch))),
                    "wall_s_per_episode": float(np.mean(walls)),
                    "returns": [float(v) for v in rets],
                    "seeds": [int(s) for s in seeds],
                    "episode_seconds": float(episode_seconds),
                    "control_timestep": float(control_timestep),
                    "hydrodynamics": hydrodynamics,
                }
            )
    return {"envs": rows}
