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
