"""auvsim control library: Laguerre CMPC, IMPC, NMPC, QP methods and observers (numpy, scipy, sympy, qpsolvers, daqp).

The controller protocol the runner drives is :class:`Controller` (``reset(y0, u0)``,
``step(meas, r) -> Move``); :class:`Measurement` is what ``step`` receives, :class:`Move` what it returns.
"""

from controllers.base import Controller, Measurement, Move, MoveStatus

__all__ = ["Controller", "Measurement", "Move", "MoveStatus"]
