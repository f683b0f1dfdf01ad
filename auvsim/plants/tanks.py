"""The coupled tanks of §4.4: nonlinear (4.8–4.9) and linearised (4.10, appendix ``TwoIO``).

Units used by the plant and the scenarios (they make the thesis's numbers of §4.6
consistent): levels h in **percent of a 50 cm tank** (0 % empty, 100 % full),
inflows q_in in **litres per second**, time in seconds. At 45 % / 40 % the steady
inflows are 0.172 L/s and 0.314 L/s, inside the case-8 limits 0 ≤ u1 ≤ 0.58,
0 ≤ u2 ≤ 1.532 L/s, and the 0.15 L/s disturbance of cases 6–7 is of their size.

Physics (SI inside): A dh1/dt = q1 − A_v·sgn(h1−h2)·√(2g|h1−h2|),
A dh2/dt = q2 + A_v·sgn(h1−h2)·√(2g|h1−h2|) − A_v·√(2g h2). The thesis writes
√(2g|h1−h2|) without the sign, which would make water flow uphill when h2 > h1;
the sign is physical and equal to the thesis whenever h1 ≥ h2 (its operating
region). A tank cannot hold a negative volume: a level is clamped at 0 and its
outflow then vanishes (documented physical clamp); a level above 100 % raises
:class:`~auvsim.errors.PlantError` (the tank overflows).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from auvsim.errors import PlantError
from auvsim.plants.base import PlantBase
from controllers.models import LinearModel

__all__ = ["CoupledTanks", "TankParams", "steady_inflows", "tanks_linear_model", "two_io"]

G = 9.81  # m/s^2
TANK_HEIGHT = 0.5  # m: 100 %
PCT_PER_M = 100.0 / TANK_HEIGHT
M3_PER_L = 1e-3


@dataclass(frozen=True)
class TankParams:
    """Coupled-tank data (plants.md, §4.4).

    Attributes
    ----------
    area : float
        Tank cross-section A, m² (15 cm diameter).
    valve_area : float
        Valve cross-section A_v, m² (2.5 cm valve, 50 % open).
    h0 : float
        The thesis's "initial level" h_0 used in (4.10), m.
    """

    area: float = 0.0176
    valve_area: float = 2.45e-4
    h0: float = 0.05


def two_io(H: float, params: TankParams = TankParams()) -> LinearModel:
    """The appendix's ``TwoIO(H)`` exactly, in SI units (levels m, flows m³/s).

    Parameters
    ----------
    H : float
        Operating level, percent (the appendix converts ``H = H/100*0.5``).

    Returns
    -------
    LinearModel
        2 states (h1, h2 in m), inputs (q1, q2 in m³/s), C = I.
    """
    if not (0 < H <= 100):
        raise PlantError(f"tanks: operating level H must be in (0, 100] %, got {H!r}")
    h = H / 100 * TANK_HEIGHT
    a = params.valve_area / params.area
    k = math.sqrt(G / 2 / h)
    A = np.array(
        [
            [-math.sqrt(G / 2) * a / math.sqrt(h), a * k],
            [a * k, -math.sqrt(G / 2) * a * (1 / math.sqrt(params.h0) + 1 / math.sqrt(h))],
        ]
    )
    return LinearModel(A, np.eye(2) / params.area, np.eye(2))


def tanks_linear_model(
    H: float = 50.0,
    *,
    linearization: str = "thesis",
    levels: Sequence[float] = (45.0, 40.0),
    params: TankParams = TankParams(),
) -> LinearModel:
    """The linearised tanks (4.10) in scenario units (levels %, flows L/s).

    Parameters
    ----------
    H : float
        ``"thesis"``: the appendix's operating level, percent (50 reproduces its CMPC matrices).
    linearization : {"thesis", "operating_point"}
        ``"thesis"``: ``TwoIO(H)`` as printed (h12 ← H, outflow at h0). ``"operating_point"``: the
        Jacobian of (4.8–4.9) at ``levels`` (h12 = h1 − h2, outflow at h2), a consistent linearisation.
    levels : (float, float)
        Operating levels for ``"operating_point"``, percent.
    """
    if linearization == "thesis":
        si = two_io(H, params)
    elif linearization == "operating_point":
        h1, h2 = (lv / PCT_PER_M for lv in levels)
        if not (h1 > h2 > 0):
            raise PlantError(f"tanks: operating_point linearisation needs h1 > h2 > 0, got {levels}")
        a = params.valve_area / params.area
        k12 = a * math.sqrt(G / (2 * (h1 - h2)))
        k2 = a * math.sqrt(G / (2 * h2))
        si = LinearModel(np.array([[-k12, k12], [k12, -k12 - k2]]), np.eye(2) / params.area, np.eye(2))
    else:
        raise PlantError(f'tanks: linearization must be "thesis" or "operating_point", got {linearization!r}')
    # h[%] = PCT_PER_M·h[m], q[m³/s] = M3_PER_L·q[L/s]
    return LinearModel(si.A, si.B * PCT_PER_M * M3_PER_L, si.C)


def steady_inflows(h1_pct: float, h2_pct: float, params: TankParams = TankParams()) -> np.ndarray:
    """Inflows (L/s) that hold the levels (percent) steady, shape (2,)."""
    h1, h2 = h1_pct / PCT_PER_M, h2_pct / PCT_PER_M
    d = h1 - h2
    q3 = math.copysign(params.valve_area * math.sqrt(2 * G * abs(d)), d)
    qout = params.valve_area * math.sqrt(2 * G * max(h2, 0.0))
    return np.array([q3, qout - q3]) / M3_PER_L


class CoupledTanks(PlantBase):
    """The nonlinear coupled tanks (4.8–4.9), integrated by RK4 with sub-steps.

    Parameters
    ----------
    levels0 : (float, float)
        Initial levels, percent (default 10 %, the thesis's h0 = 0.05 m).
    u0 : (float, float), optional
        Initial inflows, L/s (default: those holding ``levels0`` steady, clipped at 0).
    design_level : float
        H of the linearised model returned by :meth:`model`, percent.
    linearization : {"thesis", "operating_point"}
        Which linearisation :meth:`model` returns.
    max_substep : float
        Largest RK4 sub-step, s.
    """

    name = "tanks"
    #: set-points outside this range are rejected before a run (a level is 0–100 % of the tank)
    output_range = ((0.0, 100.0), (0.0, 100.0))
    input_names = ("q_in1 [L/s]", "q_in2 [L/s]")
    output_names = ("h1 [%]", "h2 [%]")
    state_names = ("h1 [%]", "h2 [%]")

    def __init__(
        self,
        levels0: tuple[float, float] = (10.0, 10.0),
        u0: tuple[float, float] | None = None,
        design_level: float = 50.0,
        linearization: str = "thesis",
        targets: tuple[float, float] = (45.0, 40.0),
        params: TankParams | Mapping = TankParams(),
        max_substep: float = 0.005,
    ) -> None:
        lv = np.asarray(levels0, dtype=float).reshape(-1)
        if lv.shape != (2,) or np.any(lv < 0) or np.any(lv > 100):
            raise PlantError(f"tanks: initial levels must be two values in 0–100 %, got {levels0!r}")
        if isinstance(params, Mapping):  # a scenario's [plant.params] table: overrides of the defaults
            try:
                params = TankParams(**dict(params))
            except TypeError as exc:
                raise PlantError(f"tanks: params: {exc}") from None
        if not all(math.isfinite(v) and v > 0 for v in (params.area, params.valve_area, params.h0)):
            raise PlantError(f"tanks: params must be positive and finite, got {params}")
        self.params = params
        self.levels0 = lv
        self.u0 = (
            np.maximum(steady_inflows(lv[0], lv[1], params), 0.0) if u0 is None else np.asarray(u0, float).reshape(2)
        )
        self.design_level = float(design_level)
        self.linearization = linearization
        self.targets = targets
        self.max_substep = float(max_substep)
        self._h = lv / PCT_PER_M
        self._t = 0.0
        self.model()  # validate the linearisation options now

    def _rhs(self, h1: float, h2: float, q1: float, q2: float) -> tuple[float, float]:
        p = self.params
        d = h1 - h2
        q3 = math.copysign(p.valve_area * math.sqrt(2 * G * abs(d)), d)
        qout = p.valve_area * math.sqrt(2 * G * h2) if h2 > 0 else 0.0
        return (q1 - q3) / p.area, (q2 + q3 - qout) / p.area

    def reset(self) -> np.ndarray:
        self._h = self.levels0 / PCT_PER_M
        self._t = 0.0
        return self._h * PCT_PER_M

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        u = self._check_input(u, dt)
        q1, q2 = (float(v) * M3_PER_L for v in u)
        n = max(1, math.ceil(dt / self.max_substep - 1e-9))
        hs = dt / n
        h1, h2 = float(self._h[0]), float(self._h[1])
        f = self._rhs
        for _ in range(n):
            k1 = f(h1, h2, q1, q2)
            a1, a2 = max(h1 + 0.5 * hs * k1[0], 0.0), max(h2 + 0.5 * hs * k1[1], 0.0)
            k2 = f(a1, a2, q1, q2)
            b1, b2 = max(h1 + 0.5 * hs * k2[0], 0.0), max(h2 + 0.5 * hs * k2[1], 0.0)
            k3 = f(b1, b2, q1, q2)
            c1, c2 = max(h1 + hs * k3[0], 0.0), max(h2 + hs * k3[1], 0.0)
            k4 = f(c1, c2, q1, q2)
            h1 = max(h1 + hs / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), 0.0)
            h2 = max(h2 + hs / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]), 0.0)
        self._t += dt
        self._h = np.array([h1, h2])
        levels = self._h * PCT_PER_M
        if np.any(levels > 100.0):
            i = int(np.argmax(levels))
            raise PlantError(f"tanks: tank {i + 1} overflowed at t = {self._t:.3f} s (level {levels[i]:.1f} % > 100 %)")
        return levels

    @property
    def state(self) -> np.ndarray:
        return self._h * PCT_PER_M

    def model(self) -> LinearModel:
        return tanks_linear_model(
            self.design_level, linearization=self.linearization, levels=self.targets, params=self.params
        )


def linear_tanks(
    design_level: float = 50.0, linearization: str = "thesis", targets: tuple[float, float] = (45.0, 40.0)
):
    """The linearised tanks (4.10) as a linear plant in scenario units (deviation from rest)."""
    from auvsim.plants.linear import LinearPlant

    return LinearPlant(
        tanks_linear_model(design_level, linearization=linearization, levels=tuple(targets)),
        name="tanks_linear",
        input_names=CoupledTanks.input_names,
        output_names=CoupledTanks.output_names,
    )
