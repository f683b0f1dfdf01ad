"""Rate, amplitude and output limits as M η ≤ γ (thesis 2.21–2.24, 3.31–3.32).

At a list of future instants τ_i the predicted input rate, input and (optionally)
output must stay inside their limits::

    u̇(t_i + τ) = Λ(τ) η
    u(t_i + τ) = u(t_i − Δt) + (Δt·Λ(0) + ∫₀^τ Λ(γ)dγ) η      ("continuous")
    u(t_i + kΔt) = u(t_i − Δt) + Δt·Σ_{j=0}^{k} P_j η          ("sampled": what the runner applies)
    y(t_i + τ) = C e^{Aτ} X + C S(τ) η

The amplitude row at τ = 0 is exactly the input the runner applies over
[t_i, t_i + Δt), u(t_i) = u(t_i − Δt) + Δt·u̇(t_i). The thesis's shrinking
limits (3.32) tighten instant i's rate limits by i·δ₁ and its amplitude limits by
i·δ₂. Infinite limits produce no rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np
import scipy.linalg as sla

from controllers.errors import DesignError
from controllers.laguerre import Laguerre
from controllers.models import LinearModel

__all__ = [
    "ConstraintMatrices",
    "Limits",
    "PredictionDesign",
    "build_constraints",
    "limit_vector",
    "output_prediction",
]


class PredictionDesign(Protocol):
    """What the constraint rows read of a design: the plant, its velocity form and the Laguerre networks.

    :class:`controllers.cmpc.CMPCDesign` satisfies it; this module depends on the models and the
    networks only, so the design (which holds a :class:`ConstraintMatrices`) sits above it.
    """

    @property
    def model(self) -> LinearModel:
        """The plant model (A_m, B_m, C_m): n states, r inputs, q outputs."""
        ...

    @property
    def augmented(self) -> LinearModel:
        """The velocity-form model (2.11), n + q states, input u̇."""
        ...

    @property
    def laguerre(self) -> Laguerre:
        """The stacked networks (p, N per input)."""
        ...


_FIELDS = ("udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max")


def limit_vector(name: str, v: object, size: int, default: float) -> np.ndarray:
    """A limit as one value per channel, shape (size,): ``None`` → ``default``, a scalar is shared.

    Raises DesignError on a non-numeric value, the wrong number of values or NaN (use ±inf for no limit).
    """
    if v is None:
        return np.full(size, default)
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DesignError(f"limit {name} must be numeric, got {v!r}") from None
    if a.size == 1:
        a = np.full(size, float(a[0]))
    if a.shape != (size,):
        raise DesignError(f"limit {name} must have {size} values (one per channel), got {a.size}")
    if np.any(np.isnan(a)):
        raise DesignError(f"limit {name} has NaN entries (use ±inf for an absent limit)")
    return a


@dataclass
class Limits:
    """Lower/upper limits per channel; ``None`` (or ±inf) means no limit.

    Attributes
    ----------
    udot_min, udot_max : array_like, shape (r,)
        Input-rate limits, input units per second.
    u_min, u_max : array_like, shape (r,)
        Input limits.
    y_min, y_max : array_like, shape (q,)
        Output limits.
    """

    udot_min: object = None
    udot_max: object = None
    u_min: object = None
    u_max: object = None
    y_min: object = None
    y_max: object = None

    def normalized(self, r: int, q: int) -> Limits:
        """Arrays of the right sizes with ±inf for absent limits; checks lower ≤ upper."""
        out = Limits(
            limit_vector("udot_min", self.udot_min, r, -np.inf),
            limit_vector("udot_max", self.udot_max, r, np.inf),
            limit_vector("u_min", self.u_min, r, -np.inf),
            limit_vector("u_max", self.u_max, r, np.inf),
            limit_vector("y_min", self.y_min, q, -np.inf),
            limit_vector("y_max", self.y_max, q, np.inf),
        )
        for lo, hi in (("udot_min", "udot_max"), ("u_min", "u_max"), ("y_min", "y_max")):
            a, b = getattr(out, lo), getattr(out, hi)
            bad = np.flatnonzero(a > b)
            if bad.size:
                i = int(bad[0])
                raise DesignError(f"limits: {lo}[{i}] = {a[i]} exceeds {hi}[{i}] = {b[i]}")
        return out

    def any(self) -> bool:
        """True when at least one limit is finite."""
        return any(
            v is not None and np.any(np.isfinite(np.asarray(v, dtype=float)))
            for v in (getattr(self, f) for f in _FIELDS)
        )


class _Bounds(NamedTuple):
    """The normalised limits as arrays (what :meth:`Limits.normalized` holds)."""

    udot_min: np.ndarray
    udot_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray


@dataclass
class ConstraintMatrices:
    """M η ≤ γ(u_prev, X) with γ = g0 + Gu·u_prev + Gx·X.

    Attributes
    ----------
    M : ndarray, shape (m, ΣN)
    g0 : ndarray, shape (m,)
    Gu : ndarray, shape (m, r)
    Gx : ndarray, shape (m, n + q)
    labels : list of str
        One per row: ``"u_max[1]@0.01"`` (channel 0-based, instant in s).
    kinds : list of str
        One of ``udot_min, udot_max, u_min, u_max, y_min, y_max`` per row.
    """

    M: np.ndarray
    g0: np.ndarray
    Gu: np.ndarray
    Gx: np.ndarray
    labels: list[str] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.M.shape[0])

    def gamma(self, u_prev: np.ndarray, X: np.ndarray) -> np.ndarray:
        """γ for the previous input (r,) and the augmented state estimate (n + q,)."""
        g: np.ndarray = self.g0 + self.Gu @ u_prev + self.Gx @ X
        return g


def output_prediction(design: PredictionDesign, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(C e^{Aτ}, C S(τ)): y(t_i + τ) = C e^{Aτ} X + C S(τ) η, shapes (q, n+q) and (q, ΣN)."""
    aug, lag = design.augmented, design.laguerre
    na = aug.n
    G = np.zeros((na + lag.size, na + lag.size))
    G[:na, :na] = aug.A
    G[:na, na:] = aug.B @ lag.Lambda0
    G[na:, na:] = lag.Ap_bar.T
    E = sla.expm(G * float(tau))
    return aug.C @ E[:na, :na], aug.C @ E[:na, na:]


def _sampled_rates(
    lag: Laguerre, dt: float, taus: list[float], rate_matrices: Sequence[np.ndarray] | None
) -> tuple[list[int], list[np.ndarray], np.ndarray]:
    """For ``amplitude="sampled"``: the sample index k_i of each instant, the rate matrices P_k (r, ΣN) for
    k = 0 … max k_i (Λ(kΔt) unless given) and their running sums times Δt, shape (max k_i + 1, r, ΣN)."""
    ks = [round(t / dt) for t in taus]
    if any(abs(k * dt - t) > 1e-9 * max(1.0, t) for k, t in zip(ks, taus, strict=True)):
        raise DesignError(f"constraints: sampled instants must be multiples of dt = {dt}, got {taus}")
    kmax = max(ks)
    if rate_matrices is None:
        T = lag.transition(dt)
        P = [lag.Lambda0]
        for _ in range(kmax):
            P.append(P[-1] @ T)
    else:
        P = [np.asarray(Pk, dtype=float) for Pk in rate_matrices]
        if len(P) < kmax + 1:
            raise DesignError(f"constraints: {len(P)} rate matrices for instants up to k = {kmax}")
    cum = np.cumsum(np.stack(P[: kmax + 1]), axis=0) * dt
    return ks, P, cum


def build_constraints(
    design: PredictionDesign,
    limits: Limits,
    dt: float,
    instants: Sequence[float] = (0.0,),
    *,
    shrink_rate: float = 0.0,
    shrink_amplitude: float = 0.0,
    shrink_relative: bool = False,
    amplitude: str = "continuous",
    rate_matrices: Sequence[np.ndarray] | None = None,
    output_instants: Sequence[float] | None = None,
) -> ConstraintMatrices:
    """Assemble the constraint rows for a CMPC/IMPC design.

    Parameters
    ----------
    design : PredictionDesign
        A :class:`controllers.cmpc.CMPCDesign` (anything with its ``model``, ``augmented`` and ``laguerre``).
    limits : Limits
    dt : float
        Sampling interval Δt, s (the runner's input integration step).
    instants : sequence of float
        Future instants τ_i ≥ 0 at which rate and amplitude limits hold, s.
    shrink_rate, shrink_amplitude : float
        δ₁, δ₂ of (3.32): instant i's limits are tightened towards the interior by i·δ.
    shrink_relative : bool
        Tighten by i·δ·|limit| instead (δ = 0.01: 1 % per instant). With the extruder's limits
        (a u̇₂ band 0.004 wide) the absolute reading of δ = 0.01 leaves an empty set.
    amplitude : {"continuous", "sampled"}
        How u(t_i + τ) is predicted (module docstring). ``"sampled"`` needs every τ_i to be
        a multiple of Δt and uses ``rate_matrices`` (the u̇ each fast sample plays).
    rate_matrices : sequence of ndarray (r, ΣN), optional
        For ``"sampled"``: P_k for k = 0 … max τ/Δt (IMPC passes what it plays). Default Λ(kΔt).
    output_instants : sequence of float, optional
        Instants for output limits (> 0; default ``instants`` without 0, or [Δt]).

    Returns
    -------
    ConstraintMatrices
    """
    lag = design.laguerre
    r, q, nL = design.model.r, design.model.q, lag.size
    na = design.augmented.n
    if not (dt > 0):
        raise DesignError(f"constraints: dt must be positive, got {dt!r}")
    lim = _Bounds(*(np.asarray(getattr(limits.normalized(r, q), f), dtype=float) for f in _FIELDS))
    taus = [float(t) for t in instants]
    if not taus or any(t < 0 or not np.isfinite(t) for t in taus):
        raise DesignError(f"constraints: instants must be a non-empty list of times ≥ 0, got {list(instants)}")
    if amplitude not in ("continuous", "sampled"):
        raise DesignError(f'constraints: amplitude must be "continuous" or "sampled", got {amplitude!r}')
    rows: list[np.ndarray] = []
    g0: list[float] = []
    Gu: list[np.ndarray] = []
    Gx: list[np.ndarray] = []
    labels: list[str] = []
    kinds: list[str] = []

    def add(row: np.ndarray, const: float, gu: np.ndarray, gx: np.ndarray, kind: str, ch: int, tau: float) -> None:
        rows.append(row)
        g0.append(const)
        Gu.append(gu)
        Gx.append(gx)
        kinds.append(kind)
        labels.append(f"{kind}[{ch}]@{tau:g}")

    zero_u = np.zeros(r)
    zero_x = np.zeros(na)
    if amplitude == "sampled":
        ks, P, cum = _sampled_rates(lag, dt, taus, rate_matrices)
    for i, tau in enumerate(taus):
        if amplitude == "sampled":
            k = ks[i]
            R_rate = P[k]
            R_amp = cum[k]
        else:
            R_rate = lag.Lambda(tau)
            R_amp = dt * lag.Lambda0 + lag.Lambda_integral(tau)
        d1, d2 = i * shrink_rate, i * shrink_amplitude

        def tight(v: float, d: float) -> float:
            return d * abs(v) if shrink_relative else d

        for j in range(r):
            if np.isfinite(lim.udot_max[j]):
                add(R_rate[j], lim.udot_max[j] - tight(lim.udot_max[j], d1), zero_u, zero_x, "udot_max", j, tau)
            if np.isfinite(lim.udot_min[j]):
                add(-R_rate[j], -(lim.udot_min[j] + tight(lim.udot_min[j], d1)), zero_u, zero_x, "udot_min", j, tau)
        for j in range(r):
            e = np.zeros(r)
            e[j] = 1.0
            if np.isfinite(lim.u_max[j]):
                add(R_amp[j], lim.u_max[j] - tight(lim.u_max[j], d2), -e, zero_x, "u_max", j, tau)
            if np.isfinite(lim.u_min[j]):
                add(-R_amp[j], -(lim.u_min[j] + tight(lim.u_min[j], d2)), e, zero_x, "u_min", j, tau)
    if np.any(np.isfinite(lim.y_min)) or np.any(np.isfinite(lim.y_max)):
        ots = output_instants if output_instants is not None else [t for t in taus if t > 0] or [dt]
        for tau in ots:
            if not tau > 0:
                raise DesignError(f"constraints: output instants must be > 0 (η has no effect at τ = 0), got {tau}")
            CeA, CS = output_prediction(design, tau)
            for j in range(q):
                if np.isfinite(lim.y_max[j]):
                    add(CS[j], lim.y_max[j], zero_u, -CeA[j], "y_max", j, tau)
                if np.isfinite(lim.y_min[j]):
                    add(-CS[j], -lim.y_min[j], zero_u, CeA[j], "y_min", j, tau)
    if not rows:
        return ConstraintMatrices(np.zeros((0, nL)), np.zeros(0), np.zeros((0, r)), np.zeros((0, na)))
    return ConstraintMatrices(np.array(rows), np.array(g0), np.array(Gu), np.array(Gx), labels, kinds)
