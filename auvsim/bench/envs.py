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
    Laguerre CMPC with the pitch held by an output constraint in the QP (|θ| ≤ 27° predicted, inside the 30° goal):
    :class:`~auvsim.autopilot.laguerre.MPCAgent`, :data:`~auvsim.autopilot.laguerre.MPC_TUNING` per task (the
    design and its tuning procedure: :mod:`auvsim.autopilot.laguerre`).
``nmpc``
    Shooting NMPC on the vehicle's own 12-state ODE, a search over a manoeuvre policy every 0.25 s:
    :class:`~auvsim.autopilot.nmpc.NMPCAgent`, :data:`~auvsim.autopilot.nmpc.NMPC_TUNING`
    (:mod:`auvsim.autopilot.nmpc`).
``impc`` (the earlier agent, kept for comparison; superseded by ``mpc``)
    Laguerre IMPC on the trim linearisation with a depth reference governor:
    :class:`~auvsim.autopilot.laguerre.IMPCAgent`, :data:`~auvsim.autopilot.laguerre.IMPC_TUNING`.
``pid``
    The tuned cascaded PID (depth → pitch → stern plane, heading → rudder, trim feed-forward):
    :class:`~auvsim.autopilot.pid.PIDAgent`, :data:`~auvsim.autopilot.pid.PID_TUNING` with
    :data:`~auvsim.autopilot.pid.PID_TASK_GAINS` (:mod:`auvsim.autopilot.pid`).
``pid30``
    The same PID held to the MPC's pitch envelope, |θ| ≤ 30°: :class:`~auvsim.autopilot.pid.EnvelopePIDAgent`,
    :data:`~auvsim.autopilot.pid.PID_ENVELOPE_GAINS`. It is the baseline at equal envelope: ``pid`` may pitch past
    30° (its limit is on the command, and the pitch overshoots it), the MPC may not.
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
