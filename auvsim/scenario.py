"""TOML scenarios: schema, validation with clear messages, ``extends`` and ``--set`` overrides.

A scenario file has the sections ``[plant]``, ``[controller]``, ``[constraints]``,
``[qp]``, ``[simulation]``, ``[environment]`` (the REMUS's ocean current) and ``[output]``
(plus top-level ``description``, ``extends`` and ``[sweep]``). Unknown keys are rejected with the list of valid ones;
every error names the file and the key, what was expected and what came. Numbers may be written as fractions
(``p = "1/15"``) and angles with a unit (``u_max = "15 deg"``); inside the code
everything is SI and radians.

``extends = "name"`` starts from another scenario (deep merge), so a case study's variants say only
what differs: a name is looked up beside the extending file first, then among the shipped
scenarios; a path (``"../base.toml"``) is relative to the extending file's folder.

The types, ranges and defaults are in :mod:`auvsim.schema` (pydantic models).
"""

from __future__ import annotations

import copy
import errno
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from auvsim.errors import ScenarioError
from auvsim.schema import (
    CONSTRAINT_KEYS_READ,
    CONTROLLER_MODELS,
    PLANT_BY_NAME,
    QP_KEYS_READ,
    Scenario,
    section_keys,
    validate_model,
)

__all__ = [
    "SCENARIO_DIR",
    "SCHEMA",
    "TOP_LEVEL",
    "apply_overrides",
    "dump_scenario",
    "list_scenarios",
    "load",
    "load_scenario",
    "parse_value",
    "resolve_path",
    "to_config",
    "validate",
    "validate_scenario",
]

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"

#: section -> the keys it accepts (over every plant and controller variant; :mod:`auvsim.schema` has the types)
SCHEMA: dict[str, dict[str, str]] = section_keys()
#: top-level keys of a scenario file
TOP_LEVEL = {"description": "str", "extends": "str", "sweep": "table"}
#: keys that exclude each other: an override of one while the file gives the other is an error
CONFLICTS = {("simulation", "r"): ("simulation", "setpoint"), ("simulation", "setpoint"): ("simulation", "r")}
#: keys the loader sets (not part of a file)
_LOADER_KEYS = ("name", "source")


def validate_scenario(raw: dict, source: str | None = None) -> Scenario:
    """Validate a scenario mapping against the typed schema (:mod:`auvsim.schema`), once.

    Returns
    -------
    auvsim.schema.Scenario
        The typed scenario (every default filled in, numbers normalised: fractions and angle units converted),
        with the mapping's ``name`` and ``source`` (when given) set as its loader keys.

    Raises
    ------
    ScenarioError
        Naming ``source`` and the offending key, what was expected and what came.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(f"a scenario must be a table, got {type(raw).__name__}", source=source)
    body = {k: v for k, v in raw.items() if k not in _LOADER_KEYS}
    if "extends" in body:
        raise ScenarioError(
            "extends must be resolved before validation (load_scenario does it)", source=source, key="extends"
        )
    return validate_model(body, source).locate(**{k: raw[k] for k in _LOADER_KEYS if k in raw})


def to_config(model: Scenario) -> dict:
    """A validated scenario as the resolved configuration mapping (no second validation).

    Keys whose default is "the design's own" are left out; a design that does not read a section's keys gets only
    the keys it reads (so that the dump round-trips); the loader keys (``name``, ``source``) come last.
    """
    cfg = model.model_dump(exclude_none=True)
    ctype = cfg["controller"]["type"]
    for section, table in (("constraints", CONSTRAINT_KEYS_READ), ("qp", QP_KEYS_READ)):
        allowed = table.get(ctype)
        if allowed is not None:
            cfg[section] = {
                k: v for k, v in cfg[section].items() if k in allowed and k in getattr(model, section).model_fields_set
            }
    if not cfg.get("description"):
        cfg.pop("description", None)
    cfg.update(model.loader_keys)
    return cfg


def validate(raw: dict, source: str | None = None) -> dict:
    """Check a scenario mapping against the typed schema: :func:`validate_scenario` as a mapping (:func:`to_config`).

    Returns
    -------
    dict
        The resolved configuration with every schema default filled in (keys whose default is
        "the design's own" are left out), numbers normalised (fractions and angle units converted).

    Raises
    ------
    ScenarioError
        Naming ``source`` and the offending key, what was expected and what came.
    """
    return to_config(validate_scenario(raw, source))


def list_scenarios(directory: Path = SCENARIO_DIR) -> list[str]:
    """Names (file stems) of the shipped scenarios, sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except OSError as exc:  # e.g. a name longer than the file system allows
        raise ScenarioError(f"cannot use the path {str(p)[:120]!r}: {exc.strerror or exc}") from None


def resolve_path(name_or_path: str, directory: Path = SCENARIO_DIR) -> Path:
    """A scenario's file from a path or a shipped name.

    Raises
    ------
    ScenarioError
        No such file or shipped scenario (with close names), or a path the system refuses.
    """
    if not isinstance(name_or_path, str | Path) or not str(name_or_path).strip():
        raise ScenarioError(f"expected a scenario name or a .toml path, got {name_or_path!r}")
    p = Path(name_or_path)
    if p.suffix == ".toml" or _exists(p):
        if not _exists(p):
            raise ScenarioError(f"scenario file {p} does not exist")
        if p.is_dir():
            raise ScenarioError(f"{p} is a directory, not a scenario file")
        return p
    cand = directory / f"{name_or_path}.toml"
    if _exists(cand):
        return cand
    names = list_scenarios(directory)
    close = [n for n in names if str(name_or_path) in n][:8]
    hint = f"; did you mean {', '.join(close)}?" if close else "; `auvsim list` shows them"
    raise ScenarioError(f"unknown scenario {str(name_or_path)[:120]!r}{hint}")


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k != "sweep":
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _parent_path(parent: str, child: Path) -> Path:
    """``extends = parent`` of ``child``: a path relative to the child's folder, or a scenario name
    looked up beside the child first, then among the shipped scenarios."""
    folder = child.parent
    if parent.endswith(".toml") or "/" in parent or "\\" in parent:
        p = Path(parent)
        p = p if p.is_absolute() else folder / p
        if not _exists(p):
            raise ScenarioError(f"extends {parent!r}: no file {p}", source=str(child), key="extends")
        return p
    for d in (folder, SCENARIO_DIR):
        cand = d / f"{parent}.toml"
        if _exists(cand):
            return cand
    close = [n for n in list_scenarios() if parent in n][:8]
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ScenarioError(
        f"extends {parent!r}: no scenario of that name beside this file ({folder}) or among the shipped ones{hint}",
        source=str(child),
        key="extends",
    )


def _drop_foreign(base: dict, child: dict) -> None:
    """A child that changes ``controller.type`` (or ``plant.name``) inherits only the parent's keys that the
    new design (plant) accepts: the others belonged to the parent's design and nothing would read them."""
    for sec, tag, models, default in (
        ("controller", "type", CONTROLLER_MODELS, "cmpc"),
        ("plant", "name", PLANT_BY_NAME, None),
    ):
        b, c = base.get(sec), child.get(sec)
        if not isinstance(b, dict) or not isinstance(c, dict) or tag not in c:
            continue
        new = models.get(c[tag]) if isinstance(c[tag], str) else None
        if new is None or b.get(tag, default) == c[tag]:
            continue
        base[sec] = {k: v for k, v in b.items() if k in new.model_fields}


def _read(path: Path, seen: tuple[str, ...] = ()) -> dict:
    try:
        raw = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"not a UTF-8 text file (byte {exc.start}: {exc.object[exc.start : exc.start + 1]!r}); "
            "TOML files must be UTF-8",
            source=str(path),
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=str(path)) from None
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise ScenarioError("is a directory, not a scenario file", source=str(path)) from None
        raise ScenarioError(f"cannot read: {exc.strerror or exc}", source=str(path)) from None
    for k in _LOADER_KEYS:
        if k in raw:
            raise ScenarioError(
                f"{k!r} is set by the loader (the file's stem and path), not by the file", source=str(path), key=k
            )
    parent = raw.pop("extends", None)
    if parent is not None:
        if not isinstance(parent, str) or not parent.strip():
            raise ScenarioError(f"expected a scenario name, got {parent!r}", source=str(path), key="extends")
        ppath = _parent_path(parent, path)
        key = str(ppath.resolve())
        if key in seen:
            raise ScenarioError(f"circular extends: {' -> '.join((*seen, key))}", source=str(path), key="extends")
        base = _read(ppath, (*seen, str(path.resolve()), key) if not seen else (*seen, key))
        base.pop("description", None)
        base.pop("sweep", None)
        _drop_foreign(base, raw)
        raw = _merge(base, raw)
    return raw


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``0.1``, ``[1, 2]``, ``true``, ``"1/15"``), else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


#: the sections whose keys depend on a tag: section -> (tag key, its default, what the tag names)
_TAGGED = {"controller": ("type", "cmpc", "controller type"), "plant": ("name", None, "plant")}


def _tag_value(sec: str, raw: dict, overrides: Iterable[str]) -> Any:
    """The ``controller.type`` (``plant.name``) the overridden scenario will have: the last override of it, else
    the mapping's."""
    tag, default, _ = _TAGGED[sec]
    value = (raw.get(sec) or {}).get(tag, default) if isinstance(raw.get(sec, {}), dict) else None
    for item in overrides:
        if isinstance(item, str) and "=" in item and item.split("=", 1)[0].strip() == f"{sec}.{tag}":
            value = parse_value(item.split("=", 1)[1].strip())
    return value


def _check_tagged_key(sec: str, name: str, value: Any, source: str | None, key: str) -> None:
    """An unknown ``[controller]`` (``[plant]``) key names only the keys of the scenario's type (plant), as its
    schema section (the registry entry's) declares them; for an unknown type, the keys of every type (the type
    itself is reported when the scenario is validated)."""
    tag, _, what = _TAGGED[sec]
    models = CONTROLLER_MODELS if sec == "controller" else PLANT_BY_NAME
    model = models.get(value) if isinstance(value, str) else None
    if model is None:
        if name not in SCHEMA[sec]:
            raise ScenarioError(
                f"unknown key {name!r} in [{sec}]; valid: {', '.join(sorted(SCHEMA[sec]))}", source=source, key=key
            )
        return
    if name in model.model_fields:
        return
    if name in SCHEMA[sec]:  # another type's key: the message of the type's own section (as validation gives it)
        raise ScenarioError(model._unknown(name, {tag: value}), source=source, key=key)
    valid = sorted(k for k in model.model_fields if k != tag)
    raise ScenarioError(
        f"unknown key {name!r} in [{sec}] ({what} {value!r}); valid: {', '.join(valid) or '(none)'}",
        source=source,
        key=key,
    )


def apply_overrides(raw: dict, overrides: Iterable[str], source: str | None = None) -> dict:
    """Apply ``section.key=value`` overrides (``--set``) to a scenario mapping.

    Raises
    ------
    ScenarioError
        Not ``KEY=VALUE``; an unknown section or key; ``extends`` (which names the file to start
        from, so it cannot be changed after the file is read); an override of a key that conflicts
        with another key of the scenario (``simulation.r`` while the file has ``simulation.setpoint``
        and vice versa), naming both.
    """
    out = copy.deepcopy(raw)
    given: set[tuple[str, str]] = set()
    for item in overrides:
        if not isinstance(item, str) or "=" not in item:
            raise ScenarioError(f"--set expects KEY=VALUE (e.g. controller.p=0.1), got {item!r}", source=source)
        key, text = item.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        value = parse_value(text.strip())
        if len(parts) == 1:
            if key == "extends":
                raise ScenarioError(
                    "extends cannot be overridden: it names the scenario this file starts from "
                    "and is resolved when the file is read; write a scenario file with "
                    f"extends = {format_toml(value)} instead",
                    source=source,
                    key="extends",
                )
            if key not in TOP_LEVEL:
                raise ScenarioError(
                    f"unknown key {key!r}; use section.key with a section of {', '.join(SCHEMA)}",
                    source=source,
                    key=key,
                )
            out[key] = value
            continue
        sec = parts[0]
        if sec not in SCHEMA:
            raise ScenarioError(f"unknown section {sec!r}; valid: {', '.join(SCHEMA)}", source=source, key=key)
        if sec in _TAGGED:
            _check_tagged_key(sec, parts[1], _tag_value(sec, raw, overrides), source, key)
        elif parts[1] not in SCHEMA[sec] and sec != "sensors":  # [sensors.<output name>]: any name (build checks)
            raise ScenarioError(
                f"unknown key {parts[1]!r} in [{sec}]; valid: {', '.join(sorted(SCHEMA[sec]))}", source=source, key=key
            )
        other = CONFLICTS.get((sec, parts[1]))
        if other is not None and other[1] in (raw.get(other[0]) or {}) and other not in given:
            raise ScenarioError(
                f"--set {key} conflicts with {'.'.join(other)}, which the scenario gives (a "
                f"constant set-point r and a schedule cannot both apply); set "
                f"{'.'.join(other)} instead, or both in a scenario file of your own",
                source=source,
                key=f"{key} / {'.'.join(other)}",
            )
        given.add((sec, parts[1]))
        node = out.setdefault(sec, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"[{sec}] is not a table", source=source, key=key)
        for p in parts[1:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"{key}: {p} is not a table", source=source, key=key)
        node[parts[-1]] = value
    return out


def load(name_or_path: str, overrides: Iterable[str] = ()) -> Scenario:
    """Read, merge (``extends``), override and validate a scenario, once: the typed scenario the build takes.

    Returns
    -------
    auvsim.schema.Scenario
        With ``name`` set to the file's stem and ``source`` to its path.
    """
    path = resolve_path(name_or_path)
    raw = _read(path)
    raw = apply_overrides(raw, overrides, source=str(path))
    return validate_scenario(raw, source=str(path)).locate(name=path.stem, source=str(path))


def load_scenario(name_or_path: str, overrides: Iterable[str] = ()) -> dict:
    """Read, merge (``extends``), override and validate a scenario (:func:`load`) as a mapping.

    Returns
    -------
    dict
        The resolved configuration (:func:`to_config`), with ``name`` set to the file's stem and
        ``source`` to its path.
    """
    return to_config(load(name_or_path, overrides))


def format_toml(value: Any) -> str:
    """One value as TOML text."""
    import tomli_w

    return tomli_w.dumps({"v": value}).strip().removeprefix("v = ")


def _plain(v: Any) -> Any:
    if isinstance(v, float):
        return float(v)
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def dump_scenario(cfg: dict) -> str:
    """A resolved scenario as TOML (tomli-w) that :func:`load_scenario` reads back to the same configuration.

    ``name`` and ``source`` are left out (a file's name is its stem). Angles are written in radians.
    """
    import tomli_w

    body = {k: _plain(v) for k, v in cfg.items() if k not in (*_LOADER_KEYS, "extends")}
    return tomli_w.dumps(body, multiline_strings=False)
