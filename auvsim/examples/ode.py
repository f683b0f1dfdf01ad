"""A nonlinear ODE plant in a few lines: a damped pendulum driven by a torque (the Plant protocol).

θ̈ = −(g/l)·sin θ − c·θ̇ + u/(m l²); output θ [rad]; integrated by RK4 with sub-steps ≤ 10 ms.
``model()`` is its linearisation about the hanging rest (θ = 0), so the shipped CMPC/IMPC can be designed
on it. In a scenario::

    [plant]
    name = "python"
    factory = "auvsim.examples.ode:pendulum"
    options = { damping = 0.5 }
"""

from __future__ import annotations

import numpy as np

from controllers.models import LinearModel

__all__ = ["Pendulum", "pendulum"]


class Pendulum:
    """State (θ [rad], θ̇ [rad/s]), input torque [N m], output θ [rad]."""

    name = "pendulum"
    input_names = ("torque [N m]",)
    output_names = ("theta [rad]",)
    state_names = ("theta [rad]", "omega [rad/s]")

    def __init__(
        self, length: float = 1.0, mass: float = 1.0, damping: float = 0.2, g: float = 9.81, theta0: float = 0.0
    ) -> None:
        self.l, self.m, self.c, self.g = float(length), float(mass), float(damping), float(g)
        self.x0 = np.array([float(theta0), 0.0])
        self.u0 = np.zeros(1)
        self._x = self.x0.copy()

    def _f(self, x: np.ndarray, u: float) -> np.ndarray:
        return np.array([x[1], -self.g / self.l * np.sin(x[0]) - self.c * x[1] + u / (self.m * self.l**2)])

    def reset(self) -> np.ndarray:
        self._x = self.x0.copy()
        return self._x[:1].copy()

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        n = max(1, int(np.ceil(dt / 0.01)))
        h, uu = dt / n, float(np.asarray(u).reshape(-1)[0])
        x = self._x
        for _ in range(n):  # RK4
            k1 = self._f(x, uu)
            k2 = self._f(x + h / 2 * k1, uu)
            k3 = self._f(x + h / 2 * k2, uu)
            k4 = self._f(x + h * k3, uu)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self._x = x
        return x[:1].copy()

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()

    def model(self) -> LinearModel:
        """Linearisation about θ = 0: ẋ = [[0, 1], [−g/l, −c]] x + [0, 1/(m l²)]ᵀ u, y = θ."""
        A = np.array([[0.0, 1.0], [-self.g / self.l, -self.c]])
        B = np.array([[0.0], [1.0 / (self.m * self.l**2)]])
        return LinearModel(A, B, np.array([[1.0, 0.0]]))


def pendulum(**options: float) -> Pendulum:
    """The factory a scenario names (``factory = "auvsim.examples.ode:pendulum"``); options as :class:`Pendulum`."""
    return Pendulum(**options)
