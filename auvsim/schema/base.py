"""Number types, the section base class and the small validators every section uses."""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from fractions import Fraction
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, TypeAlias

from pydantic import (
    BaseModel,
    ConfigDict,
    PlainValidator,
    StrictBool,
    StrictStr,
    model_validator,
)
from pydantic_core import PydanticCustomError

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


def _table(v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err("table", f"expected a table (e.g. {{maxiter = 50}}), got {_got(v)}")
    return dict(v)
