"""What every controller gives the closed-loop runner.

A controller is stepped once per sampling interval with the measurement and
the set-point and returns a :class:`Move`: either an input rate u̇ (the Laguerre
designs: the runner integrates u(t_i) = u(t_i − Δt) + Δt·u̇(t_i)) or an input u
directly (the feedback-linearisation NMPC, whose control law gives u).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "Measurement", "Move", "integer_ratio"]


@dataclass
class Measurement:
    """What the controller sees at t_i.

    Attributes
    ----------
    t : float
        Time, s.
    y : ndarray, shape (q,)
        Measured output (with noise and output disturbance).
    u_prev : ndarray, shape (r,)
        The input applied over the previous interval, u(t_i − Δt).
    x : ndarray, shape (n,) or None
        The plant state, for state-feedback designs (the chapter 5 NMPC assumes it measured);
        ``None`` when the plant does not expose it.
    """

    t: float
    y: np.ndarray
    u_prev: np.ndarray
    x: np.ndarray | None = None


@dataclass
class Move:
    """A controller's decision for the next interval.

    Attributes
    ----------
    udot : ndarray, shape (r,) or None
        Input rate u̇(t_i); the runner integrates it.
    u : ndarray, shape (r,) or None
        Input u(t_i) directly (overrides ``udot`` when given).
    xhat : ndarray or None
        The observer's estimate after this update (logged).
    solved : bool
        True when an optimisation (QP) ran at this sample.
    status : str
        QP status (``"optimal"``, ``"infeasible"``, …, ``"unconstrained"``, ``"open_loop"``).
    iterations : int
        QP iterations.
    solve_time : float
        QP wall time, s.
    active : int
        Number of active constraints.
    info : dict
        Anything else worth logging.
    """

    udot: np.ndarray | None = None
    u: np.ndarray | None = None
    xhat: np.ndarray | None = None
    solved: bool = False
    status: str = "unconstrained"
    iterations: int = 0
    solve_time: float = 0.0
    active: int = 0
    info: dict = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """The runner's view of a controller."""

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start a run: initial measured output (q,) and input (r,)."""
        ...

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: measurement at t_i and set-point r(t_i) (q,) -> the move for [t_i, t_i + Δt)."""
        ...


def integer_ratio(long: float, short: float, atol: float) -> int | None:
    """n = long/short when that is an integer ≥ 1 within ``atol`` (|n·short − long| ≤ atol), else None.

    The one test behind "Δ_ol must be a multiple of Δt" and "the control step must be a multiple of the
    physics step"; each caller raises its own error with both values.
    """
    n = round(long / short)
    if n < 1 or abs(n * short - long) > atol:
        return None
    return int(n)
