"""Symbolic feedback linearisation: relative degrees and Lie derivatives (thesis §5.2, (5.1)–(5.4)).

The model ẋ = f(x, θ) + G(x, θ) u, y = h(x, θ) (5.1) is given as sympy expressions
(:func:`linearize`, :func:`linearize_model`) or as callables that can be traced with sympy symbols
(:func:`linearize_callables`). :func:`linearize` finds each output's relative degree r_i, the Lie
derivatives L_f^k h_i, the coordinates z = T(x) = [h_i, L_f h_i, …, L_f^{r_i−1} h_i]_i (5.2),
α(x) = [L_f^{r_i} h_i]_i (5.3) and β(x) = [L_{g_j} L_f^{r_i−1} h_i]_{ij} (5.4), and builds the
Brunovsky model ż = Az + Bv, y = Cz as a :class:`~controllers.models.LinearModel`
(:func:`brunovsky_model`). Expressions are lambdified once (numpy backend, common subexpressions
eliminated).

θ are extra symbols in f, G, h (the disturbances of (5.13)–(5.14)), frozen while differentiating, as
the thesis does. (5.16) prints A with an extra 1 in position (2, 3); the Brunovsky A for relative
degrees (2, 1) has only A[0, 1] = 1, which is what :func:`brunovsky_model` builds.

A singular β is described by a :class:`SingularityReport` (which outputs' rows degenerate, which
states and θ appear in det β and their values), built by :meth:`Linearization.report`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from controllers.errors import DesignError, ModelError
from controllers.models import LinearModel

__all__ = [
    "Linearization",
    "SingularityReport",
    "brunovsky_model",
    "linearize",
    "linearize_callables",
    "linearize_model",
]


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
    outputs: list[int]
    states: dict[str, float]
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

    x: tuple[sp.Symbol, ...]
    theta: tuple[sp.Symbol, ...]
    f: sp.Matrix
    G: sp.Matrix
    h: sp.Matrix
    relative_degrees: tuple[int, ...]
    lie: list[list[sp.Expr]]
    T: sp.Matrix
    alpha: sp.Matrix
    beta: sp.Matrix
    det_beta: sp.Expr | None
    brunovsky: LinearModel
    _fns: dict[str, Callable[..., Any]] = field(default_factory=dict, repr=False)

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
        return int(self.G.shape[1])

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
        fx, Gx = self.f_G(x, theta)
        xdot: np.ndarray = fx + Gx @ u
        return xdot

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


def linearize_callables(
    f: Callable[..., Any], G: Callable[..., Any], h: Callable[..., Any], n: int, n_theta: int = 0
) -> Linearization:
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
