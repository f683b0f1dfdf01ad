"""``auvsim bench envelope``: what the pitch envelope |θ| ≤ 30° is worth on the dm_control depth tasks.

The bench's MPC agent must hold |θ| ≤ 30° (:data:`~auvsim.bench.envs.MPC_PITCH_MAX`) as a constraint; the tuned
PID limits only its pitch *command* and overshoots it (32.5° on the bench seeds). On ``depth`` and
``depth_current`` the return is lost in the transit to the new depth, and how fast the vehicle gets there is
set by how far it may pitch. Two measurements separate what the envelope costs from what the controller costs:

:func:`pitch_frontier`
    Each controller family swept over its pitch authority: the MPC over its output constraint on θ, the PID over
    its pitch command limit about trim. One row per (task, agent, limit) with the true max |θ| and the return on
    the bench seeds: at equal true pitch the families can be compared, and the rows within 30° say what the
    envelope leaves.
:func:`pitch_optimum`
    A reference no causal controller has: the best pitch-command profile over the first seconds of one episode,
    found by Powell's method with the whole episode known in advance (target, current), flown through ``pid30``'s
    pitch loop and held to |θ| ≤ 30°. It is a feasible trajectory, so its return is a lower bound on what the
    envelope allows on that seed (a local optimum of one family, not a proof of the best).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from auvsim.autopilot import make_agent
from auvsim.autopilot.base import DEFAULT_CONTROL_TIMESTEP
from auvsim.autopilot.laguerre import MPC_PITCH_CONSTRAINT, MPC_PITCH_MAX, MPCAgent
from auvsim.autopilot.pid import (
    OPTIMUM_K_Q,
    OPTIMUM_K_THETA,
    PID_ENVELOPE_GAINS,
    PID_TUNING,
    EnvelopePIDAgent,
    PIDAgent,
    PitchProfileAgent,
)
from auvsim.bench.envs import run_episode
from auvsim.envs.dmc import load
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

__all__ = [
    "FRONTIER_MPC_LIMITS_DEG",
    "FRONTIER_PID_LIMITS_DEG",
    "OPTIMUM_K_Q",
    "OPTIMUM_K_THETA",
    "PitchProfileAgent",
    "bench_envelope",
    "format_envelope",
    "pitch_frontier",
    "pitch_optimum",
]

#: the MPC's output constraint on θ swept by :func:`pitch_frontier`, degrees (27° is the bench's agent)
FRONTIER_MPC_LIMITS_DEG: tuple[float, ...] = (27.0, 28.0, 29.0, 30.0, 31.0)
#: the PID's pitch command limit about trim swept by :func:`pitch_frontier`, degrees (30° is ``pid``, 28° ``pid30``)
FRONTIER_PID_LIMITS_DEG: tuple[float, ...] = (24.0, 26.0, 28.0, 30.0)
#: Powell's objective: −return + this × Σ_steps (|θ| − θ_max)² over the steps past the envelope (1/rad²); the
#: result is the best point found with no step past it, so the weight only steers the search
_VIOLATION_WEIGHT = 2.0e5


def _params(hydrodynamics: str) -> tuple[RemusParams | FossenParams, str]:
    from auvsim.remus.vehicle import vehicle_params

    return vehicle_params(None, hydrodynamics)


def _env(task: str, seed: int, params, episode_seconds: float, control_timestep: float):
    ek = {"time_limit": float(episode_seconds), "control_timestep": float(control_timestep)}
    return load("remus", task, environment_kwargs=ek, task_kwargs={"params": params}, random=int(seed))


def _check_task(task: str) -> None:
    if task not in ("depth", "depth_current"):
        raise ValueError(f"the pitch envelope is measured on the depth tasks ('depth', 'depth_current'), got {task!r}")


def pitch_frontier(
    tasks: Sequence[str] = ("depth", "depth_current"),
    seeds: Sequence[int] = (0, 1, 2),
    mpc_limits_deg: Sequence[float] = FRONTIER_MPC_LIMITS_DEG,
    pid_limits_deg: Sequence[float] = FRONTIER_PID_LIMITS_DEG,
    episode_seconds: float = 60.0,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    hydrodynamics: str = "prestero",
    pid30: bool = True,
) -> list[dict]:
    """Return against true max pitch for the MPC and the PID, each swept over its pitch authority.

    Parameters
    ----------
    tasks : sequence of {"depth", "depth_current"}
    seeds : sequence of int
        Episode seeds (default the bench seeds).
    mpc_limits_deg : sequence of float
        The MPC's output constraint θ ∈ ±limit in its QP, degrees (``tuning["pitch_limit"]``).
    pid_limits_deg : sequence of float
        The PID's pitch command limit about trim, degrees (``theta_max``; its other gains those of ``pid``).
    episode_seconds, control_timestep : float
        s, as :func:`~auvsim.bench.envs.bench_envs`.
    hydrodynamics : {"prestero", "fossen"}
    pid30 : bool
        Also one row of the bench's ``pid30`` (:class:`~auvsim.bench.envs.EnvelopePIDAgent`, whose pitch-rate gain
        differs from ``pid``'s too; ``limit_deg`` its command limit).

    Returns
    -------
    list of dict
        One row per (task, agent, limit): ``task``, ``agent`` ("mpc", "pid" or "pid30"), ``limit_deg``,
        ``max_abs_pitch_deg`` (true, over all seeds and steps), ``within_envelope`` (≤ 30°),
        ``seed_mean_return``, ``returns`` (per seed), ``seeds``.
    """
    for task in tasks:
        _check_task(task)
    params, _ = _params(hydrodynamics)
    rows = []
    for task in tasks:
        sweeps = [("mpc", mpc_limits_deg), ("pid", pid_limits_deg)]
        if pid30:
            sweeps.append(("pid30", (math.degrees(PID_ENVELOPE_GAINS["theta_max"]),)))
        for agent, limits in sweeps:
            for lim in limits:
                rets, pitch = [], 0.0
                for seed in seeds:
                    env = _env(task, seed, params, episode_seconds, control_timestep)
                    a: MPCAgent | PIDAgent
                    if agent == "mpc":
                        a = MPCAgent(task, params, control_timestep, tuning={"pitch_limit": math.radians(lim)})
                    elif agent == "pid":
                        a = PIDAgent(task, params, control_timestep, gains={"theta_max": math.radians(lim)})
                    else:
                        a = EnvelopePIDAgent(task, params, control_timestep)
                    res = run_episode(env, a)
                    rets.append(res["return"])
                    pitch = max(pitch, res["max_abs_pitch"])
                rows.append(
                    {
                        "task": task,
                        "agent": agent,
                        "limit_deg": float(lim),
                        "max_abs_pitch_deg": math.degrees(pitch),
                        "within_envelope": bool(pitch <= MPC_PITCH_MAX),
                        "seed_mean_return": float(np.mean(rets)),
                        "returns": [float(r) for r in rets],
                        "seeds": [int(s) for s in seeds],
                    }
                )
    return rows


def _envelope_pid_commands(task, params, seed, episode_seconds, control_timestep, knots) -> np.ndarray:
    """``pid30``'s pitch command (its depth loop's output plus trim) at the knots: the optimiser's start."""
    env = _env(task, seed, params, episode_seconds, control_timestep)
    agent = EnvelopePIDAgent(task, params, control_timestep)
    ts = env.reset()
    agent.reset(ts.observation)
    times, cmds = [], []
    t = 0.0
    while t <= knots[-1] + 1e-9 and not ts.last():
        obs = ts.observation
        times.append(t)
        cmds.append(float(agent.pitch_command(obs)[0]))
        ts = env.step(agent.act(obs))
        t += agent.dt
    return np.interp(knots, times, cmds)


def pitch_optimum(
    task: str = "depth",
    seed: int = 0,
    *,
    pitch_max: float = MPC_PITCH_MAX,
    horizon: float = 12.0,
    knot_spacing: float = 0.5,
    max_evaluations: int = 3000,
    k_theta: float = OPTIMUM_K_THETA,
    k_q: float = OPTIMUM_K_Q,
    episode_seconds: float = 60.0,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    hydrodynamics: str = "prestero",
) -> dict:
    """The best pitch-command profile found for one episode known in advance, held to |θ| ≤ ``pitch_max``.

    The profile θ_c(t) has a knot every ``knot_spacing`` s over [0, ``horizon``] and is flown by
    :class:`PitchProfileAgent`; Powell's method (``scipy.optimize.minimize``, bounded to ±1.2 rad) maximises the
    episode's return, starting from ``pid30``'s own pitch command, with a quadratic penalty on every step past the
    envelope. The result is the best profile evaluated whose true pitch never left the envelope (the start is
    such a profile on the bench seeds). Each evaluation is one whole episode (0.2–0.4 s here), so the default
    budget takes 10–20 minutes per seed.

    Parameters
    ----------
    task : {"depth", "depth_current"}
    seed : int
        The episode.
    pitch_max : float
        rad, the envelope (default 30°).
    horizon, knot_spacing : float
        s, the profile's length and knot spacing; the PID flies after it.
    max_evaluations : int
        Powell's budget of episodes.
    k_theta, k_q : float
        The pitch loop that flies the profile (rad/rad, rad/(rad/s); default ``pid30``'s). Another loop is another
        family of flights: with a stiffer one the start (``pid30``'s command) flies differently and may leave the
        envelope, and the result is the best feasible profile Powell reaches from there.
    episode_seconds, control_timestep : float
        s, as :func:`~auvsim.bench.envs.bench_envs`.
    hydrodynamics : {"prestero", "fossen"}

    Returns
    -------
    dict
        ``task``, ``seed``, ``return`` (the best feasible profile's; NaN if none was found), ``max_abs_pitch_deg``,
        ``start_return`` and ``start_max_abs_pitch_deg`` (the start profile's), ``k_theta``, ``k_q``, ``knots_s``
        and ``pitch_command_deg`` (the profile), ``evaluations``, ``reference`` (the returns of ``mpc``, ``pid`` and
        ``pid30`` on the same episode) and ``reference_max_abs_pitch_deg``.
    """
    from scipy.optimize import minimize

    _check_task(task)
    knots = _knots(horizon, knot_spacing, max_evaluations)
    params, _ = _params(hydrodynamics)
    pm = float(pitch_max)

    def fly(commands: np.ndarray) -> tuple[float, float, float]:
        env = _env(task, seed, params, episode_seconds, control_timestep)
        agent = PitchProfileAgent(task, params, control_timestep, knots, commands, k_theta, k_q)
        return _fly(env, agent, pm)

    best: dict = {"return": -math.inf, "commands": None, "pitch": math.nan}
    count = [0]

    def objective(commands: np.ndarray) -> float:
        ret, worst, excess = fly(commands)
        count[0] += 1
        if worst <= pm and ret > best["return"]:
            best.update({"return": ret, "commands": np.array(commands, dtype=float), "pitch": worst})
        return -ret + _VIOLATION_WEIGHT * excess

    x0 = _envelope_pid_commands(task, params, seed, episode_seconds, control_timestep, knots)
    start_return, start_pitch, _ = fly(x0)
    if start_pitch <= pm:
        best.update({"return": start_return, "commands": x0.copy(), "pitch": start_pitch})
    minimize(
        objective,
        x0,
        method="Powell",
        bounds=[(-1.2, 1.2)] * knots.size,
        options={"maxfev": int(max_evaluations), "xtol": 1e-3, "ftol": 1e-5},
    )
    reference, ref_pitch = _references(task, seed, params, episode_seconds, control_timestep)
    found = best["commands"] is not None
    return {
        "task": task,
        "seed": int(seed),
        "return": float(best["return"]) if found else math.nan,
        "max_abs_pitch_deg": math.degrees(best["pitch"]) if found else math.nan,
        "start_return": float(start_return),
        "start_max_abs_pitch_deg": math.degrees(start_pitch),
        "k_theta": float(k_theta),
        "k_q": float(k_q),
        "knots_s": [float(k) for k in knots],
        "pitch_command_deg": [math.degrees(c) for c in best["commands"]] if found else [],
        "evaluations": int(count[0]) + 1,
        "reference": reference,
        "reference_max_abs_pitch_deg": ref_pitch,
    }


def _knots(horizon: float, knot_spacing: float, max_evaluations: int) -> np.ndarray:
    """The profile's knots (s) of :func:`pitch_optimum`; ValueError for a bad horizon, spacing or budget."""
    if not (horizon > 0 and knot_spacing > 0 and horizon >= knot_spacing):
        raise ValueError(f"need 0 < knot_spacing ≤ horizon, got knot_spacing={knot_spacing!r}, horizon={horizon!r}")
    if int(max_evaluations) < 1:
        raise ValueError(f"max_evaluations must be ≥ 1, got {max_evaluations!r}")
    return np.arange(0.0, float(horizon) + 1e-9, float(knot_spacing))


def _fly(env, agent: PitchProfileAgent, pitch_max: float) -> tuple[float, float, float]:
    """One episode of ``agent``: (its return, the max |θ| rad, Σ_steps (|θ| − pitch_max)² over the steps past it)."""
    ts = env.reset()
    agent.reset(ts.observation)
    ret, worst, excess = 0.0, 0.0, 0.0
    while not ts.last():
        ts = env.step(agent.act(ts.observation))
        ret += float(ts.reward)
        th = abs(float(ts.observation["pitch"][0]))
        worst = max(worst, th)
        excess += max(th - pitch_max, 0.0) ** 2
    return ret, worst, excess


def _references(task, seed, params, episode_seconds, control_timestep) -> tuple[dict, dict]:
    """The returns and max |θ| (degrees) of ``mpc``, ``pid`` and ``pid30`` on the episode."""
    reference, ref_pitch = {}, {}
    for name in ("mpc", "pid", "pid30"):
        res = run_episode(
            _env(task, seed, params, episode_seconds, control_timestep),
            make_agent(name, task, params, control_timestep),
        )
        reference[name] = float(res["return"])
        ref_pitch[name] = math.degrees(res["max_abs_pitch"])
    return reference, ref_pitch


#: the bench agents' own limits, degrees: the MPC's output constraint and the PID's pitch command limit
_MPC_LIMIT_DEG = math.degrees(MPC_PITCH_CONSTRAINT)
_PID_LIMIT_DEG = math.degrees(PID_TUNING["theta_max"])


def _at_envelope(rows: list[dict]) -> float:
    """A sweep's return at true max pitch 30°, linear between the two rows that bracket it (NaN if none do)."""
    pts = sorted((r["max_abs_pitch_deg"], r["seed_mean_return"]) for r in rows)
    lim = math.degrees(MPC_PITCH_MAX)
    for (p0, r0), (p1, r1) in itertools.pairwise(pts):
        if p0 <= lim <= p1 and p1 > p0:
            return r0 + (r1 - r0) * (lim - p0) / (p1 - p0)
    return math.nan


def bench_envelope(
    repeats: int = 1,
    seeds: Sequence[int] = (0, 1, 2),
    episode_seconds: float = 60.0,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    hydrodynamics: str = "prestero",
) -> dict:
    """``auvsim bench envelope``: :func:`pitch_frontier` on both depth tasks and a summary per task.

    ``repeats`` is accepted for the CLI's common flag and unused (the figures are deterministic).

    Returns
    -------
    dict
        ``frontier`` (the rows of :func:`pitch_frontier`) and ``summary``: per task the best return within the
        envelope (``best_within_return``, its ``best_within_agent``, ``best_within_limit_deg``,
        ``best_within_max_pitch_deg``) against the bench's ``pid`` (``pid_return``, ``pid_max_pitch_deg``: its
        30° command limit) and ``mpc`` (``mpc_return``, ``mpc_max_pitch_deg``: its 27° constraint), and
        ``mpc_at_30_return`` and ``pid_at_30_return``: each sweep's return interpolated linearly in its true max
        pitch at exactly 30° (NaN unless its rows bracket 30°), the two families compared at equal pitch.
    """
    del repeats
    rows = pitch_frontier(
        seeds=seeds, episode_seconds=episode_seconds, control_timestep=control_timestep, hydrodynamics=hydrodynamics
    )
    summary = []
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        inside = [r for r in mine if r["within_envelope"]]
        best = max(inside, key=lambda r: r["seed_mean_return"]) if inside else None
        at30 = {a: _at_envelope([r for r in mine if r["agent"] == a]) for a in ("mpc", "pid")}
        pid = next((r for r in mine if r["agent"] == "pid" and math.isclose(r["limit_deg"], _PID_LIMIT_DEG)), None)
        mpc = next((r for r in mine if r["agent"] == "mpc" and math.isclose(r["limit_deg"], _MPC_LIMIT_DEG)), None)
        summary.append(
            {
                "task": task,
                "best_within_return": best["seed_mean_return"] if best else math.nan,
                "best_within_agent": best["agent"] if best else "",
                "best_within_limit_deg": best["limit_deg"] if best else math.nan,
                "best_within_max_pitch_deg": best["max_abs_pitch_deg"] if best else math.nan,
                "pid_return": pid["seed_mean_return"] if pid else math.nan,
                "pid_max_pitch_deg": pid["max_abs_pitch_deg"] if pid else math.nan,
                "mpc_return": mpc["seed_mean_return"] if mpc else math.nan,
                "mpc_max_pitch_deg": mpc["max_abs_pitch_deg"] if mpc else math.nan,
                "mpc_at_30_return": at30["mpc"],
                "pid_at_30_return": at30["pid"],
            }
        )
    return {"frontier": rows, "summary": summary}


def format_envelope(result: dict, *, terminal: bool | None = None) -> str:
    """:func:`bench_envelope`'s result as two tables, returns and pitch to 0.1 (they differ by tenths)."""
    from auvsim.tables import text_table

    frontier = text_table(
        ["task", "agent", "pitch limit [deg]", "true max pitch [deg]", "within 30°", "mean return", "per seed"],
        (
            [
                r["task"],
                r["agent"],
                f"{r['limit_deg']:.1f}",
                f"{r['max_abs_pitch_deg']:.1f}",
                "yes" if r["within_envelope"] else "no",
                f"{r['seed_mean_return']:.1f}",
                ", ".join(f"{v:.1f}" for v in r["returns"]),
            ]
            for r in result["frontier"]
        ),
        terminal=terminal,
    )
    summary = text_table(
        [
            "task",
            "best within 30°",
            "by",
            "its max pitch [deg]",
            "mpc",
            "pid",
            "pid's max pitch [deg]",
            "mpc at 30°",
            "pid at 30°",
        ],
        (
            [
                s["task"],
                f"{s['best_within_return']:.1f}",
                f"{s['best_within_agent']} at {s['best_within_limit_deg']:.1f}°",
                f"{s['best_within_max_pitch_deg']:.1f}",
                f"{s['mpc_return']:.1f}",
                f"{s['pid_return']:.1f}",
                f"{s['pid_max_pitch_deg']:.1f}",
                f"{s['mpc_at_30_return']:.1f}",
                f"{s['pid_at_30_return']:.1f}",
            ]
            for s in result["summary"]
        ),
        terminal=terminal,
    )
    return f"[envelope: frontier]\n{frontier}\n\n[envelope: summary]\n{summary}"
