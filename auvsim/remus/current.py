"""Ocean currents for the REMUS: constant, or a first-order Gauss–Markov process on speed and direction.

The current is an irrotational, spatially uniform flow with earth-frame (NED) velocity v_c(t) (m/s). The vehicle's
hydrodynamics see the velocity relative to the water, ν_r = ν − ν_c with ν_c = [R(Θ)ᵀ v_c; 0] (body frame), see
:mod:`auvsim.remus.vehicle` and :mod:`auvsim.remus.reference`.

Gauss–Markov variation
----------------------
With the mean current v̄ = (v̄_N, v̄_E, v̄_D), the horizontal speed V̄ = √(v̄_N² + v̄_E²) > 0 and direction
β̄ = atan2(v̄_E, v̄_N) (the direction the water flows *to*, from north toward east), the current is::

    v_c(t) = ((V̄ + s(t)) cos(β̄ + b(t)),  (V̄ + s(t)) sin(β̄ + b(t)),  v̄_D)

where s (m/s) and b (rad) are independent first-order Gauss–Markov (Ornstein–Uhlenbeck) processes (Fossen,
Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., ch. 8: V̇_c + μ V_c = w)::

    ṡ = −s/τ + σ √(2/τ) w_s(t),     ḃ = −b/τ + σ_β √(2/τ) w_b(t),     σ_β = σ / V̄

with unit white noises w_s, w_b: zero mean, stationary standard deviations σ (speed) and σ_β (direction, so that
the cross-stream velocity V̄ b has the same σ as the along-stream one), autocorrelation e^(−|Δt|/τ). The vertical
component v̄_D is constant. No saturation is applied (it would bias the statistics); the schema keeps
|v̄| + 3σ ≤ :data:`MAX_CURRENT`.

Discretisation: the exact one at the physics step h, s_{k+1} = a s_k + σ √(1 − a²) ξ_k with a = e^(−h/τ) and
ξ_k ~ N(0, 1) from ``numpy.random.default_rng(seed)`` (b likewise, drawn after s at each step); s_0, b_0 are drawn
from the stationary distribution, so the process is stationary from t = 0. Between the samples t_k = k h the
current is linear in time (continuous), so its acceleration over a physics step is the constant
(v_c,k+1 − v_c,k)/h — exactly the change of the current the step integrates, which enters the added-mass inertia.
The sample path depends on h (the draws are per physics step): the same seed and h give the same path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from auvsim.errors import PlantError

__all__ = ["MAX_CURRENT", "GaussMarkov", "OceanCurrent", "make_current", "moving_with_water"]

#: the fastest current accepted, m/s: the REMUS makes ≈ 1.5 m/s through the water, so it cannot make way against
#: more, and 2 m/s leaves room for a drift experiment
MAX_CURRENT = 2.0


def _vec3(v: Any, what: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(c) for c in v)
    except (TypeError, ValueError):
        raise PlantError(f"{what} must be 3 numbers (vN, vE, vD) m/s, got {v!r}") from None
    if len(out) != 3 or not all(math.isfinite(c) for c in out):
        raise PlantError(f"{what} must be 3 finite numbers (vN, vE, vD) m/s, got {v!r}")
    return out  # type: ignore[return-value]


class GaussMarkov:
    """Settings of the current's variation: correlation time ``tau`` (s), ``sigma`` (m/s), ``seed``.

    Parameters
    ----------
    tau : float
        Correlation time τ > 0, s (μ = 1/τ in Fossen's notation).
    sigma : float
        Stationary standard deviation of the speed, m/s (≥ 0; the direction's is σ/V̄ rad).
    seed : int
        Seed of ``numpy.random.default_rng`` (≥ 0).
    """

    __slots__ = ("seed", "sigma", "tau")

    def __init__(self, tau: float, sigma: float, seed: int = 0) -> None:
        if isinstance(tau, bool) or not (isinstance(tau, int | float) and math.isfinite(tau) and tau > 0):
            raise PlantError(f"current variation: tau must be a finite number > 0 s, got {tau!r}")
        if isinstance(sigma, bool) or not (isinstance(sigma, int | float) and math.isfinite(sigma) and sigma >= 0):
            raise PlantError(f"current variation: sigma must be a finite number ≥ 0 m/s, got {sigma!r}")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise PlantError(f"current variation: seed must be an integer ≥ 0, got {seed!r}")
        self.tau = float(tau)
        self.sigma = float(sigma)
        self.seed = int(seed)

    def __repr__(self) -> str:
        return f"GaussMarkov(tau={self.tau!r}, sigma={self.sigma!r}, seed={self.seed!r})"


class OceanCurrent:
    """A uniform, irrotational current in NED: constant ``mean`` or that mean varied by a :class:`GaussMarkov`.

    The varying current is sampled on the grid t_k = k h (``dt`` = the physics step) and is linear between the
    samples (module docstring). The samples are drawn on demand and kept, so :meth:`velocity` and
    :meth:`acceleration` may be asked at any t ≥ 0 and the same object drives a MuJoCo run and the reference ODE.

    Parameters
    ----------
    mean : sequence of 3 floats
        (v_N, v_E, v_D) m/s, earth frame; |mean| ≤ :data:`MAX_CURRENT`.
    variation : GaussMarkov, optional
        Needs a horizontal mean (V̄ > 0): the direction is varied about it.
    dt : float, optional
        Sample interval h, s (required with ``variation``).

    Attributes
    ----------
    constant : bool
        True without variation (or with σ = 0): v_c ≡ mean, v̇_c ≡ 0.
    """

    def __init__(self, mean: Sequence[float], variation: GaussMarkov | None = None, dt: float | None = None) -> None:
        self.mean = _vec3(mean, "current")
        speed = math.sqrt(sum(c * c for c in self.mean))
        if speed > MAX_CURRENT:
            raise PlantError(
                f"current {list(self.mean)} m/s has speed {speed:.4g} m/s > {MAX_CURRENT:g} m/s: the vehicle "
                f"(≈ 1.5 m/s through the water) could not make way against it"
            )
        self.variation = variation
        self.V = math.hypot(self.mean[0], self.mean[1])
        self.beta = math.atan2(self.mean[1], self.mean[0])
        self.constant = variation is None or variation.sigma == 0.0
        self.dt: float | None = None
        if variation is not None:
            if not isinstance(variation, GaussMarkov):
                raise PlantError(f"current variation must be a GaussMarkov, got {type(variation).__name__}")
            if not self.V > 0:
                raise PlantError(
                    f"a current variation needs a horizontal mean current (its direction is varied about it), got "
                    f"{list(self.mean)} m/s"
                )
            if dt is None or not (dt > 0 and math.isfinite(dt)):
                raise PlantError(f"a varying current needs its sample interval dt > 0 s, got {dt!r}")
            self.dt = float(dt)
        self.reset()

    # ------------------------------------------------------------------------------------------
    def with_dt(self, dt: float) -> OceanCurrent:
        """A fresh copy (same mean, variation, seed) sampled at ``dt``; ``self`` when constant or already at dt."""
        if self.variation is None or self.dt == float(dt):
            return self
        return OceanCurrent(self.mean, self.variation, dt)

    def reset(self) -> None:
        """Back to t = 0: the same seed draws the same path again."""
        self._vel: list[tuple[float, float, float]] = [self.mean]
        self._speed: list[float] = [self.V]
        self._dir: list[float] = [self.beta]
        if self.constant:
            return
        gm = self.variation
        assert gm is not None and self.dt is not None  # constant covers the other case
        self._rng = np.random.default_rng(gm.seed)
        self._a = math.exp(-self.dt / gm.tau)
        self._q = math.sqrt(max(0.0, 1.0 - self._a * self._a))
        self._sig_b = gm.sigma / self.V
        s0, b0 = self._rng.standard_normal(2)
        self._s, self._b = gm.sigma * float(s0), self._sig_b * float(b0)
        self._vel, self._speed, self._dir = [], [], []
        self._push()

    def _push(self) -> None:
        V, beta = self.V + self._s, self.beta + self._b
        self._speed.append(V)
        self._dir.append(beta)
        self._vel.append((V * math.cos(beta), V * math.sin(beta), self.mean[2]))

    def _extend(self, k: int) -> None:
        """Draw samples up to index k (inclusive)."""
        gm = self.variation
        assert gm is not None
        n = k + 1 - len(self._vel)
        if n <= 0:
            return
        xi = self._rng.standard_normal((n, 2))
        a, q, sb = self._a, self._q * gm.sigma, self._q * self._sig_b
        for i in range(n):
            self._s = a * self._s + q * float(xi[i, 0])
            self._b = a * self._b + sb * float(xi[i, 1])
            self._push()

    # ------------------------------------------------------------------------------------------
    def sample(self, k: int) -> tuple[float, float, float]:
        """v_c at t_k = k·dt, NED m/s (the mean when constant)."""
        if self.constant:
            return self.mean
        if k >= len(self._vel):
            self._extend(k + 255)  # in blocks: one draw call per 256 steps
        return self._vel[k]

    def window(self, k0: int, n: int) -> np.ndarray:
        """The samples k0 … k0 + n − 1 (v_c at t_k = k·dt), shape (n, 3), NED m/s: :meth:`sample` in bulk."""
        if self.constant:
            return np.tile(np.array(self.mean), (n, 1))
        self.sample(k0 + n - 1)
        return np.array(self._vel[k0 : k0 + n])

    def samples(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The first n samples: velocity (3, n) m/s NED, speed (n,) m/s and direction β (n,) rad."""
        if self.constant:
            return (np.tile(np.array(self.mean)[:, None], (1, n)), np.full(n, self.V), np.full(n, self.beta))
        self.sample(n - 1)
        return np.array(self._vel[:n]).T, np.array(self._speed[:n]), np.array(self._dir[:n])

    def _index(self, t: float) -> tuple[int, float]:
        assert self.dt is not None
        x = t / self.dt
        k = math.floor(x + 1e-9)
        return max(k, 0), x - k

    def velocity(self, t: float, t_seg: float | None = None) -> np.ndarray:
        """v_c(t), shape (3,), NED m/s (linear between the samples).

        ``t_seg``: a time in the sample interval to use (t then may be at its ends: the same line is evaluated).
        """
        if self.constant:
            return np.array(self.mean)
        assert self.dt is not None
        k, f = self._index(t if t_seg is None else t_seg)
        if t_seg is not None:
            f = t / self.dt - k
        a, b = np.array(self.sample(k)), np.array(self.sample(k + 1))
        return a + (b - a) * f

    def acceleration(self, t: float) -> np.ndarray:
        """v̇_c(t), shape (3,), NED m/s², constant over [t_k, t_k+1) (right-continuous)."""
        if self.constant:
            return np.zeros(3)
        assert self.dt is not None
        k, _ = self._index(t)
        return (np.array(self.sample(k + 1)) - np.array(self.sample(k))) / self.dt

    def breakpoints(self, t_final: float) -> list[float]:
        """Times in (0, t_final) where v̇_c jumps (the sample grid; none when constant)."""
        if self.constant:
            return []
        assert self.dt is not None
        n = math.floor(t_final / self.dt + 1e-9)
        return [k * self.dt for k in range(1, n + 1) if k * self.dt < t_final - 1e-12]

    def describe(self) -> dict[str, Any]:
        """The settings as plain data (for reports)."""
        out: dict[str, Any] = {"current": list(self.mean)}
        if self.variation is not None:
            gm = self.variation
            out["current_variation"] = {"tau": gm.tau, "sigma": gm.sigma, "seed": gm.seed}
        return out


def make_current(spec: Any, dt: float | None = None) -> OceanCurrent | None:
    """An :class:`OceanCurrent` from a plant's ``current`` argument, or None for still water.

    Parameters
    ----------
    spec : None, OceanCurrent, sequence of 3 floats or mapping
        None: still water. A mapping takes ``current`` (3 floats) and optionally ``current_variation``
        ({tau, sigma, seed}), as the scenario's ``[environment]`` section.
    dt : float, optional
        The physics step (the sample interval of a varying current).
    """
    if spec is None:
        return None
    if isinstance(spec, OceanCurrent):
        return spec.with_dt(dt) if (spec.variation is not None and dt is not None) else spec
    if isinstance(spec, Mapping):
        extra = set(spec) - {"current", "current_variation"}
        if extra:
            raise PlantError(f"current: unknown key(s) {sorted(extra)}; valid: current, current_variation")
        mean = spec.get("current", (0.0, 0.0, 0.0))
        var = spec.get("current_variation")
        gm = None
        if var is not None:
            if isinstance(var, GaussMarkov):
                gm = var
            elif isinstance(var, Mapping):
                bad = set(var) - {"tau", "sigma", "seed"}
                if bad or "tau" not in var or "sigma" not in var:
                    raise PlantError(f"current_variation must be {{tau, sigma[, seed]}}, got {dict(var)!r}")
                gm = GaussMarkov(var["tau"], var["sigma"], var.get("seed", 0))
            else:
                raise PlantError(f"current_variation must be a table {{tau, sigma, seed}}, got {var!r}")
        return OceanCurrent(mean, gm, dt)
    return OceanCurrent(spec)


def moving_with_water(x: np.ndarray, current: OceanCurrent | None) -> np.ndarray:
    """The state x (12,) with the current at t = 0 added to its body velocity: ν + [R(Θ)ᵀ v_c(0); 0].

    The default initial states of the REMUS plants are still-water ones (ν relative to the water); in a current
    they start moving with the water, so that ν_r(0) is the still-water ν(0). Returns a new array (x itself when
    ``current`` is None).
    """
    if current is None:
        return x
    from auvsim.remus.kinematics import rotation_ned

    out = np.array(x, dtype=float)
    out[6:9] += rotation_ned(out[3], out[4], out[5]).T @ np.array(current.sample(0))
    return out
