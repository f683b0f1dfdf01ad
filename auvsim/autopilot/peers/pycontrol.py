"""python-control's ``control.optimal.create_mpc_iosystem``: the ``python_control`` peer of ``auvsim bench peers``.

The discrete model [X; u] at step h (the exact held-input model of
:func:`auvsim.autopilot.peers.discrete_mpc.held_input`), cost as CMPC's sampled, linear
input/state range constraints (scipy SLSQP with finite-difference gradients); stepped as its I/O system
is (output + update: two optimisations per step).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from auvsim.autopilot.peers.discrete_mpc import held_input, input_bounds
from controllers.base import Move
from controllers.constraints import Limits
from controllers.models import sampled_augmented
from controllers.observer import Observer

__all__ = ["PythonControlMPC", "unavailable"]


def unavailable() -> str | None:
    """Why python-control cannot be used here (not installed), or None when it can."""
    try:
        import control
        import control.optimal  # noqa: F401
    except ImportError as exc:
        return f"python-control is not installed (pip install 'auvsim[peers]'): {exc}"
    return None


class PythonControlMPC:
    """python-control's ``create_mpc_iosystem`` on the discrete model [X; u] at step h."""

    def __init__(
        self,
        model,
        dt: float,
        observer_gain: np.ndarray,
        limits: Limits,
        Tp: float,
        h: float,
        Q: np.ndarray,
        R: np.ndarray,
    ) -> None:
        import control as ct
        import control.optimal as opt
        from scipy.optimize import LinearConstraint

        from controllers.models import augment

        aug = augment(model)
        n, r, q = model.n, model.r, model.q
        na = n + q
        self.model, self.dt, self.r, self.na, self.q = model, float(dt), r, na, q
        self.m = max(1, round(h / dt))
        self.h = self.m * self.dt
        self.Np = max(1, math.ceil(Tp / self.h - 1e-9))
        self.observer = Observer(aug, observer_gain, dt, plant_model=model)
        lim = input_bounds(limits, r, q)
        self.lim = lim
        Pa, Ga = sampled_augmented(model, dt)
        Phi = np.linalg.matrix_power(Pa, self.m)
        Gam = held_input(Pa, Ga, self.m)
        Ad = np.block([[Phi, np.zeros((na, r))], [np.zeros((r, na)), np.eye(r)]])
        Bd = np.vstack([Gam, self.h * np.eye(r)])
        Cd = np.eye(na + r)
        self.sys = ct.ss(Ad, Bd, Cd, 0, dt=self.h)
        Cy = np.hstack([aug.C, np.zeros((q, r))])
        self._Qx = self.h * Cy.T @ np.asarray(Q, dtype=float) @ Cy
        self._Ru = self.h * np.asarray(R, dtype=float)
        self._Cy = Cy
        cons = []
        lo_v = np.where(np.isfinite(lim.udot_min), lim.udot_min, -np.inf)
        hi_v = np.where(np.isfinite(lim.udot_max), lim.udot_max, np.inf)
        cons.append(opt.input_range_constraint(self.sys, lo_v, hi_v))
        amp = np.flatnonzero(np.isfinite(lim.u_min) | np.isfinite(lim.u_max))
        if amp.size:
            Sel = np.zeros((amp.size, na + r + r))
            Sel[np.arange(amp.size), na + amp] = 1.0
            lo_u = np.where(np.isfinite(lim.u_min), lim.u_min, -np.inf)[amp]
            hi_u = np.where(np.isfinite(lim.u_max), lim.u_max, np.inf)[amp]
            cons.append((LinearConstraint, Sel, lo_u, hi_u))
        self._cons = cons
        self.timepts = np.arange(self.Np + 1) * self.h
        self._ctrl: Any = None  # python-control's MPC I/O system, built for the current set-point
        self._ref = np.zeros(0)  # the set-point self._ctrl was built for (none yet)
        self.decision_variables = r * self.timepts.size
        self.constraints_per_step = int(
            self.timepts.size
            * (
                np.isfinite(lim.udot_min).sum()
                + np.isfinite(lim.udot_max).sum()
                + np.isfinite(lim.u_min).sum()
                + np.isfinite(lim.u_max).sum()
            )
        )
        self._udot = np.zeros(r)

    def _build(self, ref: np.ndarray) -> None:
        import control.optimal as opt

        q, na, r = self.q, self.na, self.r
        # x0 of the quadratic cost: y part = ref; the other states carry no weight
        xr = np.zeros(na + r)
        xr[na - q : na] = ref
        cost = opt.quadratic_cost(self.sys, self._Qx, self._Ru, x0=xr, u0=np.zeros(r))
        self._ctrl = opt.create_mpc_iosystem(self.sys, self.timepts, cost, self._cons)
        self._ref = np.array(ref, copy=True)
        self._xs = np.zeros(self._ctrl.nstates)

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self.observer.reset_at_rest(y0)
        self._udot = np.zeros(self.r)
        self._ctrl = None

    def step(self, meas, r: np.ndarray) -> Move:
        X = self.observer.update(self._udot, meas.y)
        if self._ctrl is None or not np.array_equal(self._ref, r):
            self._build(np.asarray(r, dtype=float))
        x = np.concatenate([X, meas.u_prev])
        t0 = time.perf_counter()
        v = np.asarray(self._ctrl.output(0.0, self._xs, x), dtype=float).reshape(-1)
        self._xs = np.asarray(self._ctrl.dynamics(0.0, self._xs, x), dtype=float).reshape(-1)
        st = time.perf_counter() - t0
        lim = self.lim
        lo = np.maximum(lim.udot_min, (lim.u_min - meas.u_prev) / self.dt)
        hi = np.minimum(lim.udot_max, (lim.u_max - meas.u_prev) / self.dt)
        udot = np.minimum(np.maximum(v, lo), hi)
        self._udot = udot
        return Move(udot=udot, xhat=X, solved=True, status="optimal", solve_time=st)
