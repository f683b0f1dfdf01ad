"""The typed scenario schema: one pydantic model per section, every default in one place.

A scenario file is validated as a whole by :func:`validate_model` before anything is built:
unknown keys are forbidden (the message lists the valid ones), ``[plant]`` is a discriminated
union on ``name`` (each plant declares its own options), ``[controller]`` one on ``type``
(each design declares the keys it reads, ``[controller.options]`` included), and the
cross-section rules (``r`` or ``setpoint``, never both; the constraint and QP keys a design
reads; the bounded number of samples) are checked at the top.

Numbers
-------
- ``Real``: an integer, a float or a fraction string (``"1/15"``); finite; never a boolean.
- ``Int``: an integer (``2.5`` and ``"3"`` are errors).
- Angles: on the keys whose values are per-channel signals (limits, set-points, disturbance
  magnitudes, initial states and inputs), a string may carry a unit: ``"15 deg"``, ``"0.2 rad"``
  for angles, ``"20 deg/s"``, ``"0.3 rad/s"`` for rates. The value is converted to radians
  (per second) and remembers its unit (:class:`Quantity`), so that the build step can check
  that the channel it lands on really is an angle (``[rad]``) or an angular rate (``[rad/s]``).
  Anywhere else a unit is an error (``N = "100 deg"``, ``duration = "30 deg"``).
"""

from __future__ import annotations

import functools
import itertools
import math
import re
from collections.abc import Callable
from fractions import Fraction
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, TypeAlias, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    StrictBool,
    StrictStr,
    Tag,
    TypeAdapter,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from auvsim.errors import ScenarioError

__all__ = [
    "MAX_SAMPLES",
    "Quantity",
    "Scenario",
    "check_key_value",
    "section_keys",
    "to_scenario_error",
    "validate_model",
]

#: the most samples a run may have (duration/dt + 1): the runner allocates (q + r + n + …)·K floats,
#: and 2e6 samples of the largest shipped plant (REMUS, ≈ 50 rows with the observer) are ≈ 0.8 GB
MAX_SAMPLES = 2_000_000

ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
RATE_UNITS = {"deg/s": math.pi / 180.0, "rad/s": 1.0}

_NUM = re.compile(
    r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(?:/\s*([-+]?(?:\d+\.?\d*|\.\d+)"
    r"(?:[eE][-+]?\d+)?))?\s*(?:\s([A-Za-z/]+))?\s*$"
)
_INF = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf}


class Quantity(float):
    """A float that came from a string with a unit (``"15 deg"`` → 0.2618, ``unit == "deg"``)."""

    __slots__ = ("unit",)
    unit: str

    def __new__(cls, value: float, unit: str) -> Quantity:
        obj = super().__new__(cls, value)
        obj.unit = unit
        return obj

    def __reduce__(self):  # keep the unit through copy.deepcopy and pickling
        return (Quantity, (float(self), self.unit))

    @property
    def is_rate(self) -> bool:
        """True for ``deg/s`` and ``rad/s``."""
        return self.unit in RATE_UNITS


def _err(kind: str, msg: str) -> PydanticCustomError:
    return PydanticCustomError(kind, msg)  # no context: the message is not formatted


def _got(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _parse_number(v: Any, *, units: dict[str, float] | None = None, allow_inf: bool = False) -> float:
    """One scalar: int, float or a fraction/unit string. Raises PydanticCustomError."""
    unit_hint = f", or with a unit ({', '.join(repr('15 ' + u) for u in units)})" if units else ""
    expected = f'expected a number (or a fraction like "1/15"{unit_hint})'
    if isinstance(v, bool):
        raise _err("number", f"{expected}, got the boolean {v!r}")
    if isinstance(v, int):
        out: float = v
    elif isinstance(v, float):
        out = v
    elif isinstance(v, str):
        if allow_inf and v.strip().lower() in _INF:
            return _INF[v.strip().lower()]
        m = _NUM.match(v)
        if not m:
            raise _err("number", f"{expected}, got {_got(v)}")
        num, den, unit = m.groups()
        try:
            value = float(Fraction(num) / Fraction(den)) if den is not None else float(num)
        except (ValueError, ZeroDivisionError, OverflowError):
            raise _err("number", f"{expected}, got {_got(v)}") from None
        if unit is not None:
            if not units:
                raise _err("unit", f"expected a plain number (this quantity takes no unit), got {_got(v)}")
            if unit not in units:
                raise _err("unit", f"expected a unit of {', '.join(units)}, got {unit!r} in {_got(v)}")
            value = value * units[unit]
            if not math.isfinite(value):
                raise _err("number", f"expected a finite number, got {_got(v)}")
            return Quantity(value, unit)
        out = value
    else:
        raise _err("number", f"{expected}, got {type(v).__name__} {_got(v)}")
    if isinstance(out, float) and math.isnan(out):
        raise _err("finite", f"expected a number, got {_got(v)} (NaN)")
    if not allow_inf and isinstance(out, float) and math.isinf(out):
        raise _err("finite", f"expected a finite number, got {_got(v)}")
    return out


def _real(
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_strict: bool = False,
    units: dict[str, float] | None = None,
    allow_inf: bool = False,
) -> Callable[[Any], float]:
    def check(v: Any) -> float:
        x = _parse_number(v, units=units, allow_inf=allow_inf)
        if lo is not None and (x <= lo if lo_strict else x < lo):
            raise _err("range", f"expected a finite number {'>' if lo_strict else '≥'} {lo:g}, got {_got(v)}")
        if hi is not None and x > hi:
            raise _err("range", f"expected a finite number ≤ {hi:g}, got {_got(v)}")
        return x

    return check


def _int(lo: int | None = None, hi: int | None = None) -> Callable[[Any], int]:
    def check(v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise _err("int", f"expected an integer{f' ≥ {lo}' if lo is not None else ''}, got {_got(v)}")
        if lo is not None and v < lo:
            raise _err("range", f"expected an integer ≥ {lo}, got {v}")
        if hi is not None and v > hi:
            raise _err("range", f"expected an integer ≤ {hi:,}, got {_got(v)}")
        return v

    return check


def _vec(item: Callable[[Any], Any], *, allow_scalar: bool = True, length: int | None = None) -> Callable[[Any], Any]:
    """A scalar (when allowed) or a non-empty list of ``item``s (of ``length`` items, when given)."""

    def check(v: Any) -> Any:
        if isinstance(v, list | tuple):
            if not v:
                raise _err("list", "expected a non-empty list, got []")
            if length is not None and len(v) != length:
                raise _err("list", f"expected {length} values, got {len(v)}: {_got(v)}")
            out = []
            for i, x in enumerate(v):
                try:
                    out.append(item(x))
                except PydanticCustomError as exc:
                    raise _err(exc.type, f"[{i}] {exc.message()}") from None
            return out
        if not allow_scalar:
            raise _err("list", f"expected a list, got {_got(v)}")
        return item(v)

    return check


def _matrix(item: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """A scalar, a list (the diagonal) or a list of lists (the matrix)."""
    row = _vec(item, allow_scalar=False)

    def check(v: Any) -> Any:
        if isinstance(v, list | tuple) and v and isinstance(v[0], list | tuple):
            out = []
            for i, r in enumerate(v):
                try:
                    out.append(row(r))
                except PydanticCustomError as exc:
                    raise _err(exc.type, f"[{i}]{exc.message()}") from None
            if len({len(r) for r in out}) != 1:
                raise _err("shape", f"expected rows of equal length, got lengths {[len(r) for r in out]}")
            return out
        return _vec(item)(v)

    return check


#: symmetry and definiteness tolerance of a weight matrix, relative to its largest entry
WEIGHT_TOL = 1e-9


def _weight(*, definite: bool) -> Callable[[Any], Any]:
    """A weight: scalar or diagonal entries ≥ 0 (> 0 when ``definite``), or a symmetric positive
    semidefinite (definite) matrix."""
    entry = _real(lo=0.0, lo_strict=definite)
    mat = _matrix(_real())

    def check(v: Any) -> Any:
        if isinstance(v, list | tuple) and v and isinstance(v[0], list | tuple):
            out = mat(v)
            import numpy as np

            W = np.asarray(out, dtype=float)
            if W.shape[0] != W.shape[1]:
                raise _err("shape", f"expected a square matrix, got {W.shape[0]}×{W.shape[1]}")
            scale = max(1.0, float(np.abs(W).max()))
            if np.abs(W - W.T).max() > WEIGHT_TOL * scale:
                raise _err("symmetric", f"expected a symmetric matrix, got {_got(v)}")
            lam = float(np.linalg.eigvalsh(0.5 * (W + W.T)).min())
            if (lam <= WEIGHT_TOL * scale) if definite else (lam < -WEIGHT_TOL * scale):
                raise _err(
                    "definite",
                    f"expected a positive {'definite' if definite else 'semidefinite'} matrix "
                    f"(smallest eigenvalue {lam:.3g}), got {_got(v)}",
                )
            return out
        return _vec(entry)(v)

    return check


# ------------------------------------------------------------------ the number types of the schema
# Each is ``Annotated[Any, PlainValidator(check)]``: the validator alone decides what is accepted and what it
# becomes (a float, an int, a Quantity or a list of them: most keys take a scalar or one value per channel), and a
# field's default None means "not given"; so the static type of such a field is Any.
Real = Annotated[Any, PlainValidator(_real())]
PosReal = Annotated[Any, PlainValidator(_real(lo=0.0, lo_strict=True))]
NonNegReal = Annotated[Any, PlainValidator(_real(lo=0.0))]
Int = Annotated[Any, PlainValidator(_int())]
PosInt = Annotated[Any, PlainValidator(_int(1))]
NonNegInt = Annotated[Any, PlainValidator(_int(0))]
#: per-channel signal values: angles allowed, checked against the channel by the build step
Signal = Annotated[Any, PlainValidator(_vec(_real(units={**ANGLE_UNITS, **RATE_UNITS})))]
#: limits may be ±inf (no limit on that channel)
Limit = Annotated[Any, PlainValidator(_vec(_real(units=ANGLE_UNITS, allow_inf=True)))]
RateLimit = Annotated[Any, PlainValidator(_vec(_real(units=RATE_UNITS, allow_inf=True)))]
PosReals = Annotated[Any, PlainValidator(_vec(_real(lo=0.0, lo_strict=True)))]
NonNegReals = Annotated[Any, PlainValidator(_vec(_real(lo=0.0)))]
#: the most Laguerre functions per input: far above any useful network (the thesis uses N ≤ 12), and it keeps
#: the design's matrices (ΣN × ΣN) and the IMPC play matrices small
MAX_LAGUERRE_N = 50
#: the most fast samples in one IMPC open-loop interval (the shipped cases play at most 200): the controller
#: precomputes a matrix and, with limits, constraint rows for every one of them
MAX_INTERVAL_SAMPLES = 10_000
#: the largest Taylor order of the chapter 5 NMPC (its factorials and powers overflow far beyond the useful 2–8)
MAX_TAYLOR_ORDER = 20
#: the most prediction instants of the Taylor NMPC (each adds a block of rows to its QP)
MAX_TAYLOR_INSTANTS = 1_000
LaguerreN = Annotated[Any, PlainValidator(_vec(_int(1, MAX_LAGUERRE_N)))]
Reals = Annotated[Any, PlainValidator(_vec(_real()))]
#: output weights Q ≥ 0 and input-rate weights R > 0
QWeight = Annotated[Any, PlainValidator(_weight(definite=False))]
RWeight = Annotated[Any, PlainValidator(_weight(definite=True))]


def _strings(v: Any) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list | tuple) or not v or not all(isinstance(s, str) for s in v):
        raise _err("strings", f"expected a list of names, got {_got(v)}")
    if len(set(v)) != len(v):
        raise _err("strings", f"expected distinct names, got {_got(v)}")
    return list(v)


Names = Annotated[Any, PlainValidator(_strings)]


def _choices(*allowed: str) -> PlainValidator:
    def check(v: Any) -> str:
        if not isinstance(v, str) or v not in allowed:
            raise _err("choice", f"expected one of {', '.join(repr(a) for a in allowed)}, got {_got(v)}")
        return v

    return PlainValidator(check)


if TYPE_CHECKING:
    # Keys whose default None means "not given": that None is never validated (validate_default=False), and an
    # explicit None is refused, since the run-time annotation is the strict type alone; statically the value may be
    # None.
    OptBool: TypeAlias = bool | None
    OptStr: TypeAlias = str | None
else:
    OptBool = StrictBool
    OptStr = StrictStr


class Section(BaseModel):
    """Forbids unknown keys, naming the valid ones."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, validate_default=False)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise _err("table", f"expected a table, got {type(data).__name__} {_got(data)}")
        for k in data:
            if k not in cls.model_fields:
                raise PydanticCustomError("unknown_key", "{msg}", {"key": k, "msg": cls._unknown(k, data)})
        return data

    @classmethod
    def _unknown(cls, key: str, data: dict) -> str:
        """The message for an unknown key (sections say which design or plant they belong to)."""
        valid = [f for f in cls.model_fields if f not in ("name", "type")] or ["(none)"]
        return f"unknown key {key!r}; valid keys: {', '.join(sorted(valid))}"


class _Options(Section):
    """A ``[controller.options]`` table: the message lists the options in their order."""

    _design: ClassVar[str] = ""

    @classmethod
    def _unknown(cls, key: str, data: dict) -> str:
        return (
            f"unknown option {key!r} for controller type {cls._design!r}; valid options: {', '.join(cls.model_fields)}"
        )


def _param_table(dataclass_path: str, what: str) -> PlainValidator:
    """A table of named numeric parameters (e.g. RemusParams overrides); the names are those of the
    dataclass's fields (looked up when first needed, so importing the schema stays light)."""

    def check(v: Any) -> dict:
        fields = _dataclass_fields(dataclass_path)
        if not isinstance(v, dict):
            raise _err("table", f"expected a table of {what} parameters, got {_got(v)}")
        out = {}
        for k, x in v.items():
            if k not in fields:
                raise _err("unknown_param", f"unknown {what} parameter {k!r}; valid: {', '.join(fields)}")
            try:
                out[k] = _vec(_real())(x)
            except PydanticCustomError as exc:
                raise _err(exc.type, f"{k}: {exc.message()}") from None
        return out

    return PlainValidator(check)


@functools.cache
def _dataclass_fields(path: str) -> tuple[str, ...]:
    import dataclasses
    import importlib

    mod, attr = path.split(":")
    return tuple(f.name for f in dataclasses.fields(getattr(importlib.import_module(mod), attr)))


_REMUS_PARAMS = _param_table("auvsim.remus.params:RemusParams", "RemusParams")
_FOSSEN_PARAMS = _param_table("auvsim.remus.fossen:FossenParams", "FossenParams")


def _vehicle_params(v: Any) -> dict:
    """``[plant] params`` of the MuJoCo vehicles: RemusParams or (``hydrodynamics = "fossen"``) FossenParams names;
    which of the two is checked by :meth:`_RemusHydro._model_keys` once ``hydrodynamics`` is known."""
    if isinstance(v, dict) and any(k not in _dataclass_fields("auvsim.remus.params:RemusParams") for k in v):
        try:
            return _FOSSEN_PARAMS.func(v)  # type: ignore[call-arg]
        except PydanticCustomError:
            pass
    return _REMUS_PARAMS.func(v)  # type: ignore[call-arg]


_TANK_PARAMS = _param_table("auvsim.plants.tanks:TankParams", "TankParams")
_THESIS_COEFFS = _param_table("auvsim.remus.linear:ThesisCoefficients", "ThesisCoefficients")


def _hydro_scale(v: Any) -> dict:
    """``[plant] hydro_scale``: {group = factor > 0, buoyancy_offset = N} (:func:`auvsim.remus.params.scale_hydro`)."""
    from auvsim.remus.params import HYDRO_SCALE_KEYS

    if not isinstance(v, dict):
        raise _err("table", f"expected a table {{group = factor}} of {', '.join(HYDRO_SCALE_KEYS)}, got {_got(v)}")
    out = {}
    for k, x in v.items():
        path = f"plant.hydro_scale.{k}"
        if k not in HYDRO_SCALE_KEYS:
            msg = f"unknown coefficient group {k!r}; valid: {', '.join(HYDRO_SCALE_KEYS)}"
            raise PydanticCustomError("not_read", "{msg}", {"path": path, "msg": msg})
        try:
            out[k] = _real()(x) if k == "buoyancy_offset" else _real(lo=0.0, lo_strict=True)(x)
        except PydanticCustomError as exc:
            what = " (N, added to the buoyancy)" if k == "buoyancy_offset" else " (a factor)"
            raise PydanticCustomError("not_read", "{msg}", {"path": path, "msg": exc.message() + what}) from None
    return out


_HYDRO_SCALE = PlainValidator(_hydro_scale)

VEHICLE_OUTPUTS = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
LINEAR_REMUS_OUTPUTS = ("q", "r", "y", "z", "psi", "theta")


def _outputs(allowed: tuple[str, ...]) -> PlainValidator:
    def check(v: Any) -> list[str]:
        names = _strings(v)
        bad = [n for n in names if n not in allowed]
        if bad:
            raise _err("choice", f"expected outputs among {', '.join(allowed)}, got {bad}")
        return names

    return PlainValidator(check)


# ------------------------------------------------------------------------------------ [plant]
class _Plant(Section):
    name: str

    @classmethod
    def _unknown(cls, key: str, data: dict) -> str:
        valid = [f for f in cls.model_fields if f != "name"]
        return f"plant {data.get('name')!r} takes no option {key!r}; it takes: {', '.join(valid) or 'none'}"


class _Controller(Section):
    @classmethod
    def _unknown(cls, key: str, data: dict) -> str:
        valid = [f for f in cls.model_fields if f != "type"]
        return (
            f"{key!r} is not used by controller type {data.get('type', 'cmpc')!r} (unknown key); valid keys: "
            f"{', '.join(valid)}"
        )


class NoOptions(_Plant):
    """extruder, extruder_siso, copolymer: no options."""

    name: Literal["extruder", "extruder_siso", "copolymer"]


class TanksPlant(_Plant):
    """The nonlinear coupled tanks (levels in % of 50 cm, inflows in L/s)."""

    name: Literal["tanks"]
    levels0: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, hi=100.0), allow_scalar=False, length=2))] = None
    u0: Annotated[Any, PlainValidator(_vec(_real(lo=0.0), allow_scalar=False, length=2))] = None
    design_level: Annotated[Any, PlainValidator(_real(lo=0.0, hi=100.0, lo_strict=True))] = None
    linearization: Annotated[Any, _choices("thesis", "operating_point")] = None
    targets: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, hi=100.0), allow_scalar=False, length=2))] = None
    params: Annotated[Any, _TANK_PARAMS] = None
    max_substep: PosReal = None


class TanksLinearPlant(_Plant):
    name: Literal["tanks_linear"]
    design_level: Annotated[Any, PlainValidator(_real(lo=0.0, hi=100.0, lo_strict=True))] = None
    linearization: Annotated[Any, _choices("thesis", "operating_point")] = None
    targets: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, hi=100.0), allow_scalar=False, length=2))] = None


class SymbolicPlantOptions(_Plant):
    name: Literal["mimo515", "mimo517", "ballbeam_thesis"]
    x0: Signal = None


class BallBeamPlant(_Plant):
    name: Literal["ballbeam"]
    x0: Signal = None
    B: PosReal = None
    g: PosReal = None


class CSTRPlant(_Plant):
    name: Literal["cstr"]
    x0: Signal = None
    Cb1: PosReal = None
    Cb2: PosReal = None
    k1: PosReal = None
    k2: PosReal = None


class DiveTurnNonlinearPlant(_Plant):
    name: Literal["remus_diveturn_nonlinear"]
    x0: Signal = None
    U: PosReal = None


class RemusLinearPlant(_Plant):
    name: Literal["remus_linear"]
    coeffs: Annotated[Any, _THESIS_COEFFS] = None
    outputs: Annotated[Any, _outputs(LINEAR_REMUS_OUTPUTS)] = None
    x0: Signal = None


class _RemusHydro(_Plant):
    """``hydrodynamics = "prestero" | "fossen"`` of the MuJoCo vehicles: ``params`` names the chosen model's
    parameters, and ``hydro_scale`` (Prestero's coefficient groups) is refused on Fossen's model."""

    hydrodynamics: Annotated[Any, _choices("prestero", "fossen")] = None

    @model_validator(mode="after")
    def _model_keys(self) -> _RemusHydro:
        def bad(path: str, msg: str) -> PydanticCustomError:
            return PydanticCustomError("not_read", "{msg}", {"key": path, "path": path, "msg": msg})

        fossen = self.hydrodynamics == "fossen"
        if fossen and getattr(self, "hydro_scale", None):
            raise bad(
                "plant.hydro_scale",
                "hydro_scale scales Prestero's coefficient groups; it is not defined for plant.hydrodynamics = "
                "'fossen' (remove hydro_scale, or use hydrodynamics = 'prestero')",
            )
        params = getattr(self, "params", None) or {}
        cls = "auvsim.remus.fossen:FossenParams" if fossen else "auvsim.remus.params:RemusParams"
        fields = _dataclass_fields(cls)
        unknown = [k for k in params if k not in fields]
        if unknown:
            what = "FossenParams (plant.hydrodynamics = 'fossen')" if fossen else "RemusParams"
            raise bad("plant.params", f"unknown {what} parameter {unknown[0]!r}; valid: {', '.join(fields)}")
        return self


_VEHICLE_PARAMS = PlainValidator(_vehicle_params)


class RemusPlant(_RemusHydro):
    """The MuJoCo vehicle, fins neutral at the start. (``RemusVehicle``'s ``control_dt`` is not a scenario key:
    a scenario's control step is ``simulation.dt``.)"""

    name: Literal["remus"]
    params: Annotated[Any, _VEHICLE_PARAMS] = None
    physics_dt: PosReal = None
    outputs: Annotated[Any, _outputs(VEHICLE_OUTPUTS)] = None
    x0: Signal = None
    rate_limit: OptBool = None
    speed_bound: PosReal = None
    rate_bound: PosReal = None
    xml: OptStr = None
    hydro_scale: Annotated[Any, _HYDRO_SCALE] = None


class RemusMissionPlant(_RemusHydro):
    """The MuJoCo vehicle started in trim, designed on its own linearisation."""

    name: Literal["remus_mission"]
    params: Annotated[Any, _VEHICLE_PARAMS] = None
    outputs: Annotated[Any, _outputs(VEHICLE_OUTPUTS)] = None
    physics_dt: PosReal = None
    x0: Signal = None
    u0: Signal = None
    model: Annotated[Any, _choices("trim", "trim_full")] = None
    hydro_scale: Annotated[Any, _HYDRO_SCALE] = None


def _diveturn_outputs(v: Any) -> list[str]:
    """``["y", "z"]`` or ``["psi", "z"]``: the output pairs (6.16) is feedback-linearisable for."""
    names = _strings(v)
    if names not in (["y", "z"], ["psi", "z"]):
        raise _err("choice", f'expected ["y", "z"] or ["psi", "z"] (heading guidance), got {_got(v)}')
    return names


class RemusDiveTurnPlant(_Plant):
    name: Literal["remus_vehicle_diveturn"]
    params: Annotated[Any, _REMUS_PARAMS] = None
    physics_dt: PosReal = None
    x0: Signal = None
    U: PosReal = None
    model: Annotated[Any, _choices("body", "velocity")] = None
    outputs: Annotated[Any, PlainValidator(_diveturn_outputs)] = None


_FACTORY = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")


def _factory_name(v: Any) -> str:
    """``"package.module:function"``: the syntax only (importing it is the build's job)."""
    if not isinstance(v, str) or not _FACTORY.match(v.strip()):
        raise _err(
            "factory", f'expected "package.module:function" (a module path, a colon, a callable\'s name), got {_got(v)}'
        )
    return v.strip()


def _free_table(v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err("table", f"expected a table of keyword arguments for the factory, got {_got(v)}")
    return dict(v)


class PythonPlant(_Plant):
    """``name = "python"``: a plant built by user code, ``factory(**options)`` (the scenario executes it)."""

    name: Literal["python"]
    factory: Annotated[Any, PlainValidator(_factory_name)]
    options: Annotated[Any, PlainValidator(_free_table)] = Field(default_factory=dict)


PLANT_MODELS: tuple[type[_Plant], ...] = (
    NoOptions,
    TanksPlant,
    TanksLinearPlant,
    SymbolicPlantOptions,
    BallBeamPlant,
    CSTRPlant,
    DiveTurnNonlinearPlant,
    RemusLinearPlant,
    RemusPlant,
    RemusMissionPlant,
    RemusDiveTurnPlant,
    PythonPlant,
)


def _plant_tag(v: Any) -> str | None:
    return v.get("name") if isinstance(v, dict) else getattr(v, "name", None)


def _plant_names() -> dict[str, type[_Plant]]:
    out: dict[str, type[_Plant]] = {}
    for m in PLANT_MODELS:
        for n in get_args(m.model_fields["name"].annotation):
            out[n] = m
    return out


PLANT_BY_NAME = _plant_names()
#: the union's tag of each plant model (one tag per model; a plant name maps to its model's tag)
_TAGS: dict[str, type[_Plant]] = {get_args(m.model_fields["name"].annotation)[0]: m for m in PLANT_MODELS}
_NAME_TO_TAG = {n: next(t for t, mm in _TAGS.items() if mm is m) for n, m in PLANT_BY_NAME.items()}


def _plant_discriminator(v: Any) -> str | None:
    name = _plant_tag(v)
    if not isinstance(name, str):
        return None
    return _NAME_TO_TAG.get(name, name)  # an unknown name is an invalid tag (reported with the list)


PlantSection = Annotated[
    Annotated[NoOptions, Tag("extruder")]
    | Annotated[TanksPlant, Tag("tanks")]
    | Annotated[TanksLinearPlant, Tag("tanks_linear")]
    | Annotated[SymbolicPlantOptions, Tag("mimo515")]
    | Annotated[BallBeamPlant, Tag("ballbeam")]
    | Annotated[CSTRPlant, Tag("cstr")]
    | Annotated[DiveTurnNonlinearPlant, Tag("remus_diveturn_nonlinear")]
    | Annotated[RemusLinearPlant, Tag("remus_linear")]
    | Annotated[RemusPlant, Tag("remus")]
    | Annotated[RemusMissionPlant, Tag("remus_mission")]
    | Annotated[RemusDiveTurnPlant, Tag("remus_vehicle_diveturn")]
    | Annotated[PythonPlant, Tag("python")],
    Discriminator(_plant_discriminator),
]


# ------------------------------------------------------------------------------- [controller]
class _Laguerre(_Controller):
    """The Laguerre CMPC design keys (chapter 2)."""

    p: PosReals
    N: LaguerreN
    Tp: PosReal
    Q: QWeight = None
    R: RWeight = None
    alpha: NonNegReal = 0.0
    rbar: Annotated[Any, _choices("thesis", "horizon")] = "thesis"
    observer: Annotated[Any, _choices("poles", "kalman")] = "poles"
    observer_poles: Reals = None
    kalman_process_noise: Annotated[Any, PlainValidator(_matrix(_real(lo=0.0)))] = 1.0
    kalman_measurement_noise: Annotated[Any, PlainValidator(_matrix(_real(lo=0.0)))] = 1.0


class CMPCController(_Laguerre):
    """``type = "cmpc"`` (the default type)."""

    type: Literal["cmpc"] = "cmpc"


class IMPCController(_Laguerre):
    """``type = "impc"``: ``open_loop_interval`` defaults to ``simulation.dt`` (then IMPC is CMPC)."""

    type: Literal["impc"]
    open_loop_interval: PosReal = None
    predicted_steps: Annotated[Any, PlainValidator(_int(1, MAX_INTERVAL_SAMPLES))] = None


FL_CONSTRAINT_METHODS = ("linear_qp", "nonlinear_slsqp", "nonlinear_shor")
FL_POLICIES = ("hold", "saturate", "raise")


def _theta(allowed: tuple[str, ...]) -> PlainValidator:
    def check(v: Any) -> Any:
        if isinstance(v, str) and not _NUM.match(v):
            if v not in allowed:
                raise _err(
                    "choice", f"expected {' or '.join(repr(a) for a in allowed)} or nominal value(s), got {_got(v)}"
                )
            return v
        return _vec(_real())(v)

    return PlainValidator(check)


def _table(v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err("table", f"expected a table (e.g. {{maxiter = 50}}), got {_got(v)}")
    return dict(v)


class FLOptions(_Options):
    """``[controller.options]`` of ``nmpcfl``."""

    _design: ClassVar[str] = "nmpcfl"
    constraint_method: Annotated[Any, _choices(*FL_CONSTRAINT_METHODS)] = "linear_qp"
    solve_every: Annotated[Any, PlainValidator(_int(1, MAX_SAMPLES))] = 1
    policy: Annotated[Any, _choices(*FL_POLICIES)] = "saturate"
    zdot: Annotated[Any, _choices("difference", "model")] = "difference"
    theta: Annotated[Any, _theta(("plant", "zero"))] = "plant"
    design_model: Annotated[Any, _choices("exact", "approximate")] = "exact"
    cond_max: Annotated[Any, PlainValidator(_real(lo=1.0, lo_strict=True))] = None
    sigma_min: NonNegReal = None
    damping: PosReal = None
    optimizer: Annotated[Any, PlainValidator(_table)] = Field(default_factory=dict)


class TaylorOptions(_Options):
    """``[controller.options]`` of ``nmpctaylor``; ``tau`` defaults to ``simulation.dt``."""

    _design: ClassVar[str] = "nmpctaylor"
    order: Annotated[Any, PlainValidator(_int(1, MAX_TAYLOR_ORDER))] = 6
    Np: Annotated[Any, PlainValidator(_int(1, MAX_TAYLOR_INSTANTS))] = 6
    tau: PosReal = None
    relinearize: Annotated[Any, PlainValidator(_int(0, MAX_SAMPLES))] = 2
    theta: Annotated[Any, _theta(("zero",))] = None


class FLController(_Controller):
    """``type = "nmpcfl"``: feedback linearisation + Laguerre CMPC on the Brunovsky model (§5.2)."""

    type: Literal["nmpcfl"]
    p: PosReals
    N: LaguerreN
    Tp: PosReal
    Q: QWeight = None
    R: RWeight = 1e-4
    alpha: NonNegReal = 0.0
    options: FLOptions = Field(default_factory=FLOptions)


class TaylorController(_Controller):
    """``type = "nmpctaylor"``: Taylor-series prediction NMPC (§5.4)."""

    type: Literal["nmpctaylor"]
    Q: QWeight = None
    R: RWeight = None
    options: TaylorOptions = Field(default_factory=TaylorOptions)


class PythonController(_Controller):
    """``type = "python"``: a controller built by user code (the scenario executes it).

    ``factory(model, **options)`` is called with the plant's design model (``plant.model()``, None
    when the plant has none) and the ``[controller.options]`` table, plus ``dt`` (s), ``limits`` (the
    ``[constraints]`` limits, one list per key) and ``plant`` when its signature names them.
    ``state_feedback = true`` passes the plant state to ``step`` (``Measurement.x``).
    """

    type: Literal["python"]
    factory: Annotated[Any, PlainValidator(_factory_name)]
    options: Annotated[Any, PlainValidator(_free_table)] = Field(default_factory=dict)
    state_feedback: StrictBool = False


def _controller_tag(v: Any) -> str | None:
    if isinstance(v, dict):
        return v.get("type", "cmpc") if isinstance(v.get("type", "cmpc"), str) else None
    return getattr(v, "type", None)


CONTROLLER_MODELS: dict[str, type[_Controller]] = {
    "cmpc": CMPCController,
    "impc": IMPCController,
    "nmpcfl": FLController,
    "nmpctaylor": TaylorController,
    "python": PythonController,
}
ControllerSection = Annotated[
    Annotated[CMPCController, Tag("cmpc")]
    | Annotated[IMPCController, Tag("impc")]
    | Annotated[FLController, Tag("nmpcfl")]
    | Annotated[TaylorController, Tag("nmpctaylor")]
    | Annotated[PythonController, Tag("python")],
    Discriminator(_controller_tag),
]

#: the [constraints] and [qp] keys each design reads (everything else is an error for it)
CONSTRAINT_KEYS_READ = {
    "nmpcfl": {"u_min", "u_max"},
    "nmpctaylor": {"u_min", "u_max", "y_min", "y_max"},
    # a user controller gets the limits (its factory's ``limits``) and is checked against them; no QP keys
    "python": {"udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max"},
}
#: designs that never read the measured outputs (so a sensor could change nothing)
SENSORLESS = {
    "nmpctaylor": "controller type 'nmpctaylor' reads the plant state (Measurement.x) and never the measured "
    "outputs, so a sensor would change nothing; remove [sensors] (sensors act on the outputs y only)"
}
QP_KEYS_READ = {"nmpcfl": {"method"}, "nmpctaylor": {"method"}, "python": set()}


# ------------------------------------------------------------------------------ [constraints]
class Constraints(Section):
    """Limits (2.21–2.24) and their instants; ``instants`` defaults to the design's own
    (τ = 0 for CMPC, every fast sample of the interval for IMPC)."""

    udot_min: RateLimit = None
    udot_max: RateLimit = None
    u_min: Limit = None
    u_max: Limit = None
    y_min: Limit = None
    y_max: Limit = None
    instants: NonNegReals = None
    output_instants: NonNegReals = None
    shrink_rate: NonNegReal = 0.0
    shrink_amplitude: NonNegReal = 0.0
    shrink_relative: StrictBool = False
    amplitude: Annotated[Any, _choices("continuous", "sampled")] = "continuous"
    policy: Annotated[Any, _choices("hold", "soft", "raise")] = "hold"

    @model_validator(mode="after")
    def _ordered(self) -> Constraints:
        for lo_key, hi_key in (("udot_min", "udot_max"), ("u_min", "u_max"), ("y_min", "y_max")):
            lo, hi = getattr(self, lo_key), getattr(self, hi_key)
            if lo is None or hi is None:
                continue
            lo_l = lo if isinstance(lo, list) else [lo]
            hi_l = hi if isinstance(hi, list) else [hi]
            if len(lo_l) != len(hi_l) and 1 not in (len(lo_l), len(hi_l)):
                raise _err("shape", f"{lo_key} has {len(lo_l)} values but {hi_key} has {len(hi_l)}")
            n = max(len(lo_l), len(hi_l))
            lo_l, hi_l = lo_l * (n if len(lo_l) == 1 else 1), hi_l * (n if len(hi_l) == 1 else 1)
            for i, (a, b) in enumerate(zip(lo_l, hi_l, strict=True)):
                if a > b:
                    raise _err("order", f"{lo_key}[{i}] = {a:g} is above {hi_key}[{i}] = {b:g}")
        return self


# --------------------------------------------------------------------------------------- [qp]
def _method(v: Any) -> str:
    from controllers.qp import available_methods

    if not isinstance(v, str):
        raise _err("choice", f"expected a string naming a QP method ({', '.join(available_methods())}), got {_got(v)}")
    methods = available_methods()
    if v not in methods and v != "daqp_qpsolvers":
        from controllers.qp.backends import BACKENDS

        missing = [f"{b} (pip install {pkg})" for b, pkg in BACKENDS.items() if b not in methods]
        hint = f"; not installed: {', '.join(missing)}" if missing else ""
        raise _err("choice", f"expected one of {', '.join(methods)}{hint}, got {v!r}")
    return v


class QPSection(Section):
    """``method`` defaults to each design's own (``daqp``); ``shortcut = false`` solves the QP even when the
    unconstrained optimum is feasible."""

    method: Annotated[Any, PlainValidator(_method)] = None
    options: Annotated[Any, PlainValidator(_table)] = Field(default_factory=dict)
    shortcut: StrictBool = True

    @model_validator(mode="after")
    def _options_known(self) -> QPSection:
        """Every option is one the method takes, with a value it accepts (a probe solve of a 1×1 QP with one
        row), so a bad option stops the scenario here instead of at the run's first QP."""
        if not self.options:
            return self
        import numpy as np

        from controllers.errors import ControllersError
        from controllers.qp import DEFAULT_METHOD, QP, method_options, solve

        method = self.method or DEFAULT_METHOD
        valid = method_options(method)
        for k in self.options:
            if k not in valid:
                raise PydanticCustomError(
                    "unknown_option",
                    "unknown option {key} of QP method {method}; it takes: {valid}",
                    {"key": k, "method": method, "valid": ", ".join(sorted(valid)) or "(none)"},
                )
        try:
            solve(QP(np.eye(1), np.ones(1), np.ones((1, 1)), np.ones(1)), method=method, **self.options)
        except (ControllersError, TypeError, ValueError) as exc:
            raise _err("option", f"QP method {method!r} rejects options {self.options}: {exc}") from None
        return self


# ------------------------------------------------------------------------------- [simulation]
class SetpointEntry(Section):
    t: NonNegReal = 0.0
    r: Signal


if TYPE_CHECKING:
    OptSetpoints: TypeAlias = list[SetpointEntry] | None  # as OptBool: None is "not given", never an input
else:
    OptSetpoints = list[SetpointEntry]


class DisturbanceEntry(Section):
    kind: Annotated[Any, _choices("input", "output")]
    magnitude: Signal
    start: NonNegReal
    stop: Annotated[Any, PlainValidator(_real(allow_inf=True))] = math.inf
    channel: NonNegInt = None

    @model_validator(mode="after")
    def _interval(self) -> DisturbanceEntry:
        if not self.stop > self.start:
            raise _err("order", f"stop = {self.stop:g} must be after start = {self.start:g}")
        if self.channel is not None and isinstance(self.magnitude, list) and len(self.magnitude) != 1:
            raise _err(
                "shape", f"with channel = {self.channel}, magnitude must be one value, got {len(self.magnitude)}"
            )
        return self


class ReferenceModelEntry(Section):
    """The reference model of one output (:class:`auvsim.reference_model.ChannelModel`)."""

    omega: PosReal  # rad/s
    zeta: PosReal = 1.0
    rate_max: Annotated[Any, PlainValidator(_real(lo=0.0, lo_strict=True, units=RATE_UNITS))] = None
    start: Annotated[Any, PlainValidator(_real(units=ANGLE_UNITS))] = None


class Simulation(Section):
    """Exactly one of ``r`` (constant set-point) and ``setpoint`` (a schedule)."""

    duration: PosReal
    dt: PosReal
    r: Signal = None
    setpoint: OptSetpoints = None
    disturbances: list[DisturbanceEntry] = Field(default_factory=list)
    noise_std: NonNegReals = None
    seed: NonNegInt = 0
    reference_model: dict[str, ReferenceModelEntry] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Simulation:
        if self.r is not None and self.setpoint is not None:
            raise _err(
                "conflict",
                "give r or setpoint, not both: r = [...] is a constant set-point, "
                "setpoint = [{t, r}, …] a schedule (remove one)",
            )
        if self.r is None and self.setpoint is None:
            raise _err("missing", "give a set-point: r = [...] or setpoint = [{t = 0, r = [...]}]")
        if self.setpoint is not None:
            if not self.setpoint:
                raise _err("list", "setpoint must have at least one entry")
            times = [e.t for e in self.setpoint]
            if any(b < a for a, b in itertools.pairwise(times)):
                raise _err("order", f"setpoint times must not decrease, got {times}")
        if self.dt > self.duration:
            raise _err("range", f"dt = {self.dt:g} s is longer than duration = {self.duration:g} s")
        k = self.duration / self.dt
        if not k < MAX_SAMPLES:
            raise _err(
                "range",
                f"duration/dt = {k:.4g} samples; at most {MAX_SAMPLES:,} are allowed (raise dt or shorten the run)",
            )
        return self


# ------------------------------------------------------------------------------- [guidance]
#: plants whose state has the horizontal NED position (x, y) the guidance reads, and a heading output
GUIDED_PLANTS = ("remus", "remus_mission", "remus_vehicle_diveturn", "python")
#: the default outputs of the REMUS plants (when ``plant.outputs`` is not given)
_DEFAULT_OUTPUTS = {"remus": ("z", "theta", "psi"), "remus_mission": ("z", "psi"), "remus_vehicle_diveturn": ("y", "z")}


def _waypoints(v: Any) -> list[list[float]]:
    """At least two [x, y] or [x, y, z] rows (m, NED; the same length each, depth z ≥ 0)."""
    what = "a list of at least two waypoints [x, y] or [x, y, z] (m, NED)"
    if not isinstance(v, list | tuple) or len(v) < 2:
        raise _err("waypoints", f"expected {what}, got {_got(v)}")
    out: list[list[float]] = []
    for i, w in enumerate(v):
        if not isinstance(w, list | tuple) or len(w) not in (2, 3):
            raise _err("waypoints", f"[{i}] expected [x, y] or [x, y, z] (m), got {_got(w)}")
        row = []
        for j, c in enumerate(w):
            try:
                row.append(float(_real()(c)))
            except PydanticCustomError as exc:
                raise _err(exc.type, f"[{i}][{j}] {exc.message()}") from None
        if len(row) == 3 and row[2] < 0:
            raise _err("range", f"[{i}] depth z = {row[2]:g} m is above the surface (NED: z ≥ 0)")
        out.append(row)
    if len({len(r) for r in out}) != 1:
        raise _err("waypoints", f"expected every waypoint with the same number of coordinates, got {_got(v)}")
    return out


class GuidanceSection(Section):
    """``[guidance]``: LOS/ILOS waypoint path following (:mod:`auvsim.guidance`)."""

    law: Annotated[Any, _choices("los", "ilos")] = "ilos"
    lookahead: PosReal
    kappa: PosReal = None
    acceptance_radius: PosReal
    waypoints: Annotated[Any, PlainValidator(_waypoints)]
    #: the heading set-point's largest rate (rad/s, or "3 deg/s")
    turn_rate: Annotated[Any, PlainValidator(_real(lo=0.0, lo_strict=True, units=RATE_UNITS))] = None

    @model_validator(mode="after")
    def _consistent(self) -> GuidanceSection:
        def bad(key: str, msg: str) -> PydanticCustomError:
            return PydanticCustomError("not_read", "{msg}", {"key": key, "path": f"guidance.{key}", "msg": msg})

        if self.law == "los" and self.kappa is not None:
            raise bad("kappa", 'kappa (the ILOS integral gain) is not used by law = "los"; remove it or use "ilos"')
        if self.law == "ilos" and self.kappa is None:
            raise bad("kappa", 'law = "ilos" needs kappa, the integral gain (m/s, > 0), e.g. kappa = 0.3')
        for i, (a, b) in enumerate(itertools.pairwise(self.waypoints)):
            d = math.hypot(b[0] - a[0], b[1] - a[1])
            if d <= self.acceptance_radius:
                raise bad(
                    "waypoints",
                    f"waypoints [{i}] and [{i + 1}] are {d:.4g} m apart (horizontally), not more than "
                    f"acceptance_radius = {self.acceptance_radius:g} m: the leg would be switched as soon as it "
                    f"starts",
                )
        return self


# ------------------------------------------------------------------------------ [environment]
#: plants an ocean current acts on (the MuJoCo REMUS vehicles)
CURRENT_PLANTS = ("remus", "remus_mission")


def _current(v: Any) -> list[float]:
    from auvsim.remus.current import MAX_CURRENT

    out = _vec(_real(), allow_scalar=False, length=3)(v)
    speed = math.sqrt(sum(c * c for c in out))
    if speed > MAX_CURRENT:
        raise _err(
            "range",
            f"expected a current of at most {MAX_CURRENT:g} m/s (the vehicle makes ≈ 1.5 m/s through the water and "
            f"could not make way against more), got {_got(v)} of speed {speed:.4g} m/s",
        )
    return out


class CurrentVariation(Section):
    """A first-order Gauss–Markov variation of the current's speed and direction (:mod:`auvsim.remus.current`)."""

    tau: PosReal
    sigma: NonNegReal
    seed: NonNegInt = 0


if TYPE_CHECKING:
    OptCurrentVariation: TypeAlias = CurrentVariation | None
else:
    OptCurrentVariation = CurrentVariation


class Environment(Section):
    """The water the vehicle moves in: ``current = [vN, vE, vD]`` m/s (NED) and its ``current_variation``."""

    current: Annotated[Any, PlainValidator(_current)] = None
    current_variation: OptCurrentVariation = None

    @model_validator(mode="after")
    def _consistent(self) -> Environment:
        from auvsim.remus.current import MAX_CURRENT

        var = self.current_variation
        if var is None:
            return self
        mean = self.current or [0.0, 0.0, 0.0]
        if not math.hypot(mean[0], mean[1]) > 0:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "path": "environment.current_variation",
                    "msg": "a current variation varies the speed and direction of a horizontal mean current: give "
                    f"environment.current with a horizontal part, got {mean}",
                },
            )
        top = math.sqrt(sum(c * c for c in mean)) + 3.0 * var.sigma
        if top > MAX_CURRENT:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "path": "environment.current_variation.sigma",
                    "msg": f"|current| + 3 sigma = {top:.4g} m/s exceeds {MAX_CURRENT:g} m/s (the vehicle could not "
                    f"make way against it), got sigma = {var.sigma!r}",
                },
            )
        return self


if TYPE_CHECKING:
    OptGuidance: TypeAlias = GuidanceSection | None  # as OptBool: None is "not given"
    OptEnvironment: TypeAlias = Environment | None
else:
    OptGuidance = GuidanceSection
    OptEnvironment = Environment


class Output(Section):
    dir: StrictStr = "out"
    save: StrictBool = False
    record: OptStr = None
    plot: OptStr = None


# ------------------------------------------------------------------------------------ [sensors]
#: the REMUS instruments of ``[sensors]`` and the outputs each measures, in this order (auvsim.sensors)
SENSOR_GROUPS: dict[str, tuple[str, ...]] = {
    "depth": ("z",),
    "ahrs": ("phi", "theta", "psi"),
    "dvl": ("u", "v", "w"),
    "gyro": ("p", "q", "r"),
    "position": ("x", "y"),
}
_SENSOR_UNITS = {**ANGLE_UNITS, **RATE_UNITS}


class SensorEntry(Section):
    """One sensor: white noise ``sigma`` (≥ 0) and constant ``bias`` in the output's unit (angles may carry a unit),
    one value or one per channel; ``rate`` in Hz (default: the control rate, 1/``simulation.dt``)."""

    sigma: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, units=_SENSOR_UNITS)))] = 0.0
    bias: Signal = 0.0
    rate: PosReal = None


class Sensors(Section):
    """``[sensors]``: ``seed`` and one table per sensor, keyed by a REMUS instrument (:data:`SENSOR_GROUPS`) or by
    an output's name (``[sensors.SME]``); which names exist is the plant's business (checked by the build)."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True, validate_default=False)
    __pydantic_extra__: dict[str, SensorEntry] = Field(init=False)
    seed: NonNegInt = 0

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise _err("table", f"expected a table, got {type(data).__name__} {_got(data)}")
        if not any(k != "seed" for k in data):
            raise _err(
                "no_sensor",
                "expected at least one sensor table: [sensors.depth], [sensors.ahrs], [sensors.dvl], "
                "[sensors.gyro], [sensors.position] (REMUS) or [sensors.<output name>]",
            )
        return data


if TYPE_CHECKING:
    OptSensors: TypeAlias = Sensors | None  # as OptBool: None is "not given", never an input
else:
    OptSensors = Sensors


def _sweep(v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err("table", f'expected a table of KEY = [values] (e.g. "controller.p" = [0.1, 0.2]), got {_got(v)}')
    return dict(v)


class Scenario(Section):
    """A whole scenario (after ``extends`` is resolved)."""

    description: StrictStr = ""
    plant: PlantSection
    controller: ControllerSection
    constraints: Constraints = Field(default_factory=Constraints)
    qp: QPSection = Field(default_factory=QPSection)
    simulation: Simulation
    environment: OptEnvironment = None
    output: Output = Field(default_factory=Output)
    guidance: OptGuidance = None
    sensors: OptSensors = None
    sweep: Annotated[Any, PlainValidator(_sweep)] = None

    @model_validator(mode="after")
    def _guided_plant(self) -> Scenario:
        """Guidance needs a position (x, y) in the plant's state and the heading ψ (and, for 3-D waypoints, the
        depth z) among its outputs (a python plant is checked when it is built)."""
        g = self.guidance
        if g is None:
            return self
        name = self.plant.name

        def bad(path: str, msg: str) -> PydanticCustomError:
            return PydanticCustomError("not_read", "{msg}", {"key": path, "path": path, "msg": msg})

        if name not in GUIDED_PLANTS:
            raise bad(
                "guidance",
                f"guidance needs a vehicle with a horizontal position (x, y) and a heading output: plant "
                f"{name!r} has none (guided plants: {', '.join(GUIDED_PLANTS)})",
            )
        if name == "python":
            return self
        outs = getattr(self.plant, "outputs", None) or _DEFAULT_OUTPUTS[name]
        if "psi" not in outs:
            raise bad("plant.outputs", f"guidance steers the heading: the outputs must include 'psi', got {list(outs)}")
        if len(g.waypoints[0]) == 3 and "z" not in outs:
            raise bad(
                "guidance.waypoints",
                f"3-D waypoints give a depth set-point: the outputs must include 'z', got {list(outs)} "
                f"(or give [x, y] waypoints)",
            )
        return self

    @model_validator(mode="after")
    def _keys_read(self) -> Scenario:
        env = self.environment
        if env is not None and env.model_fields_set and self.plant.name not in CURRENT_PLANTS:
            key = sorted(env.model_fields_set)[0]
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "path": f"environment.{key}",
                    "msg": f"an ocean current acts only on the MuJoCo REMUS plants ({', '.join(CURRENT_PLANTS)}); "
                    f"plant {self.plant.name!r} has no current (remove [environment])",
                },
            )
        ctype = self.controller.type
        ol = getattr(self.controller, "open_loop_interval", None)
        if ol is not None and not ol / self.simulation.dt <= MAX_INTERVAL_SAMPLES:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "key": "open_loop_interval",
                    "path": "controller.open_loop_interval",
                    "msg": f"open_loop_interval / dt = {ol / self.simulation.dt:.4g} fast samples; at most "
                    f"{MAX_INTERVAL_SAMPLES:,} are allowed (IMPC precomputes every one of them)",
                },
            )
        if self.sensors is not None and ctype in SENSORLESS:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {"key": "sensors", "path": "sensors", "msg": SENSORLESS[ctype]},
            )
        for section, table in (("constraints", CONSTRAINT_KEYS_READ), ("qp", QP_KEYS_READ)):
            allowed = table.get(ctype)
            if allowed is None:
                continue
            given = getattr(self, section).model_fields_set
            extra = sorted(given - allowed)
            if extra:
                hint = (
                    "; the singular-β policy is controller.options.policy"
                    if section == "constraints" and "policy" in extra and ctype == "nmpcfl"
                    else ""
                )
                raise PydanticCustomError(
                    "not_read",
                    "'{key}' is not used by controller type '{ctype}'; in [{section}] it takes: {valid}{hint}",
                    {
                        "key": extra[0],
                        "path": f"{section}.{extra[0]}",
                        "ctype": ctype,
                        "section": section,
                        "valid": ", ".join(sorted(allowed)),
                        "hint": hint,
                    },
                )
        return self


# ------------------------------------------------------------------------------ errors, helpers
def _loc(loc: tuple) -> str:
    parts: list[str] = []
    for i, p in enumerate(loc):
        if (
            i == 1
            and loc[0] in ("plant", "controller")
            and isinstance(p, str)
            and (p in _TAGS or p in CONTROLLER_MODELS)
        ):
            continue  # the union's tag
        if isinstance(p, int):
            parts[-1:] = [f"{parts[-1]}[{p}]"] if parts else [f"[{p}]"]
        else:
            parts.append(str(p))
    return ".".join(parts)


def to_scenario_error(exc: ValidationError, source: str | None) -> ScenarioError:
    """The first error of a pydantic ValidationError as a ScenarioError (file, key, expected, got)."""
    e = exc.errors(include_url=False)[0]
    key = _loc(tuple(e["loc"]))
    typ = e["type"]
    ctx = e.get("ctx") or {}
    if typ == "unknown_key":
        key = f"{key}.{ctx['key']}" if key else ctx["key"]
        msg = ctx["msg"]
    elif typ == "unknown_option":
        key = f"{key}.options.{ctx['key']}" if key else f"options.{ctx['key']}"
        msg = f"unknown option {ctx['key']!r} of QP method {ctx['method']!r}; it takes: {ctx['valid']}"
    elif typ == "not_read":
        key = ctx["path"]
        msg = e["msg"]
    elif typ == "missing":
        msg = "missing required key"
    elif typ in ("union_tag_invalid", "union_tag_not_found"):
        inp = e["input"]
        tag = "name" if key == "plant" else "type"
        if not isinstance(inp, dict):
            msg = f"expected a table, got {_got(inp)}"
        elif key == "plant":
            key = "plant.name"
            msg = (
                f"unknown plant {_got(inp.get('name'))}" if "name" in inp else "missing"
            ) + f"; available: {', '.join(sorted(PLANT_BY_NAME))}"
        else:
            key = "controller.type"
            msg = f"expected one of {', '.join(CONTROLLER_MODELS)}, got {_got(inp.get(tag))}"
            if isinstance(inp.get(tag), str):
                msg = f"unknown controller type {inp.get(tag)!r}; available: {', '.join(CONTROLLER_MODELS)}"
    elif typ in ("bool_type", "bool_parsing"):
        msg = f"expected true or false, got {_got(e['input'])}"
    elif typ in ("string_type",):
        msg = f"expected a string, got {_got(e['input'])}"
    elif typ in ("list_type",):
        msg = f"expected a list of tables, got {_got(e['input'])}"
    elif typ in ("model_type", "dict_type", "model_attributes_type"):
        msg = f"expected a table, got {_got(e['input'])}"
    elif typ == "literal_error":
        msg = f"expected {ctx.get('expected')}, got {_got(e['input'])}"
    else:
        msg = e["msg"]
    return ScenarioError(msg, source=source, key=key or None)


_ADAPTER = TypeAdapter(Scenario)


def validate_model(raw: Any, source: str | None = None) -> Scenario:
    """Validate a resolved scenario mapping (``extends`` merged, overrides applied).

    Raises
    ------
    ScenarioError
        Naming ``source``, the key path, what was expected and what came.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(f"a scenario must be a table, got {type(raw).__name__}", source=source)
    try:
        return _ADAPTER.validate_python(raw)
    except ValidationError as exc:
        raise to_scenario_error(exc, source) from None


def section_keys() -> dict[str, dict[str, str]]:
    """Every key each section accepts (over all plant and controller variants), with a short description.

    The ``--set``/``--vary`` front ends use it to reject an unknown key early; whether a design
    reads it is checked when the whole scenario is validated.
    """

    def doc(model: type[BaseModel], name: str) -> str:
        return model.__name__

    out: dict[str, dict[str, str]] = {"plant": {}, "controller": {}}
    m: type[BaseModel]
    for m in PLANT_MODELS:
        for k in m.model_fields:
            out["plant"].setdefault(k, doc(m, k))
    for m in CONTROLLER_MODELS.values():
        for k in m.model_fields:
            out["controller"].setdefault(k, doc(m, k))
    for sec, m in (
        ("constraints", Constraints),
        ("qp", QPSection),
        ("simulation", Simulation),
        ("environment", Environment),
        ("output", Output),
        ("guidance", GuidanceSection),
    ):
        out[sec] = {k: doc(m, k) for k in m.model_fields}
    # the sensor tables are keyed by instrument or by output name (any name: the build checks it against the plant)
    out["sensors"] = {"seed": "Sensors", **{g: "SensorEntry" for g in SENSOR_GROUPS}}
    return out


def _field_models(section: str) -> list[type[BaseModel]]:
    if section == "plant":
        return list(PLANT_MODELS)
    if section == "controller":
        return list(CONTROLLER_MODELS.values())
    sections: dict[str, type[BaseModel]] = {
        "constraints": Constraints,
        "qp": QPSection,
        "simulation": Simulation,
        "environment": Environment,
        "output": Output,
        "guidance": GuidanceSection,
        "sensors": Sensors,
    }
    return [sections[section]]


def check_key_value(key: str, value: Any, source: str | None = None) -> None:
    """Type-check one ``section.key`` value against its field (any variant that has the key accepts it).

    Raises
    ------
    ScenarioError
        An unknown key, or a value that no variant's field accepts.
    """
    parts = key.split(".")
    if len(parts) < 2 or parts[0] not in section_keys():
        raise ScenarioError(
            f"unknown key {key!r}; use section.key with a section of {', '.join(section_keys())} (e.g. controller.p)",
            source=source,
            key=key,
        )
    sec, name = parts[0], parts[1]
    if sec == "sensors" and name != "seed":  # sensors.<sensor>[.<key>]: one sensor table, checked as one
        try:
            SensorEntry.model_validate(value if len(parts) == 2 else {".".join(parts[2:]): value})
        except ValidationError as exc:
            err = to_scenario_error(exc, None)
            sub = f".{err.key}" if err.key and len(parts) == 2 else ""
            raise ScenarioError(err.detail, source=source, key=key + sub) from None
        return
    tag_tables: dict[tuple[str, str], dict[str, type[BaseModel]]] = {
        ("plant", "name"): dict(PLANT_BY_NAME),
        ("controller", "type"): dict(CONTROLLER_MODELS),
    }
    tags = tag_tables.get((sec, name))
    if tags is not None:
        if value not in tags:
            what = "plant" if sec == "plant" else "controller type"
            raise ScenarioError(
                f"unknown {what} {value!r}; available: {', '.join(sorted(tags))}", source=source, key=key
            )
        return
    last: ScenarioError | None = None
    found = False
    for m in _field_models(sec):
        if name not in m.model_fields:
            continue
        found = True
        ann = m.model_fields[name]
        if len(parts) > 2:
            return  # a key inside a table (e.g. controller.options.order): checked with the whole scenario
        annotation = ann.annotation
        if annotation is None:  # pragma: no cover - every schema field is annotated
            raise TypeError(f"schema field {m.__name__}.{name} has no annotation")
        # Annotated[...] built at run time is a typing special form, which pydantic >= 2.14 types TypeAdapter's
        # argument (TypeForm) without: typed as Any here, the value is what pydantic documents it accepts
        typ: Any = Annotated[annotation, *ann.metadata] if ann.metadata else annotation
        try:
            TypeAdapter(typ).validate_python(value)
            return
        except ValidationError as exc:
            last = to_scenario_error(exc, source)
            last = ScenarioError(str(last).removeprefix(f"{source}: " if source else ""), source=source, key=key)
    if not found:
        raise ScenarioError(
            f"unknown key {name!r} in [{sec}]; valid: {', '.join(sorted(section_keys()[sec]))}", source=source, key=key
        )
    if last is not None:
        raise last
