"""Intermittent continuous-time MPC (IMPC, thesis chapter 4).

The optimisation runs once per open-loop interval Δ_ol; the observer and the input
integration run at the fast sampling interval Δt. At an intermittent instant t_i the
Laguerre coefficients η come from the estimate X̂(t_i), unconstrained (4.1)::

    η = Ω⁻¹(Ψ₁ r(t_i) − Ψ X̂(t_i))

or from the QP ½ηᵀEη + ηᵀF s.t. Mη ≤ γ (3.6) through the controller's :class:`controllers.qp.QPSolver`.
For the n_ol = Δ_ol/Δt fast samples t_i + kΔt, k = 0 … n_ol − 1, of the interval the
controller plays (4.3)::

    u̇(t_i + kΔt) = P_k η,   P_k = Λ(kΔt) = Λ0 e^{k Ā_pᵀ Δt}

computed exactly (matrix exponential, no truncated series). The thesis's "number of
steps predicted ahead" (appendix A.1, ``num``) is the option ``predicted_steps``: the
samples k = 0 … num follow P_k = Λ(kΔt) and the rest of the interval holds
P_k = Λ((num + 1)Δt); ``None`` plays the full trajectory.

Limits on u and u̇ are imposed at fast samples inside the open-loop interval (default:
every one of them) with the amplitude predicted exactly as the runner integrates the
played rates, u(t_i + kΔt) = u(t_i − Δt) + Δt·Σ_{j≤k} P_j η, so a feasible η keeps
them at the fast rate over the whole interval, not only at t_i.

With Δ_ol = Δt the controller is the CMPC of :class:`controllers.cmpc.CMPCController`
sample for sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from controllers.base import Measurement, Move, MoveStatus, integer_ratio
from controllers.cmpc import CMPCController, CMPCDesign
from controllers.constraints import ConstraintMatrices, Limits, build_constraints
from controllers.errors import DesignError
from controllers.laguerre import Laguerre

__all__ = ["IMPCController", "play_matrices", "samples_per_interval"]

#: relative tolerance of "Δ_ol is an integer multiple of Δt"
_MULTIPLE_TOL = 1e-9


def samples_per_interval(open_loop_interval: float, dt: float) -> int:
    """n_ol = Δ_ol/Δt, checked to be a positive integer.

    Parameters
    ----------
    open_loop_interval : float
        Δ_ol, s (> 0).
    dt : float
        Δt, s (> 0).

    Returns
    -------
    int
        Fast samples per open-loop interval (≥ 1).

    Raises
    ------
    DesignError
        When either is not positive and finite, or Δ_ol is not an integer multiple of Δt.
    """
    try:
        ol, h = float(open_loop_interval), float(dt)
    except (TypeError, ValueError):
        raise DesignError(
            f"IMPC: open_loop_interval and dt must be numbers, got {open_loop_interval!r} and {dt!r}"
        ) from None
    if not (h > 0 and np.isfinite(h)):
        raise DesignError(f"IMPC: the sampling interval dt must be positive and finite, got {dt!r}")
    if not (ol > 0 and np.isfinite(ol)):
        raise DesignError(f"IMPC: open_loop_interval must be positive and finite, got {open_loop_interval!r}")
    n = integer_ratio(ol, h, _MULTIPLE_TOL * max(1.0, ol))
    if n is None:
        raise DesignError(
            f"IMPC: open_loop_interval = {ol:g} s must be an integer multiple of the sampling "
            f"interval dt = {h:g} s (ratio {ol / h:.6g})"
        )
    return n


def play_matrices(laguerre: Laguerre, dt: float, n_samples: int, predicted_steps: int | None = None) -> np.ndarray:
    """The rate matrices P_k played at the fast samples of one open-loop interval.

    Parameters
    ----------
    laguerre : controllers.laguerre.Laguerre
        The stacked networks (r inputs, ΣN coefficients).
    dt : float
        Fast sampling interval Δt, s.
    n_samples : int
        n_ol, fast samples per open-loop interval.
    predicted_steps : int or None
        ``None``: P_k = Λ(kΔt) for every k. An integer num (0 ≤ num ≤ n_ol): P_k = Λ(kΔt)
        for k ≤ num and Λ((num + 1)Δt) for k > num (appendix A.1).

    Returns
    -------
    ndarray, shape (n_ol, r, ΣN)
        u̇(t_i + kΔt) = P[k] @ η.
    """
    num = n_samples if predicted_steps is None else int(predicted_steps)
    out = np.empty((n_samples, laguerre.r, laguerre.size))
    for k in range(n_samples):
        kk = k if k <= num else num + 1
        out[k] = laguerre.Lambda0 @ sla.expm(laguerre.Ap_bar.T * (kk * float(dt)))
    return out


def _predicted_steps(value: object, n_ol: int, ol: float, dt: float) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer | float) or int(value) != value:
        raise DesignError(f"IMPC: predicted_steps must be an integer ≥ 0 or None (full trajectory), got {value!r}")
    num = int(value)
    if num < 0:
        raise DesignError(f"IMPC: predicted_steps must be ≥ 0, got {num}")
    if num > n_ol:
        raise DesignError(
            f"IMPC: predicted_steps = {num} exceeds the {n_ol} fast samples per open-loop "
            f"interval (open_loop_interval = {ol:g} s, dt = {dt:g} s)"
        )
    return num


class IMPCController(CMPCController):
    """Laguerre IMPC in closed loop: fast observer, one optimisation per open-loop interval.

    Parameters
    ----------
    design : CMPCDesign
        The CMPC design (Ω, Ψ, Laguerre networks) on the plant's linear model.
    dt : float
        Fast sampling interval Δt, s: the observer, the input integration and the played u̇.
    observer_gain : ndarray, shape (n + q, q)
        Current-estimator gain at Δt (:func:`controllers.observer.discrete_gain`).
    open_loop_interval : float, keyword-only
        Δ_ol, s: an integer multiple of Δt (Δ_ol = Δt is CMPC).
    predicted_steps : int or None, keyword-only
        The thesis's ``num`` (module docstring); ``None`` plays the full Laguerre trajectory.
        Must not exceed Δ_ol/Δt.
    limits : Limits, optional
        Limits on u̇, u (and y); ``None`` or all-infinite for unconstrained IMPC.
    instants : sequence of float, optional
        Offsets τ ∈ [0, Δ_ol) into the interval (multiples of Δt, s) where the u̇ and u limits
        are imposed; default every fast sample kΔt, k = 0 … n_ol − 1.
    method : str, optional
        QP method of :func:`controllers.qp.solve` (default its DEFAULT_METHOD).
    policy : {"hold", "soft", "raise"}
        On QP failure: keep playing the last feasible trajectory (advanced by Δ_ol), re-solve with
        penalised slacks, or raise :class:`~controllers.errors.QPFailure`. Never NaN.
    qp_options : dict, optional
        Passed to the QP method.
    shortcut : bool, keyword-only
        As in CMPC: skip the QP at an optimisation instant when the unconstrained optimum (4.1)
        satisfies every row (it is then the constrained optimum); ``False`` solves the QP at every
        optimisation instant (for timing the methods).
    shrink_rate, shrink_amplitude, shrink_relative
        The thesis's tightening of the limits at the i-th instant (see
        :func:`controllers.constraints.build_constraints`).
    output_instants : sequence of float, optional
        Future instants (s, > 0, any length of the horizon) for output limits; default the input
        instants inside the interval.

    Attributes
    ----------
    samples_per_interval : int
        n_ol = Δ_ol/Δt.
    play : ndarray, shape (n_ol, r, ΣN)
        The rate matrices P_k.
    constraints : ConstraintMatrices or None
        Mη ≤ γ(u(t_i − Δt), X̂(t_i)) imposed at every optimisation.

    Raises
    ------
    DesignError
        Δ_ol not a multiple of Δt, predicted_steps out of range, instants outside the interval,
        bad limits or policy.

    Notes
    -----
    :class:`~controllers.base.Move` ``solved`` is True exactly at the optimisation instants
    (status ``"optimal"`` — for unconstrained IMPC the closed form (4.1) is the optimum — or the QP's
    status); in between it is False with status ``"open_loop"``. A set-point change between
    optimisations takes effect at the next optimisation instant.
    """

    def __init__(
        self,
        design: CMPCDesign,
        dt: float,
        observer_gain: np.ndarray,
        *,
        open_loop_interval: float,
        predicted_steps: int | None = None,
        limits: Limits | None = None,
        instants: Sequence[float] | None = None,
        method: str | None = None,
        policy: str = "hold",
        qp_options: dict[str, Any] | None = None,
        shortcut: bool = True,
        shrink_rate: float = 0.0,
        shrink_amplitude: float = 0.0,
        shrink_relative: bool = False,
        output_instants: Sequence[float] | None = None,
    ) -> None:
        n_ol = samples_per_interval(open_loop_interval, dt)
        self.open_loop_interval = float(open_loop_interval)
        self.samples_per_interval = n_ol
        self.predicted_steps = _predicted_steps(predicted_steps, n_ol, self.open_loop_interval, float(dt))
        lag = design.laguerre
        self.play = play_matrices(lag, float(dt), n_ol, self.predicted_steps)
        cm: ConstraintMatrices | None = None
        if limits is not None and not isinstance(limits, Limits):
            raise DesignError(f"IMPC: limits must be a controllers.constraints.Limits, got {type(limits).__name__}")
        if limits is not None and limits.any():
            if instants is None:
                taus = [k * float(dt) for k in range(n_ol)]
            else:
                taus = [float(t) for t in np.atleast_1d(np.asarray(instants, dtype=float))]
                bad = [t for t in taus if not (-1e-12 <= t < self.open_loop_interval - 0.5 * float(dt))]
                if not taus or bad:
                    raise DesignError(
                        f"IMPC: constraint instants must lie in the open-loop interval "
                        f"[0, {self.open_loop_interval:g}) s (as offsets from the optimisation "
                        f"instant), got {taus}"
                    )
            cm = build_constraints(
                design,
                limits,
                float(dt),
                taus,
                amplitude="sampled",
                rate_matrices=list(self.play),
                shrink_rate=shrink_rate,
                shrink_amplitude=shrink_amplitude,
                shrink_relative=shrink_relative,
                output_instants=output_instants,
            )
        super().__init__(
            design, dt, observer_gain, cm, method=method, policy=policy, qp_options=qp_options, shortcut=shortcut
        )
        self._T_ol = lag.transition(self.open_loop_interval)
        self._k = 0
        self._eta = np.zeros(lag.size)

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        """Start from rest at the measured output y0 (q,): X̂ = [0; y0]; the first sample optimises."""
        super().reset(y0, u0)
        self._k = 0
        self._eta = np.zeros(self.design.n_eta)

    @property
    def eta(self) -> np.ndarray:
        """The η being played, shape (ΣN,)."""
        return self._eta.copy()

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        """One fast sample: observer update with y(t_i); optimise at intermittent instants, else play P_k η.

        Parameters
        ----------
        meas : Measurement
            y (q,), u_prev = u(t − Δt) (r,).
        r : ndarray, shape (q,)
            Set-point (read at optimisation instants only).

        Returns
        -------
        Move
            ``udot`` (r,) for [t, t + Δt).
        """
        X = self.observer.update(self._udot, meas.y)
        k = self._k
        if k == 0:
            if self._zeta is not None:
                self._zeta = self._T_ol @ self._zeta  # the held trajectory moves on by one interval
            X_, r_ = self.design.check_state(X, r)
            eta, stats = self.optimise(X_, r_, np.asarray(meas.u_prev, dtype=float).reshape(-1))
            self._eta = np.asarray(eta, dtype=float)
            if stats["status"] == MoveStatus.UNCONSTRAINED:  # the closed form (4.1) is the optimum
                stats["status"] = MoveStatus.OPTIMAL
            move = {**stats, "solved": True}
        else:
            move = {"solved": False, "status": MoveStatus.OPEN_LOOP, "iterations": 0, "solve_time": 0.0, "active": 0}
        udot = self.play[k] @ self._eta
        self._udot = udot
        self._k = (k + 1) % self.samples_per_interval
        return Move(udot=udot, xhat=X, info={"interval_sample": k}, **move)
