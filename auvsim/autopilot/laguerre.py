"""The Laguerre MPC autopilots of the REMUS 100 on the trim linearisation: :class:`MPCAgent` (``mpc``) and
:class:`IMPCAgent` (``impc``), both on :class:`controllers.impc.IMPCController`.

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
"""

from __future__ import annotations

import functools
import math

import numpy as np

from auvsim.autopilot.base import DEFAULT_CONTROL_TIMESTEP, HeadingUnwrap, setpoints, trim_point
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

__all__ = [
    "IMPC_TUNING",
    "MPC_PITCH_CONSTRAINT",
    "MPC_PITCH_INSTANTS",
    "MPC_PITCH_MAX",
    "MPC_TUNING",
    "IMPCAgent",
    "MPCAgent",
    "laguerre_design",
]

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
        d, K = laguerre_design(self.params, self.dt, _design_key(IMPC_TUNING))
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
        self._psi = HeadingUnwrap(float(obs["heading"][0]))
        z_ref, psi_ref = setpoints(self.task, obs)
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
def laguerre_design(params: RemusParams | FossenParams, dt: float, key: tuple):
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
    """The hashable part of a tuning dict that :func:`laguerre_design` reads."""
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
        d, K = laguerre_design(self.params, self.dt, _design_key(tu))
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
        _, psi_ref = setpoints(self.task, obs)
        return self._psi.prev + math.remainder(psi_ref - self._psi.prev, 2 * math.pi)

    def reset(self, obs) -> None:
        self._psi = HeadingUnwrap(float(obs["heading"][0]))
        self.t = 0.0
        z_ref, _ = setpoints(self.task, obs)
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
