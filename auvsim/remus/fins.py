"""The REMUS fin actuator: rudder and stern plane with a travel limit and a slew-rate limit.

One class for every loop that drives the fins: :class:`auvsim.remus.vehicle.RemusVehicle` (and through it the
mission plants) and the dm_control physics :class:`auvsim.envs.dmc.RemusPhysics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from auvsim.remus.params import RemusParams

if TYPE_CHECKING:
    from auvsim.remus.fossen import FossenParams

if TYPE_CHECKING:
    import numpy as np

__all__ = ["FinActuator"]


class FinActuator:
    """Two fins (δr, δs): commands clipped to ±``fin_max``, angles slewed toward them at ``fin_rate_max``.

    The command is held over a control step; at each physics step the fins move toward it by at most
    ``fin_rate_max · physics_dt`` (or jump to it when the rate limit is off or ``fin_rate_max`` is infinite).

    Parameters
    ----------
    fin_max : float
        Travel, rad (symmetric, ±fin_max).
    fin_rate_max : float
        Slew rate, rad/s (``inf``: no rate limit).
    physics_dt : float
        Physics step, s.
    rate_limit : bool
        Apply the slew-rate limit (default True).

    Attributes
    ----------
    angles : list of 2 floats
        The fin angles actually applied, rad (mutated in place by :meth:`step`).
    rate_limited : bool
        True when the fins slew (``rate_limit`` and a finite ``fin_rate_max``).
    max_step : float
        Largest change of a fin angle per physics step, rad.
    """

    __slots__ = ("angles", "fin_max", "max_step", "rate_limited")

    def __init__(self, fin_max: float, fin_rate_max: float, physics_dt: float, rate_limit: bool = True) -> None:
        self.fin_max = float(fin_max)
        self.rate_limited = bool(rate_limit) and math.isfinite(fin_rate_max)
        self.max_step = fin_rate_max * physics_dt
        self.angles = [0.0, 0.0]

    @classmethod
    def from_params(cls, params: RemusParams | FossenParams, physics_dt: float, rate_limit: bool = True) -> FinActuator:
        """The actuator of ``params`` (``fin_max``, ``fin_rate_max``) at physics step ``physics_dt`` s."""
        return cls(params.fin_max, params.fin_rate_max, physics_dt, rate_limit)

    def reset(self, angles: Sequence[float] | np.ndarray = (0.0, 0.0)) -> None:
        """Set the applied angles (δr, δs), rad (in place: :attr:`angles` stays the same list)."""
        self.angles[0], self.angles[1] = float(angles[0]), float(angles[1])

    def clip(self, u: Sequence[float] | np.ndarray) -> tuple[float, float]:
        """The command ``u`` (δr, δs) rad clipped to the travel ±``fin_max``."""
        fm = self.fin_max
        return (min(fm, max(-fm, float(u[0]))), min(fm, max(-fm, float(u[1]))))

    def step(self, cmd: Sequence[float] | np.ndarray) -> list[float]:
        """One physics step toward the (clipped) command ``cmd`` (rad); returns :attr:`angles`."""
        fins = self.angles
        if self.rate_limited:
            lim = self.max_step
            for i in (0, 1):
                dlt = cmd[i] - fins[i]
                fins[i] += lim if dlt > lim else (-lim if dlt < -lim else dlt)
        else:
            fins[0], fins[1] = cmd[0], cmd[1]
        return fins
