"""Batched closed-loop controllers: B Laguerre CMPC/IMPC loops of one structure advanced together.

Every array carries a LEADING batch axis B (the samples): estimates X̂ (B, n_a), measurements Y (B, q),
inputs (B, r). A matrix of the single controllers is *shared* (one (a, b) array) when it is identical in every
sample, else *stacked* (B, a, b) and applied with a batched matmul; the two give the same numbers.

Built from B single controllers (:meth:`BatchCMPC.from_controllers`), which must share the class
(:class:`~controllers.cmpc.CMPCController` or :class:`~controllers.impc.IMPCController`), the dimensions
(n, q, r, ΣN, constraint rows m), Δt and (IMPC) the open-loop interval n_ol. One batched step reproduces
``single.step`` per sample:

- unconstrained CMPC: u̇ = K_r r − K_x X̂;
- constrained: one batched product W·v gives η_unc, the slack γ − Mη_unc, γ and F; one mask picks the samples
  whose unconstrained optimum is infeasible (the shortcut test, batched). Only those need a QP. With ``qp=
  "batched"`` (default), the runs' QP method DAQP without options (:data:`BATCHED_QP_METHODS`; any other method,
  or options, is each run's own) and E, M shared, their QPs are first solved together by a warm-started dual active-set
  iteration on the common H = M E⁻¹ Mᵀ (each sample keeps its own working set between steps), and an answer is
  accepted only when it passes the KKT test of :func:`controllers.qp.problem.certify`'s scale
  (primal, dual and complementarity residuals ≤ ``CERT_TOL``·(1 + max(|F|, |γ|, |Eη|)), multipliers ≥ 0).
  What is not certified in ``max_rounds`` rounds goes to the sample's own controller (its own
  :class:`~controllers.qp.QPSolver`, warm start and held trajectory ζ), whose ``hold``/``soft``/``raise``
  policy then applies exactly as in a single run. With ``qp="per_sample"`` every sample that needs a QP goes
  there (QP statistics then equal a single run's too).

The η of a certified QP is the unique optimum (E = 2Ω is positive definite), so both paths give the single
controller's move to rounding; the QP statistics (iterations, time) of the batched path are its own.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.base import MoveStatus
from controllers.cmpc import CMPCController
from controllers.errors import ControllersError, DesignError
from controllers.impc import IMPCController
from controllers.observer import Observer
from controllers.qp.problem import CERT_NEG_TOL, CERT_SHIFT_TOL, CERT_TOL

__all__ = ["BATCHED_QP_METHODS", "STATUS_CODES", "BatchCMPC", "BatchIMPC", "BatchMove", "BatchObserver", "stack"]

#: per-sample status codes of :class:`BatchMove` (index → the logged status); other statuses (held, softened)
#: are in ``BatchMove.logged``
STATUS_CODES = (str(MoveStatus.UNCONSTRAINED), str(MoveStatus.OPTIMAL), str(MoveStatus.OPEN_LOOP), "other")
_UNC, _OPT, _OPEN, _OTHER = 0, 1, 2, 3
#: the batched QP path is used up to this many constraint rows (each working set's table is m×m; a REMUS
#: mission's IMPC has 80 rows: 2 fins × (u and u̇ limits, both sides) × 10 samples per open-loop interval)
BATCH_QP_MAX_ROWS = 128
#: the QP methods the batched iteration may stand in for (it returns their answer: the certified optimum)
BATCHED_QP_METHODS = ("daqp",)
#: the working-set tables kept at most (then the cache starts again: m×m floats each)
_TABLE_CACHE = 2048
#: rows i, j are parallel when |H_ij| ≥ (1 − this)·√(H_ii H_jj)
_PARALLEL_TOL = 1e-9
#: a working set whose H_WW has a reciprocal condition number below this is left to the per-sample solver
_RCOND_MIN = 1e-12


def stack(mats: Sequence[np.ndarray]) -> np.ndarray:
    """One array when every matrix is identical (shared), else the stack (B, …) (per sample).

    Parameters
    ----------
    mats : sequence of ndarray, each of shape (a, b) (or (a,))

    Returns
    -------
    ndarray
        Shape (a, b) when shared, (B, a, b) when stacked.
    """
    first = np.asarray(mats[0], dtype=float)
    if all(m is mats[0] or np.array_equal(np.asarray(m, dtype=float), first) for m in mats[1:]):
        return first.copy()
    return np.stack([np.asarray(m, dtype=float) for m in mats])


def _mv(A: np.ndarray, x: np.ndarray, shared_ndim: int = 2) -> np.ndarray:
    """A x per sample: x (B, b); A (a, b) shared or (B, a, b) stacked; returns (B, a)."""
    if A.ndim == shared_ndim:
        shared: np.ndarray = x @ A.T
        return shared
    stacked: np.ndarray = np.matmul(A, x[:, :, None])[:, :, 0]
    return stacked


def _take(A: np.ndarray, idx: np.ndarray, shared_ndim: int = 2) -> np.ndarray:
    return A if A.ndim == shared_ndim else A[idx]


class BatchObserver:
    """B sampled observers (current estimators): X̂ (B, n).

    X̂ ← (I − LC)Φ X̂ + (I − LC)Γ u̇_prev + L y per sample, as :meth:`controllers.observer.Observer.update`.

    Parameters
    ----------
    A, B, L : ndarray
        (I − LC)Φ (n, n), (I − LC)Γ (n, r), L (n, q), each shared or stacked (B, …).
    n_outputs : int
        q (the last q states of an augmented model are the outputs: :meth:`reset_at_rest`).
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, L: np.ndarray, n_outputs: int) -> None:
        self.A, self.B, self.L = A, B, L
        self.q = int(n_outputs)
        self.n = A.shape[-1]
        self.xhat: np.ndarray = np.zeros((0, self.n))

    @classmethod
    def from_observers(cls, observers: Sequence[Observer]) -> BatchObserver:
        """Stack B single observers (same state and output dimensions)."""
        n = {o.model.n for o in observers}
        q = {o.model.q for o in observers}
        if len(n) != 1 or len(q) != 1:
            raise DesignError(f"batch observer: dimensions differ (n {sorted(n)}, q {sorted(q)})")
        return cls(
            stack([o._A for o in observers]), stack([o._B for o in observers]), stack([o.L for o in observers]), q.pop()
        )

    def select(self, idx: np.ndarray) -> BatchObserver:
        """The samples ``idx`` (int array) only."""
        out = BatchObserver(_take(self.A, idx), _take(self.B, idx), _take(self.L, idx), self.q)
        out.xhat = self.xhat[idx].copy()
        return out

    def reset_at_rest(self, Y0: np.ndarray) -> None:
        """X̂ = [0; y0] per sample, Y0 (B, q)."""
        Y0 = np.asarray(Y0, dtype=float)
        self.xhat = np.zeros((Y0.shape[0], self.n))
        self.xhat[:, self.n - self.q :] = Y0

    def update(self, udot_prev: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Advance one interval with u̇_prev (B, r) and Y (B, q); returns X̂ (B, n)."""
        xhat: np.ndarray = _mv(self.A, self.xhat) + _mv(self.B, udot_prev) + _mv(self.L, Y)
        self.xhat = xhat
        return xhat


@dataclass
class BatchMove:
    """One batched step's moves and statistics (B samples).

    Attributes
    ----------
    udot : ndarray, shape (B, r)
        Input rate for [t, t + Δt).
    xhat : ndarray, shape (B, n_a)
    solved : ndarray of bool, shape (B,)
        As :attr:`controllers.base.Move.solved`.
    status : ndarray of int8, shape (B,)
        Index into :data:`STATUS_CODES`; ``"other"`` samples have their logged status in ``logged``.
    iterations, active : ndarray of int, shape (B,)
    solve_time : ndarray, shape (B,)
        s (the batched QP's time is shared equally by the samples it solved).
    ok : ndarray of bool, shape (B,)
        As :attr:`controllers.base.Move.ok`.
    logged : dict of int to str
        Sample → logged status (``"hold(infeasible)"``, ``"soft(...)"``) where status is ``"other"``.
    errors : dict of int to ControllersError
        Samples whose controller raised (the ``raise`` policy's QPFailure): their udot row is 0 and must not
        be applied; the caller stops them.
    """

    udot: np.ndarray
    xhat: np.ndarray
    solved: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    solve_time: np.ndarray
    active: np.ndarray
    ok: np.ndarray
    logged: dict[int, str] = field(default_factory=dict)
    errors: dict[int, ControllersError] = field(default_factory=dict)

    def logged_status(self, i: int) -> str:
        """Sample i's status as :meth:`controllers.base.Move.logged_status` writes it."""
        c = int(self.status[i])
        return self.logged[i] if c == _OTHER else STATUS_CODES[c]


class BatchCMPC:
    """B Laguerre CMPC loops (:class:`~controllers.cmpc.CMPCController`) advanced together.

    Build with :meth:`from_controllers`. State: X̂ (B, n + q) in :attr:`observer`, the last move u̇ (B, r),
    the held trajectories ζ (B, ΣN) and, for the batched QP, each sample's working set (B, m).

    Parameters
    ----------
    controllers : sequence of CMPCController
        The B single controllers (kept: a sample whose QP the batched path does not certify is solved by its
        own controller's :meth:`~controllers.cmpc.CMPCController.optimise`).
    qp : {"batched", "per_sample"}
        How the samples that need a QP are solved (module docstring).
    max_rounds : int
        Active-set rounds of the batched QP before the uncertified samples go to their own solver.
    """

    _cls: type = CMPCController

    def __init__(self, controllers: Sequence[CMPCController], *, qp: str = "batched", max_rounds: int = 8) -> None:
        ctrls = list(controllers)
        if not ctrls:
            raise DesignError("batch controller: no controllers")
        if qp not in ("batched", "per_sample"):
            raise DesignError(f'batch controller: qp must be "batched" or "per_sample", got {qp!r}')
        kinds = {type(c) for c in ctrls}
        if kinds != {self._cls}:
            raise DesignError(
                f"{type(self).__name__} needs {self._cls.__name__} controllers, got {sorted(k.__name__ for k in kinds)}"
            )
        d0 = ctrls[0].design
        dims = {(c.design.model.n, c.design.model.q, c.design.model.r, c.design.n_eta) for c in ctrls}
        if len(dims) != 1:
            raise DesignError(f"batch controller: dimensions (n, q, r, ΣN) differ: {sorted(dims)}")
        dts = {c.dt for c in ctrls}
        if len(dts) != 1:
            raise DesignError(f"batch controller: dt differs: {sorted(dts)}")
        rows = {0 if c.constraints is None else c.constraints.m for c in ctrls}
        if len(rows) != 1:
            raise DesignError(f"batch controller: the number of constraint rows differs: {sorted(rows)}")
        self.singles = ctrls
        self.n_samples = len(ctrls)
        self.dt = ctrls[0].dt
        self.r, self.q, self.nL = d0.model.r, d0.model.q, d0.n_eta
        self.m = rows.pop()
        self.qp_mode = qp
        self.max_rounds = int(max_rounds)
        self._compacted = False
        self._index = np.arange(len(ctrls))  # position of each current sample among ``singles``
        self.observer = BatchObserver.from_observers([c.observer for c in ctrls])
        self.Lambda0 = stack([c.design.laguerre.Lambda0 for c in ctrls])
        self.T = stack([c._T for c in ctrls])
        if self.m == 0:
            self.Kx = stack([c.design.Kx for c in ctrls])
            self.Kr = stack([c.design.Kr for c in ctrls])
            self.Hx = stack([c.design.Hx for c in ctrls])
            self.Hr = stack([c.design.Hr for c in ctrls])
        else:
            self.W = stack([c._W for c in ctrls])
            self.shortcut = np.array([c.shortcut for c in ctrls])
            E = stack([c._E for c in ctrls])
            M = stack([c.constraints.M for c in ctrls if c.constraints is not None])
            # the batched iteration stands in for DAQP only: both return the certified optimum. A run that asked
            # for another method (the thesis's Hildreth, active set, primal-dual interior point, an external solver)
            # gets it, with that method's own answers, iterations and failures, from its own solver
            # (and without options: a DAQP iteration limit or tolerance must act as it does in the single run)
            methods = {c.method for c in ctrls}
            self._batched_qp = (
                qp == "batched"
                and methods <= set(BATCHED_QP_METHODS)
                and not any(c.qp_options for c in ctrls)
                and E.ndim == 2
                and M.ndim == 2
                and self.m <= BATCH_QP_MAX_ROWS
            )
            if self._batched_qp:
                self.E, self.M = E, M
                self._G = np.linalg.solve(E, M.T)  # E⁻¹Mᵀ (ΣN, m)
                self.H = M @ self._G
                self.H = 0.5 * (self.H + self.H.T)
                # rows parallel in the metric of E⁻¹ (u̇ and u limits of one input at τ = 0): a row added to a
                # working set replaces its parallels (both tight at once is degenerate, or infeasible)
                dg = np.sqrt(np.diag(self.H))
                self._par = np.abs(self.H) >= (1.0 - _PARALLEL_TOL) * np.outer(dg, dg)
                np.fill_diagonal(self._par, False)
                # working sets are keyed by their packed bits (any m: an integer code would overflow past 63 rows)
                self._empty_key = bytes(np.packbits(np.zeros(self.m, dtype=bool)).tobytes())
                self._tables: dict[bytes, np.ndarray | None] = {self._empty_key: np.zeros((self.m, self.m))}
        self.udot = np.zeros((self.n_samples, self.r))
        self.zeta = np.zeros((self.n_samples, self.nL))
        self.has_zeta = np.zeros(self.n_samples, dtype=bool)
        self.working = np.zeros((self.n_samples, self.m), dtype=bool)

    @classmethod
    def from_controllers(cls, controllers: Sequence[CMPCController], **kw: Any) -> BatchCMPC:
        """The batch of these single controllers (matrices shared where identical, else stacked)."""
        return cls(controllers, **kw)

    # ------------------------------------------------------------------ state
    def select(self, idx: np.ndarray) -> None:
        """Keep only the current samples ``idx`` (positions in the current batch, int array), in place."""
        idx = np.asarray(idx, dtype=int)
        self._compacted = True
        self._index = self._index[idx]
        self.n_samples = idx.size
        self.observer = self.observer.select(idx)
        for name in ("Lambda0", "T", "Kx", "Kr", "Hx", "Hr", "W"):
            if hasattr(self, name):
                setattr(self, name, _take(getattr(self, name), idx))
        if self.m:
            self.shortcut = self.shortcut[idx]
        for name in ("udot", "zeta", "has_zeta", "working"):
            setattr(self, name, getattr(self, name)[idx].copy())
        self._select_extra(idx)

    def _select_extra(self, idx: np.ndarray) -> None:
        pass

    def reset(self, Y0: np.ndarray, U0: np.ndarray) -> None:
        """Every sample from rest at its measured output: X̂ = [0; y0]; Y0 (B, q), U0 (B, r).

        A batch reduced by :meth:`select` is first restored to all its samples (Y0 then has one row per single
        controller).
        """
        if self._compacted:
            type(self).__init__(self, self.singles, qp=self.qp_mode, max_rounds=self.max_rounds)
        Y0 = np.asarray(Y0, dtype=float)
        for j, i in enumerate(self._index):
            self.singles[i].reset(Y0[j], np.asarray(U0, dtype=float)[j])
        self.observer.reset_at_rest(Y0)
        B = Y0.shape[0]
        self.udot = np.zeros((B, self.r))
        self.zeta = np.zeros((B, self.nL))
        self.has_zeta = np.zeros(B, dtype=bool)
        self.working = np.zeros((B, self.m), dtype=bool)

    # ---------------------------------------------------------------- one step
    def _blank(self, B: int, code: int, solved: bool) -> BatchMove:
        return BatchMove(
            udot=self.udot,
            xhat=self.observer.xhat,
            solved=np.full(B, solved),
            status=np.full(B, code, dtype=np.int8),
            iterations=np.zeros(B, dtype=int),
            solve_time=np.zeros(B),
            active=np.zeros(B, dtype=int),
            ok=np.ones(B, dtype=bool),
        )

    def step(self, t: float, Y: np.ndarray, u_prev: np.ndarray, R: np.ndarray) -> BatchMove:
        """One sample of every loop: observer update with Y, then u̇ = Λ(0)η.

        Parameters
        ----------
        t : float
            s (for the per-sample fallback's Measurement).
        Y : ndarray, shape (B, q)
            Measured outputs.
        u_prev : ndarray, shape (B, r)
            u(t − Δt) as the actuator saturated it.
        R : ndarray, shape (B, q)
            Set-points.

        Returns
        -------
        BatchMove
        """
        X = self.observer.update(self.udot, Y)
        B = X.shape[0]
        if self.m == 0:
            self.udot = _mv(self.Kr, R) - _mv(self.Kx, X)
            return self._blank(B, _UNC, False)
        self.zeta = _mv(self.T, self.zeta)  # the held trajectories move on by Δt
        eta, mv = self._optimise(t, X, R, u_prev)
        self.udot = _mv(self.Lambda0, eta)
        mv.udot, mv.xhat = self.udot, X
        return mv

    def _unconstrained_eta(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        out: np.ndarray = _mv(self.Hr, R) - _mv(self.Hx, X)
        return out

    def _optimise(self, t: float, X: np.ndarray, R: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, BatchMove]:
        """η (B, ΣN) of every sample and the statistics, as :meth:`CMPCController.optimise` per sample."""
        B = X.shape[0]
        mv = self._blank(B, _OPT, True)
        if self.m == 0:
            return self._unconstrained_eta(X, R), mv
        nL, m = self.nL, self.m
        v = np.concatenate((X, R, u_prev, np.ones((B, 1))), axis=1)
        out = _mv(self.W, v)
        eta = out[:, :nL].copy()
        slack = out[:, nL : nL + m]
        need = ~(slack.min(axis=1) >= 0.0) | ~self.shortcut
        self.zeta[~need] = eta[~need]
        self.has_zeta[~need] = True
        idx = np.flatnonzero(need)
        if idx.size == 0:
            return eta, mv
        todo = idx
        if self._batched_qp:
            gamma = out[idx, nL + m : nL + 2 * m]
            F = out[idx, nL + 2 * m :]
            t0 = time.perf_counter()
            x, ok, rounds, nact = self._batched_solve(eta[idx], slack[idx], gamma, F, idx)
            share = (time.perf_counter() - t0) / idx.size
            done = idx[ok]
            eta[done] = x[ok]
            self.zeta[done] = x[ok]
            self.has_zeta[done] = True
            mv.iterations[done] = rounds[ok]
            mv.active[done] = nact[ok]
            mv.solve_time[done] = share
            todo = idx[~ok]
        for j in todo:  # the sample's own controller: its QPSolver, warm start, policy and ζ
            c = self.singles[self._index[j]]
            c._zeta = self.zeta[j].copy() if self.has_zeta[j] else None
            try:
                e, st = c.optimise(X[j], R[j], u_prev[j])
            except ControllersError as exc:
                mv.errors[int(j)] = exc
                eta[j] = 0.0
                continue
            eta[j] = e
            if c._zeta is not None:
                self.zeta[j] = c._zeta
                self.has_zeta[j] = True
            mv.iterations[j], mv.solve_time[j], mv.active[j] = st["iterations"], st["solve_time"], st["active"]
            mv.solved[j] = st["solved"]
            if st["status"] == MoveStatus.OPTIMAL:
                mv.status[j] = _OPT
            else:
                mv.status[j] = _OTHER
                s = str(st["status"])
                q = st["qp_status"]
                mv.logged[int(j)] = f"{s}({q})" if q is not None and s in (MoveStatus.HOLD, MoveStatus.SOFT) else s
                mv.ok[j] = (not st["solved"]) or st["status"] in (MoveStatus.OPTIMAL, MoveStatus.SINGULAR_BETA)
        return eta, mv

    def _table(self, code: bytes) -> np.ndarray | None:
        """(H_WW)⁻¹ embedded in an m×m zero matrix for the working set ``code`` (its packed bits), None when
        singular."""
        tab = self._tables.get(code)
        if tab is None and code not in self._tables:
            if len(self._tables) >= _TABLE_CACHE:
                self._tables = {self._empty_key: np.zeros((self.m, self.m))}
            w = np.flatnonzero(np.unpackbits(np.frombuffer(code, dtype=np.uint8))[: self.m])
            Hw = self.H[np.ix_(w, w)]
            tab = None
            if 1.0 / np.linalg.cond(Hw) > _RCOND_MIN:
                tab = np.zeros((self.m, self.m))
                tab[np.ix_(w, w)] = np.linalg.inv(Hw)
            self._tables[code] = tab
        return tab

    def _batched_solve(
        self, eta: np.ndarray, slack: np.ndarray, gamma: np.ndarray, F: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The QPs ½ηᵀEη + ηᵀF s.t. Mη ≤ γ of S samples by a dual active-set iteration on their working sets.

        For a working set W: λ_W = −H_WW⁻¹ s_W (s = γ − Mη_unc), η = η_unc − E⁻¹M_Wᵀλ_W. A round drops every
        row whose multiplier is negative or, when none is, adds the most violated row (in place of the rows
        parallel to it); a sample stops when neither happens, and its answer is accepted only when
        certified: every row feasible to the fast certificate's shift tolerance
        CERT_SHIFT_TOL·(‖γ‖ + max‖M_i‖·‖η‖), stationarity and complementarity ≤ CERT_TOL·(1 + max(|F|, |γ|, |Eη|)).

        Returns
        -------
        x : ndarray, shape (S, ΣN)
        ok : ndarray of bool, shape (S,)
            Certified.
        rounds, n_active : ndarray of int, shape (S,)
        """
        S, m = eta.shape[0], self.m
        Wset = self.working[idx].copy()
        lam = np.zeros((S, m))
        s_new = slack.copy()
        live = np.ones(S, dtype=bool)
        rounds = np.zeros(S, dtype=int)
        bad = np.zeros(S, dtype=bool)
        # a row is violated beyond the fast certificate's shift tolerance τ = CERT_SHIFT_TOL·(‖γ‖ + ‖M_i‖·‖η‖)
        # (tight: F can be large, and a primal test on F's scale would accept a visibly infeasible η)
        rho = float(np.sqrt((self.M * self.M).sum(axis=1).max()))
        gn = np.sqrt((gamma * gamma).sum(axis=1))

        def shift_tol(x: np.ndarray) -> np.ndarray:
            out: np.ndarray = CERT_SHIFT_TOL * (gn + rho * np.sqrt((x * x).sum(axis=1))) + 1e-300
            return out

        tol = shift_tol(eta)
        for _ in range(self.max_rounds):
            li = np.flatnonzero(live)
            if li.size == 0:
                break
            codes = np.packbits(Wset[li], axis=1)
            uniq, inv = np.unique(codes, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            tabs_all = [self._table(c.tobytes()) for c in uniq]
            tabs: list[np.ndarray] = [tb for tb in tabs_all if tb is not None]
            sing = np.array([tb is None for tb in tabs_all])
            if sing.any():
                hit = sing[inv]
                bad[li[hit]] = True
                live[li[hit]] = False
                li, inv = li[~hit], inv[~hit]
                keep = ~sing
                remap = np.cumsum(keep) - 1
                inv = remap[inv]
                if li.size == 0:
                    break
            rounds[li] += 1
            sl = slack[li]
            if len(tabs) == 1:
                lm = -(sl @ tabs[0].T)
            else:
                lm = -np.matmul(np.stack(tabs)[inv], sl[:, :, None])[:, :, 0]
            sn = sl + lm @ self.H
            lam[li], s_new[li] = lm, sn
            ws = Wset[li]
            neg = ws & (lm < -CERT_NEG_TOL * (1.0 + np.abs(lm).max(axis=1, keepdims=True)))
            viol = ~ws & (sn < -tol[li, None])
            drop, add = neg.any(axis=1), viol.any(axis=1)
            ws[neg] = False
            grow = add & ~drop  # drop first; add the most violated row when nothing was dropped
            if grow.any():
                g = np.flatnonzero(grow)
                j = np.argmin(np.where(viol[g], sn[g], np.inf), axis=1)
                ws[g] &= ~self._par[j]
                ws[g, j] = True
            Wset[li] = ws
            live[li[~(drop | add)]] = False
        lam = np.where(Wset, np.maximum(lam, 0.0), 0.0)
        x = eta - lam @ self._G.T
        # the certificate: KKT residuals at (x, λ) with the true F and γ
        Ex = x @ self.E.T
        grad = Ex + F + lam @ self.M
        res = x @ self.M.T - gamma
        scale = 1.0 + np.maximum(np.maximum(np.abs(F).max(axis=1), np.abs(gamma).max(axis=1)), np.abs(Ex).max(axis=1))
        primal = np.maximum(res.max(axis=1), 0.0)
        dual = np.abs(grad).max(axis=1)
        comp = np.abs(lam * res).max(axis=1)
        ok = ~live & ~bad & (primal <= shift_tol(x)) & (np.maximum(dual, comp) <= CERT_TOL * scale)
        w_ok = idx[ok]
        self.working[w_ok] = Wset[ok]
        self.working[idx[~ok]] = False
        return x, ok, rounds, np.count_nonzero(lam > 0.0, axis=1)


class BatchIMPC(BatchCMPC):
    """B Laguerre IMPC loops (:class:`~controllers.impc.IMPCController`): one optimisation per open-loop
    interval for all samples (the interval n_ol must be shared), P_k η played in between."""

    _cls = IMPCController

    def __init__(self, controllers: Sequence[IMPCController], **kw: Any) -> None:
        ctrls = list(controllers)
        nol = {c.samples_per_interval for c in ctrls}
        if len(nol) != 1:
            raise DesignError(f"batch IMPC: the samples per open-loop interval differ: {sorted(nol)}")
        super().__init__(ctrls, **kw)
        self.n_ol = nol.pop()
        self.play = stack([c.play for c in ctrls])  # (n_ol, r, ΣN) or (B, n_ol, r, ΣN)
        self.T_ol = stack([c._T_ol for c in ctrls])
        self.eta = np.zeros((self.n_samples, self.nL))
        self._k = 0

    def _select_extra(self, idx: np.ndarray) -> None:
        self.play = _take(self.play, idx, 3)
        self.T_ol = _take(self.T_ol, idx)
        self.eta = self.eta[idx].copy()

    def reset(self, Y0: np.ndarray, U0: np.ndarray) -> None:
        super().reset(Y0, U0)
        self.eta = np.zeros((np.asarray(Y0).shape[0], self.nL))
        self._k = 0

    def step(self, t: float, Y: np.ndarray, u_prev: np.ndarray, R: np.ndarray) -> BatchMove:
        """One fast sample of every loop (as :meth:`IMPCController.step`); shapes as :meth:`BatchCMPC.step`."""
        X = self.observer.update(self.udot, Y)
        B = X.shape[0]
        k = self._k
        if k == 0:
            if self.m:
                self.zeta = _mv(self.T_ol, self.zeta)  # the held trajectories move on by one interval
            self.eta, mv = self._optimise(t, X, R, u_prev)
        else:
            mv = self._blank(B, _OPEN, False)
        P = self.play[k] if self.play.ndim == 3 else self.play[:, k]
        self.udot = _mv(P, self.eta)
        self._k = (k + 1) % self.n_ol
        mv.udot, mv.xhat = self.udot, X
        return mv
