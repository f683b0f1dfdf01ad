"""An autopilot agent as a closed-loop controller: ``[controller] type = "autopilot"`` in a scenario.

The agents of this package act on the observation of the dm_control tasks (:func:`auvsim.autopilot.base.observation`:
depth, pitch, heading, body velocities, fins, target). :class:`AgentController` builds that observation from the
vehicle's state (``Measurement.x``, the runner's state feedback), the fins it commanded last (``u_prev``) and the
set-point of one output, and returns the agent's fin angles as the input, so the runner, sweeps and campaigns fly
the same autopilot the environments and benches fly.
"""

from __future__ import annotations

import numpy as np

from auvsim.autopilot.base import Agent, observation
from auvsim.errors import AuvsimError
from controllers.base import Measurement, Move

__all__ = ["AgentController"]


class AgentController:
    """The :class:`~controllers.base.Controller` of one autopilot agent.

    Parameters
    ----------
    agent : Agent
        From :func:`auvsim.autopilot.make_agent` (its task's tuning and control step).
    target_index : int
        The output whose set-point is the task's target (``z`` for the depth tasks, ``psi`` for ``heading``).
    """

    state_feedback = True

    def __init__(self, agent: Agent, target_index: int) -> None:
        self.agent = agent
        self.target_index = int(target_index)
        self._started = False

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """A new run: the agent is reset at the first step, on the first observation."""
        self._started = False

    def _observation(self, meas: Measurement, r: np.ndarray) -> dict[str, np.ndarray]:
        if meas.x is None:
            raise AuvsimError("autopilot: the controller needs the vehicle state (Measurement.x)")
        x = np.asarray(meas.x, dtype=float).reshape(1, 12)
        fins = np.asarray(meas.u_prev, dtype=float).reshape(1, 2)
        obs = observation(x, fins, np.asarray([r[self.target_index]], dtype=float))
        return {k: v[0] for k, v in obs.items()}

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """The agent's fin angles (δr, δs), rad, for [t, t + Δt)."""
        obs = self._observation(meas, np.asarray(r, dtype=float))
        if not self._started:
            self.agent.reset(obs)
            self._started = True
        return Move(u=np.asarray(self.agent.act(obs), dtype=float).reshape(2).copy())
