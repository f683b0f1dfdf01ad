"""Nonlinear ODE plants of thesis chapters 5 and 6, input-affine and symbolic.

Every plant here is ẋ = f(x, θ(t)) + G(x, θ(t)) u, y = h(x), written once in sympy.
:meth:`SymbolicPlant.symbolic` hands the expressions to the NMPC designs
(:mod:`controllers.nmpc`), and the plant integrates the same expressions, lambdified
to numpy, by fixed-step RK4 with the input held over the step (zero-order hold).

=========================  ======  =====================================================
class                      eq.     notes
=========================  ======  =====================================================
:class:`Mimo515`           (5.15)  2 inputs, 2 linear outputs y = (x1, x3)
:class:`Mimo517`           (5.17)  polar outputs y = (√(x1²+x2²), atan(x1/x2))
:class:`BallBeamThesis`    (5.18)  as printed, θ = sin t; β = −2θx3 vanishes at x3 = 0
:class:`BallBeam`          HSK92   standard ball and beam, φ̈ = u
:class:`CSTR`              (5.32)  the two-feed CSTR of ``plants.md``
=========================  ======  =====================================================

Shapes: ``u`` (r,), ``y`` (q,), ``state`` (n,) for SISO and MIMO alike.

The REMUS dive/turn model (6.16), built on :class:`SymbolicPlant` too, lives with the other vehicle models in
:mod:`auvsim.remus.diveturn`. ``RemusDiveTurnNonlinear`` is still importable from here, deprecated (a warning
names the new place): the alias loads it by name, because this module is the layer below the vehicle's and
imports nothing of :mod:`auvsim.remus`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp

from auvsim.errors import PlantError
from auvsim.moved import moved
from auvsim.plants.base import PlantBase
from controllers.models import LinearModel

__all__ = [
    "CSTR",
    "BallBeam",
    "BallBeamThesis",
    "Mimo515",
    "Mimo517",
    "SymbolicModel",
    "SymbolicPlant",
]


@dataclass(frozen=True)
class SymbolicModel:
    """ẋ = f(x, θ) + G(x, θ) u, y = h(x, θ) in sympy.

    Attributes
    ----------
    x : tuple of sympy.Symbol, length n
    f : sympy.Matrix, shape (n, 1)
    G : sympy.Matrix, shape (n, r)
    h : sympy.Matrix, shape (q, 1)
    theta : tuple of sympy.Symbol
        Disturbance / parameter symbols (5.13–5.14); empty when there are none.
    theta_of_t : callable or None
        t -> θ(t), shape (len(theta),), the plant's actual disturbance.
    """

    x: tuple
    f: sp.Matrix
    G: sp.Matrix
    h: sp.Matrix
    theta: tuple = ()
    theta_of_t: Callable[[float], np.ndarray] | None = None

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.x)

    @property
    def r(self) -> int:
        """Number of inputs."""
        return self.G.shape[1]

    @property
    def q(self) -> int:
        """Number of outputs."""
        return self.h.shape[0]


class SymbolicPlant(PlantBase):
    """A plant integrated from its :class:`SymbolicModel` (RK4, input held over each step).

    Subclasses set ``name``, the channel names, ``x0``, ``u0``, ``max_step`` and build
    ``self._model`` in ``__init__`` before calling :meth:`_compile`.
    """

    x0: np.ndarray
    u0: np.ndarray
    _model: SymbolicModel
    #: largest RK4 sub-step, s
    max_step: float = 1e-3

    def _compile(self) -> None:
        m = self._model
        args = (m.x, m.theta)
        self._f = sp.lambdify(args, m.f, "numpy", cse=True)
        self._G = sp.lambdify(args, m.G, "numpy", cse=True)
        self._h = sp.lambdify(args, m.h, "numpy", cse=True)
        self._x = np.array(self.x0, dtype=float)
        self._t = 0.0

    def symbolic(self) -> SymbolicModel:
        """The model as sympy expressions, for :mod:`controllers.nmpc`."""
        return self._model

    def theta(self, t: float) -> np.ndarray:
        """θ(t), shape (len(theta),) (empty when the plant has none)."""
        m = self._model
        if not m.theta:
            return np.zeros(0)
        return np.asarray(m.theta_of_t(t), dtype=float).reshape(-1)  # type: ignore[misc]

    def _guard(self, x: np.ndarray) -> None:
        """Raise PlantError when x leaves the model's domain (overridden by plants with one)."""

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = f(x, θ(t)) + G(x, θ(t)) u, shape (n,)."""
        self._guard(x)
        th = self.theta(t)
        return np.asarray(self._f(x, th), dtype=float).reshape(-1) + np.asarray(self._G(x, th), dtype=float) @ u

    def output(self, x: np.ndarray | None = None) -> np.ndarray:
        """y = h(x), shape (q,), at ``x`` (default: the current state)."""
        x = self._x if x is None else np.asarray(x, dtype=float)
        self._guard(x)
        return np.asarray(self._h(x, self.theta(self._t)), dtype=float).reshape(-1)

    def _initial_state(self, x0, default: np.ndarray) -> np.ndarray:
        """``x0`` (or ``default``) as a finite array of one value per state; PlantError otherwise."""
        if x0 is None:
            return np.asarray(default, dtype=float)
        try:
            x = np.asarray(x0, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise PlantError(f"{self.name}: x0 must be {len(self.state_names)} numbers, got {x0!r}") from None
        if x.shape != (len(self.state_names),) or not np.all(np.isfinite(x)):
            raise PlantError(
                f"{self.name}: x0 must be {len(self.state_names)} finite numbers "
                f"({', '.join(self.state_names)}), got {x0!r}"
            )
        return x

    def reset(self, x0: np.ndarray | None = None) -> np.ndarray:
        """Back to ``x0`` (default: the plant's own) at t = 0; returns y(0), shape (q,)."""
        x = np.array(self.x0 if x0 is None else x0, dtype=float).reshape(-1)
        if x.shape != (len(self.state_names),):
            raise PlantError(f"{self.name}: x0 must have shape ({len(self.state_names)},), got {x.shape}")
        self._x = x
        self._t = 0.0
        return self.output()

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold ``u`` (r,) for ``dt`` s (RK4, sub-steps ≤ ``max_step``); returns y, shape (q,)."""
        u = self._check_input(u, dt)
        k = max(1, math.ceil(dt / self.max_step - 1e-9))
        h = dt / k
        x, t = self._x, self._t
        # a diverging state overflows inside the step: that is reported below as a PlantError (the run's stop
        # reason), so numpy's overflow/invalid warnings along the way would only repeat it
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(k):
                k1 = self.rhs(t, x, u)
                k2 = self.rhs(t + h / 2, x + h / 2 * k1, u)
                k3 = self.rhs(t + h / 2, x + h / 2 * k2, u)
                k4 = self.rhs(t + h, x + h * k3, u)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                t += h
        if not np.all(np.isfinite(x)):
            raise PlantError(f"{self.name}: state became non-finite at t = {t:.4g} s: {x}")
        self._guard(x)
        self._x, self._t = x, self._t + dt
        return self.output()

    @property
    def state(self) -> np.ndarray:
        """The current state, shape (n,)."""
        return self._x.copy()

    @property
    def time(self) -> float:
        """The plant's clock, s."""
        return self._t

    def model(self, x: np.ndarray | None = None, u: np.ndarray | None = None) -> LinearModel:
        """Jacobian linearisation (A, B, C) at (x, u), default (x0, u0), θ at t = 0."""
        m = self._model
        x = np.asarray(self.x0 if x is None else x, dtype=float)
        u = np.asarray(self.u0 if u is None else u, dtype=float)
        us = sp.symbols(f"_u0:{m.r}")
        rhs = m.f + m.G * sp.Matrix(us)
        subs = dict(zip(m.x, x, strict=True)) | dict(zip(us, u, strict=True))
        subs |= dict(zip(m.theta, self.theta(0.0), strict=True))
        A = np.array(rhs.jacobian(sp.Matrix(m.x)).subs(subs), dtype=float)
        B = np.array(rhs.jacobian(sp.Matrix(us)).subs(subs), dtype=float)
        C = np.array(m.h.jacobian(sp.Matrix(m.x)).subs(subs), dtype=float)
        return LinearModel(A, B, C)


class Mimo515(SymbolicPlant):
    """Example 1 of chapter 5, (5.15): x1' = x2 + x3², x2' = x1² + (1 + x1²)u1, x3' = x2² + u2, y = (x1, x3).

    Relative degrees (2, 1), z = (x1, x2 + x3², x3); dimensionless. Starts at rest at the origin.
    """

    name = "mimo515"
    input_names = ("u1", "u2")
    output_names = ("y1", "y2")
    state_names = ("x1", "x2", "x3")

    def __init__(self, x0: np.ndarray | None = None) -> None:
        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        f = sp.Matrix([x2 + x3**2, x1**2, x2**2])
        G = sp.Matrix([[0, 0], [1 + x1**2, 0], [0, 1]])
        h = sp.Matrix([x1, x3])
        self._model = SymbolicModel((x1, x2, x3), f, G, h)
        self.x0 = self._initial_state(x0, np.zeros(3))
        self.u0 = np.zeros(2)
        self.max_step = 5e-4
        self._compile()


class Mimo517(SymbolicPlant):
    """Example 2 of chapter 5, (5.17): polar outputs of two scalar systems.

    x1' = x1² + (1 + x1²)u1, x2' = x2² + u2, y1 = √(x1² + x2²), y2 = atan(x1/x2) [rad].
    y2 is evaluated as atan2(x1, x2) (equal to atan(x1/x2) for x2 > 0, which the default
    x0 = (0.5, 1) and sensible set-points keep). Both relative degrees are 1.
    """

    name = "mimo517"
    input_names = ("u1", "u2")
    output_names = ("rho", "angle [rad]")
    state_names = ("x1", "x2")

    def __init__(self, x0: np.ndarray | None = None) -> None:
        x1, x2 = sp.symbols("x1 x2", real=True)
        f = sp.Matrix([x1**2, x2**2])
        G = sp.Matrix([[1 + x1**2, 0], [0, 1]])
        h = sp.Matrix([sp.sqrt(x1**2 + x2**2), sp.atan2(x1, x2)])
        self._model = SymbolicModel((x1, x2), f, G, h)
        self.x0 = self._initial_state(x0, np.array([0.5, 1.0]))
        self.u0 = np.array([-(self.x0[0] ** 2) / (1 + self.x0[0] ** 2), -(self.x0[1] ** 2)])
        self.max_step = 2e-4
        self._compile()

    def _guard(self, x: np.ndarray) -> None:
        if x[0] == 0.0 and x[1] == 0.0:
            raise PlantError("mimo517: the polar outputs are undefined at the origin x1 = x2 = 0")


class BallBeamThesis(SymbolicPlant):
    """Example 3 of chapter 5, (5.18) as printed, with θ(t) = sin t.

    x1' = x2 + θx3², x2' = x2 − 2θx3x4, x3' = x4, x4' = u, y = x1.
    Relative degree 4 with β = L_g L_f³ h = −2θx3 (θ frozen), which vanishes at x3 = 0 (its
    equilibrium) and whenever sin t = 0: as printed it is not feedback-linearisable there
    (``plants.md``). Kept to show that the NMPC reports the singularity instead of dividing by 0.
    """

    name = "ballbeam_thesis"
    input_names = ("u",)
    output_names = ("y",)
    state_names = ("x1", "x2", "x3", "x4")

    def __init__(self, x0: np.ndarray | None = None, theta: Callable[[float], float] = math.sin) -> None:
        x1, x2, x3, x4 = sp.symbols("x1 x2 x3 x4", real=True)
        th = sp.Symbol("theta", real=True)
        f = sp.Matrix([x2 + th * x3**2, x2 - 2 * th * x3 * x4, x4, 0])
        G = sp.Matrix([0, 0, 0, 1])
        h = sp.Matrix([x1])
        self._model = SymbolicModel((x1, x2, x3, x4), f, G, h, (th,), lambda t: np.array([theta(t)]))
        self.x0 = self._initial_state(x0, np.zeros(4))
        self.u0 = np.zeros(1)
        self._compile()


class BallBeam(SymbolicPlant):
    """The standard ball and beam (Hauser, Sastry & Kokotović, IEEE TAC 37(3), 1992).

    State (r [m], ṙ [m/s], φ [rad], φ̇ [rad/s]), input u = φ̈ [rad/s²] (after the usual input
    transformation), output r. r̈ = B(r φ̇² − g sin φ), B = M R²/(J_b + M R²) (= 5/7 for a solid ball).

    The exact model has L_g L_f h = 0 and L_g L_f² h = 2B r φ̇, which vanishes at rest: its relative
    degree is not defined at the equilibrium. ``symbolic(approximate=True)`` drops the centrifugal
    term B r φ̇² from the design model (HSK's approximate linearisation): relative degree 4,
    β = −B g cos φ, invertible for |φ| < π/2. The plant always integrates the exact model.
    """

    name = "ballbeam"
    input_names = ("phi_ddot [rad/s^2]",)
    output_names = ("r [m]",)
    state_names = ("r [m]", "r_dot [m/s]", "phi [rad]", "phi_dot [rad/s]")

    def __init__(self, x0: np.ndarray | None = None, B: float = 5.0 / 7.0, g: float = 9.81) -> None:
        x1, x2, x3, x4 = sp.symbols("x1 x2 x3 x4", real=True)
        self._syms = (x1, x2, x3, x4)
        self.B, self.g = float(B), float(g)
        f = sp.Matrix([x2, self.B * (x1 * x4**2 - self.g * sp.sin(x3)), x4, 0])
        G = sp.Matrix([0, 0, 0, 1])
        self._model = SymbolicModel(self._syms, f, G, sp.Matrix([x1]))
        self.x0 = self._initial_state(x0, np.zeros(4))
        self.u0 = np.zeros(1)
        self._compile()

    def symbolic(self, approximate: bool = False) -> SymbolicModel:
        """The exact model, or with ``approximate=True`` HSK's design model without B r φ̇²."""
        if not approximate:
            return self._model
        _, x2, x3, x4 = self._syms
        f = sp.Matrix([x2, -self.B * self.g * sp.sin(x3), x4, 0])
        return SymbolicModel(self._syms, f, self._model.G, self._model.h)


class CSTR(SymbolicPlant):
    """The two-feed CSTR of (5.32) in the form of ``plants.md`` (MATLAB's ``predcstr``).

    h' = w1 + w2 − 0.2√h,  Cb' = (Cb1 − Cb)w1/h + (Cb2 − Cb)w2/h − k1 Cb/(1 + k2 Cb)²,
    Cb1 = 24.9, Cb2 = 0.1, k1 = k2 = 1; x = y = (h, Cb), u = (w1, w2). x(0) = (0.4, 0.4).
    The model is undefined for h ≤ 0 (√h, 1/h): the plant raises PlantError there.
    """

    name = "cstr"
    input_names = ("w1", "w2")
    output_names = ("h", "Cb")
    state_names = ("h", "Cb")

    def __init__(
        self, x0: np.ndarray | None = None, Cb1: float = 24.9, Cb2: float = 0.1, k1: float = 1.0, k2: float = 1.0
    ) -> None:
        h, cb = sp.symbols("h Cb", positive=True)
        f = sp.Matrix([-0.2 * sp.sqrt(h), -k1 * cb / (1 + k2 * cb) ** 2])
        G = sp.Matrix([[1, 1], [(Cb1 - cb) / h, (Cb2 - cb) / h]])
        self._model = SymbolicModel((h, cb), f, G, sp.Matrix([h, cb]))
        self.x0 = self._initial_state(x0, np.array([0.4, 0.4]))
        self.u0 = np.array([0.1, 0.1])
        self.max_step = 5e-3
        self._compile()

    def _guard(self, x: np.ndarray) -> None:
        if not x[0] > 0.0:
            raise PlantError(
                f"cstr: liquid level h = {x[0]:.4g} ≤ 0, where the model (√h, 1/h) is undefined "
                "(the tank ran dry; lower the outflow or raise the lower input limits)"
            )


def __getattr__(name: str) -> object:
    return moved(__name__, name)  # the names that moved to a higher layer (auvsim.moved.MOVED), with a warning
