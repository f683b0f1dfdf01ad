"""User code in a run: controllers and plants named by a scenario (``factory = "module:function"``) or
passed as objects to :func:`auvsim.run`.

**A scenario with ``type = "python"`` or ``name = "python"`` imports and executes the named code.**

Everything here is checked before the loop runs, and again at every sample, so that user code fails
with this package's errors (never a traceback from deep inside the runner, never a NaN into the plant):

- a factory that cannot be imported, is not callable, raises, or returns an object that is not a
  controller (``reset`` and ``step``) or a plant (the :class:`~auvsim.plants.base.Plant` attributes)
  is a :class:`~auvsim.errors.ScenarioError` with key ``controller.factory`` or ``plant.factory``;
- a controller whose ``step`` does not return a :class:`~controllers.base.Move`, or whose move has the
  wrong shape or a non-finite entry, raises :class:`ControllerError` at that sample (the first step at
  the latest), which stops the run (:class:`~auvsim.errors.SimulationError`, exit 3);
- a plant whose ``reset``/``step`` return the wrong shape raises :class:`~auvsim.errors.PlantError`.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from auvsim.errors import AuvsimError, PlantError, ScenarioError
from controllers.base import Measurement, Move

__all__ = [
    "CheckedController",
    "CheckedPlant",
    "ControllerError",
    "check_controller",
    "check_plant",
    "load_factory",
    "make_python_controller",
    "python_plant",
]

#: what a plant object must have (the Plant protocol; ``model()`` only when a design needs it)
PLANT_ATTRS = ("input_names", "output_names", "u0", "reset", "step", "state")


class ControllerError(AuvsimError, ValueError):
    """A user controller returned something the runner cannot apply (wrong type, shape, non-finite)."""


def load_factory(spec: str, key: str, source: str | None = None) -> Callable[..., Any]:
    """Import ``"package.module:function"`` (dotted attributes allowed after the colon).

    Raises
    ------
    ScenarioError
        With ``key`` (``"controller.factory"`` or ``"plant.factory"``) when the module cannot be
        imported, the attribute is missing or is not callable.
    """
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ScenarioError(f'expected "package.module:function", got {spec!r}', source=source, key=key)
    mod_name, attr = spec.split(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except Exception as exc:  # ImportError, or anything the module raises when imported
        raise ScenarioError(
            f"factory {spec!r}: cannot import module {mod_name!r} ({type(exc).__name__}: {exc})", source=source, key=key
        ) from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ScenarioError(
                f"factory {spec!r}: module {mod_name!r} has no attribute {attr!r}", source=source, key=key
            )
        obj = getattr(obj, part)
    if not callable(obj):
        raise ScenarioError(f"factory {spec!r} is a {type(obj).__name__}, not a callable", source=source, key=key)
    return obj


def _call(
    fn: Callable[..., Any], spec: str, key: str, source: str | None, args: tuple, kwargs: dict, extra: Mapping[str, Any]
) -> Any:
    """Call a factory with ``args``, ``kwargs`` (the scenario's options) and whichever of ``extra``
    its signature names (or all of them when it takes ``**kwargs``)."""
    params: Mapping[str, inspect.Parameter]
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        params = {}
    var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    kw = dict(kwargs)
    for k, v in extra.items():
        if (k in params or var_kw) and k not in kw:
            kw[k] = v
    try:
        return fn(*args, **kw)
    except AuvsimError as exc:
        raise ScenarioError(f"factory {spec!r}: {type(exc).__name__}: {exc}", source=source, key=key) from None
    except Exception as exc:  # user code: any exception is a build error naming the factory
        raise ScenarioError(f"factory {spec!r} raised {type(exc).__name__}: {exc}", source=source, key=key) from exc


def _what(obj: Any, where: str) -> str:
    """ "controller factory 'm:f' returned a int, which is" or "the controller object C is"."""
    return f"{where} returned a {type(obj).__name__}, which is" if "factory" in where else f"{where} is"


def check_controller(obj: Any, where: str, key: str | None = None, source: str | None = None) -> CheckedController:
    """``obj`` wrapped in the runner's checks, or a ScenarioError saying what a controller needs."""
    if isinstance(obj, CheckedController):
        return obj
    missing = [m for m in ("reset", "step") if not callable(getattr(obj, m, None))]
    if missing:
        raise ScenarioError(
            f"{_what(obj, where)} not a controller: it has no "
            f"{' and no '.join(missing)} method (expected reset(y0, u0) and "
            f"step(meas, r) -> controllers.base.Move)",
            source=source,
            key=key,
        )
    return CheckedController(obj, where)


def check_plant(obj: Any, where: str, key: str | None = None, source: str | None = None) -> CheckedPlant:
    """``obj`` wrapped in shape checks, or a ScenarioError saying what a plant needs."""
    if isinstance(obj, CheckedPlant):
        return obj
    # on the class too: a ``state`` property may fail before reset()
    missing = [a for a in PLANT_ATTRS if not (hasattr(type(obj), a) or hasattr(obj, a))]
    if missing:
        raise ScenarioError(
            f"{_what(obj, where)} not a plant: it lacks "
            f"{', '.join(missing)} (expected the auvsim.plants.base.Plant attributes: "
            f"{', '.join(PLANT_ATTRS)}, and model() for model-based controllers)",
            source=source,
            key=key,
        )
    try:
        u0 = np.asarray(obj.u0, dtype=float).reshape(-1)
        r, q = len(obj.input_names), len(obj.output_names)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(
            f"{where}: u0, input_names and output_names must be a vector and two sequences of names ({exc})",
            source=source,
            key=key,
        ) from None
    if u0.shape != (r,) or not np.all(np.isfinite(u0)):
        raise ScenarioError(
            f"{where}: u0 must hold {r} finite values (one per input), got {u0.tolist()}", source=source, key=key
        )
    if q < 1 or r < 1:
        raise ScenarioError(
            f"{where}: a plant needs at least one input and one output (got r = {r}, q = {q})", source=source, key=key
        )
    return CheckedPlant(obj, where)


class CheckedController:
    """A user controller behind the runner's checks (same ``reset``/``step``; other attributes forwarded).

    ``step`` must return a :class:`~controllers.base.Move` with ``udot`` or ``u`` of shape (r,), finite;
    ``xhat``, when given, a finite vector of the same size at every sample. Anything else raises
    :class:`ControllerError` naming the controller, the sample time and what was expected.
    """

    def __init__(self, inner: Any, where: str) -> None:
        self.inner = inner
        self.where = where
        self._r = 0
        self._nx: int | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["inner"], name)

    def reset(self, y0: np.ndarray, u0: np.ndarray) -> None:
        self._r = int(np.asarray(u0).size)
        self._nx = None
        self.inner.reset(y0, u0)

    def step(self, meas: Measurement, r: np.ndarray) -> Move:
        move = self.inner.step(meas, r)
        t = f"t = {meas.t:.4g} s"
        if not isinstance(move, Move):
            raise ControllerError(
                f"{self.where}: step() at {t} returned a {type(move).__name__}; expected a "
                f"controllers.base.Move (Move(udot=...) or Move(u=...), shape ({self._r},))"
            )
        which = "u" if move.u is not None else "udot"
        val = move.u if move.u is not None else move.udot
        if val is None:
            raise ControllerError(
                f"{self.where}: step() at {t} returned a Move with neither udot nor u; "
                f"expected one of them, shape ({self._r},)"
            )
        try:
            arr = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            raise ControllerError(f"{self.where}: step() at {t}: Move.{which} is not numeric: {val!r}") from None
        if arr.shape != (self._r,):
            raise ControllerError(
                f"{self.where}: step() at {t}: Move.{which} has shape {arr.shape}; expected "
                f"({self._r},), one value per plant input"
            )
        if not np.all(np.isfinite(arr)):
            raise ControllerError(
                f"{self.where}: step() at {t}: Move.{which} = {arr.tolist()} is not finite; "
                f"nothing was applied to the plant"
            )
        out = Move(**{**move.__dict__, which: arr})
        if move.xhat is not None:
            xh = np.asarray(move.xhat, dtype=float).reshape(-1)
            if self._nx is None:
                self._nx = xh.size
            if xh.size != self._nx:
                raise ControllerError(
                    f"{self.where}: step() at {t}: Move.xhat has {xh.size} entries, earlier "
                    f"{self._nx}; an estimate must keep its size"
                )
            out.xhat = xh
        if not isinstance(out.status, str):
            out.status = str(out.status)
        return out


class CheckedPlant:
    """A user plant behind shape checks (other attributes, e.g. ``model``, ``input_range``, forwarded)."""

    def __init__(self, inner: Any, where: str) -> None:
        self.inner = inner
        self.where = where
        self.name = str(getattr(inner, "name", type(inner).__name__))
        self.input_names = tuple(str(n) for n in inner.input_names)
        self.output_names = tuple(str(n) for n in inner.output_names)
        self.state_names = tuple(str(n) for n in getattr(inner, "state_names", ()))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["inner"], name)

    @property
    def u0(self) -> np.ndarray:
        return np.asarray(self.inner.u0, dtype=float).reshape(-1)

    def _y(self, y: Any, what: str) -> np.ndarray:
        try:
            arr = np.asarray(y, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise PlantError(f"{self.where}: {what} returned {type(y).__name__}, not a numeric vector") from None
        q = len(self.output_names)
        if arr.shape != (q,):
            raise PlantError(
                f"{self.where}: {what} returned {arr.size} values; expected {q} (one per output "
                f"{', '.join(self.output_names)})"
            )
        return arr

    def reset(self) -> np.ndarray:
        return self._y(self.inner.reset(), "reset()")

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        return self._y(self.inner.step(u, dt), "step(u, dt)")

    @property
    def state(self) -> np.ndarray:
        x = np.asarray(self.inner.state, dtype=float).reshape(-1)
        if self.state_names and x.size != len(self.state_names):
            raise PlantError(f"{self.where}: state has {x.size} entries for {len(self.state_names)} state names")
        return x

    def model(self):
        fn = getattr(self.inner, "model", None)
        if fn is None:
            raise PlantError(
                f"{self.where}: the plant has no model() (a linear design model is needed by this controller)"
            )
        return fn()


def python_plant(factory: str, options: Mapping[str, Any] | None = None, *, source: str | None = None):
    """The plant of ``[plant] name = "python"``: ``factory(**options)``, checked.

    Raises
    ------
    ScenarioError
        Key ``plant.factory``: the factory cannot be imported, raised, or returned no plant.
    """
    fn = load_factory(factory, "plant.factory", source)
    obj = _call(fn, factory, "plant.factory", source, (), dict(options or {}), {})
    return check_plant(obj, f"plant factory {factory!r}", "plant.factory", source)


def make_python_controller(scenario: Any, plant, spec) -> CheckedController:
    """The controller of ``[controller] type = "python"`` (its builder in :mod:`auvsim.registry`).

    Calls ``factory(model, **options)`` with ``model = plant.model()`` (None when the plant has no
    model), adding ``dt``, ``limits`` and ``plant`` when the factory's signature names them; ``scenario`` is the
    validated :class:`auvsim.schema.Scenario` (its ``controller`` a :class:`auvsim.schema.PythonController`).
    """
    c = scenario.controller
    factory = c.factory
    source = scenario.source
    fn = load_factory(factory, "controller.factory", source)
    model_fn = getattr(plant, "model", None)
    model = None
    if model_fn is not None:
        try:
            model = model_fn()
        except (NotImplementedError, PlantError):
            model = None
    spec.state_feedback = bool(c.state_feedback)
    extra = {"dt": scenario.simulation.dt, "limits": dict(spec.limits), "plant": plant}
    obj = _call(fn, factory, "controller.factory", source, (model,), dict(c.options), extra)
    return check_controller(obj, f"controller factory {factory!r}", "controller.factory", source)
