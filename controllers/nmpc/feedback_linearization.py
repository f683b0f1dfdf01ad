"""Feedback-linearisation NMPC with Laguerre functions (thesis §5.2, (5.1)–(5.14)).

The user gives ẋ = f(x, θ) + G(x, θ) u, y = h(x, θ) (sympy expressions, or callables that
can be traced with sympy symbols). :func:`linearize` finds each output's relative degree
r_i, the Lie derivatives L_f^k h_i, the coordinates z = T(x) = [h_i, L_f h_i, …,
L_f^{r_i−1} h_i]_i (5.2), α(x) = [L_f^{r_i} h_i]_i and β(x) = [L_{g_j} L_f^{r_i−1} h_i]_{ij}
(5.3–5.4), and builds the Brunovsky model ż = Az + Bv, y = Cz as a
:class:`~controllers.models.LinearModel`. :class:`FeedbackLinearizationNMPC` designs the
Laguerre CMPC of chapter 2 on it (:func:`controllers.cmpc.design`) and applies
u = β⁻¹(x)(v − α(x)) (5.5).

Interpretations (the thesis is terse or garbled here)
-----------------------------------------------------
* **Velocity form.** ``cmpc.design`` works in the augmented coordinates X = [ż; y] (2.11),
  so the Laguerre network gives v̇ and v is integrated as the thesis integrates u:
  v(t_i) = v(t_i − Δt) + Δt Λ(0)η. (5.8)–(5.9) are written in z without augmentation;
  the velocity form adds integral action, which the disturbance cases (5.2–5.5) need.
  The "Lᵀη" of (5.10)–(5.12) is read as v(t_i) = v(t_i − Δt) + Δt Λ(0)η.
* **Where the peaks come from.** The MPC is solved every ``solve_every`` samples; between
  solves v follows the Laguerre prediction and the linearising law (5.5) runs at every
  sample at the measured state. The linear QP (5.10) constrains u only at the solve instant
  (τ_i = 0, "we only impose constraints at the current time"), so u can leave its limits as x
  moves before the next solve. The nonlinear constraints (5.11)–(5.12) predict x over the hold
  by Euler steps of the closed loop, x_{j+1} = x_j + Δt[f + Gβ⁻¹(v_j − α)](x_j), and constrain
  u_j at every predicted x_j, j = 0 … ``solve_every`` (with ``solve_every = 1`` this is exactly
  (5.11)–(5.12): the current instant and the next one).
* **Anti-windup.** After the law (and any clipping or singularity policy) the integrated v is
  reset to the realised one, v = α(x) + β(x)u.
* **Disturbances θ (5.13)–(5.14).** θ are extra symbols in f, G, h, frozen while
  differentiating (as the thesis does); the controller uses θ(t) when given a function, a
  nominal constant otherwise (the "unknown" case).
* (5.16) prints A with an extra 1 in position (2, 3); the Brunovsky A for relative degrees
  (2, 1) has only A[0, 1] = 1, which is what :func:`linearize` builds.

Singular β. β is checked at every sample (its condition number). Near singularity the law
never divides: the event is recorded in ``Move.info["singular"]`` (which outputs' rows
degenerate, which states and θ appear in det β and their values) and the policy applies:
``"hold"`` keeps the last u, ``"saturate"`` uses the damped pseudo-inverse
βᵀ(ββᵀ + λ²I)⁻¹(v − α) clipped to the limits, ``"raise"`` raises :class:`SingularDecouplingError`.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize as so
import sympy as sp

from controllers.base import Measurement, Move
from controllers.cmpc import CMPCDesign, design
from controllers.errors import DesignError, ModelError
from controllers.models import LinearModel
from controllers.qp import QP, solve

__all__ = [
    "FeedbackLinearizationNMPC",
    "Linearization",
    "SingularDecouplingError",
    "SingularityReport",
    "linearize",
    "linearize_callables",
    "linearize_model",
]

CONSTRAINT_METHODS = ("linear_qp", "nonlinear_slsqp", "nonlinear_shor")
POLICIES = ("hold", "saturate", "raise")


class SingularDecouplingError(DesignError):
    """β(x) is (numerically) singular and the policy is ``"raise"``.

    Attributes
    ----------
    report : SingularityReport
    """

    def __init__(self, message: str, report: SingularityReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class SingularityReport:
    """Where and how β(x) degenerates.

    Attributes
    ----------
    t : float
        Time, s.
    cond : float
        Condition number of β (inf when exactly singular).
    sigma_min : float
        Smallest singular value of β.
    outputs : list of int
        Outputs whose rows of β make up the degenerate direction (left singular vector of σ_min).
    states : dict
        The states and θ that appear in det β, with their values at this sample.
    det_expr : str
        det β as a string (empty when m > 4, where it is not formed).
    """

    t: float
    cond: float
    sigma_min: float
    outputs: list
    states: dict
    det_expr: str = ""

    def __str__(self) -> str:
        where = ", ".join(f"{k} = {v:.4g}" for k, v in self.states.items())
        return (f"β singular at t = {self.t:.4g} s (cond = {self.cond:.3g}, σ_min = {self.sigma_min:.3g}); "
                f"degenerate rows: outputs {self.outputs}; det β = {self.det_expr or '?'} at {where}")


def _is_zero(expr: sp.Expr, syms: Sequence[sp.Symbol], rng: np.random.Generator) -> bool:
    """True when ``expr`` vanishes identically (expand, then random probes, then simplify)."""
    e = sp.expand(expr)
    if e == 0:
        return True
    free = sorted(e.free_symbols, key=str)
    if not free:
        return bool(abs(complex(e)) < 1e-14)
    fn = sp.lambdify(free, e, "numpy")
    vals = []
    with np.errstate(all="ignore"):
        for _ in range(6):
            pt = rng.uniform(0.3, 1.7, len(free)) * rng.choice([-1.0, 1.0], len(free))
            try:
                vals.append(complex(fn(*pt)))
            except (ZeroDivisionError, ValueError, TypeError):
                continue
    finite = [v for v in vals if np.isfinite(v)]
    if finite and max(abs(v) for v in finite) > 1e-10:
        return False
    return bool(sp.simplify(e) == 0)


def _lie(phi: sp.Expr, vec: sp.Matrix, x: sp.Matrix) -> sp.Expr:
    """L_vec φ = ∇φ · vec."""
    return (sp.Matrix([phi]).jacobian(x) * vec)[0, 0]


@dataclass
class Linearization:
    """The result of :func:`linearize`: symbolic pieces and their numpy functions.

    Attributes
    ----------
    x : tuple of sympy.Symbol, length n
    theta : tuple of sympy.Symbol
    f, G, h : sympy.Matrix, shapes (n, 1), (n, m), (m, 1)
    relative_degrees : tuple of int, length m
    lie : list of list of sympy.Expr
        lie[i][k] = L_f^k h_i, k = 0 … r_i.
    T : sympy.Matrix, shape (Σr, 1)
        z = T(x) (5.2).
    alpha : sympy.Matrix, shape (m, 1)
        α(x) = [L_f^{r_i} h_i] (5.3).
    beta : sympy.Matrix, shape (m, m)
        β(x) = [L_{g_j} L_f^{r_i − 1} h_i] (5.4).
    det_beta : sympy.Expr or None
        det β (formed for m ≤ 4).
    brunovsky : LinearModel
        ż = Az + Bv, y = Cz.
    """

    x: tuple
    theta: tuple
    f: sp.Matrix
    G: sp.Matrix
    h: sp.Matrix
    relative_degrees: tuple
    lie: list
    T: sp.Matrix
    alpha: sp.Matrix
    beta: sp.Matrix
    det_beta: sp.Expr | None
    brunovsky: LinearModel
    _fns: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        args = (self.x, self.theta)
        for name, expr in (("T", self.T), ("alpha", self.alpha), ("beta", self.beta), ("f", self.f),
                           ("G", self.G), ("h", self.h)):
            self._fns[name] = sp.lambdify(args, expr, "numpy", cse=True)
        self._det_syms = sorted(self.det_beta.free_symbols, key=str) if self.det_beta is not None else []
        self._index = {s: ("x", i) for i, s in enumerate(self.x)} | {s: ("theta", i) for i, s in
                                                                     enumerate(self.theta)}

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.x)

    @property
    def m(self) -> int:
        """Number of inputs (= outputs)."""
        return self.G.shape[1]

    @property
    def zero_dynamics(self) -> int:
        """n − Σr_i, the dimension of the internal (zero) dynamics."""
        return self.n - int(sum(self.relative_degrees))

    def _call(self, name: str, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return np.asarray(self._fns[name](x, theta), dtype=float)

    def z(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """z = T(x, θ), shape (Σr,)."""
        return self._call("T", x, self._th(theta)).reshape(-1)

    def alpha_beta(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """α(x, θ) shape (m,), β(x, θ) shape (m, m)."""
        th = self._th(theta)
        return self._call("alpha", x, th).reshape(-1), self._call("beta", x, th).reshape(self.m, self.m)

    def rhs(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """ẋ = f + G u of the design model, shape (n,)."""
        th = self._th(theta)
        return self._call("f", x, th).reshape(-1) + self._call("G", x, th).reshape(self.n, self.m) @ u

    def output(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """y = h(x, θ), shape (m,)."""
        return self._call("h", x, self._th(theta)).reshape(-1)

    def _th(self, theta: np.ndarray | None) -> np.ndarray:
        if theta is None:
            return np.zeros(len(self.theta))
        return np.asarray(theta, dtype=float).reshape(-1)

    def report(self, t: float, beta: np.ndarray, x: np.ndarray, theta: np.ndarray) -> SingularityReport:
        """A :class:`SingularityReport` for β at (t, x, θ)."""
        with np.errstate(all="ignore"):
            if np.all(np.isfinite(beta)):
                U, s, _ = np.linalg.svd(beta)
                smin = float(s[-1])
                cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
                w = np.abs(U[:, -1])
                outs = [int(i) for i in np.flatnonzero(w >= 0.3 * w.max())]
            else:
                smin, cond, outs = float("nan"), float("inf"), list(range(self.m))
        states = {}
        for s_ in self._det_syms:
            kind, i = self._index.get(s_, ("?", -1))
            if kind == "x":
                states[str(s_)] = float(x[i])
            elif kind == "theta":
                states[str(s_)] = float(theta[i])
        det = str(self.det_beta) if self.det_beta is not None else ""
        return SingularityReport(float(t), cond, smin, outs, states, det)


def _as_matrix(name: str, e: Any, rows: int | None = None) -> sp.Matrix:
    try:
        M = sp.Matrix(e)
    except (TypeError, ValueError, sp.SympifyError) as exc:
        raise ModelError(f"{name} must be a sympy matrix/vector expression, got {type(e).__name__}: {exc}") from None
    if rows is not None and M.shape[0] != rows:
        if M.shape == (1, rows):
            M = M.T
        else:
            raise ModelError(f"{name} must have {rows} rows, got shape {M.shape}")
    return M


def linearize(x: Sequence[sp.Symbol], f: Any, G: Any, h: Any, theta: Sequence[sp.Symbol] = (),
              *, seed: int = 0) -> Linearization:
    """Relative degrees, Lie derivatives, T(x), α(x), β(x) and the Brunovsky model.

    Parameters
    ----------
    x : sequence of n sympy symbols
        The state.
    f : sympy expressions, shape (n,) or (n, 1)
        Drift.
    G : sympy expressions, shape (n, m)
        Input vector fields g_j as columns (a length-n vector for m = 1).
    h : sympy expressions, shape (m,)
        Outputs, as many as inputs (square, as (5.4) needs).
    theta : sequence of sympy symbols, optional
        Disturbance/parameter symbols of (5.13)–(5.14), frozen while differentiating.
    seed : int
        Seed of the random probes that decide whether a Lie derivative vanishes identically.

    Returns
    -------
    Linearization

    Raises
    ------
    ModelError
        On inconsistent shapes, or symbols in f, G, h that are neither states nor θ.
    DesignError
        When an output has no relative degree ≤ n (u never reaches it), Σr_i > n, or β is
        identically singular (the outputs are not input-decoupled).
    """
    xs = tuple(x)
    n = len(xs)
    if n == 0:
        raise ModelError("linearize: the state x is empty")
    X = sp.Matrix(xs)
    fM = _as_matrix("f", f, n)
    GM = _as_matrix("G", G, n)
    if GM.shape[0] != n:
        raise ModelError(f"G must have n = {n} rows, got shape {GM.shape}")
    m = GM.shape[1]
    hM = _as_matrix("h", h)
    if hM.shape[1] != 1:
        hM = hM.T if hM.shape[0] == 1 else hM
    if hM.shape != (m, 1):
        raise ModelError(f"h must have as many outputs as G has inputs (m = {m}), got shape {hM.shape}")
    ths = tuple(theta)
    known = set(xs) | set(ths)
    for name, M in (("f", fM), ("G", GM), ("h", hM)):
        extra = {s for s in M.free_symbols if s not in known}
        if extra:
            raise ModelError(f"{name} contains symbols {sorted(map(str, extra))} that are neither states "
                             f"{[str(s) for s in xs]} nor θ {[str(s) for s in ths]}")
    rng = np.random.default_rng(seed)
    syms = list(xs) + list(ths)
    rdeg, lie, beta_rows, alpha = [], [], [], []
    for i in range(m):
        phi = hM[i, 0]
        chain = [phi]
        for k in range(1, n + 1):
            row = [_lie(phi, GM[:, j], X) for j in range(m)]
            if not all(_is_zero(e, syms, rng) for e in row):
                rdeg.append(k)
                beta_rows.append([sp.simplify(e) if len(str(e)) < 400 else e for e in row])
                a = _lie(phi, fM, X)
                alpha.append(a)
                chain.append(a)
                break
            phi = _lie(phi, fM, X)
            chain.append(phi)
        else:
            raise DesignError(f"output {i} ({hM[i, 0]}) has no relative degree ≤ n = {n}: "
                              "L_g L_f^k h is identically zero for every k < n (u never reaches it)")
        lie.append(chain)
    if sum(rdeg) > n:
        raise DesignError(f"relative degrees {rdeg} sum to more than n = {n}; the model is inconsistent")
    beta = sp.Matrix(beta_rows)
    det = None
    if m <= 4:
        det = sp.factor(sp.simplify(beta.det())) if m <= 3 else beta.det()
        if _is_zero(det, syms, rng):
            raise DesignError(f"β(x) is identically singular (det β ≡ 0) for relative degrees {rdeg}: the outputs "
                              "are not input-decoupled; dynamic extension is not implemented")
    T = sp.Matrix([lie[i][k] for i in range(m) for k in range(rdeg[i])])
    nz = int(sum(rdeg))
    A = np.zeros((nz, nz))
    B = np.zeros((nz, m))
    C = np.zeros((m, nz))
    off = 0
    for i, ri in enumerate(rdeg):
        for k in range(ri - 1):
            A[off + k, off + k + 1] = 1.0
        B[off + ri - 1, i] = 1.0
        C[i, off] = 1.0
        off += ri
    return Linearization(xs, ths, fM, GM, hM, tuple(rdeg), lie, T, sp.Matrix(alpha), beta, det,
                         LinearModel(A, B, C))


def linearize_model(model: Any) -> Linearization:
    """:func:`linearize` on anything with ``x, f, G, h`` (and optionally ``theta``) attributes,
    e.g. ``auvsim.plants.nonlinear.SymbolicModel``."""
    return linearize(model.x, model.f, model.G, model.h, getattr(model, "theta", ()))


def linearize_callables(f: Callable, G: Callable, h: Callable, n: int, n_theta: int = 0) -> Linearization:
    """:func:`linearize` for Python callables ``f(x, θ)``, ``G(x, θ)``, ``h(x, θ)``.

    The callables are traced once with sympy symbols, so they must use arithmetic and
    functions that accept sympy objects (``sympy.sin`` or ``math``-free code); numpy ufuncs
    cannot be traced.

    Raises
    ------
    ModelError
        When a callable cannot be traced.
    """
    xs = sp.symbols(f"x1:{n + 1}", real=True)
    ths = sp.symbols(f"theta1:{n_theta + 1}", real=True) if n_theta else ()
    out = []
    for name, fn in (("f", f), ("G", G), ("h", h)):
        try:
            out.append(sp.Matrix(fn(sp.Matrix(xs), sp.Matrix(ths) if ths else ())))
        except Exception as exc:  # user code: report what failed, never a bare traceback
            raise ModelError(f"{name}(x, θ) could not be traced with sympy symbols ({type(exc).__name__}: {exc}); "
                             "write it with sympy functions (sympy.sin, sympy.sqrt) or pass sympy expressions") from None
    return linearize(xs, out[0], out[1], out[2], ths)


def _limits(name: str, val: Any, m: int, default: float) -> np.ndarray:
    if val is None:
        return np.full(m, default)
    a = np.asarray(val, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(m, float(a[0]))
    if a.shape != (m,):
        raise DesignError(f"{name} must be a scalar or {m} values, got {a.size}")
    if np.any(np.isnan(a)):
        raise DesignError(f"{name} has NaN entries (use ±inf for an absent limit)")
    return a


class FeedbackLinearizationNMPC:
    """Laguerre CMPC on the Brunovsky model plus the linearising law (5.5); a Controller.

    Parameters
    ----------
    system : Linearization or model with x, f, G, h (theta)
        The design model; a SymbolicModel is linearised here.
    p, N, Tp, Q, R, alpha
        Laguerre CMPC tuning, passed to :func:`controllers.cmpc.design` (p 1/s, Tp s); Q weights
        the m outputs, R the m rates v̇.
    dt : float
        Sampling interval, s: the law runs every dt.
    u_min, u_max : array_like (m,), optional
        Input limits (±inf for none).
    constraint_method : {"linear_qp", "nonlinear_slsqp", "nonlinear_shor"}
        (5.10) as a QP at the current state, or (5.11)–(5.12) by SLSQP or the r-algorithm.
    qp_method : str
        Method for :func:`controllers.qp.solve` (linear QP, and the SLSQP warm start).
    solve_every : int
        Solve the MPC every this many samples (the law runs at every sample).
    singular_policy : {"hold", "saturate", "raise"}
    cond_max : float
        β is treated as singular above this condition number (or at σ_min < ``sigma_min``).
    sigma_min : float
        Absolute smallest singular value of β below which it is singular.
    damping : float
        λ of the damped pseudo-inverse, relative to max(σ_max, 1).
    clip : bool
        Clip u to the limits after the law (off by default so that violations are visible).
    theta : callable t -> (p,), array_like (p,) or None
        θ the controller uses: a known θ(t), a nominal constant (unknown disturbance), or
        None for zeros.
    zdot : {"model", "difference"}
        ż in X = [ż; y]: A z + B(α + βu_prev) or (z_i − z_{i−1})/Δt (offset-free under
        unmeasured input disturbances).
    optimizer_options : dict, optional
        Passed to SLSQP (``maxiter``, ``ftol``) or the r-algorithm.
    """

    def __init__(self, system: Any, p: float | Sequence[float], N: int | Sequence[int], Tp: float,
                 Q: Any = None, R: Any = None, *, dt: float, alpha: float = 0.0, u_min: Any = None,
                 u_max: Any = None, constraint_method: str = "linear_qp", qp_method: str = "daqp",
                 solve_every: int = 1, singular_policy: str = "saturate", cond_max: float = 1e8,
                 sigma_min: float = 1e-9, damping: float = 1e-3, clip: bool = False,
                 theta: Callable[[float], Any] | Any = None, zdot: str = "model",
                 optimizer_options: dict | None = None) -> None:
        self.lin = system if isinstance(system, Linearization) else linearize_model(system)
        m = self.lin.m
        if not (isinstance(dt, int | float) and dt > 0 and np.isfinite(dt)):
            raise DesignError(f"dt must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        if constraint_method not in CONSTRAINT_METHODS:
            raise DesignError(f"constraint_method must be one of {CONSTRAINT_METHODS}, got {constraint_method!r}")
        if singular_policy not in POLICIES:
            raise DesignError(f"singular_policy must be one of {POLICIES}, got {singular_policy!r}")
        if zdot not in ("model", "difference"):
            raise DesignError(f'zdot must be "model" or "difference", got {zdot!r}')
        if not (isinstance(solve_every, int) and solve_every >= 1):
            raise DesignError(f"solve_every must be an integer ≥ 1, got {solve_every!r}")
        self.u_min = _limits("u_min", u_min, m, -np.inf)
        self.u_max = _limits("u_max", u_max, m, np.inf)
        if np.any(self.u_min > self.u_max):
            raise DesignError(f"u_min {self.u_min} exceeds u_max {self.u_max}")
        self.constrained = bool(np.any(np.isfinite(self.u_min)) or np.any(np.isfinite(self.u_max)))
        self.constraint_method = constraint_method
        self.qp_method = qp_method
        self.solve_every = solve_every
        self.policy = singular_policy
        self.cond_max, self.sigma_min, self.damping = float(cond_max), float(sigma_min), float(damping)
        self.clip = bool(clip)
        self.zdot_mode = zdot
        self.options = dict(optimizer_options or {})
        if callable(theta):
            self._theta = theta
        else:
            th0 = self.lin._th(theta)
            if th0.shape != (len(self.lin.theta),):
                raise DesignError(f"theta must have {len(self.lin.theta)} values, got {th0.shape}")
            self._theta = lambda t: th0
        self.design: CMPCDesign = design(self.lin.brunovsky, p, N, Tp, Q, R, alpha=alpha)
        # whitening η = L⁻ᵀξ with E = LLᵀ: the QPs are solved in ξ (Hessian I), because E is
        # ill-conditioned for integrator chains over long horizons (cond ≈ 1e12 for (5.15), Tp = 150)
        Lc = np.linalg.cholesky(self.design.hessian)
        self._Linv_T = np.linalg.inv(Lc).T
        self._build_jacobians()
        lag = self.design.laguerre
        # Δt·Λ(jΔt) for j = 0 … solve_every (the v increments over the hold and one beyond)
        self._steps = np.stack([self.dt * lag.Lambda(j * self.dt) for j in range(solve_every + 1)])
        self._shor = None
        if constraint_method == "nonlinear_shor":
            try:
                self._shor = importlib.import_module("controllers.qp.shor").r_algorithm
            except (ImportError, AttributeError):
                raise DesignError("constraint_method='nonlinear_shor' needs controllers.qp.shor.r_algorithm, "
                                  "which is not available yet; use 'nonlinear_slsqp'") from None
        self.events: list[SingularityReport] = []
        self.reset(np.zeros(m), np.zeros(m))

    # -- Controller protocol -------------------------------------------------------------
    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start a run at input u0 (m,); v is initialised from the first state measured."""
        self.u = np.asarray(u0, dtype=float).reshape(-1).copy()
        self.v: np.ndarray | None = None
        self.eta = np.zeros(self.design.n_eta)
        self._j = 0
        self._z_prev: np.ndarray | None = None
        self.events = []

    def _beta_ok(self, beta: np.ndarray) -> bool:
        if not np.all(np.isfinite(beta)):
            return False
        s = np.linalg.svd(beta, compute_uv=False)
        return bool(s[-1] > self.sigma_min and s[0] <= self.cond_max * s[-1])

    def _damped(self, a: np.ndarray, b: np.ndarray, v: np.ndarray) -> np.ndarray:
        bb = np.where(np.isfinite(b), b, 0.0)
        lam = self.damping * max(float(np.linalg.norm(bb, 2)), 1.0)
        rhs = np.where(np.isfinite(a), v - a, 0.0)
        return bb.T @ np.linalg.solve(bb @ bb.T + lam**2 * np.eye(len(v)), rhs)

    def law(self, x: np.ndarray, v: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """u = β⁻¹(x)(v − α(x)) (5.5) for a regular β; damped pseudo-inverse otherwise, shape (m,)."""
        with np.errstate(all="ignore"):
            a, b = self.lin.alpha_beta(x, theta)
        if self._beta_ok(b) and np.all(np.isfinite(a)):
            return np.linalg.solve(b, v - a)
        return self._damped(a, b, v)

    def _build_jacobians(self) -> None:
        """Lambdify ∂α/∂x, ∂β/∂x, ∂f/∂x, ∂G/∂x once, for the sensitivities of (5.11)."""
        lin = self.lin
        X = sp.Matrix(lin.x)
        args = (lin.x, lin.theta)
        n, m = lin.n, lin.m
        self._Ja = sp.lambdify(args, lin.alpha.jacobian(X), "numpy", cse=True)
        self._Jf = sp.lambdify(args, lin.f.jacobian(X), "numpy", cse=True)
        self._Jb = sp.lambdify(args, [lin.beta.diff(xk) for xk in lin.x], "numpy", cse=True)
        self._JG = sp.lambdify(args, [lin.G.diff(xk) for xk in lin.x], "numpy", cse=True)
        self._nm = (n, m)

    def _inverse(self, b: np.ndarray) -> np.ndarray:
        """β⁻¹, or the damped pseudo-inverse when β is singular (never divides by zero)."""
        if self._beta_ok(b):
            return np.linalg.inv(b)
        bb = np.where(np.isfinite(b), b, 0.0)
        lam = self.damping * max(float(np.linalg.norm(bb, 2)), 1.0)
        return bb.T @ np.linalg.inv(bb @ bb.T + lam**2 * np.eye(bb.shape[0]))

    def _predict_u(self, eta: np.ndarray, x: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """u_j along the Euler-predicted closed loop (5.11) and ∂u_j/∂η, j = 0 … solve_every.

        Returns
        -------
        U : ndarray, shape (k+1, m)
        dU : ndarray, shape (k+1, m, ΣN)
        """
        n, m = self._nm
        k = self.solve_every
        ne = eta.size
        U = np.empty((k + 1, m))
        dU = np.empty((k + 1, m, ne))
        v = self.v.copy()  # type: ignore[union-attr]
        S = np.zeros((m, ne))
        xj = x.copy()
        dx = np.zeros((n, ne))
        lin = self.lin
        with np.errstate(all="ignore"):
            for j in range(k + 1):
                th = np.asarray(self._theta(t + j * self.dt), dtype=float).reshape(-1)
                S = S + self._steps[j]
                v = v + self._steps[j] @ eta
                a, b = lin.alpha_beta(xj, th)
                Binv = self._inverse(b)
                uj = Binv @ (v - a)
                Jb = np.asarray(self._Jb(xj, th), dtype=float).reshape(n, m, m)
                D = np.einsum("kij,j->ik", Jb, uj)
                Ja = np.asarray(self._Ja(xj, th), dtype=float).reshape(m, n)
                du = Binv @ (S - (Ja + D) @ dx)
                U[j], dU[j] = uj, du
                if j < k:
                    G = np.asarray(lin._fns["G"](xj, th), dtype=float).reshape(n, m)
                    JG = np.asarray(self._JG(xj, th), dtype=float).reshape(n, n, m)
                    H = np.einsum("kij,j->ik", JG, uj)
                    Jf = np.asarray(self._Jf(xj, th), dtype=float).reshape(n, n)
                    xdot = lin._fns["f"](xj, th)
                    xj = xj + self.dt * (np.asarray(xdot, dtype=float).reshape(-1) + G @ uj)
                    dx = dx + self.dt * ((Jf + H) @ dx + G @ du)
        if not (np.all(np.isfinite(U)) and np.all(np.isfinite(dU))):
            U = np.where(np.isfinite(U), U, 1e12)
            dU = np.where(np.isfinite(dU), dU, 0.0)
        return U, dU

    def _solve(self, X: np.ndarray, r: np.ndarray, x: np.ndarray, t: float, a: np.ndarray, b: np.ndarray,
               b_ok: bool) -> tuple[np.ndarray, dict]:
        d = self.design
        E, F = d.hessian, d.linear_term(X, r)
        if not self.constrained:
            return d.eta(X, r), {"status": "unconstrained", "iterations": 0}
        info: dict = {}
        eta_lin = None
        if b_ok:
            # (5.10) at τ = 0: u = β⁻¹(v_prev + ΔtΛ(0)η − α)
            W = np.linalg.solve(b, self._steps[0])
            c = np.linalg.solve(b, self.v - a)  # type: ignore[operator]
            M = np.vstack([W, -W])
            g = np.concatenate([self.u_max - c, -self.u_min + c])
            keep = np.isfinite(g)
            Li = self._Linv_T
            res = solve(QP(np.eye(E.shape[0]), Li.T @ F, M[keep] @ Li, g[keep]), method=self.qp_method)
            eta_lin = Li @ res.x
            info = {"status": str(res.status), "iterations": int(res.iterations), "active": int(np.sum(
                M[keep] @ eta_lin >= g[keep] - 1e-9))}
        else:
            eta_lin = d.eta(X, r)
            info = {"status": "singular_beta", "iterations": 0}
        if self.constraint_method == "linear_qp":
            return eta_lin, info
        lo, hi = self.u_min, self.u_max
        fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
        Li = self._Linv_T
        Fw = Li.T @ F
        cache: dict = {}

        def cons_both(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = xi.tobytes()
            if key not in cache:
                cache.clear()
                U, dU = self._predict_u(Li @ xi, x, t)
                g = np.concatenate([(hi - U)[:, fin_hi].ravel(), (U - lo)[:, fin_lo].ravel()])
                J = np.concatenate([-dU[:, fin_hi, :].reshape(-1, dU.shape[2]),
                                    dU[:, fin_lo, :].reshape(-1, dU.shape[2])]) @ Li
                cache[key] = (g, J)
            return cache[key]

        xi0 = np.linalg.solve(Li, eta_lin)
        if self.constraint_method == "nonlinear_slsqp":
            opts = {"maxiter": 100, "ftol": 1e-12} | self.options
            sol = so.minimize(lambda e: (0.5 * e @ e + Fw @ e, e + Fw), xi0, jac=True, method="SLSQP",
                              constraints=[{"type": "ineq", "fun": lambda e: cons_both(e)[0],
                                            "jac": lambda e: cons_both(e)[1]}], options=opts)
            eta = Li @ sol.x if np.all(np.isfinite(sol.x)) else eta_lin
            return eta, {"status": "optimal" if sol.success else f"slsqp: {sol.message}",
                         "iterations": int(sol.nit)}
        # r-algorithm on the exact penalty ½ξᵀξ + F'ᵀξ + μ Σ max(0, −g(ξ))
        mu = float(self.options.get("penalty", 1e3 * max(1.0, float(np.abs(Fw).max()))))
        opts = {k: v for k, v in self.options.items() if k != "penalty"}

        def f_and_subgrad(xi: np.ndarray) -> tuple[float, np.ndarray]:
            g0, J = cons_both(np.asarray(xi, dtype=float))
            viol = g0 < 0
            val = 0.5 * xi @ xi + Fw @ xi - mu * float(np.sum(g0[viol]))
            grad = xi + Fw - mu * J[viol].sum(axis=0)
            return float(val), grad

        res = self._shor(f_and_subgrad, xi0, **opts)  # type: ignore[misc]
        x_opt = getattr(res, "x", res[0] if isinstance(res, tuple) else res)
        xi = np.asarray(x_opt, dtype=float).reshape(-1)
        eta = Li @ xi if np.all(np.isfinite(xi)) else eta_lin
        return eta, {"status": str(getattr(res, "status", "done")), "iterations": int(getattr(res, "iterations", 0))}

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: the measured state ``meas.x`` (n,) is required; returns Move(u=(m,))."""
        t0 = time.perf_counter()
        if meas.x is None:
            raise DesignError("FeedbackLinearizationNMPC needs the plant state (Measurement.x); "
                              "this plant does not expose it")
        x = np.asarray(meas.x, dtype=float).reshape(-1)
        if x.shape != (self.lin.n,):
            raise DesignError(f"state must have shape ({self.lin.n},), got {x.shape}")
        m = self.lin.m
        r = np.asarray(r, dtype=float).reshape(-1)
        if r.shape != (m,):
            raise DesignError(f"set-point must have shape ({m},), got {r.shape}")
        t = float(meas.t)
        th = np.asarray(self._theta(t), dtype=float).reshape(-1)
        with np.errstate(all="ignore"):
            z = self.lin.z(x, th)
            a, b = self.lin.alpha_beta(x, th)
        b_ok = self._beta_ok(b) and bool(np.all(np.isfinite(a)))
        if self.v is None:
            self.v = np.where(np.isfinite(a), a + np.where(np.isfinite(b), b, 0.0) @ self.u, 0.0)
        info: dict = {}
        solved = False
        if self._j % self.solve_every == 0:
            A, B = self.lin.brunovsky.A, self.lin.brunovsky.B
            if self.zdot_mode == "difference" and self._z_prev is not None:
                zd = (z - self._z_prev) / self.dt
            else:
                zd = A @ z + B @ self.v
            y = np.asarray(meas.y, dtype=float).reshape(-1) if meas.y is not None else self.lin.brunovsky.C @ z
            X = np.concatenate([zd, y])
            self.eta, info = self._solve(X, r, x, t, a, b, b_ok)
            self._j = 0
            solved = True
        self._z_prev = z
        v_cmd = self.v + self._steps[min(self._j, self.solve_every)] @ self.eta
        self._j += 1
        if b_ok:
            u = np.linalg.solve(b, v_cmd - a)
        else:
            rep = self.lin.report(t, b, x, th)
            self.events.append(rep)
            info["singular"] = rep
            if self.policy == "raise":
                raise SingularDecouplingError(str(rep), rep)
            if self.policy == "hold":
                u = self.u.copy()
            else:
                u = np.clip(self._damped(a, b, v_cmd), self.u_min, self.u_max)
        if self.clip:
            u = np.clip(u, self.u_min, self.u_max)
        viol = float(np.max(np.concatenate([u - self.u_max, self.u_min - u, [0.0]])))
        info["violation"] = viol
        info["v"] = v_cmd
        self.u = u
        with np.errstate(all="ignore"):
            v_real = a + b @ u
        self.v = np.where(np.isfinite(v_real), v_real, v_cmd) if b_ok else v_cmd
        return Move(u=u.copy(), solved=solved, status=str(info.get("status", "law")),
                    iterations=int(info.get("iterations", 0)), solve_time=time.perf_counter() - t0,
                    active=int(info.get("active", 0)), info=info)
