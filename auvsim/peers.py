"""CMPC against what a user would pick instead (issue 8): ``auvsim bench peers``.

For each plant the chapter 2/4 constrained case is run closed loop through
:func:`auvsim.runner.run` at the scenario's sampling interval Δt with the same
set-point schedule, disturbances, limits and plant:

``cmpc``
    auvsim's Laguerre CMPC (N = 3 per input, the default QP method), built from the scenario.
``discrete_daqp`` / ``discrete_osqp``
    A conventional discrete-time MPC on the same augmented model, written here. Prediction
    step h = m·Δt (stated per plant in :data:`CASES`), Np = ⌈Tp/h⌉ steps covering the same Tp,
    control horizon N_c per input (moves at the first N_c prediction steps, none after).
    The model is the *exact* sampled velocity form of what the runner applies
    (:func:`controllers.models.sampled_augmented`) with u̇ held over each prediction step (move
    blocking on the Δt grid: the runner's staircase u climbs by Δt·u̇_k at each of the m samples
    of step k), so X_{k+1} = Φᵐ X_k + (Σ_{j<m} Φʲ)Γ u̇_k exactly. Cost
    Σ_k h·[(y_k − r)ᵀQ(y_k − r) + u̇_kᵀR u̇_k], the sampled counterpart of CMPC's
    ∫(r − y)ᵀQ(r − y) + u̇ᵀRu̇ dτ with the scenario's Q and R. Limits: rate limits on every
    move (box), amplitude limits on u at the end of every moving step (u is monotone within a
    step, so the runner's samples in between hold them too). ``discrete_daqp``: condensed dense
    QP (all matrices precomputed, per step only f = F_x X̂ + F_r r and the amplitude bounds),
    the unconstrained optimum tried first exactly as CMPC does, then DAQP's native API with
    simple bounds and the last active set as warm start. ``discrete_osqp``: the sparse form
    (states and moves as variables, dynamics as equalities; scipy.sparse csc built once,
    OSQP warm-started, only q and the bounds updated per step); its applied move is clipped
    into the (box) rate/amplitude limits, which OSQP meets only to its tolerance.
    Both use the same observer (gain and exact sampled prediction) as CMPC.
``do_mpc``
    do-mpc (CasADi + IPOPT, orthogonal collocation) on the same continuous velocity-form
    model Ẋ = A X + B u̇ plus u̇ → u, horizon Np steps of h, cost ∫ as CMPC's, rate limits as
    input bounds, amplitude limits as state bounds, fed the same observer estimate.
``python_control``
    ``control.optimal.create_mpc_iosystem`` on the discrete model [X; u] at step
    max(h, Tp/:data:`PC_STEPS`) (its SLSQP with finite-difference gradients is too slow for more) with
    linear input/state range constraints (scipy SLSQP); stepped as its I/O system is
    (output + update: two optimisations per step).

Timing: wall time of every ``controller.step`` call (observer included) in the same process;
median and 99th percentile in µs. The slow peers (do-mpc, python-control) run the full
schedule when it fits ``slow_budget_s`` per run, otherwise the prefix that does; such rows
say so (``duration_s``) and carry CMPC's IAE over the same window (``cmpc_iae_same_window``).

For the discrete MPC, N_c is swept (:data:`NC_GRID`) and the smallest N_c whose total IAE
(summed over outputs) is at most 1.05 × CMPC's is reported (:func:`smallest_matching_nc`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import partial

import numpy as np
import scipy.linalg as sla

from controllers.base import Move
from controllers.constraints import Limits
from controllers.models import sampled_augmented
from controllers.observer import Observer

__all__ = ["CASES", "NC_GRID", "DiscreteMPC", "PeerCase", "format_peers", "run_peer_bench", "smallest_matching_nc"]

#: the N_c values tried, smallest first
NC_GRID = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 25, 30)

#: N_c values of the comparison sweep at h = Δt (the textbook discrete MPC)
DT_GRID = (4, 16, 32)

#: most prediction steps given to python-control (its SLSQP takes ~12 s a step at 75 steps × 2 inputs)
PC_STEPS = 15

#: IAE tolerance of the N_c match
IAE_TOL = 0.05

_BIG = 1e30  # DAQP's / OSQP's infinity


@dataclass(frozen=True)
class PeerCase:
    """One plant's benchmark case.

    Attributes
    ----------
    scenario : str
        The shipped constrained scenario.
    overrides : tuple of str
        ``--set`` overrides applied to it.
    h : float
        Prediction step of the discrete MPC / do-mpc / python-control, s (a multiple of Δt).
    """

    scenario: str
    overrides: tuple[str, ...]
    h: float


#: the three constrained cases. The tanks run is CMPC at every 0.02 s sample with the §4.6 case-8
#: limits: tanks_cmpc_baseline (CMPC, p = 1/15) plus tanks_impc_case8's limits, policy and QP options
#: (``--set controller.type=cmpc`` on the IMPC file is refused: its open_loop_interval is an IMPC key)
_TANKS_CASE8 = (
    "constraints.udot_min=[-0.009, -0.01]",
    "constraints.udot_max=[0.016, 0.02]",
    "constraints.u_min=[0.0, 0.0]",
    "constraints.u_max=[0.58, 1.532]",
    'constraints.policy="soft"',
    'qp.method="daqp"',
    "qp.options={primal_tol = 1e-10}",
)
CASES: dict[str, PeerCase] = {
    "extruder": PeerCase("extruder_cmpc_case6", (), 2.0),
    "tanks": PeerCase("tanks_cmpc_baseline", _TANKS_CASE8, 2.0),
    "copolymer": PeerCase("copolymer_cmpc_case4a", (), 1.0),
}


def smallest_matching_nc(iae_by_nc: dict[int, float], iae_ref: float, tol: float = IAE_TOL) -> int | None:
    """The smallest N_c whose total IAE is at most (1 + tol)·iae_ref, or None when none is."""
    for nc in sorted(iae_by_nc):
        v = iae_by_nc[nc]
        if v is not None and np.isfinite(v) and v <= (1.0 + tol) * iae_ref:
            return nc
    return None


# ---------------------------------------------------------------------------
# the conventional discrete-time MPC
# ---------------------------------------------------------------------------


def _held_input(Pa: np.ndarray, Ga: np.ndarray, m: int) -> np.ndarray:
    """Σ_{j<m} Paʲ Ga: the input matrix of m runner samples with the same u̇."""
    out = np.zeros_like(Ga)
    P = np.eye(Pa.shape[0])
    for _ in range(m):
        out += P @ Ga
        P = P @ Pa
    return out


class DiscreteMPC:
    """Discrete-time MPC on the exact sampled velocity-form model (module docstring).

    Parameters
    ----------
    model : LinearModel
        Plant model (A_m, B_m, C_m).
    dt : float
        Sampling interval Δt, s.
    observer_gain : ndarray, shape (n + q, q)
        The CMPC observer's gain (same estimator).
    limits : Limits
    Tp, h : float
        Horizon and prediction step, s; h is rounded to a multiple of Δt.
    n_c : int
        Moves per input.
    Q, R : ndarray
        Output and input-rate weights (q×q, r×r).
    solver : {"daqp", "osqp"}
        Dense condensed QP by DAQP or sparse QP by OSQP.
    osqp_settings : dict, optional
    """

    def __init__(
        self,
        model,
        dt: float,
        observer_gain: np.ndarray,
        limits: Limits,
        Tp: float,
        h: float,
        n_c: int,
        Q: np.ndarray,
        R: np.ndarray,
        solver: str = "daqp",
        osqp_settings: dict | None = None,
    ) -> None:
        from controllers.models import augment

        if solver not in ("daqp", "osqp"):
            raise ValueError(f'solver must be "daqp" or "osqp", got {solver!r}')
        n, r, q = model.n, model.r, model.q
        self.model, self.dt, self.solver = model, float(dt), solver
        self.m = max(1, round(h / dt))
        self.h = self.m * self.dt
        self.Np = max(1, math.ceil(Tp / self.h - 1e-9))
        self.n_c = int(min(n_c, self.Np))
        self.r, self.q, self.na = r, q, n + q
        aug = augment(model)
        self.observer = Observer(aug, observer_gain, dt, plant_model=model)
        Pa, Ga = sampled_augmented(model, dt)
        Phi = np.linalg.matrix_power(Pa, self.m)
        Gam = _held_input(Pa, Ga, self.m)
        C = aug.C
        Q = np.asarray(Q, dtype=float)
        R = np.asarray(R, dtype=float)
        lim = limits.normalized(r, q)
        self.lim = lim
        Np, Nc, na = self.Np, self.n_c, self.na
        nz = r * Nc
        self.nz = nz
        w = self.h
        # rate bounds on every move, amplitude rows u_prev + h·Σ_{j≤k} u̇_j after every moving step
        self.zlo = np.tile(np.where(np.isfinite(lim.udot_min), lim.udot_min, -_BIG), Nc)
        self.zhi = np.tile(np.where(np.isfinite(lim.udot_max), lim.udot_max, _BIG), Nc)
        amp_ch = np.flatnonzero(np.isfinite(lim.u_min) | np.isfinite(lim.u_max))
        S = self.h * np.kron(np.tril(np.ones((Nc, Nc))), np.eye(r))
        rows = np.array([k * r + j for k in range(Nc) for j in amp_ch], dtype=int)
        self.A_amp = S[rows] if rows.size else np.zeros((0, nz))
        self._amp_ch = np.array([j for _k in range(Nc) for j in amp_ch], dtype=int)
        self._alo = np.where(np.isfinite(lim.u_min), lim.u_min, -_BIG)[self._amp_ch]
        self._ahi = np.where(np.isfinite(lim.u_max), lim.u_max, _BIG)[self._amp_ch]
        self.constraints_per_step = int(
            Nc
            * (
                np.isfinite(lim.udot_min).sum()
                + np.isfinite(lim.udot_max).sum()
                + np.isfinite(lim.u_min).sum()
                + np.isfinite(lim.u_max).sum()
            )
        )
        self.decision_variables = nz if solver == "daqp" else nz + Np * na
        self._udot = np.zeros(r)
        self._r_cached = None
        if solver == "daqp":
            # condensed prediction Y = Sx X + Su z
            CPhi = [C]
            for _ in range(Np):
                CPhi.append(CPhi[-1] @ Phi)
            Sx = np.vstack(CPhi[1:])
            CPG = [c @ Gam for c in CPhi[:Np]]
            Su = np.zeros((Np * q, nz))
            for k in range(1, Np + 1):
                for j in range(min(k, Nc)):
                    Su[(k - 1) * q : k * q, j * r : (j + 1) * r] = CPG[k - 1 - j]
            # Q̄ = I_Np ⊗ hQ applied block by block (never formed: Np = Tp/Δt is thousands at h = Δt)
            QSu = np.einsum("ij,kjl->kil", self.h * Q, Su.reshape(Np, q, nz)).reshape(Np * q, nz)
            Rb = np.kron(np.eye(Nc), w * R)
            H = 2.0 * (Su.T @ QSu + Rb)
            self.H = 0.5 * (H + H.T)
            self.Fx = 2.0 * QSu.T @ Sx
            self.Fr = -2.0 * QSu.reshape(Np, q, nz).sum(axis=0).T
            cho = sla.cho_factor(self.H)
            self.Kx = sla.cho_solve(cho, self.Fx)
            self.Kr = sla.cho_solve(cho, self.Fr)
            self._sense = np.zeros(nz + self.A_amp.shape[0], dtype=np.intc)
            self._daqp_opts = {"primal_tol": 1e-10}
        else:
            self._setup_osqp(Phi, Gam, C, Q, R, w, osqp_settings)

    # --------------------------------------------------------------- sparse form
    def _setup_osqp(self, Phi, Gam, C, Q, R, w, settings) -> None:
        import osqp
        import scipy.sparse as sp

        Np, Nc, na, nz = self.Np, self.n_c, self.na, self.nz
        nx = Np * na
        Pxx = sp.kron(sp.eye(Np), sp.csc_matrix(2.0 * self.h * C.T @ Q @ C))
        Pzz = sp.kron(sp.eye(Nc), sp.csc_matrix(2.0 * w * R))
        P = sp.block_diag([Pxx, Pzz], format="csc")
        self._qx = -2.0 * self.h * C.T @ Q  # (na, q): q-vector of step k is _qx @ r
        # dynamics: X_{k+1} − Φ X_k − Γ z_k = 0 (k ≥ 1), X_1 − Γ z_0 = Φ X̂
        Ax = sp.eye(nx) - sp.kron(sp.eye(Np, k=-1), sp.csc_matrix(Phi))
        Bz = sp.kron(sp.eye(Np, Nc), sp.csc_matrix(Gam))
        Aeq = sp.hstack([Ax, -Bz])
        Abox = sp.hstack([sp.csc_matrix((nz, nx)), sp.eye(nz)])
        rows = [Aeq, Abox]
        if self.A_amp.shape[0]:
            rows.append(sp.hstack([sp.csc_matrix((self.A_amp.shape[0], nx)), sp.csc_matrix(self.A_amp)]))
        A = sp.vstack(rows, format="csc")
        self._Phi = Phi
        self._neq = nx
        l = np.concatenate([np.zeros(nx), self.zlo, self._alo])
        u = np.concatenate([np.zeros(nx), self.zhi, self._ahi])
        self._l, self._u = l, u
        self._q = np.zeros(nx + nz)
        # eps 1e-5 gives the DAQP closed loop to 0.1 % of IAE; OSQP's default infeasibility tolerance
        # (1e-4) calls about 40 % of the tanks QPs "primal infeasible" (badly scaled: levels in %, rates
        # ~0.01), so detection is made strict
        opts = {
            "verbose": False,
            "warm_starting": True,
            "polishing": False,
            "eps_abs": 1e-5,
            "eps_rel": 1e-5,
            "eps_prim_inf": 1e-12,
            "eps_dual_inf": 1e-12,
            "max_iter": 20000,
            "check_termination": 10,
        }
        opts.update(settings or {})
        self._osqp = osqp.OSQP()
        self._osqp.setup(P=sp.triu(P, format="csc"), q=self._q, A=A, l=l, u=u, **opts)
        self._amp_lo0 = self._alo.copy()
        self._amp_hi0 = self._ahi.copy()

    # --------------------------------------------------------------- protocol
    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self.observer.reset_at_rest(y0)
        self._udot = np.zeros(self.r)
        self._r_cached = None
        if self.solver == "daqp":
            self._sense[:] = 0

    def _first_move_box(self, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lim = self.lim
        lo = np.maximum(lim.udot_min, (lim.u_min - u_prev) / self.dt)
        hi = np.minimum(lim.udot_max, (lim.u_max - u_prev) / self.dt)
        return lo, hi

    def step(self, meas, r: np.ndarray) -> Move:
        X = self.observer.update(self._udot, meas.y)
        u_prev = meas.u_prev
        up = u_prev[self._amp_ch]
        alo = self._alo - up
        ahi = self._ahi - up
        solved, status, it, st, act = False, "optimal", 0, 0.0, 0
        if self.solver == "daqp":
            z = -(self.Kx @ X + self.Kr @ r)
            ok = np.all(z >= self.zlo) and np.all(z <= self.zhi)
            if ok and self.A_amp.shape[0]:
                a = self.A_amp @ z
                ok = bool(np.all(a >= alo) and np.all(a <= ahi))
            if not ok:
                import daqp

                t0 = time.perf_counter()
                f = self.Fx @ X + self.Fr @ r
                bu = np.concatenate([self.zhi, ahi])
                bl = np.concatenate([self.zlo, alo])
                z, _fv, flag, info = daqp.solve(self.H, f, self.A_amp, bu, bl, self._sense, **self._daqp_opts)
                st = time.perf_counter() - t0
                solved = True
                it = int(info.get("iterations", 0))
                lam = np.asarray(info["lam"])
                self._sense[:] = np.where(lam > 0, 1, np.where(lam < 0, 3, 0))
                act = int(np.count_nonzero(lam))
                if flag not in (1, 2) or not np.all(np.isfinite(z)):
                    status = f"daqp_exit_{flag}"
                    self._sense[:] = 0
                    z = np.zeros(self.nz)
            z0 = z[: self.r]
        else:
            s = self._osqp
            nx = self._neq
            if self._r_cached is None or not np.array_equal(self._r_cached, r):
                self._q[:nx] = np.tile(self._qx @ r, self.Np)
                self._r_cached = np.array(r, copy=True)
                qvec = self._q
            else:
                qvec = None
            b = self._Phi @ X
            self._l[: self.na] = b
            self._u[: self.na] = b
            na_amp = self._alo.size
            if na_amp:
                self._l[-na_amp:] = alo
                self._u[-na_amp:] = ahi
            t0 = time.perf_counter()
            if qvec is not None:
                s.update(q=qvec, l=self._l, u=self._u)
            else:
                s.update(l=self._l, u=self._u)
            res = s.solve()
            st = time.perf_counter() - t0
            solved = True
            it = int(res.info.iter)
            sv = res.info.status_val
            z0 = np.asarray(res.x[nx : nx + self.r], dtype=float)
            if sv not in (1, 2):  # solved / solved inaccurate; else the last iterate, clipped below
                status = f"osqp_{res.info.status}"
            if not np.all(np.isfinite(z0)):
                z0 = np.zeros(self.r)
        lo, hi = self._first_move_box(u_prev)
        udot = np.minimum(np.maximum(z0, lo), hi)
        self._udot = udot
        return Move(udot=udot, xhat=X, solved=solved, status=status, iterations=it, solve_time=st, active=act)


# ---------------------------------------------------------------------------
# do-mpc and python-control
# ---------------------------------------------------------------------------


def _import_do_mpc():
    import warnings

    try:
        with warnings.catch_warnings():  # do-mpc warns about every optional feature it lacks
            warnings.simplefilter("ignore")
            import do_mpc  # noqa: F401
    except ImportError as exc:
        return f"do-mpc is not installed (pip install 'auvsim[peers]'): {exc}"
    return None


def _import_control():
    try:
        import control
        import control.optimal  # noqa: F401
    except ImportError as exc:
        return f"python-control is not installed (pip install 'auvsim[peers]'): {exc}"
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
        lim = limits.normalized(r, q)
        self.lim = lim
        Pa, Ga = sampled_augmented(model, dt)
        Phi = np.linalg.matrix_power(Pa, self.m)
        Gam = _held_input(Pa, Ga, self.m)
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
        self._ctrl = None
        self._ref = None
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


# ---------------------------------------------------------------------------
# the benchmark
# ---------------------------------------------------------------------------


class _Timed:
    """Wraps a controller and records the wall time of every step, s."""

    def __init__(self, ctrl) -> None:
        self.ctrl = ctrl
        self.times: list[float] = []

    def reset(self, y0, u0) -> None:
        self.ctrl.reset(y0, u0)

    def step(self, meas, r):
        t0 = time.perf_counter()
        mv = self.ctrl.step(meas, r)
        self.times.append(time.perf_counter() - t0)
        return mv


def _spec(case: PeerCase):
    from auvsim.build import build
    from auvsim.scenario import load_scenario

    cfg = load_scenario(case.scenario, list(case.overrides))
    return cfg, build(cfg)


def _closed_loop(cfg: dict, spec, ctrl, duration: float | None = None):
    from auvsim.runner import run

    sim = cfg["simulation"]
    timed = _Timed(ctrl)
    traj = run(
        spec.plant,
        timed,
        duration=float(duration or sim["duration"]),
        dt=sim["dt"],
        setpoint=spec.setpoint,
        disturbances=spec.disturbances,
        noise_std=sim.get("noise_std"),
        seed=sim.get("seed", 0),
        limits=spec.limits,
    )
    return traj, np.asarray(timed.times)


def _iae(traj, k: int | None = None) -> list[float]:
    from auvsim.trajectory import step_metrics

    t = traj.t if k is None else traj.t[:k]
    return [float(step_metrics(t, traj.y[i, : t.size], traj.r[i, : t.size])["iae"]) for i in range(traj.y.shape[0])]


def _max_violation(traj) -> float:
    v = traj.violations()
    return float(max(v.values())) if v else 0.0


def _row(controller: str, n_c, times_list, traj, dv, ncons, **extra) -> dict:
    times = np.concatenate(times_list) * 1e6
    row = {
        "controller": controller,
        "n_c": n_c,
        "median_us": float(np.median(times)),
        "p99_us": float(np.percentile(times, 99)),
        "iae": _iae(traj),
        "max_violation": _max_violation(traj),
        "skipped": None,
        "decision_variables": dv,
        "constraints_per_step": ncons,
        "ratio_to_cmpc": None,
    }
    row["iae_total"] = float(sum(row["iae"]))
    qt = traj.qp_time[traj.qp_solved & (traj.qp_time > 0)] * 1e6
    row["qp_calls"] = int(qt.size)  # steps on which an optimiser ran (not the unconstrained shortcut)
    row["qp_median_us"] = float(np.median(qt)) if qt.size else 0.0
    row["samples"] = int(traj.n_samples)
    row["duration_s"] = float(traj.t[-1])
    row.update(extra)
    return row


def _skipped(controller: str, reason: str, **extra) -> dict:
    row = {
        "controller": controller,
        "n_c": None,
        "median_us": None,
        "p99_us": None,
        "iae": [],
        "max_violation": None,
        "skipped": reason,
        "decision_variables": None,
        "constraints_per_step": None,
        "ratio_to_cmpc": None,
    }
    row.update(extra)
    return row


def _weights(cfg: dict, model) -> tuple[np.ndarray, np.ndarray]:
    from controllers.cmpc import _weight

    c = cfg["controller"]
    return _weight("Q", c.get("Q"), model.q), _weight("R", c.get("R"), model.r)


def _run_slow(make, cfg, spec, cmpc_traj, budget_s: float, duration: float | None, probe: int = 2):
    """Run a slow peer: the whole schedule if it fits ``budget_s``, else the prefix that does."""
    sim = cfg["simulation"]
    full = float(duration or sim["duration"])
    dt = float(sim["dt"])
    ctrl = make()
    _, t = _closed_loop(cfg, spec, ctrl, duration=probe * dt)
    per_step = float(np.median(t))
    steps = int(budget_s / max(per_step, 1e-9))
    dur = full if steps * dt >= full else max(probe, steps) * dt
    ctrl = make()
    traj, times = _closed_loop(cfg, spec, ctrl, duration=dur)
    extra = {}
    if dur < full:
        extra["cmpc_iae_same_window"] = _iae(cmpc_traj, traj.n_samples)
        extra["note"] = (
            f"prefix of {dur:g} s of the {full:g} s run (≈{per_step * 1e3:.0f} ms/step would need "
            f"{per_step * (full / dt):.0f} s); iae over that window"
        )
    return ctrl, traj, times, extra


def run_peer_bench(
    plant: str | None = None,
    repeats: int = 1,
    *,
    duration: float | None = None,
    nc_grid: tuple[int, ...] = NC_GRID,
    dt_grid: tuple[int, ...] = DT_GRID,
    slow_budget_s: float = 60.0,
    peers: tuple[str, ...] = ("discrete", "do_mpc", "python_control"),
) -> dict:
    """CMPC against the discrete MPC (DAQP dense, OSQP sparse), do-mpc and python-control.

    Parameters
    ----------
    plant : {"extruder", "tanks", "copolymer"}, optional
        One plant (default all three).
    repeats : int
        Closed-loop runs per timed controller (per-step times are pooled).
    duration : float, optional
        Shorter run, s (the tests); default the scenario's.
    nc_grid : tuple of int
        N_c values of the sweep, smallest first; the sweep stops at the first match.
    dt_grid : tuple of int
        N_c values of the extra sweep with the textbook prediction step h = Δt (``nc_sweep_h_dt``).
    slow_budget_s : float
        Wall-time budget per do-mpc / python-control run.
    peers : tuple of str
        Which peers to run besides CMPC.

    Returns
    -------
    dict
        ``{"plants": [{"plant": ..., "rows": [...]}, ...]}`` (module docstring, issue 8).
    """
    names = [plant] if plant else list(CASES)
    for nm in names:
        if nm not in CASES:
            raise ValueError(f"unknown plant {nm!r}; choose from {sorted(CASES)}")
    out = []
    for nm in names:
        case = CASES[nm]
        cfg, spec = _spec(case)  # one plant and CMPC per case: run() resets both
        sim = cfg["simulation"]
        dt = float(sim["dt"])
        d = spec.design
        model, K = d.model, spec.observer_gain
        lim = Limits(**{k: spec.limits.get(k) for k in ("udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max")})
        Q, R = _weights(cfg, model)
        Tp = float(d.Tp)
        rows = []
        # 1. CMPC (after an untimed warm-up run that pays the imports and first-call costs)
        _closed_loop(cfg, spec, spec.controller, 20 * dt)
        times, traj_c = [], None
        for _ in range(max(1, repeats)):
            traj_c, t = _closed_loop(cfg, spec, spec.controller, duration)
            times.append(t)
        cons = spec.controller.constraints
        rows.append(
            _row(
                "cmpc",
                None,
                times,
                traj_c,
                int(d.n_eta),
                int(cons.m) if cons is not None else 0,
                N=[int(v) for v in d.laguerre.N],
                p=[float(v) for v in d.laguerre.p],
                Tp_s=Tp,
            )
        )
        ref_iae = rows[0]["iae_total"]
        if "discrete" in peers:
            sweep, iae_by, chosen = [], {}, None
            for nc in nc_grid:
                ctrl = DiscreteMPC(model, dt, K, lim, Tp, case.h, nc, Q, R, solver="daqp")
                if ctrl.n_c != nc:
                    break
                tr, t = _closed_loop(cfg, spec, ctrl, duration)
                iae_by[nc] = float(sum(_iae(tr)))
                sweep.append(
                    {
                        "n_c": nc,
                        "iae_total": iae_by[nc],
                        "median_us": float(np.median(t) * 1e6),
                        "max_violation": _max_violation(tr),
                    }
                )
                if smallest_matching_nc(iae_by, ref_iae) is not None:
                    chosen = nc
                    break
            matched = chosen is not None
            if chosen is None:
                chosen = max(iae_by) if iae_by else nc_grid[0]
            # the textbook set-up for comparison: prediction step h = Δt, moves at the first N_c samples
            sweep_dt = []
            for nc in dt_grid:
                ctrl = DiscreteMPC(model, dt, K, lim, Tp, dt, nc, Q, R, solver="daqp")
                tr, t = _closed_loop(cfg, spec, ctrl, duration)
                tot = float(sum(_iae(tr)))
                sweep_dt.append(
                    {
                        "n_c": nc,
                        "iae_total": tot,
                        "median_us": float(np.median(t) * 1e6),
                        "max_violation": _max_violation(tr),
                    }
                )
                if tot <= (1.0 + IAE_TOL) * ref_iae:
                    break
            for solver in ("daqp", "osqp"):
                times, tr, ctrl = [], None, None
                for _ in range(max(1, repeats)):
                    ctrl = DiscreteMPC(model, dt, K, lim, Tp, case.h, chosen, Q, R, solver=solver)
                    tr, t = _closed_loop(cfg, spec, ctrl, duration)
                    times.append(t)
                extra = {"h_s": ctrl.h, "Np": ctrl.Np, "iae_matched": matched}
                if solver == "daqp":
                    extra["nc_sweep"] = sweep
                    extra["nc_sweep_h_dt"] = sweep_dt
                rows.append(
                    _row(
                        f"discrete_{solver}",
                        int(chosen),
                        times,
                        tr,
                        ctrl.decision_variables,
                        ctrl.constraints_per_step,
                        **extra,
                    )
                )
        if "do_mpc" in peers:
            why = _import_do_mpc()
            if why:
                rows.append(_skipped("do_mpc", why))
            else:
                try:
                    ctrl, tr, t, extra = _run_slow(
                        partial(DoMPCController, model, dt, K, lim, Tp, case.h, Q, R),
                        cfg,
                        spec,
                        traj_c,
                        slow_budget_s,
                        duration,
                    )
                    rows.append(
                        _row(
                            "do_mpc",
                            None,
                            [t],
                            tr,
                            ctrl.decision_variables,
                            ctrl.constraints_per_step,
                            h_s=ctrl.h,
                            Np=ctrl.Np,
                            **extra,
                        )
                    )
                except Exception as exc:  # a peer that cannot run is reported, not fatal
                    rows.append(_skipped("do_mpc", f"failed: {type(exc).__name__}: {exc}"))
        if "python_control" in peers:
            why = _import_control()
            if why:
                rows.append(_skipped("python_control", why))
            else:
                try:
                    # SLSQP with finite-difference gradients grows ~cubically with the number of input
                    # values: python-control gets at most PC_STEPS prediction steps over the same Tp
                    h_pc = max(case.h, dt * math.ceil(Tp / PC_STEPS / dt - 1e-9))
                    ctrl, tr, t, extra = _run_slow(
                        partial(PythonControlMPC, model, dt, K, lim, Tp, h_pc, Q, R),
                        cfg,
                        spec,
                        traj_c,
                        slow_budget_s,
                        duration,
                    )
                    rows.append(
                        _row(
                            "python_control",
                            None,
                            [t],
                            tr,
                            ctrl.decision_variables,
                            ctrl.constraints_per_step,
                            h_s=ctrl.h,
                            Np=ctrl.Np,
                            **extra,
                        )
                    )
                except Exception as exc:
                    rows.append(_skipped("python_control", f"failed: {type(exc).__name__}: {exc}"))
        base = rows[0]["median_us"]
        for row in rows:
            if row["median_us"] is not None:
                row["ratio_to_cmpc"] = float(row["median_us"] / base)
        out.append({"plant": nm, "rows": rows})
    return {"plants": out}


def format_peers(result: dict) -> str:
    """One table per plant: controller, N_c, decision variables, constraints, µs, ratio, IAE, violation."""
    cols = ["controller", "n_c", "vars", "cons", "median_us", "p99_us", "ratio", "iae", "max_viol", "note"]
    parts = []
    for pl in result["plants"]:
        lines = []
        for r in pl["rows"]:
            if r.get("skipped"):
                lines.append([r["controller"], "-", "-", "-", "-", "-", "-", "-", "-", f"skipped: {r['skipped']}"])
                continue
            note = []
            if r.get("controller", "").startswith("discrete"):
                note.append(
                    f"h={r.get('h_s'):g}s Np={r.get('Np')}" + ("" if r.get("iae_matched", True) else " IAE NOT matched")
                )
            if r.get("note"):
                note.append(r["note"])
                if r.get("cmpc_iae_same_window"):
                    note.append("cmpc iae same window " + "/".join(f"{v:.3g}" for v in r["cmpc_iae_same_window"]))
            lines.append(
                [
                    r["controller"],
                    "-" if r["n_c"] is None else str(r["n_c"]),
                    str(r["decision_variables"]),
                    str(r["constraints_per_step"]),
                    f"{r['median_us']:.1f}",
                    f"{r['p99_us']:.1f}",
                    f"{r['ratio_to_cmpc']:.1f}x",
                    "/".join(f"{v:.4g}" for v in r["iae"]),
                    f"{r['max_violation']:.2g}",
                    "; ".join(note),
                ]
            )
        widths = [max(len(c), *(len(ln[i]) for ln in lines)) for i, c in enumerate(cols)]
        txt = [
            f"[peers: {pl['plant']}]",
            "  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)).rstrip(),
            "  ".join("-" * w for w in widths),
        ]
        txt += ["  ".join(v.ljust(w) for v, w in zip(ln, widths, strict=True)).rstrip() for ln in lines]
        for r in pl["rows"]:
            for key, what in (
                ("nc_sweep", "N_c sweep (discrete_daqp, h as above)"),
                ("nc_sweep_h_dt", "N_c sweep at h = dt (textbook)"),
            ):
                if r.get(key):
                    txt.append(
                        f"{what}: "
                        + ", ".join(f"{s['n_c']}: IAE {s['iae_total']:.4g}, {s['median_us']:.0f} us" for s in r[key])
                    )
        cm = pl["rows"][0] if pl["rows"] else {}
        if cm.get("controller") == "cmpc" and cm.get("iae_total") is not None:
            txt.append(
                f"CMPC total IAE {cm['iae_total']:.4g}; QP on {cm.get('qp_calls')} of {cm.get('samples')} "
                f"steps, QP median {cm.get('qp_median_us', 0):.1f} us"
            )
        parts.append("\n".join(txt))
    return "\n\n".join(parts)
