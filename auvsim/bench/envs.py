"""``auvsim bench envs``: an IMPC, a tuned PID and a random policy on the dm_control REMUS tasks.

:func:`bench_envs` runs each agent on both tasks of :mod:`auvsim.envs.dmc` (``depth``, ``heading``)
and on the same seeds (the seed fixes the episode: initial depth and target), and returns one row per
(task, agent) with the figures side by side.

Agents
------
All three see only the observation dict (plus the trim point, which a controller designer has) and
return fin commands (rad) within the action spec. Every agent controls both fins: on the depth task
it holds the initial heading, on the heading task the initial depth.

``impc``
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
``random``
    Uniform in the action spec (``numpy.random.RandomState(seed)``), a new command every control step.

Figures
-------
Per (task, agent): ``seed_mean_return`` (mean over seeds of the episode's summed reward; at most
``episode_seconds / control_timestep``), ``return_std``, ``mean_abs_tracking_error`` (mean over
seeds and control steps of ``|depth − target|`` in m, or of ``|wrap(ψ − target)|`` in rad), ``final_abs_error``
(mean over seeds at the last step), ``max_abs_pitch_deg`` (over all seeds and steps),
``wall_s_per_episode`` (agent plus environment; median over ``repeats``, mean over seeds) and
``returns`` (one per seed).
"""

from __future__ import annotations

import functools
import math
import statistics
from collections.abc import Sequence

import numpy as np

from auvsim.bench.timing import stopwatch
from auvsim.envs.dmc import DEFAULT_CONTROL_TIMESTEP, load, trim_point
from auvsim.remus.params import RemusParams

__all__ = ["IMPC_TUNING", "PID_TUNING", "IMPCAgent", "PIDAgent", "RandomAgent", "bench_envs", "run_episode"]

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
    """(depth, heading) set-points: the target for the task's channel, the initial value for the other."""
    if task == "depth":
        return float(obs["target"][0]), float(obs["heading"][0])
    return float(obs["depth"][0]), float(obs["target"][0])


@functools.lru_cache(maxsize=4)
def _impc_design(params: RemusParams, dt: float):
    from auvsim.remus.missions import design_states
    from auvsim.remus.vehicle import RemusVehicle
    from controllers.cmpc import design
    from controllers.observer import default_poles, discrete_gain

    tu = IMPC_TUNING
    trim = trim_point(params)
    veh = RemusVehicle(params)
    model = veh.linearize(trim, outputs=tu["outputs"], states=design_states(tu["outputs"]))
    Q, R = (np.asarray(tu[k], dtype=float) for k in ("Q", "R"))
    d = design(model, tu["p"], tu["N"], tu["Tp"], Q, R, alpha=tu["alpha"])
    K = discrete_gain(d.augmented, dt, default_poles(tu["p"], d.augmented.n), plant_model=model)
    return d, K


class IMPCAgent:
    """Laguerre IMPC on the trim linearisation (module docstring, :data:`IMPC_TUNING`)."""

    name = "impc"

    def __init__(
        self, task: str, params: RemusParams | None = None, control_timestep: float = DEFAULT_CONTROL_TIMESTEP
    ) -> None:
        from controllers.constraints import Limits
        from controllers.impc import IMPCController

        self.task = task
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.trim = trim_point(self.params)
        d, K = _impc_design(self.params, self.dt)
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
        if rate is not None:
            step = rate * self.dt
            self.r[0] += max(-step, min(step, self.z_goal - self.r[0]))
        move = self.controller.step(Measurement(t=0.0, y=self._y(obs), u_prev=self.u), self.r)
        self.u = np.clip(self.u + self.dt * np.asarray(move.udot, dtype=float), -self.fin_max, self.fin_max)
        return self.u.copy()


class PIDAgent:
    """Cascaded PID (module docstring, :data:`PID_TUNING`)."""

    name = "pid"

    def __init__(
        self,
        task: str,
        params: RemusParams | None = None,
        control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
        gains: dict | None = None,
    ) -> None:
        self.task = task
        self.params = RemusParams() if params is None else params
        self.dt = float(control_timestep)
        self.trim = trim_point(self.params)
        self.g = {**PID_TUNING, **(gains or {})}

    def reset(self, obs) -> None:
        self.z_ref, self.psi_ref = _setpoints(self.task, obs)
        self.iz = 0.0
        self.ipsi = 0.0

    def act(self, obs) -> np.ndarray:
        g, fm = self.g, self.params.fin_max
        th0, (dr0, ds0) = float(self.trim.state[4]), self.trim.fins
        z, theta, psi = float(obs["depth"][0]), float(obs["pitch"][0]), float(obs["heading"][0])
        q, r = float(obs["velocity"][4]), float(obs["velocity"][5])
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
    agents: Sequence[str] = ("impc", "pid", "random"),
    tasks: Sequence[str] = ("depth", "heading"),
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
    bad = [a for a in agents if a not in ("impc", "pid", "random")]
    if bad:
        raise ValueError(f"unknown agent(s) {bad}; available: impc, pid, random")
    params = RemusParams()
    rows = []
    ek = {"time_limit": float(episode_seconds), "control_timestep": float(control_timestep)}
    for task in tasks:
        for name in agents:
            rets, errs, finals, pitch, walls = [], [], [], [], []
            for seed in seeds:
                env = load("remus", task, environment_kwargs=ek, random=int(seed))
                runs = []
                for _ in range(int(repeats)):
                    env.task.random.seed(int(seed))  # the same episode on every repeat
                    agent: IMPCAgent | PIDAgent | RandomAgent
                    if name == "impc":
                        agent = IMPCAgent(task, params, control_timestep)
                    elif name == "pid":
                        agent = PIDAgent(task, params, control_timestep)
                    else:
                        agent = RandomAgent(task, env.action_spec(), int(seed))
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
                    "error_unit": "m" if task == "depth" else "rad",
                    "max_abs_pitch_deg": float(math.degrees(max(pitch))),
                    "wall_s_per_episode": float(np.mean(walls)),
                    "returns": [float(v) for v in rets],
                    "seeds": [int(s) for s in seeds],
                    "episode_seconds": float(episode_seconds),
                    "control_timestep": float(control_timestep),
                }
            )
    return {"envs": rows}
