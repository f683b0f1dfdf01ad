"""A conventional discrete-time MPC on CMPC's augmented model: the ``discrete_daqp`` and ``discrete_osqp``
peers of ``auvsim bench peers``.

Prediction step h = m·Δt, Np = ⌈Tp/h⌉ steps covering the same Tp, control horizon N_c per input (moves
at the first N_c prediction steps, none after). The model is the *exact* sampled velocity form of what
the runner applies (:func:`controllers.models.sampled_augmented`) with u̇ held over each prediction step
(move blocking on the Δt grid: the runner's staircase u climbs by Δt·u̇_k at each of the m samples of
step k), so X_{k+1} = Φᵐ X_k + (Σ_{j<m} Φʲ)Γ u̇_k exactly (:func:`held_input`). Cost
Σ_k h·[(y_k − r)ᵀQ(y_k − r) + u̇_kᵀR u̇_k], the sampled counterpart of CMPC's ∫(r − y)ᵀQ(r − y) + u̇ᵀRu̇ dτ
with the scenario's Q and R. Limits: rate limits on every move (box), amplitude limits on u at
the end of every moving step (u is monotone within a step, so the runner's samples in between hold them
too).

``solver="daqp"``: condensed dense QP (all matrices precomputed, per step only f = F_x X̂ + F_r r and the
amplitude bounds), the unconstrained optimum tried first exactly as CMPC does, then DAQP's native API
with simple bounds and the last active set as warm start. ``solver="osqp"``: the sparse form (states and
moves as variables, dynamics as equalities; scipy.sparse csc built once, OSQP warm-started, only q and
the bounds updated per step); its applied move is clipped into the (box) rate/amplitude limits, which
OSQP meets only to its tolerance. Both use the same observer (gain and exact sampled prediction) as CMPC.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from controllers.base import Move
from controllers.constraints import Limits
from controllers.models import sampled_augmented
from controllers.observer import Observer

__all__ = ["DiscreteMPC", "InputBounds", "held_input", "input_bounds"]

_BIG = 1e30  # DAQP's / OSQP's infinity


class InputBounds(NamedTuple):
    """The rate and amplitude limits of the inputs, shape (r,) each, ±inf where a channel has none."""

    udot_min: np.ndarray
    udot_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray


def input_bounds(limits: Limits, r: int, q: int) -> InputBounds:
    """``limits.normalized(r, q)``'s input limits as float arrays."""
    lim = limits.normalized(r, q)
    return InputBounds(*(np.asarray(getattr(lim, f), dtype=float) for f in InputBounds._fields))


def held_input(Pa: np.ndarray, Ga: np.ndarray, m: int) -> np.ndarray:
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
        Gam = held_input(Pa, Ga, self.m)
        C = aug.C
        Q = np.asarray(Q, dtype=float)
        R = np.asarray(R, dtype=float)
        lim = input_bounds(limits, r, q)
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
        self._r_cached: np.ndarray | None = None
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
            ok = bool(np.all(z >= self.zlo) and np.all(z <= self.zhi))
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
