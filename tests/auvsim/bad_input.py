"""Helpers of the bad-input tests: a shipped scenario with keys changed, and "the CLI exits 2 before running"."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import tomli_w

from auvsim import runner
from auvsim.cli import main
from auvsim.scenario import SCENARIO_DIR, _read


def scenario_file(tmp_path: Path, name: str, doc: dict, filename: str = "s.toml") -> Path:
    """The shipped scenario ``name`` with the dotted keys of ``doc`` set (``None`` removes the key), written to
    ``tmp_path/filename``."""
    raw = _read(SCENARIO_DIR / f"{name}.toml")
    for dotted, value in doc.items():
        node = raw
        *head, last = dotted.split(".")
        for h in head:
            node = node.setdefault(h, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    path = tmp_path / filename
    path.write_text(tomli_w.dumps(raw))
    return path


def exit2(argv: list[str], capsys, *needles: str) -> str:
    """Exit 2 with the needles in the message and no traceback, before anything runs: the closed loop must never
    start. Returns the message."""
    refused = AssertionError("the closed loop started on an input that should have been refused")
    with mock.patch.object(runner, "_run", side_effect=refused):
        assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, f"{n!r} not in {err!r}"
    return err
