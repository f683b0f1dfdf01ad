"""``auvsim bench envs``: an MPC, a shooting NMPC, a tuned PID (free, and held to 30° of pitch), the earlier IMPC
and a random policy on the dm_control REMUS tasks.

:func:`bench_envs` runs each agent (:data:`AGENTS`) on every task of :mod:`auvsim.envs.dmc` (``depth``,
``heading``, ``path``, ``depth_current``) and on the same seeds (the seed fixes the episode: initial depth,
target, leg, current), and returns one row per (task, agent) with the figures side by side.

Agents
------
The agents are the autopilots of :mod:`auvsim.autopilot` (built by :func:`auvsim.autopilot.make_agent`; their
classes and tunings are re-exported here under their old names). Every agent sees only the observation dict
(plus the trim point, which a controller designer has) and returns fin commands (rad) within the action spec.
Every agent controls both fins: on the depth task it holds the initial heading, on the heading task the initial
depth.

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
    Shooting NMPC on the vehicle's own 12-state ODE (:class:`auvsim.autopilot.nmpc.NMPCAgent`,
    :data:`~auvsim.autopilot.nmpc.NMPC_TUNING`): every 0.25 s it predicts 12–15 s ahead, in one batched RK4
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

import math
import statistics
from collections.abc import Sequence

import numpy as np

from auvsim.autopilot import AGENTS, make_agent
from auvsim.autopilot.base import DEFAULT_CONTROL_TIMESTEP, RandomAgent
from auvsim.autopilot.laguerre import (
    IMPC_TUNING,
    MPC_PITCH_CONSTRAINT,
    MPC_PITCH_INSTANTS,
    MPC_PITCH_MAX,
    MPC_TUNING,
    IMPCAgent,
    MPCAgent,
)
from auvsim.autopilot.pid import PID_ENVELOPE_GAINS, PID_TASK_GAINS, PID_TUNING, EnvelopePIDAgent, PIDAgent
from auvsim.bench.timing import stopwatch
from auvsim.envs.dmc import load

__all__ = [
    "AGENTS",
    "DEFAULT_CONTROL_TIMESTEP",
    "IMPC_TUNING",
    "MPC_PITCH_CONSTRAINT",
    "MPC_PITCH_INSTANTS",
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
