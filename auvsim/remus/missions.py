"""The REMUS mission plant: :class:`RemusVehicle` started in trim, designed on its own linearisation.

``RemusVehicle`` starts level at the trim speed with the fins neutral, but Prestero's vehicle is
buoyant (B − W = 7 N) and pitch-unstable, so straight-and-level flight needs the stern plane at
≈ −9.3° (and the rudder at ≈ −0.9° against the propeller torque). For a mission the plant should
start *in* that trim, with the fins already there (``u0``), and the controller should be designed on
the linearisation about it, reduced to the states the outputs need (the north position x — and y
when it is not an output — are pure integrators nobody sees; keeping them would make the augmented
model unobservable and the observer impossible). :class:`RemusMission` does exactly that and nothing
else; the physics are :class:`RemusVehicle`'s.

Scenario keys (``[plant]``, name ``"remus_mission"``): ``params``, ``outputs``, ``physics_dt``, ``x0``,
``u0``, ``model``, ``hydro_scale``, ``hydrodynamics``; and the scenario's ``[environment]`` (the ocean current).

Nominal design, perturbed plant: the trim and the design model are always those of the *nominal* vehicle
(``params`` without ``hydro_scale``) in *still water*. With ``hydro_scale`` the simulated vehicle is the perturbed
one (:func:`~auvsim.remus.params.scale_hydro`) and a current acts on it, but the controller is designed on the
nominal linearisation and the run starts from the nominal trim (fins at the nominal trim angles; in a current the
vehicle starts moving with the water): the controller meets the perturbation as a model error, which is the point
of the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from auvsim.errors import PlantError
from auvsim.remus.current import OceanCurrent, moving_with_water
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams
from auvsim.remus.vehicle import STATE_NAMES, RemusVehicle, Trim
from controllers.models import LinearModel

__all__ = ["MODEL_KINDS", "RemusMission", "design_states"]

#: ``model`` values: which states the design model keeps
MODEL_KINDS = ("trim", "trim_full")


def design_states(outputs: Sequence[str]) -> tuple[str, ...]:
    """States of the reduced linearisation: all but x, and y unless it is an output."""
    drop = {"x"} | ({"y"} if "y" not in outputs else set())
    return tuple(s for s in STATE_NAMES if s not in drop)


class RemusMission(RemusVehicle):
    """:class:`RemusVehicle` started in straight-and-level trim, ``model()`` its linearisation there.

    Parameters
    ----------
    params : RemusParams or mapping, optional
        Vehicle parameters (as :class:`RemusVehicle`).
    outputs : sequence of str
        Measured states (default ``("z", "psi")``: depth and heading, the dive missions).
    physics_dt : float
        MuJoCo step, s (default 0.01).
    x0 : array_like (12,), optional
        Initial NED state (default: the trim state at the origin).
    u0 : array_like (2,), optional
        Initial fin angles (δr, δs), rad (default: the trim fins). The fins start there (no slew).
    model : {"trim", "trim_full"}
        Design model: the linearisation about the trim reduced to :func:`design_states` (default),
        or all 12 states (only for analysis: x is unobservable from any output but x itself).
    current : optional
        Ocean current (as :class:`RemusVehicle`).
    hydro_scale : mapping, optional
        Perturbation of the simulated vehicle (as :class:`RemusVehicle`); the design stays nominal.
    hydrodynamics : {"prestero", "fossen"}, optional
        The force model (as :class:`RemusVehicle`); trim and design model are that model's.

    Attributes
    ----------
    trim_point : Trim
        The straight-and-level trim of the nominal vehicle in still water (state (12,), fins (2,)).
    fin_min, fin_max_seen : ndarray (2,)
        Smallest and largest fin angle actually applied at any physics step since the last reset, rad.
    """

    name = "remus_mission"

    def __init__(
        self,
        params: RemusParams | FossenParams | Mapping | None = None,
        *,
        outputs: Sequence[str] = ("z", "psi"),
        physics_dt: float = 0.01,
        x0: Sequence[float] | np.ndarray | None = None,
        u0: Sequence[float] | np.ndarray | None = None,
        model: str = "trim",
        current: OceanCurrent | Sequence[float] | Mapping | None = None,
        hydro_scale: Mapping[str, float] | None = None,
        hydrodynamics: str | None = None,
    ) -> None:
        if model not in MODEL_KINDS:
            raise PlantError(f"remus_mission: model must be one of {MODEL_KINDS}, got {model!r}")
        super().__init__(
            params,
            physics_dt=physics_dt,
            outputs=tuple(outputs),
            x0=x0,
            current=current,
            hydro_scale=hydro_scale,
            hydrodynamics=hydrodynamics,
        )
        twin = self.design_twin()  # self for the nominal vehicle in still water
        self.trim_point: Trim = twin.trim()
        if x0 is None:
            self.x0 = moving_with_water(self.trim_point.state.copy(), self.current)
        u0 = self.trim_point.fins.copy() if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
        if u0.shape != (2,) or not np.all(np.isfinite(u0)) or np.any(np.abs(u0) > self.params.fin_max):
            raise PlantError(
                f"remus_mission: u0 must be 2 finite fin angles within ±{self.params.fin_max:.4g} rad, got {u0}"
            )
        self.u0 = u0
        self.model_kind = model
        states = STATE_NAMES if model == "trim_full" else design_states(self.outputs)
        self.design_state_names = tuple(states)
        self._model = twin.linearize(self.trim_point, outputs=self.outputs, states=states)
        self.reset()

    def reset(self, x0: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """Back to ``x0`` with the fins at ``u0``; returns y(0)."""
        y = super().reset(x0)
        u0 = getattr(self, "u0", np.zeros(2))
        self.fin_actuator.reset(u0)
        self.fins = np.array(self.fin_actuator.angles)
        self.applied_input = self.fins.copy()
        self.mj_data.ctrl[:] = self.fin_actuator.angles
        self.fin_min = self.fins.copy()
        self.fin_max_seen = self.fins.copy()
        return y

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """As :meth:`RemusVehicle.step`; also tracks the fin extremes (the fins only move at the
        physics steps, linearly when slewing, so the extremes over a control step are at its physics
        steps and the end-of-step value after the last one)."""
        f = self.fin_actuator.angles
        f0 = f[0], f[1]
        y = super().step(u, dt)
        lo, hi = self.fin_min, self.fin_max_seen
        for i in (0, 1):
            # the fins slew monotonically from f0 toward the (clipped) command within a control step
            a, b = (f0[i], f[i]) if f0[i] <= f[i] else (f[i], f0[i])
            if a < lo[i]:
                lo[i] = a
            if b > hi[i]:
                hi[i] = b
        return y

    def fin_margin(self) -> float:
        """Smallest distance of any applied fin angle to the travel limit since the reset, rad."""
        fm = self.params.fin_max
        return float(min(fm - np.max(self.fin_max_seen), np.min(self.fin_min) + fm))

    def model(self) -> LinearModel:
        """The linearisation of the nominal MuJoCo vehicle in still water about its straight-and-level trim
        (``design_state_names``), whatever ``hydro_scale`` and the current do to the simulated one."""
        return self._model

    def trim_degrees(self) -> dict[str, float]:
        """Trim pitch, roll and fins in degrees (for descriptions and reports)."""
        x, f = self.trim_point.state, self.trim_point.fins
        return {
            "phi": math.degrees(x[3]),
            "theta": math.degrees(x[4]),
            "u": float(x[6]),
            "delta_r": math.degrees(f[0]),
            "delta_s": math.degrees(f[1]),
        }
