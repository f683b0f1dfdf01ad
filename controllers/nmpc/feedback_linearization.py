"""Feedback-linearisation NMPC with Laguerre functions (thesis §5.2, (5.1)–(5.14)).

The user gives ẋ = f(x, θ) + G(x, θ) u, y = h(x, θ) as sympy expressions (:func:`linearize`,
:func:`linearize_model`), as callables that can be traced with sympy symbols
(:func:`linearize_callables`), or as numpy callables plus ∂h/∂x (and optionally ∂f/∂x)
(:class:`NumericLinearization`, central differences for the higher Lie derivatives; slow and
less accurate beyond relative degree 2). :func:`linearize` finds each output's relative degree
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

Per-step ``Move.info``: ``"v"`` (the v the law inverted), ``"violation"`` (max limit excess of u,
0 inside), ``"singular"`` (a :class:`SingularityReport`, only when β was singular),
``"nonlinear"`` (``"linear_qp_feasible"`` when the linear-QP optimum already met (5.12)).
Expressions are lambdified once (numpy backend, common subexpressions eliminated).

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
from controllers.constraints import limit_vector
from controllers.errors import DesignError, ModelError
from controllers.models import LinearModel
from controllers.qp import QP, solve

__all__ = [
    "FeedbackLinearizationNMPC",
    "Linearization",
    "NumericLinearization",
    "SingularDecouplingError",
    "SingularityReport",
    "brunovsky_model",
    "linearize",
    "linearize_callables",
    "linearize_model",
]

CONSTRAINT_METHODS = ("linear_qp", "nonlinear_slsqp", "nonlinear_shor")
POLICIES = ("hold", "saturate", "raise")


def brunovsky_model(relative_degrees: tuple[int, ...] | list[int]) -> LinearModel:
    """ż = Az + Bv, y = Cz: one chain of ρ_i integrators per output (Σρ_i states, m inputs and outputs)."""
    rdeg = [int(r) for r in relative_degrees]
    nz, m = sum(rdeg), len(rdeg)
    A, B, C = np.zeros((nz, nz)), np.zeros((nz, m)), np.zeros((m, nz))
    off = 0
    for i, ri in enumerate(rdeg):
        for k in range(ri - 1):
            A[off + k, off + k + 1] = 1.0
        B[off + ri - 1, i] = 1.0
        C[i, off] = 1.0
        off += ri
    return LinearModel(A, B, C)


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
        return (
            f"β singular at t = {self.t:.4g} s (cond = {self.cond:.3g}, σ_min = {self.sigma_min:.3g}); "
            f"degenerate rows: outputs {self.outputs}; det β = {self.det_expr or '?'} at {where}"
        )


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
        for name, expr in (
            ("T", self.T),
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("f", self.f),
            ("G", self.G),
            ("h", self.h),
        ):
            self._fns[name] = sp.lambdify(args, expr, "numpy", cse=True)
        self._det_syms = sorted(self.det_beta.free_symbols, key=str) if self.det_beta is not None else []
        self._index = {s: ("x", i) for i, s in enumerate(self.x)} | {s: ("theta", i) for i, s in enumerate(self.theta)}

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

    def f_G(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """f(x, θ) shape (n,) and G(x, θ) shape (n, m)."""
        th = self._th(theta)
        return self._call("f", x, th).reshape(-1), self._call("G", x, th).reshape(self.n, self.m)

    def jacobians(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """∂α/∂x (m, n), ∂β/∂x (n, m, m), ∂f/∂x (n, n), ∂G/∂x (n, n, m) (lambdified on first use)."""
        if "Ja" not in self._fns:
            X = sp.Matrix(self.x)
            args = (self.x, self.theta)
            self._fns["Ja"] = sp.lambdify(args, self.alpha.jacobian(X), "numpy", cse=True)
            self._fns["Jf"] = sp.lambdify(args, self.f.jacobian(X), "numpy", cse=True)
            self._fns["Jb"] = sp.lambdify(args, [self.beta.diff(xk) for xk in self.x], "numpy", cse=True)
            self._fns["JG"] = sp.lambdify(args, [self.G.diff(xk) for xk in self.x], "numpy", cse=True)
        th = self._th(theta)
        n, m = self.n, self.m
        return (
            self._call("Ja", x, th).reshape(m, n),
            self._call("Jb", x, th).reshape(n, m, m),
            self._call("Jf", x, th).reshape(n, n),
            self._call("JG", x, th).reshape(n, n, m),
        )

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


def linearize(
    x: Sequence[sp.Symbol], f: Any, G: Any, h: Any, theta: Sequence[sp.Symbol] = (), *, seed: int = 0
) -> Linearization:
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
            raise ModelError(
                f"{name} contains symbols {sorted(map(str, extra))} that are neither states "
                f"{[str(s) for s in xs]} nor θ {[str(s) for s in ths]}"
            )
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
            raise DesignError(
                f"output {i} ({hM[i, 0]}) has no relative degree ≤ n = {n}: "
                "L_g L_f^k h is identically zero for every k < n (u never reaches it)"
            )
        lie.append(chain)
    if sum(rdeg) > n:
        raise DesignError(f"relative degrees {rdeg} sum to more than n = {n}; the model is inconsistent")
    beta = sp.Matrix(beta_rows)
    det = None
    if m <= 4:
        det = sp.factor(sp.simplify(beta.det())) if m <= 3 else beta.det()
        if _is_zero(det, syms, rng):
            raise DesignError(
                f"β(x) is identically singular (det β ≡ 0) for relative degrees {rdeg}: "
                "the outputs "
                "are not input-decoupled; dynamic extension is not implemented"
            )
    T = sp.Matrix([lie[i][k] for i in range(m) for k in range(rdeg[i])])
    return Linearization(xs, ths, fM, GM, hM, tuple(rdeg), lie, T, sp.Matrix(alpha), beta, det, brunovsky_model(rdeg))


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
            raise ModelError(
                f"{name}(x, θ) could not be traced with sympy symbols ({type(exc).__name__}: "
                f"{exc}); write it with sympy functions (sympy.sin, sympy.sqrt) or pass sympy "
                "expressions"
            ) from None
    return linearize(xs, out[0], out[1], out[2], ths)


def _central(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float) -> np.ndarray:
    """Central-difference Jacobian of ``fun`` at x: shape fun(x).shape + (n,)."""
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = eps * max(1.0, abs(x[k]))
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * e[k]))
    return np.stack(cols, axis=-1)


class NumericLinearization:
    """Feedback linearisation from callables: f(x), G(x), h(x) and the Jacobian ∂h/∂x.

    L_f h = (∂h/∂x) f and L_g h = (∂h/∂x) G are exact; each further Lie derivative
    differentiates the previous one by central differences (step ``eps``), so the error grows
    by about 1/eps per order: accurate to ~1e-7 for relative degree ≤ 2, usable for 3, and
    a sympy model (:func:`linearize`) is the better choice beyond. Relative degrees are
    decided at the probe states (a Lie derivative counts as zero when it is below ``tol``
    at all of them). The interface is that of :class:`Linearization`.

    Parameters
    ----------
    f, G, h : callable
        x (n,) -> f (n,), G (n, m), h (m,); with ``n_theta > 0`` they take (x, θ).
    jac_h : callable
        x -> ∂h/∂x, shape (m, n) (same signature as h).
    n : int
        Number of states.
    jac_f : callable, optional
        x -> ∂f/∂x (n, n); central differences otherwise.
    x_probe : array_like, shape (k, n), optional
        States at which relative degrees are decided (default: 5 random states in [−1, 1]ⁿ).
    eps, tol : float
        Difference step (relative) and zero threshold.
    n_theta : int
        Number of θ parameters.
    """

    def __init__(
        self,
        f: Callable,
        G: Callable,
        h: Callable,
        jac_h: Callable,
        n: int,
        *,
        jac_f: Callable | None = None,
        x_probe: Any = None,
        eps: float = 1e-5,
        tol: float = 1e-7,
        n_theta: int = 0,
    ) -> None:
        self.n = int(n)
        self.theta = tuple(range(n_theta))
        wrap = (lambda fn: fn) if n_theta else (lambda fn: lambda x, th: fn(x))
        self._f = wrap(f)
        self._Gf = wrap(G)
        self._h = wrap(h)
        self._jh = wrap(jac_h)
        self._jf = wrap(jac_f) if jac_f is not None else None
        self.eps = float(eps)
        x0 = np.zeros(self.n)
        th0 = np.zeros(n_theta)
        try:
            G0 = np.asarray(self._Gf(x0, th0), dtype=float).reshape(self.n, -1)
            h0 = np.asarray(self._h(x0, th0), dtype=float).reshape(-1)
        except Exception as exc:  # user code: say which callable failed
            raise ModelError(f"G(x) or h(x) failed at x = 0: {type(exc).__name__}: {exc}") from None
        self._m = G0.shape[1]
        if h0.size != self._m:
            raise ModelError(f"h must have as many outputs as G has inputs (m = {self._m}), got {h0.size}")
        probes = (
            np.random.default_rng(0).uniform(-1, 1, (5, self.n))
            if x_probe is None
            else np.atleast_2d(np.asarray(x_probe, dtype=float))
        )
        rdeg = []
        for i in range(self._m):
            for k in range(1, self.n + 1):
                vals = [np.abs(self._grad(i, k - 1, xp, th0) @ self._G(xp, th0)).max() for xp in probes]
                if max(vals) > tol:
                    rdeg.append(k)
                    break
            else:
                raise DesignError(f"output {i} has no relative degree ≤ n = {self.n} at the probe states")
        if sum(rdeg) > self.n:
            raise DesignError(f"relative degrees {rdeg} sum to more than n = {self.n}")
        self.relative_degrees = tuple(rdeg)
        self.brunovsky = brunovsky_model(rdeg)

    @property
    def m(self) -> int:
        """Number of inputs (= outputs)."""
        return self._m

    @property
    def zero_dynamics(self) -> int:
        """n − Σr_i."""
        return self.n - int(sum(self.relative_degrees))

    def _th(self, theta: np.ndarray | None) -> np.ndarray:
        return np.zeros(len(self.theta)) if theta is None else np.asarray(theta, dtype=float).reshape(-1)

    def _G(self, x: np.ndarray, th: np.ndarray) -> np.ndarray:
        return np.asarray(self._Gf(x, th), dtype=float).reshape(self.n, self._m)

    def _phi(self, i: int, k: int, x: np.ndarray, th: np.ndarray) -> float:
        """L_f^k h_i(x)."""
        if k == 0:
            return float(np.asarray(self._h(x, th), dtype=float).reshape(-1)[i])
        return float(self._grad(i, k - 1, x, th) @ np.asarray(self._f(x, th), dtype=float).reshape(-1))

    def _grad(self, i: int, k: int, x: np.ndarray, th: np.ndarray) -> np.ndarray:
        """∇L_f^k h_i(x), shape (n,)."""
        if k == 0:
            return np.asarray(self._jh(x, th), dtype=float).reshape(self._m, self.n)[i]
        return _central(lambda xx: self._phi(i, k, xx, th), x, self.eps)

    def z(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """z = T(x), shape (Σr,)."""
        th = self._th(theta)
        return np.array([self._phi(i, k, x, th) for i, r in enumerate(self.relative_degrees) for k in range(r)])

    def alpha_beta(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """α (m,), β (m, m)."""
        th = self._th(theta)
        Gx = self._G(x, th)
        a = np.array([self._phi(i, r, x, th) for i, r in enumerate(self.relative_degrees)])
        b = np.array([self._grad(i, r - 1, x, th) @ Gx for i, r in enumerate(self.relative_degrees)])
        return a, b

    def f_G(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """f (n,), G (n, m)."""
        th = self._th(theta)
        return np.asarray(self._f(x, th), dtype=float).reshape(-1), self._G(x, th)

    def rhs(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """f + G u, shape (n,)."""
        fx, Gx = self.f_G(x, theta)
        return fx + Gx @ u

    def output(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """h(x), shape (m,)."""
        return np.asarray(self._h(x, self._th(theta)), dtype=float).reshape(-1)

    def jacobians(self, x: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """∂α/∂x (m, n), ∂β/∂x (n, m, m), ∂f/∂x (n, n), ∂G/∂x (n, n, m), by central differences."""
        th = self._th(theta)
        eps = self.eps
        Ja = _central(lambda xx: self.alpha_beta(xx, th)[0], x, eps)
        Jb = np.moveaxis(_central(lambda xx: self.alpha_beta(xx, th)[1], x, eps), -1, 0)
        Jf = (
            np.asarray(self._jf(x, th), dtype=float).reshape(self.n, self.n)
            if self._jf is not None
            else _central(lambda xx: np.asarray(self._f(xx, th), dtype=float).reshape(-1), x, eps)
        )
        JG = np.moveaxis(_central(lambda xx: self._G(xx, th), x, eps), -1, 0)
        return Ja, Jb, Jf, JG

    def report(self, t: float, beta: np.ndarray, x: np.ndarray, theta: np.ndarray) -> SingularityReport:
        """Like :meth:`Linearization.report`; the states are those that move det β the most."""
        th = self._th(theta)
        with np.errstate(all="ignore"):
            U, sv, _ = np.linalg.svd(np.where(np.isfinite(beta), beta, 0.0))
            w = np.abs(U[:, -1])
            gd = np.abs(_central(lambda xx: np.linalg.det(self.alpha_beta(xx, th)[1]), x, self.eps))
        top = np.flatnonzero(gd >= 0.1 * gd.max()) if gd.max() > 0 else np.arange(self.n)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        return SingularityReport(
            float(t),
            cond,
            float(sv[-1]),
            [int(i) for i in np.flatnonzero(w >= 0.3 * w.max())],
            {f"x[{k}]": float(x[k]) for k in top},
            "",
        )


class FeedbackLinearizationNMPC:
    """Laguerre CMPC on the Brunovsky model plus the linearising law (5.5); a Controller.

    Parameters
    ----------
    system : Linearization, NumericLinearization or model with x, f, G, h (theta)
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

    def __init__(
        self,
        system: Any,
        p: float | Sequence[float],
        N: int | Sequence[int],
        Tp: float,
        Q: Any = None,
        R: Any = None,
        *,
        dt: float,
        alpha: float = 0.0,
        u_min: Any = None,
        u_max: Any = None,
        constraint_method: str = "linear_qp",
        qp_method: str = "daqp",
        solve_every: int = 1,
        singular_policy: str = "saturate",
        cond_max: float = 1e8,
        sigma_min: float = 1e-9,
        damping: float = 1e-3,
        clip: bool = False,
        theta: Callable[[float], Any] | Any = None,
        zdot: str = "difference",
        optimizer_options: dict | None = None,
    ) -> None:
        self.lin = system if isinstance(system, Linearization | NumericLinearization) else linearize_model(system)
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
        self.u_min = limit_vector("u_min", u_min, m, -np.inf)
        self.u_max = limit_vector("u_max", u_max, m, np.inf)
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
        lag = self.design.laguerre
        # Δt·Λ(jΔt) for j = 0 … solve_every (the v increments over the hold and one beyond)
        self._steps = np.stack([self.dt * lag.Lambda(j * self.dt) for j in range(solve_every + 1)])
        self._shor = None
        if constraint_method == "nonlinear_shor":
            try:
                self._shor = importlib.import_module("controllers.qp.shor").r_algorithm
            except (ImportError, AttributeError):
                raise DesignError(
                    "constraint_method='nonlinear_shor' needs controllers.qp.shor.r_algorithm, "
                    "which is not available yet; use 'nonlinear_slsqp'"
                ) from None
        if constraint_method != "linear_qp" and isinstance(self.lin, Linearization):
            with np.errstate(all="ignore"):
                self.lin.jacobians(np.full(self.lin.n, 0.5), self.lin._th(None))  # lambdify now, not mid-run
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
        n, m = self.lin.n, self.lin.m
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
                Ja, Jb, Jf, JG = lin.jacobians(xj, th)
                D = np.einsum("kij,j->ik", Jb, uj)
                du = Binv @ (S - (Ja + D) @ dx)
                U[j], dU[j] = uj, du
                if j < k:
                    fx, G = lin.f_G(xj, th)
                    H = np.einsum("kij,j->ik", JG, uj)
                    xj = xj + self.dt * (fx + G @ uj)
                    dx = dx + self.dt * ((Jf + H) @ dx + G @ du)
        if not (np.all(np.isfinite(U)) and np.all(np.isfinite(dU))):
            U = np.where(np.isfinite(U), U, 1e12)
            dU = np.where(np.isfinite(dU), dU, 0.0)
        return U, dU

    def _solve(
        self, X: np.ndarray, r: np.ndarray, x: np.ndarray, t: float, a: np.ndarray, b: np.ndarray, b_ok: bool
    ) -> tuple[np.ndarray, dict]:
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
            eta_u = d.eta(X, r)
            if np.all(M[keep] @ eta_u <= g[keep]):
                # the unconstrained optimum is feasible: it is the QP's solution, exactly
                eta_lin, info = eta_u, {"status": "optimal", "iterations": 0, "active": 0}
            else:
                Li = self._Linv_T
                res = solve(QP(np.eye(E.shape[0]), Li.T @ F, M[keep] @ Li, g[keep]), method=self.qp_method)
                eta_lin = Li @ res.x
                info = {
                    "status": str(res.status),
                    "iterations": int(res.iterations),
                    "active": int(np.sum(M[keep] @ eta_lin >= g[keep] - 1e-9)),
                }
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
                J = (
                    np.concatenate(
                        [-dU[:, fin_hi, :].reshape(-1, dU.shape[2]), dU[:, fin_lo, :].reshape(-1, dU.shape[2])]
                    )
                    @ Li
                )
                cache[key] = (g, J)
            return cache[key]

        if np.all(cons_both(np.linalg.solve(Li, eta_lin))[0] >= 0):
            # the linear-QP optimum already satisfies (5.12) along the whole hold: it is optimal for
            # the nonlinear problem too (same cost, same j = 0 constraints, a smaller feasible set)
            return eta_lin, info | {"nonlinear": "linear_qp_feasible"}
        xi0 = np.linalg.solve(Li, eta_lin)
        if self.constraint_method == "nonlinear_slsqp":
            opts = {"maxiter": 50, "ftol": 1e-12} | self.options
            sol = so.minimize(
                lambda e: (0.5 * e @ e + Fw @ e, e + Fw),
                xi0,
                jac=True,
                method="SLSQP",
                constraints=[{"type": "ineq", "fun": lambda e: cons_both(e)[0], "jac": lambda e: cons_both(e)[1]}],
                options=opts,
            )
            eta = Li @ sol.x if np.all(np.isfinite(sol.x)) else eta_lin
            return eta, {"status": "optimal" if sol.success else f"slsqp: {sol.message}", "iterations": int(sol.nit)}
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
        ok = bool(getattr(res, "converged", True))
        return eta, {
            "status": "optimal" if ok else f"r_algorithm: {getattr(res, 'message', '')}",
            "iterations": int(getattr(res, "iterations", 0)),
        }

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One sample: the measured state ``meas.x`` (n,) is required; returns Move(u=(m,))."""
        t0 = time.perf_counter()
        if meas.x is None:
            raise DesignError(
                "FeedbackLinearizationNMPC needs the plant state (Measurement.x); this plant does not expose it"
            )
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
        return Move(
            u=u.copy(),
            solved=solved,
            status=str(info.get("status", "law")),
            iterations=int(info.get("iterations", 0)),
            solve_time=time.perf_counter() - t0,
            active=int(info.get("active", 0)),
            info=info,
        )
