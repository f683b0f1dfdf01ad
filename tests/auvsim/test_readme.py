"""Every ```python block of README.md runs (each in a fresh namespace, in a temporary directory), and the README's
table of the example controllers is what :mod:`auvsim.examples.compare` measures."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_readme_has_python_blocks() -> None:
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_python_block_runs(i: int, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = compile(BLOCKS[i], f"README.md python block {i + 1}", "exec")
    exec(code, {"__name__": f"readme_block_{i + 1}"})


def test_readme_comparison_table_is_measured() -> None:
    from auvsim.examples.compare import comparison, markdown

    table = markdown(comparison())
    assert table in README.read_text(encoding="utf-8"), f"README's comparison table is stale; now:\n{table}"


def _resolve(dotted: str) -> object:
    """The object a dotted name names: the longest importable module prefix, then attributes."""
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def _try(dotted: str) -> object | None:
    try:
        return _resolve(dotted)
    except (ImportError, AttributeError):
        return None


def test_equation_index_names_exist() -> None:
    """Every name in README's Equation index resolves; a bare name is looked up beside the cell's previous one."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Equation index", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| (")]
    assert len(rows) >= 20
    checked = 0
    for row in rows:
        cell = row.rstrip("|").split("|")[-1]
        parent = ""
        for name in re.findall(r"`([A-Za-z_][\w.]*)`", cell):
            if name.startswith(("controllers.", "auvsim.")):
                obj, parent = _resolve(name), name.rsplit(".", 1)[0]
            else:  # beside the previous name: in its class or module, or further up
                prefixes = [parent.rsplit(".", i)[0] for i in range(parent.count(".") + 1)]
                obj = next((o for o in (_try(f"{p}.{name}") for p in prefixes) if o is not None), None)
                assert obj is not None, f"README's Equation index names {name!r} (after {parent!r}): not found"
            assert obj is not None
            checked += 1
    assert checked >= 40
