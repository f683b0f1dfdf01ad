"""Every benchmark lives in ``auvsim/bench/``: the modules ``auvsim bench`` runs, and every ``bench_*`` function —
but one: ``bench campaign`` measures the campaign layer and lives in it (``auvsim/campaign/benchmark.py``), because
the import layers put the benchmarks beside the campaigns, not above them (tests/test_import_layers.py)."""

from __future__ import annotations

import argparse
import ast
import importlib
from pathlib import Path

import auvsim
import controllers
from auvsim import cli

AUVSIM = Path(auvsim.__file__).parent
BENCH = AUVSIM / "bench"
#: the one benchmark outside bench/: it measures the campaign layer, which bench/ may not import
CAMPAIGN_BENCH = AUVSIM / "campaign" / "benchmark.py"
ROOTS = (AUVSIM, Path(controllers.__file__).parent)


def _cmd_bench_targets() -> dict[str, tuple[str, str]]:
    """``what -> (module, function)`` as written in :func:`auvsim.cli.cmd_bench` (read from its source)."""
    tree = ast.parse(Path(cli.__file__).read_text())
    (fn,) = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == "cmd_bench"]
    (table,) = [n for n in ast.walk(fn) if isinstance(n, ast.Dict) and n.keys]
    out = {}
    for k, v in zip(table.keys, table.values, strict=True):
        assert isinstance(k, ast.Constant) and isinstance(v, ast.Tuple), ast.dump(v)
        out[k.value] = tuple(e.value for e in v.elts)  # type: ignore[attr-defined]
    return out


def test_every_benchmark_cmd_bench_names_is_a_module_of_auvsim_bench():
    targets = _cmd_bench_targets()
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    what = next(a for a in sub.choices["bench"]._actions if a.dest == "what")
    assert (
        set(targets)
        == set(what.choices)
        == {
            "design",
            "loop",
            "qp",
            "envs",
            "envelope",
            "peers",
            "campaign",
            "batch",
        }
    )
    for what, (module, name) in targets.items():
        mod = importlib.import_module(module)
        path = Path(mod.__file__).resolve()
        if what == "campaign":
            assert path == CAMPAIGN_BENCH.resolve(), (what, path)
        else:
            assert module.startswith("auvsim.bench."), (what, module)
            assert path.parent == BENCH.resolve(), (what, path)
        assert callable(getattr(mod, name)), (what, module, name)


def _bench_functions_outside() -> list[str]:
    found = []
    for root in ROOTS:
        for path in sorted(root.rglob("*.py")):
            if BENCH in path.parents or path == CAMPAIGN_BENCH:
                continue
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.name.startswith("bench_"):
                    found.append(f"{path.relative_to(root.parent)}:{node.lineno} {node.name}")
    return found


def test_no_bench_function_outside_auvsim_bench():
    assert _bench_functions_outside() == []


def test_the_old_benchmark_modules_are_gone():
    for old in ("bench.py", "bench_extra.py", "bench_impc.py", "bench_nmpc.py", "qp_bench.py", "peers.py"):
        assert not (AUVSIM / old).exists(), old
    assert not (AUVSIM / "envs" / "bench.py").exists()
    assert not (ROOTS[1] / "qp" / "bench.py").exists()
