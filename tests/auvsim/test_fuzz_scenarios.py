"""Fuzzed scenarios: whatever a careless or hostile user writes, `run`, `show` and `design` end with
exit 0, 2 or 3 — never a traceback — and every exit 2 names the file and the key.

Each example takes a shipped scenario, resolves its ``extends`` into one self-contained file, mutates it
(a value replaced by a wrong type, NaN, ±inf, a negative, huge or tiny number, a wrong unit, a wrong
length; a key deleted or an unknown one added; invalid bytes or a truncated file), writes it and runs a
command on it in-process. ``run`` and ``design`` are used on the scenarios that build in well under a
second (the others get ``show``, which validates the whole file too); a run is shortened to a few
samples unless the mutation is on its duration or step.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from auvsim.cli import main
from auvsim.scenario import SCENARIO_DIR, _read, list_scenarios

SCENARIOS = list_scenarios()
#: scenarios whose build takes well under a second (so `run` and `design` fit the default budget)
CHEAP = [
    n
    for n in SCENARIOS
    if n.startswith(("extrudersiso", "mimo515", "mimo517", "ballbeamthesis", "remus_linear", "tanks"))
]

BAD_VALUES = st.one_of(
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            -1,
            -1.0,
            0,
            0.0,
            2.5,
            -1e300,
            1e300,
            1e-300,
            10**30,
            True,
            False,
            "",
            "fast",
            "3 deg",
            "20 deg/s",
            "1 m",
            "1/0",
            "nan",
            "inf",
            [],
            [1.0],
            [1.0] * 7,
            [[1.0, 2.0], [3.0]],
            [[1.0, 0.0], [0.0, -1.0]],
            {"x": 1},
            [{"t": 0}],
            ["a", "b"],
            "\x00",
            "é" * 3,
        ]
    ),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
)


def _paths(node, prefix=()):
    """Every key path of a TOML document (dict keys and list indices), leaves and tables alike."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


def _parent(doc, path):
    node = doc
    for p in path[:-1]:
        node = node[p]
    return node


@st.composite
def mutated(draw, names):
    name = draw(st.sampled_from(names))
    doc = _read(SCENARIO_DIR / f"{name}.toml")  # extends resolved: a self-contained file
    kind = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add", "bytes", "truncate"]))
    path: tuple = ()
    if kind in ("replace", "delete"):
        path = draw(st.sampled_from(_paths(doc)))
        parent = _parent(doc, path)
        if kind == "replace":
            parent[path[-1]] = draw(BAD_VALUES)
        else:
            del parent[path[-1]]
    elif kind == "add":
        tables = [p for p in _paths(doc) if isinstance(_parent(doc, p)[p[-1]], dict)]
        path = draw(st.sampled_from([(), *tables]))
        target = doc if not path else _parent(doc, path)[path[-1]]
        target[draw(st.sampled_from(["foo", "P", "n", "dtt", "setpoints", "Name"]))] = draw(BAD_VALUES)
    try:
        data = tomli_w.dumps(doc).encode()
    except (TypeError, ValueError):  # a value TOML cannot hold (e.g. a NUL in a key) : write it raw instead
        data = b'[plant]\nname = "extruder"\nbad = "\\u0000' + b"\n"
    if kind == "bytes":
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.sampled_from([b"\xff\xfe", b"\x80", b"\xc3\x28", b"\x00"])) + data[at:]
    elif kind == "truncate":
        data = data[: draw(st.integers(0, max(0, len(data) - 1)))]
    command = draw(st.sampled_from(["run", "design", "show"])) if name in CHEAP else "show"
    return name, kind, path, data, command


def _check(example) -> None:
    name, kind, path, data, command = example
    with tempfile.TemporaryDirectory() as d:
        file = Path(d) / f"{name}_fuzz.toml"
        file.write_bytes(data)
        argv = [command, str(file)]
        if command == "run" and not (len(path) >= 2 and path[:2] in (("simulation", "duration"), ("simulation", "dt"))):
            argv += ["--set", "simulation.duration=0.2"]
        err, out = io.StringIO(), io.StringIO()
        cwd = os.getcwd()
        os.chdir(d)  # an [output] mutation writes there, never into the repository
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                rc = main(argv)  # an exception escaping here is the failure this test looks for
        finally:
            os.chdir(cwd)
        msg = err.getvalue()
        event(f"{command}: exit {rc}")
        assert rc in (0, 2, 3), (example[:3], rc, msg)
        assert "Traceback" not in msg
        if rc == 2:
            assert str(file) in msg or file.name in msg, (example[:3], msg)
            if kind in ("replace", "delete", "add") and path != ():
                assert re.search(r"\[[A-Za-z_][\w.\[\]/ ]*\]", msg), (example[:3], msg)


FUZZ = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
)


@FUZZ
@given(mutated(SCENARIOS))
def test_fuzzed_scenarios_exit_0_2_or_3_and_name_file_and_key(example) -> None:
    _check(example)


@pytest.mark.slow
@settings(FUZZ, max_examples=2000)
@given(mutated(SCENARIOS))
def test_fuzzed_scenarios_slow(example) -> None:
    _check(example)
