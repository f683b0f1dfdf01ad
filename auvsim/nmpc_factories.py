"""Scenario factories for the chapter 5 NMPC designs (``controller.type = "nmpcfl" | "nmpctaylor"``).

``make_nmpcfl(scenario, plant, spec)`` (the registry's builder of the type, :mod:`auvsim.registry`;
``scenario`` the validated :class:`auvsim.schema.Scenario`, read as typed attributes) builds a
:class:`~controllers.nmpc.feedback_linearization.FeedbackLinearizationNMPC` on the plant's symbolic model,
``make_nmpctaylor`` a :class:`~controllers.nmpc.taylor.TaylorNMPC`. Both need the plant state, so they set
``spec.state_feedback``; the sampling interval is ``[simulation] dt``.

Scenario keys used
------------------
nmpcfl
    ``[controller]`` p, N, Tp (required), Q, R (default 1e-4), alpha, options;
    ``[constraints]`` u_min, u_max; ``[qp]`` method (the linear QP (5.10), default daqp).
nmpctaylor
    ``[controller]`` Q, R (default 1e-3, the Taylor design's own), options;
    ``[constraints]`` u_min, u_max, y_min, y_max; ``[qp]`` method.

Any other ``[controller]``, ``[constraints]`` or ``[qp]`` key is rejected (the Laguerre
observer, the QP policy, u̇ limits… do not exist in these designs), as is any unknown
``options`` key; each error lists what is valid. The checks and defaults are the typed schema's
(:class:`auvsim.schema.FLController`, :class:`auvsim.schema.TaylorController`), run before
anything is built.

``[controller.options]`` of nmpcfl
    ``constraint_method`` ("linear_qp" | "nonlinear_slsqp" | "nonlinear_shor"), ``solve_every``
    (int ≥ 1), ``policy`` (singular β: "hold" | "saturate" | "raise"),
    ``zdot`` ("difference" | "model"), ``theta`` ("plant": the plant's own θ(t), known to the
    controller; "zero"; or nominal value(s)), ``design_model`` ("exact" | "approximate", the
    latter for plants whose ``symbolic()`` takes ``approximate``, e.g. ballbeam: HSK's model),
    ``cond_max``, ``sigma_min``, ``damping`` (floats), ``optimizer`` (table passed to SLSQP or
    the r-algorithm, e.g. ``{maxiter = 50}`` or ``{penalty = 1e4, max_iter = 500}``).
``[controller.options]`` of nmpctaylor
    ``order`` (Taylor order ρ), ``Np`` (prediction instants), ``tau`` (their spacing, s,
    default dt), ``relinearize`` (int ≥ 0), ``theta`` (nominal θ values or "zero").

The applied input is always inside ``[constraints] u_min``/``u_max`` (the controller saturates the law's u;
where it clipped, the trajectory's ``u_cmd`` holds the law's u and ``--json`` ``input_applied`` counts the samples
and the largest excess). A singular β is visible in the trajectory: every sample where it occurred has the status
``"singular_beta"`` (``Trajectory.qp_status``), and the controller keeps the reports in ``events``.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np

from auvsim.errors import ScenarioError
from auvsim.schema import FLController, Scenario, TaylorController
from controllers.base import Measurement, Move, MoveStatus
from controllers.nmpc.feedback_linearization import FeedbackLinearizationNMPC
from controllers.nmpc.lie import linearize_model
from controllers.nmpc.taylor import TaylorNMPC

__all__ = ["ScenarioFLNMPC", "make_nmpcfl", "make_nmpctaylor"]


class ScenarioFLNMPC(FeedbackLinearizationNMPC):
    """:class:`FeedbackLinearizationNMPC` whose Move.status says ``"singular_beta"`` at every sample
    where β was singular (between solves too), so a run's trajectory shows it."""

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        mv = super().step(meas, r)
        if "singular" in mv.info:
            mv.status = MoveStatus.SINGULAR_BETA
        return mv


def _bad(sc: Scenario, key: str, msg: str) -> ScenarioError:
    return ScenarioError(msg, source=sc.source, key=f"controller.options.{key}")


def _theta_values(sc: Scenario, v: Any, n: int) -> np.ndarray:
    if v == "zero":
        return np.zeros(n)
    arr = np.atleast_1d(np.asarray(v, dtype=float))  # numbers, checked by the schema
    if arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    if arr.shape != (n,):
        raise _bad(sc, "theta", f"the model has {n} θ symbol(s); got {arr.size} value(s)")
    return arr


def _symbolic(sc: Scenario, plant, design_model: str = "exact"):
    if not hasattr(plant, "symbolic"):
        raise ScenarioError(
            f"plant {getattr(plant, 'name', '?')!r} has no symbolic model; the NMPC designs need "
            "one of the auvsim.plants.nonlinear plants",
            source=sc.source,
            key="plant.name",
        )
    if design_model == "approximate":
        if "approximate" not in inspect.signature(plant.symbolic).parameters:
            raise _bad(
                sc, "design_model", f"plant {plant.name!r} has only its exact model; 'approximate' exists for ballbeam"
            )
        return plant.symbolic(approximate=True)
    return plant.symbolic()


def _limit(spec, key: str):
    v = spec.limits.get(key)
    return None if v is None else np.asarray(v, dtype=float)


def _weight(v: Any) -> np.ndarray | None:
    return None if v is None else np.asarray(v, dtype=float)


def _qp_method(sc: Scenario) -> str:
    """``[qp] method``, the designs' own daqp when not given."""
    return "daqp" if sc.qp.method is None else sc.qp.method


def make_nmpcfl(sc: Scenario, plant, spec) -> FeedbackLinearizationNMPC:
    """Feedback-linearisation NMPC (§5.2) for a scenario; sets ``spec.state_feedback``.

    Raises
    ------
    ScenarioError
        Missing p/N/Tp, an unknown or ill-typed option, or a key this design does not use.
    """
    c = sc.controller_as(FLController)
    opts = c.options  # every option checked and defaulted by auvsim.schema.FLOptions
    model = _symbolic(sc, plant, opts.design_model)
    method, policy, zdot = opts.constraint_method, opts.policy, opts.zdot
    solve_every, optimizer = opts.solve_every, opts.optimizer
    kw: dict[str, Any] = {
        k: float(getattr(opts, k)) for k in ("cond_max", "sigma_min", "damping") if getattr(opts, k) is not None
    }
    n_th = len(getattr(model, "theta", ()))
    theta_opt = opts.theta
    if theta_opt == "plant":
        theta = plant.theta if n_th and hasattr(plant, "theta") else None
    else:
        theta = _theta_values(sc, theta_opt, n_th)
    N = c.N
    lin = linearize_model(model)
    spec.state_feedback = True
    spec.extra["nmpc"] = {
        "relative_degrees": list(lin.relative_degrees),
        "constraint_method": method,
        "solve_every": solve_every,
        "policy": policy,
    }
    return ScenarioFLNMPC(
        lin,
        c.p,
        N,
        c.Tp,
        _weight(c.Q),
        _weight(c.R),
        dt=float(sc.simulation.dt),
        alpha=float(c.alpha),
        u_min=_limit(spec, "u_min"),
        u_max=_limit(spec, "u_max"),
        constraint_method=method,
        qp_method=_qp_method(sc),
        solve_every=solve_every,
        singular_policy=policy,
        theta=theta,
        zdot=zdot,
        optimizer_options=dict(optimizer),
        **kw,
    )


def make_nmpctaylor(sc: Scenario, plant, spec) -> TaylorNMPC:
    """Taylor-series prediction NMPC (§5.4) for a scenario; sets ``spec.state_feedback``.

    Raises
    ------
    ScenarioError
        An unknown or ill-typed option, or a key this design does not use.
    """
    c = sc.controller_as(TaylorController)
    opts = c.options  # checked and defaulted by auvsim.schema.TaylorOptions
    model = _symbolic(sc, plant)
    dt = float(sc.simulation.dt)
    order, Np, relin = opts.order, opts.Np, opts.relinearize
    tau = float(dt if opts.tau is None else opts.tau)
    n_th = len(getattr(model, "theta", ()))
    theta = _theta_values(sc, opts.theta, n_th) if opts.theta is not None else None
    if theta is None and n_th and hasattr(plant, "theta"):
        theta = plant.theta(0.0)  # the Taylor design holds θ constant
    spec.state_feedback = True
    spec.extra["nmpc"] = {"order": order, "Np": Np, "tau": tau, "relinearize": relin}
    return TaylorNMPC(
        model,
        dt=dt,
        order=order,
        Np=Np,
        tau=tau,
        Q=_weight(c.Q),
        R=_weight(c.R),
        u_min=_limit(spec, "u_min"),
        u_max=_limit(spec, "u_max"),
        y_min=_limit(spec, "y_min"),
        y_max=_limit(spec, "y_max"),
        qp_method=_qp_method(sc),
        relinearize=relin,
        theta=theta,
    )
