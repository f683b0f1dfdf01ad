"""TOML scenarios: schema, validation with clear messages, ``extends`` and ``--set`` overrides.

A scenario file has the sections ``[plant]``, ``[controller]``, ``[constraints]``,
``[qp]``, ``[simulation]`` and ``[output]`` (plus top-level ``description``,
``extends`` and ``[sweep]``). Unknown keys are rejected with the list of valid ones;
every error names the file and the key. Numbers may be written as fractions
(``p = "1/15"``) and angles with a unit (``u_max = "15 deg"``); inside the code
everything is SI and radians.

``extends = "name"`` starts from another shipped scenario (deep merge), so a case
study's variants say only what differs.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from typing import Any

from auvsim.errors import ScenarioError

__all__ = [
    "SCENARIO_DIR",
    "SCHEMA",
    "apply_overrides",
    "dump_scenario",
    "list_scenarios",
    "load_scenario",
    "parse_value",
    "resolve_path",
    "validate",
]

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"

# kinds: float, int, str, bool, floats (scalar or list), matrix (scalar, list or list of lists),
# table (free dict checked later by its consumer), tables (list of dicts), any
SCHEMA: dict[str, dict[str, str]] = {
    "plant": {"name": "str", "levels0": "floats", "u0": "floats", "design_level": "float",
              "linearization": "str", "targets": "floats", "params": "table", "outputs": "any",
              "physics_dt": "float", "x0": "floats", "model": "str"},
    "controller": {"type": "str", "p": "floats", "N": "floats", "Tp": "float", "Q": "matrix", "R": "matrix",
                   "alpha": "float", "rbar": "str", "observer": "str", "observer_poles": "floats",
                   "kalman_process_noise": "matrix", "kalman_measurement_noise": "matrix",
                   "open_loop_interval": "float", "predicted_steps": "int", "options": "table"},
    "constraints": {"udot_min": "floats", "udot_max": "floats", "u_min": "floats", "u_max": "floats",
                    "y_min": "floats", "y_max": "floats", "instants": "floats", "output_instants": "floats",
                    "shrink_rate": "float", "shrink_amplitude": "float", "shrink_relative": "bool",
                    "policy": "str", "amplitude": "str"},
    "qp": {"method": "str", "options": "table", "shortcut": "bool"},
    "simulation": {"duration": "float", "dt": "float", "setpoint": "tables", "r": "floats",
                   "disturbances": "tables", "noise_std": "floats", "seed": "int"},
    "output": {"dir": "str", "save": "bool", "record": "str", "plot": "str"},
}
TOP_LEVEL = {"description": "str", "extends": "str", "sweep": "table", "name": "str"}
SETPOINT_KEYS = {"t": "float", "r": "floats"}
DISTURBANCE_KEYS = {"kind": "str", "magnitude": "floats", "start": "float", "stop": "float",
                    "channel": "int"}

_NUM = re.compile(r"^\s*([-+]?[\d.eE+-]+(?:\s*/\s*[-+]?[\d.eE+-]+)?)\s*(deg|rad)?\s*$")


def _number(value: Any, where: str, source: str | None) -> float:
    if isinstance(value, bool):
        raise ScenarioError(f"expected a number, got the boolean {value!r}", source=source, key=where)
    if isinstance(value, int):
        return value  # integers stay integers (N = 3), everything else is float
    if isinstance(value, float):
        return value
    if isinstance(value, str):
        m = _NUM.match(value)
        if m:
            try:
                num = float(Fraction(m.group(1).replace(" ", ""))) if "/" in m.group(1) else float(m.group(1))
            except (ValueError, ZeroDivisionError):
                num = None
            if num is not None:
                return math.radians(num) if m.group(2) == "deg" else num
    raise ScenarioError(f"expected a number (or a fraction like \"1/15\", or \"15 deg\"), got {value!r}",
                        source=source, key=where)


def _check(kind: str, value: Any, where: str, source: str | None) -> Any:
    if kind == "any":
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ScenarioError(f"expected a string, got {value!r}", source=source, key=where)
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(f"expected true or false, got {value!r}", source=source, key=where)
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ScenarioError(f"expected an integer, got {value!r}", source=source, key=where)
        return value
    if kind == "float":
        return _number(value, where, source)
    if kind == "floats":
        if isinstance(value, list):
            return [_number(v, f"{where}[{i}]", source) for i, v in enumerate(value)]
        return _number(value, where, source)
    if kind == "matrix":
        if isinstance(value, list):
            return [_check("floats", v, f"{where}[{i}]", source) for i, v in enumerate(value)]
        return _number(value, where, source)
    if kind == "table":
        if not isinstance(value, dict):
            raise ScenarioError(f"expected a table, got {value!r}", source=source, key=where)
        return value
    if kind == "tables":
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise ScenarioError(f"expected a list of tables (e.g. [{{t = 0, r = [1]}}]), got {value!r}",
                                source=source, key=where)
        return value
    raise AssertionError(kind)  # pragma: no cover - schema is internal


def _check_table(table: dict, keys: dict[str, str], where: str, source: str | None) -> dict:
    out = {}
    for k, v in table.items():
        if k not in keys:
            raise ScenarioError(f"unknown key {k!r}; valid keys: {', '.join(sorted(keys))}",
                                source=source, key=f"{where}.{k}" if where else k)
        out[k] = _check(keys[k], v, f"{where}.{k}" if where else k, source)
    return out


def validate(raw: dict, source: str | None = None) -> dict:
    """Check a scenario dict against :data:`SCHEMA`; returns it with numbers normalised.

    Raises
    ------
    ScenarioError
        Naming ``source`` and the offending key, what was expected and what came.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(f"a scenario must be a table, got {type(raw).__name__}", source=source)
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k in SCHEMA:
            if not isinstance(v, dict):
                raise ScenarioError(f"[{k}] must be a table, got {v!r}", source=source, key=k)
            out[k] = _check_table(v, SCHEMA[k], k, source)
        elif k in TOP_LEVEL:
            out[k] = _check(TOP_LEVEL[k], v, k, source)
        else:
            raise ScenarioError(f"unknown section or key {k!r}; valid: {', '.join(sorted([*SCHEMA, *TOP_LEVEL]))}",
                                source=source, key=k)
    sim = out.get("simulation", {})
    for i, sp in enumerate(sim.get("setpoint", [])):
        sim["setpoint"][i] = _check_table(sp, SETPOINT_KEYS, f"simulation.setpoint[{i}]", source)
    for i, d in enumerate(sim.get("disturbances", [])):
        d = _check_table(d, DISTURBANCE_KEYS, f"simulation.disturbances[{i}]", source)
        if d.get("kind") not in ("input", "output"):
            raise ScenarioError(f'kind must be "input" or "output", got {d.get("kind")!r}', source=source,
                                key=f"simulation.disturbances[{i}].kind")
        for req in ("magnitude", "start"):
            if req not in d:
                raise ScenarioError(f"missing {req!r}", source=source, key=f"simulation.disturbances[{i}]")
        sim["disturbances"][i] = d
    if "plant" not in out or "name" not in out["plant"]:
        raise ScenarioError("missing [plant] name", source=source, key="plant.name")
    for req in ("duration", "dt"):
        if req not in sim:
            raise ScenarioError(f"missing [simulation] {req}", source=source, key=f"simulation.{req}")
    for key in ("duration", "dt"):
        if not sim[key] > 0:
            raise ScenarioError(f"must be positive, got {sim[key]}", source=source, key=f"simulation.{key}")
    if "setpoint" not in sim and "r" not in sim:
        raise ScenarioError("give a set-point: r = [...] or setpoint = [{t = 0, r = [...]}]", source=source,
                            key="simulation")
    return out


def list_scenarios(directory: Path = SCENARIO_DIR) -> list[str]:
    """Names (file stems) of the shipped scenarios, sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def resolve_path(name_or_path: str, directory: Path = SCENARIO_DIR) -> Path:
    """A scenario's file from a path or a shipped name."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ScenarioError(f"scenario file {p} does not exist")
        return p
    cand = directory / f"{name_or_path}.toml"
    if cand.exists():
        return cand
    names = list_scenarios(directory)
    close = [n for n in names if name_or_path in n][:8]
    hint = f"; did you mean {', '.join(close)}?" if close else "; `auvsim list` shows them"
    raise ScenarioError(f"unknown scenario {name_or_path!r}{hint}")


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k != "sweep":
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _read(path: Path, seen: tuple[str, ...] = ()) -> dict:
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=str(path)) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc}", source=str(path)) from None
    parent = raw.pop("extends", None)
    if parent is not None:
        if not isinstance(parent, str):
            raise ScenarioError(f"extends must be a scenario name, got {parent!r}", source=str(path), key="extends")
        if parent in seen:
            raise ScenarioError(f"circular extends: {' -> '.join((*seen, parent))}", source=str(path))
        base = _read(resolve_path(parent, path.parent if (path.parent / f"{parent}.toml").exists()
                                  else SCENARIO_DIR), (*seen, parent))
        base.pop("description", None)
        base.pop("sweep", None)
        raw = _merge(base, raw)
    return raw


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``0.1``, ``[1, 2]``, ``true``, ``"1/15"``), else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict, overrides: Iterable[str], source: str | None = None) -> dict:
    """Apply ``section.key=value`` overrides (``--set``), checking the key exists in the schema."""
    out = copy.deepcopy(raw)
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"--set expects KEY=VALUE (e.g. controller.p=0.1), got {item!r}", source=source)
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        value = parse_value(text.strip())
        if len(parts) == 1:
            if parts[0] not in TOP_LEVEL:
                raise ScenarioError(f"unknown key {key!r}; use section.key with a section of "
                                    f"{', '.join(SCHEMA)}", source=source, key=key)
            out[parts[0]] = value
            continue
        sec = parts[0]
        if sec not in SCHEMA:
            raise ScenarioError(f"unknown section {sec!r}; valid: {', '.join(SCHEMA)}", source=source, key=key)
        if parts[1] not in SCHEMA[sec]:
            raise ScenarioError(f"unknown key {parts[1]!r} in [{sec}]; valid: {', '.join(sorted(SCHEMA[sec]))}",
                                source=source, key=key)
        node = out.setdefault(sec, {})
        for p in parts[1:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"{key}: {p} is not a table", source=source, key=key)
        node[parts[-1]] = value
    return out


def load_scenario(name_or_path: str, overrides: Iterable[str] = ()) -> dict:
    """Read, merge (``extends``), override and validate a scenario.

    Returns
    -------
    dict
        The resolved configuration, with ``name`` set to the file's stem and ``source`` to its path.
    """
    path = resolve_path(name_or_path)
    raw = _read(path)
    raw = apply_overrides(raw, overrides, source=str(path))
    cfg = validate(raw, source=str(path))
    cfg["name"] = path.stem
    cfg["source"] = str(path)
    return cfg


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        # JSON's string escapes are TOML's (\\uXXXX for control characters); TOML also forbids a raw DEL
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise ScenarioError(f"cannot write {type(v).__name__} {v!r} to TOML")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


def dump_scenario(cfg: dict) -> str:
    """A resolved scenario as TOML that :func:`load_scenario` reads back to the same configuration.

    ``name`` and ``source`` are left out (a file's name is its stem).
    """
    lines = []
    for k in ("description",):
        if k in cfg:
            lines.append(f"{k} = {_toml_value(cfg[k])}")
    for sec, body in cfg.items():
        if sec in ("name", "source", "description", "extends"):
            continue
        if not isinstance(body, dict):
            lines.append(f"{_toml_key(sec)} = {_toml_value(body)}")
            continue
        lines.append(f"\n[{sec}]")
        for k, v in body.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"
