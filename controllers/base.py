"""What every controller gives the closed-loop runner.

A controller is stepped once per sampling interval with the measurement and
the set-point and returns a :class:`Move`: either an input rate u̇ (the Laguerre
designs: the runner integrates u(t_i) = u(t_i − Δt) + Δt·u̇(t_i)) or an input u
directly (the feedback-linearisation NMPC, whose control law gives u).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["OK_STATUSES", "Controller", "Measurement", "Move", "MoveStatus", "integer_ratio", "parse_status"]


class MoveStatus(StrEnum):
    """What a controller did at a sample; compares equal to its string value (what is logged).

    ``HOLD`` and ``SOFT`` are logged with the QP's own status as ``"hold(<qp status>)"`` /
    ``"soft(<qp status>)"`` (:attr:`Move.qp_status` holds it); :meth:`Move.logged_status` writes that.
    """

    #: the QP (or the closed form, when no row binds) gave a certified optimum
    OPTIMAL = "optimal"
    #: no constraint rows: the closed form (2.20)
    UNCONSTRAINED = "unconstrained"
    #: between two optimisations of an intermittent controller: the Laguerre trajectory plays on
    OPEN_LOOP = "open_loop"
    #: the QP failed and the last feasible trajectory is held (policy "hold")
    HOLD = "hold"
    #: the QP failed and the soft-constrained QP was solved instead (policy "soft")
    SOFT = "soft"
    #: the feedback-linearisation NMPC met a singular decoupling matrix β
    SINGULAR_BETA = "singular_beta"
    #: the QP failed (its status in :attr:`Move.qp_status`), nothing held or softened
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    NUMERICAL_ERROR = "numerical_error"


#: controller statuses a solved sample may report without counting as a failure
OK_STATUSES = frozenset({MoveStatus.OPTIMAL, MoveStatus.SINGULAR_BETA})


def parse_status(logged: str) -> tuple[str, str | None]:
    """The inverse of :meth:`Move.logged_status`: ``"hold(infeasible)"`` → (MoveStatus.HOLD, "infeasible").

    Parameters
    ----------
    logged : str
        A status as logged per sample (a :class:`MoveStatus` value, ``"<hold|soft>(<qp status>)"``, or a
        controller's own string).

    Returns
    -------
    status : MoveStatus or str
        The member when ``logged`` names one, else ``logged`` itself.
    qp_status : str or None
        The QP's status of a held or softened move.
    """
    for kind in (MoveStatus.HOLD, MoveStatus.SOFT):
        if logged.startswith(f"{kind}(") and logged.endswith(")"):
            return kind, logged[len(kind) + 1 : -1]
    try:
        return MoveStatus(logged), None
    except ValueError:
        return logged, None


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
    u_unsaturated : ndarray, shape (r,) or None
        What the control law asked for before the controller saturated ``u`` to its own limits
        (given only at samples where it did; the runner records it as the command ``u_cmd``, while ``u`` is
        what is sent). None: the controller's ``u`` (or ``udot``) is its command.
    xhat : ndarray or None
        The observer's estimate after this update (logged).
    solved : bool
        True when an optimisation (QP) ran at this sample.
    status : MoveStatus or str
        What the controller did (a :class:`MoveStatus`; a controller of one's own may give any string).
    qp_status : str or None
        For ``MoveStatus.HOLD`` / ``SOFT``: the status of the QP that failed (``"infeasible"``, …).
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
    status: str = MoveStatus.UNCONSTRAINED
    iterations: int = 0
    solve_time: float = 0.0
    active: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    qp_status: str | None = None
    u_unsaturated: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """A sample that ran no optimisation, or whose optimisation succeeded (optimal, or NMPC's β report)."""
        return (not self.solved) or self.status in OK_STATUSES

    def logged_status(self) -> str:
        """The status as logged per sample (``Trajectory.qp_status``): ``"hold(infeasible)"`` for a held
        move whose QP was infeasible, ``"soft(...)"`` likewise, else the status itself."""
        if self.qp_status is not None and self.status in (MoveStatus.HOLD, MoveStatus.SOFT):
            return f"{self.status}({self.qp_status})"
        return str(self.status)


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
