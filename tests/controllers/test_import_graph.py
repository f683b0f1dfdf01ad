"""The one-way import rule: ``controllers`` is a pure control library.

No module of ``controllers`` imports ``auvsim``, MuJoCo, dm_control or Rerun, and no test under
``tests/controllers/`` imports ``auvsim`` (so the library's tests run without the application).  Checked on
the source (every ``import`` statement, including the ones inside functions) and at run time (importing every
``controllers`` module in a fresh interpreter loads none of the forbidden packages).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = ("auvsim", "mujoco", "dm_control", "rerun")


def _imported_modules(path: Path) -> set[str]:
    """Top-level names of every module an ``import`` statement in ``path`` names."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def _sources(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.py"))


@pytest.mark.parametrize("path", _sources(ROOT / "controllers"), ids=lambda p: str(p.relative_to(ROOT)))
def test_controllers_module_imports_nothing_of_the_application(path: Path) -> None:
    bad = _imported_modules(path) & set(FORBIDDEN)
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", _sources(ROOT / "tests" / "controllers"), ids=lambda p: p.name)
def test_controllers_tests_do_not_import_auvsim(path: Path) -> None:
    bad = _imported_modules(path) & set(FORBIDDEN)
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_rule_check_sees_a_violation(tmp_path: Path) -> None:
    """The checker itself: an import inside a function body is found (a test that could not fail is no test)."""
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from auvsim.runner import run\n    import mujoco.viewer\n", encoding="utf-8")
    assert _imported_modules(src) >= {"auvsim", "mujoco"}


def test_importing_every_controllers_module_loads_no_forbidden_package() -> None:
    modules = sorted(
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in _sources(ROOT / "controllers")
    )
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        f"print(sorted(k for k in sys.modules if k.split('.')[0] in {FORBIDDEN!r}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
