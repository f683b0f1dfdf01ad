"""do-mpc (CasADi + IPOPT, orthogonal collocation): the ``do_mpc`` peer of ``auvsim bench peers``.

The same continuous velocity-form model as CMPC, Ẋ = A X + B u̇ plus u̇ → u, horizon Np steps of h, cost ∫
as CMPC's, rate limits as input bounds, amplitude limits as state bounds, fed the same observer
estimate; stepped every Δt.
"""

from __future__ import annotations

import math
import time

import numpy as np

from controllers.base import Move
from controllers.constraints import Limits
from controllers.observer import Observer

__all__ = ["DoMPCController", "unavailable"]


def unavailable() -> str | None:
    """Why do-mpc cannot be used here (not installed), or None when it can."""
    import warnings

    try:
        with warnings.catch_warnings():  # do-mpc warns about every optional feature it lacks
            warnings.simplefilter("ignore")
            import do_mpc  # noqa: F401
    except ImportError as exc:
        return f"do-mpc is not installed (pip install 'auvsim[peers]'): {exc}"
    return None


class DoMPCController:
    """do-mpc on the continuous velocity-form model, stepped every Δt (module docstring)."""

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
        collocation_deg: int = 2,
    ) -> None:
        import warnings

        with warnings.catch_warnings():  # do-mpc's optional-feature and CasADi's numpy-mode notices
            warnings.simplefilter("ignore")
            self._setup(model, dt, observer_gain, limits, Tp, h, Q, R, collocation_deg)

    def _setup(self, model, dt, observer_gain, limits, Tp, h, Q, R, collocation_deg) -> None:
        import casadi
        import do_mpc

        from controllers.models import augment

        aug = augment(model)
        n, r, q = model.n, model.r, model.q
        na = n + q
        self.model, self.dt, self.r, self.na = model, float(dt), r, na
        self.m = max(1, round(h / dt))
        self.h = self.m * self.dt
        self.Np = max(1, math.ceil(Tp / self.h - 1e-9))
        self.observer = Observer(aug, observer_gain, dt, plant_model=model)
        lim = limits.normalized(r, q)
        self.lim = lim
        mdl = do_mpc.model.Model("continuous")
        X = mdl.set_variable("_x", "X", (na, 1))
        U = mdl.set_variable("_x", "u", (r, 1))
        V = mdl.set_variable("_u", "v", (r, 1))
        ref = mdl.set_variable("_tvp", "ref", (q, 1))
        mdl.set_rhs("X", aug.A @ X + aug.B @ V)
        mdl.set_rhs("u", V)
        e = aug.C @ X - ref
        Qm, Rm = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
        mdl.set_expression("stage", self.h * (e.T @ Qm @ e + V.T @ Rm @ V))
        del U  # a state (u integrates u̇), bounded below
        mdl.setup()
        mpc = do_mpc.controller.MPC(mdl)
        mpc.settings.n_horizon = self.Np
        mpc.settings.t_step = self.h
        mpc.settings.n_robust = 0
        mpc.settings.store_full_solution = False
        mpc.settings.collocation_deg = collocation_deg
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0}
        mpc.set_objective(lterm=mdl.aux["stage"], mterm=casadi.DM(0))
        mpc.set_rterm(v=np.zeros(r))  # the rate is the input; its weight is in the stage cost
        tvp = mpc.get_tvp_template()
        self._tvp, self._ref = tvp, np.zeros(q)

        def tvp_fun(_t):
            for k in range(self.Np + 1):
                tvp["_tvp", k, "ref"] = self._ref
            return tvp

        mpc.set_tvp_fun(tvp_fun)
        lo_v = np.where(np.isfinite(lim.udot_min), lim.udot_min, -np.inf)
        hi_v = np.where(np.isfinite(lim.udot_max), lim.udot_max, np.inf)
        lo_u = np.where(np.isfinite(lim.u_min), lim.u_min, -np.inf)
        hi_u = np.where(np.isfinite(lim.u_max), lim.u_max, np.inf)
        mpc.bounds["lower", "_u", "v"] = lo_v
        mpc.bounds["upper", "_u", "v"] = hi_v
        mpc.bounds["lower", "_x", "u"] = lo_u
        mpc.bounds["upper", "_x", "u"] = hi_u
        mpc.setup()
        self.mpc = mpc
        # NLP size: every collocation state and input is a variable; constraints = the collocation
        # equalities plus the finite variable bounds
        self.decision_variables = int(mpc.n_opt_x)
        lb = np.asarray(mpc._lb_opt_x.cat.full()).ravel()
        ub = np.asarray(mpc._ub_opt_x.cat.full()).ravel()
        ng = int(np.asarray(casadi.DM(mpc._nlp_cons_lb).full()).size)
        self.constraints_per_step = int(ng + np.isfinite(lb).sum() + np.isfinite(ub).sum())
        self._udot = np.zeros(r)
        self._first = True

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self.observer.reset_at_rest(y0)
        self._udot = np.zeros(self.r)
        self._first = True

    def step(self, meas, r: np.ndarray) -> Move:
        X = self.observer.update(self._udot, meas.y)
        self._ref = np.asarray(r, dtype=float)
        x0 = np.concatenate([X, meas.u_prev]).reshape(-1, 1)
        if self._first:
            self.mpc.x0 = x0
            self.mpc.set_initial_guess()
            self._first = False
        t0 = time.perf_counter()
        v = np.asarray(self.mpc.make_step(x0), dtype=float).reshape(-1)
        st = time.perf_counter() - t0
        stats = self.mpc.solver_stats
        ok = bool(stats.get("success", True))
        lim = self.lim
        lo = np.maximum(lim.udot_min, (lim.u_min - meas.u_prev) / self.dt)
        hi = np.minimum(lim.udot_max, (lim.u_max - meas.u_prev) / self.dt)
        udot = np.minimum(np.maximum(v, lo), hi)
        self._udot = udot
        return Move(
            udot=udot,
            xhat=X,
            solved=True,
            status="optimal" if ok else str(stats.get("return_status")),
            iterations=int(stats.get("iter_count", 0)),
            solve_time=st,
        )
