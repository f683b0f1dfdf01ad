"""Validation of a whole scenario or of one ``section.key`` value, and pydantic's errors as ScenarioErrors
(file, key, what was expected, what came)."""

from __future__ import annotations

import functools
import operator
from typing import Annotated, Any, get_args

from pydantic import BaseModel, Discriminator, Tag, TypeAdapter, ValidationError
from pydantic.fields import FieldInfo

from auvsim.errors import ScenarioError
from auvsim.schema.base import _got
from auvsim.schema.constraints import Constraints
from auvsim.schema.controller import CONTROLLER_MODELS, _Controller, _controller_tag
from auvsim.schema.environment import Environment
from auvsim.schema.guidance import GuidanceSection
from auvsim.schema.output import Output
from auvsim.schema.plant import _NAME_TO_TAG, _TAGS, PLANT_BY_NAME, _Plant, _plant_discriminator
from auvsim.schema.qp import QPSection
from auvsim.schema.scenario import Scenario
from auvsim.schema.sensors import SENSOR_GROUPS, SensorEntry, Sensors
from auvsim.schema.simulation import Simulation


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


def _plant_models() -> list[type[_Plant]]:
    """Every plant model, in the order of :data:`PLANT_MODELS` (and then the registered ones)."""
    return list(dict.fromkeys(PLANT_BY_NAME.values()))


def register_section(kind: str, model: type[BaseModel]) -> list[str]:
    """Add a ``[plant]`` (``kind = "plant"``) or ``[controller]`` model to the schema's tagged unions.

    ``model`` subclasses the section's base (``auvsim.schema.plant._Plant``, ``auvsim.schema.controller._Controller``)
    and declares its tag as ``name: Literal["..."]`` (plants, one or more names) or ``type: Literal["..."]``
    (controllers); its other fields are the keys the section takes, so that an unknown key names only those.
    :func:`auvsim.registry.register_plant` and :func:`~auvsim.registry.register_controller` call it.

    Returns
    -------
    list of str
        The names (plant) or types (controller) the model's tag accepts.

    Raises
    ------
    TypeError
        ``model`` is not a section model of that kind, or has no ``Literal`` tag.
    """
    global _ADAPTER
    base, tag = (_Plant, "name") if kind == "plant" else (_Controller, "type")
    if kind not in ("plant", "controller") or not (isinstance(model, type) and issubclass(model, base)):
        raise TypeError(f"a {kind} section model subclasses {base.__module__}.{base.__name__}, got {model!r}")
    field = model.model_fields.get(tag)
    names = [n for n in get_args(field.annotation) if isinstance(n, str)] if field is not None else []
    if not names:
        raise TypeError(f'{model.__name__} must declare its tag: {tag}: Literal["..."]')
    if kind == "plant":
        for n in names:
            PLANT_BY_NAME[n] = model  # type: ignore[assignment]
            _NAME_TO_TAG[n] = names[0]
        _TAGS[names[0]] = model  # type: ignore[assignment]
        members = [Annotated[m, Tag(t)] for t, m in _TAGS.items()]
        disc = Discriminator(_plant_discriminator)
    else:
        for n in names:
            CONTROLLER_MODELS[n] = model  # type: ignore[assignment]
        members = [Annotated[m, Tag(t)] for t, m in CONTROLLER_MODELS.items()]
        disc = Discriminator(_controller_tag)
    union: Any = Annotated[functools.reduce(operator.or_, members), disc]
    Scenario.__pydantic_fields__[kind] = FieldInfo.from_annotation(union)
    Scenario.model_rebuild(force=True)
    _ADAPTER = TypeAdapter(Scenario)
    return names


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
    for m in _plant_models():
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
        return list(_plant_models())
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
