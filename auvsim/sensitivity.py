"""How far a scenario's results move when its run is nudged by rounding-sized amounts.

A well-posed closed loop damps rounding: perturb the plant's initial state, or the model the
controller is designed on, by a relative 1e-12 and every ``--json`` metric should move by no more
than about that much (this module's goal: ≤ :data:`GOAL` relative). A metric that moves by more
hangs on rounding, so it can differ between two machines (another BLAS kernel sums a dot product
in another order); the golden tests derive their per-metric tolerances from these measurements.

Two perturbations, each of a relative size ``rel`` with a fixed pattern of signs (``seed``):

``x0``
    the plant's initial state: every entry x_i of it moves by ``rel · max(|x_i|, 1) · s_i`` with
    s_i = ±1 (the ``max`` so that states that start at zero move too; in the state's unit);
``model``
    the linear model the controller is designed on (:meth:`Plant.model`, or the Brunovsky model of
    the feedback-linearising NMPC): every entry of A, B and C moves by ``rel · |entry| · s`` (zero
    entries stay zero, so the structure is kept). Controllers designed on neither (the Taylor NMPC,
    a PID) report it as not applicable.

:func:`measure` runs the scenario three times (nominal, ``x0``, ``model``) and returns, for each
perturbation, every metric's change (:func:`change`) and the largest; ``auvsim sensitivity`` prints it.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from auvsim.errors import SimulationError

__all__ = [
    "ABS_FLOOR",
    "GOAL",
    "REL",
    "SENSITIVE",
    "TIMING_KEYS",
    "VIOLATION_FLOOR",
    "change",
    "delta",
    "flatten",
    "floors",
    "measure",
    "metrics_of",
]

#: the default size of both perturbations, relative
REL = 1e-12
#: the goal for every metric of a well-posed scenario: moved by at most this, relative, at ``REL``
GOAL = 1e-8
#: a value below this (in its own unit) is zero for the comparison: final errors of 1e-13 or a limit
#: violation of 1e-16 are rounding, and a relative change of them says nothing (the golden files' ATOL)
ABS_FLOOR = 1e-9
#: a limit violation is compared on the scale of the limits themselves (O(1e-3 … 1e2) in the shipped scenarios): a
#: violation of 1e-12 that moves by 2e-12 is rounding, not a change of result
VIOLATION_FLOOR = 1e-3
#: wall-clock figures in the metrics: not results
TIMING_KEYS = frozenset({"median_us", "p99_us"})
#: scenarios known not to meet :data:`GOAL`, with the measured reason (records: ``tests/golden/sensitivity/NAME.json``)
SENSITIVE: dict[str, str] = {
    "ballbeamthesis_nmpcfl_constrained": (
        "the thesis's ball and beam as printed: β = −2θx3 vanishes at the rest point, so the feedback linearisation "
        "is singular where the run ends; the final error moves 4.4e-8 of the mean tracking error, the IAE 4.4e-9"
    ),
    "extruder_cmpc_qpcase2": (
        "Shor's r-algorithm stops on its iteration budget, so the iteration count moves (mean 122, by 1.5e-2); "
        "the tracking metrics move by 5e-15 and the limits hold to 1e-14"
    ),
    "extruder_cmpc_qpcase4": (
        "the primal-dual interior point method reaches its tolerance on the first QP (merit 3e-10 in 15 steps) "
        "but its polished point fails the certificate, so every QP of the nominal run is a numerical_error and the "
        "loop holds u̇ = 0 for 300 s (3001 failures of 3001, shown as such); a 1e-12 change of x0 lets some QPs "
        "pass and the run moves (rise times appear): a knife edge of the solver, not of the plant"
    ),
    "mimo515_nmpcfl_constrained": (
        "the Laguerre CMPC on the Brunovsky chain (p = 5, Tp = 150 s) has cond(Ω) = 2.6e12, so a 1e-12 change of "
        "that model moves the overshoot (9.86 %) by 8e-5 relative; its state-dependent limits add 3.3e-7 (x0)"
    ),
    "mimo515_nmpcfl_inputdist": (
        "the Brunovsky design's cond(Ω) = 2.6e12 (p = 5, Tp = 150 s): a 1e-12 change of that model moves the "
        "overshoot by 1.1e-4 relative; x0 by 2.7e-12"
    ),
    "mimo515_nmpcfl_outputdist": (
        "the Brunovsky design's cond(Ω) = 2.6e12: a 1e-12 change of that model moves the final error by 2.0e-6 of "
        "the mean tracking error; x0 by 1.0e-12"
    ),
    "mimo515_nmpcfl_unconstrained": (
        "the Brunovsky design's cond(Ω) = 2.6e12: a 1e-12 change of that model moves the final error by 1.5e-6 of "
        "the mean tracking error; x0 by 1.5e-12"
    ),
    "mimo517_nmpcfl_constrained": (
        "the Brunovsky design's cond(Ω) = 2.8e9 (p = 23, Tp = 150 s): a 1e-12 change of that model moves the "
        "overshoot by 3.2e-6 relative; x0 by 3.9e-12"
    ),
    "remus_nmpcfl_lawnmower": (
        "the Brunovsky design's cond(Ω) = 3.6e13 (p = 3, Tp = 150 s): a 1e-12 change of that model moves the "
        "IAE by 1.1e-7 relative; x0 by 1e-12"
    ),
    "mimo515_nmpcfl_constrainednonlinear": (
        "SLSQP on the nonlinear input constraints stops unconverged at some samples (qp.failures moves by 83 %), "
        "so the applied input differs by up to 0.73 of its limit gap; the IAE moves by 1.5e-5"
    ),
    "mimo515_nmpcfl_constrainedshor": (
        "Shor's r-algorithm on the nonlinear input constraints stops on its iteration budget; the applied input "
        "moves by 2.1e-2, the IAE by 3.8e-5, the overshoot by 4.8e-4"
    ),
    "remusvehicle_nmpcfl_case1": (
        "the documented divergent case (p = 1/15 on the MuJoCo vehicle leaves the depth by 21 m): after its first "
        "infeasible QP the loop magnifies rounding; x0 moves the IAE by 5.5e-8, the applied input by 5.6e-7, and "
        "the Brunovsky design model (cond(Ω) large) the count of clipped samples by 2 of 14"
    ),
}


def flatten(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The leaves of a metrics mapping by dotted path (``outputs[0].iae``), timing keys left out."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        if k in TIMING_KEYS:
            continue
        path = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out.update(flatten(v, path))
        elif isinstance(v, list | tuple):
            for i, item in enumerate(v):
                if isinstance(item, Mapping):
                    out.update(flatten(item, f"{path}[{i}]"))
                else:
                    out[f"{path}[{i}]"] = item
        else:
            out[path] = v
    return out


def delta(a: Any, b: Any) -> float:
    """|a − b| for two numbers (inf when one is not a number, or a non-number differs), 0 when equal."""
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, int | float) or not isinstance(b, int | float):
        return 0.0 if a == b else math.inf
    if math.isnan(a) or math.isnan(b):
        return 0.0 if math.isnan(a) and math.isnan(b) else math.inf
    return float(abs(a - b))


def change(a: Any, b: Any, floor: float = ABS_FLOOR) -> float:
    """How far ``b`` is from ``a``: :func:`delta` over ``max(|a|, floor)`` for floats, over ``max(|a|, 1)`` for
    integers (0 or inf for anything else: equal or not; a number against None is inf)."""
    d = delta(a, b)
    if d == 0.0 or math.isinf(d):
        return d
    return d / max(abs(a), 1 if isinstance(a, int) and isinstance(b, int) else floor)


def floors(flat: Mapping[str, Any], duration: float) -> dict[str, float]:
    """The scale below which a metric's value is zero for :func:`change`, by path.

    A final error is a small difference y − r: its scale is the output's mean tracking error over the run
    (IAE / duration), so that 1e-12 of the output's own size is rounding. A limit violation's is
    :data:`VIOLATION_FLOOR` (in the limit's unit). Everything else: :data:`ABS_FLOOR`.
    """
    out: dict[str, float] = {}
    for k in flat:
        if k.endswith(".final_error"):
            iae = flat.get(k[: -len("final_error")] + "iae")
            mean = abs(iae) / duration if isinstance(iae, int | float) and duration > 0 else 0.0
            out[k] = max(ABS_FLOOR, mean)
        elif k.startswith("constraints.") or k == "input_applied.max_difference":
            out[k] = VIOLATION_FLOOR
        else:
            out[k] = ABS_FLOOR
    return out


def metrics_of(cfg: dict) -> dict[str, Any]:
    """Build and run a scenario mapping; its metrics, with ``stopped`` (the reason, or None) added."""
    from auvsim.build import build, run_spec

    spec = build(cfg)
    try:
        traj = run_spec(spec)
        stopped = None
    except SimulationError as exc:
        traj, stopped = exc.trajectory, str(exc)
    return {**traj.metrics(), "stopped": stopped}


def _signs(size: int, seed: int) -> np.ndarray:
    return np.where(np.random.default_rng(seed).random(size) < 0.5, -1.0, 1.0)


def _nudge_state(plant: Any, rel: float, seed: int) -> str | None:
    """Perturb the plant's initial state in place; the attribute's name, or None if it has none."""
    for owner, attr, label in (
        (plant, "x0", "x0"),
        (plant, "levels0", "levels0"),
        (getattr(plant, "vehicle", None), "x0", "vehicle.x0"),
    ):
        value = getattr(owner, attr, None) if owner is not None else None
        if value is None:
            continue
        x = np.asarray(value, dtype=float)
        setattr(owner, attr, x + rel * np.maximum(np.abs(x), 1.0) * _signs(x.size, seed).reshape(x.shape))
        return label
    return None


def _nudge_model(plant: Any, rel: float, seed: int, used: list[bool]) -> str | None:
    """Make ``plant.model()`` return its model with A, B, C perturbed; sets ``used[0]`` when it is called."""
    from controllers.models import LinearModel

    original = getattr(plant, "model", None)
    if not callable(original):
        return None

    def model() -> LinearModel:
        used[0] = True
        return _perturbed_model(original(), rel, seed)

    plant.model = model
    return "model"


def _perturbed_model(m: Any, rel: float, seed: int) -> Any:
    """The LinearModel ``m`` with every entry of A, B, C moved by ``rel · |entry| · ±1``."""
    from controllers.models import LinearModel

    A, B, C = (np.asarray(x, dtype=float) for x in (m.A, m.B, m.C))
    s = _signs(A.size + B.size + C.size, seed)
    a, b = A.size, A.size + B.size
    return LinearModel(
        A * (1 + rel * s[:a].reshape(A.shape)),
        B * (1 + rel * s[a:b].reshape(B.shape)),
        C * (1 + rel * s[b:].reshape(C.shape)),
    )


@contextlib.contextmanager
def _perturbed(kind: str, rel: float, seed: int, report: dict[str, Any]) -> Iterator[None]:
    """While open, scenarios are built with the ``kind`` perturbation (and without the design cache)."""
    import auvsim.build as build_mod

    make, cache = build_mod._make_plant, build_mod._DESIGN_CACHE
    used = [False]

    def make_plant(cfg: dict, name: str, pl: dict) -> Any:
        plant = make(cfg, name, pl)
        report["perturbed"] = _nudge_state(plant, rel, seed) if kind == "x0" else _nudge_model(plant, rel, seed, used)
        return plant

    import controllers.nmpc.feedback_linearization as fl_mod

    fl_ns = vars(fl_mod)  # the module's own name for controllers.cmpc.design (imported there by name)
    fl_design = fl_ns["design"]
    fl_used = [False]

    def perturbed_design(model: Any, *args: Any, **kwargs: Any) -> Any:
        # the feedback-linearising NMPC designs its Laguerre CMPC on the Brunovsky model ż = Az + Bv
        fl_used[0] = True
        return fl_design(_perturbed_model(model, rel, seed), *args, **kwargs)

    build_mod._make_plant = make_plant
    build_mod._DESIGN_CACHE = {}  # a perturbed design must neither be reused nor be left for a nominal run
    if kind == "model":
        fl_ns["design"] = perturbed_design
    try:
        yield
    finally:
        build_mod._make_plant, build_mod._DESIGN_CACHE = make, cache
        fl_ns["design"] = fl_design
        if kind == "model":
            report["perturbed"] = "model" if used[0] else ("brunovsky design model" if fl_used[0] else None)


def measure(cfg: dict, rel: float = REL, seed: int = 0) -> dict[str, Any]:
    """The sensitivity of one scenario's metrics to a relative ``rel`` perturbation of x0 and of the design model.

    Parameters
    ----------
    cfg : dict
        A scenario mapping (:func:`auvsim.scenario.load_scenario`).
    rel : float
        Relative size of each perturbation.
    seed : int
        Seed of the perturbations' sign pattern.

    Returns
    -------
    dict
        ``scenario``, ``rel``, and for ``x0`` and ``model`` each: ``perturbed`` (what was perturbed, None when
        not applicable), ``max`` (the largest :func:`change` of any metric, None when not applicable),
        ``worst`` (that metric's path), ``changes`` (every metric's change, by path, against its
        :func:`floors` scale) and ``deltas`` (every metric's absolute change |Δ|, by path).
    """
    nominal = flatten(metrics_of(cfg))
    scale = floors(nominal, float(cfg.get("simulation", {}).get("duration", 0.0)))
    out: dict[str, Any] = {"scenario": cfg.get("name"), "rel": rel}
    for kind in ("x0", "model"):
        report: dict[str, Any] = {}
        with _perturbed(kind, rel, seed, report):
            now = flatten(metrics_of(cfg))
        if report.get("perturbed") is None:
            out[kind] = {"perturbed": None, "max": None, "worst": None, "changes": {}, "deltas": {}}
            continue
        changes = {k: change(v, now.get(k), scale[k]) for k, v in nominal.items()}
        changes.update({k: math.inf for k in now if k not in nominal})
        deltas = {k: delta(v, now.get(k)) for k, v in nominal.items()}
        worst = max(changes, key=lambda k: changes[k]) if changes else None
        out[kind] = {
            "perturbed": report["perturbed"],
            "max": changes[worst] if worst is not None else 0.0,
            "worst": worst,
            "changes": changes,
            "deltas": deltas,
        }
    return out
