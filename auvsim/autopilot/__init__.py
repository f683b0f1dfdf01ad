"""The REMUS 100's autopilots: every vehicle controller, one module per family, behind one agent protocol.

==========================  =============================================================================
module                      autopilots
==========================  =============================================================================
:mod:`.base`                the :class:`~.base.Agent` protocol (``reset(obs)``, ``act(obs) -> fins``), the
                            observation (:func:`~.base.observation`), the trim, the set-points, ``random``
:mod:`.pid`                 the cascaded PID: ``pid``, ``pid30``, its batched form, the pitch-profile variant
:mod:`.laguerre`            the Laguerre MPC on the trim linearisation: ``mpc`` (CMPC, pitch constraint), ``impc``
:mod:`.nmpc`                the shooting NMPC on the vehicle's own ODE: ``nmpc``
:mod:`.peers`               the peer MPCs of ``auvsim bench peers`` (discrete MPC, do-mpc, python-control), on the
                            controllers' ``reset(y0, u0)`` / ``step(meas, r) -> Move`` protocol
==========================  =============================================================================

:func:`make_agent` builds any agent of :data:`AGENTS` by name. The agents read observation dicts and return fin
commands in rad; the environments (:mod:`auvsim.envs`), the benches (:mod:`auvsim.bench`) and campaigns call them,
and nothing here imports those. Wiring an agent as a scenario's ``[controller] type``: the registry's builder
makes the agent with :func:`make_agent` (name, the scenario's task, the plant's parameters, the control step)
and, at each control step, hands it :func:`~.base.observation` of the plant's NED state, its applied fins and the
set-point (B = 1: entry ``[0]`` of each array), and feeds ``act``'s fins to the plant.
"""

from __future__ import annotations

from typing import Any

from auvsim.autopilot.base import DEFAULT_CONTROL_TIMESTEP, Agent, RandomAgent, observation, trim_point
from auvsim.autopilot.laguerre import IMPCAgent, MPCAgent
from auvsim.autopilot.pid import BatchPIDAgent, EnvelopePIDAgent, PIDAgent, PitchProfileAgent
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

__all__ = [
    "AGENTS",
    "DEFAULT_CONTROL_TIMESTEP",
    "Agent",
    "BatchPIDAgent",
    "EnvelopePIDAgent",
    "IMPCAgent",
    "MPCAgent",
    "PIDAgent",
    "PitchProfileAgent",
    "RandomAgent",
    "make_agent",
    "observation",
    "trim_point",
]

#: the agents :func:`make_agent` builds, in the bench's row order
AGENTS = ("mpc", "nmpc", "pid", "pid30", "impc", "random")


def make_agent(
    name: str,
    task: str,
    params: RemusParams | FossenParams,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    env: Any = None,
    seed: int = 0,
) -> Agent:
    """The agent ``name`` (one of :data:`AGENTS`) for ``task`` on the vehicle ``params`` at the control step (s).

    ``random`` samples an action spec (``minimum``, ``maximum``): ``env``'s ``action_spec()``, with ``seed``.

    Raises
    ------
    ValueError
        An unknown name, or ``random`` without ``env``.
    """
    if name == "mpc":
        return MPCAgent(task, params, control_timestep)
    if name == "nmpc":
        from auvsim.autopilot.nmpc import NMPCAgent  # numpy-heavy set-up; imported when asked for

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
