"""The import graph of ``auvsim`` and ``controllers`` is a layered DAG.

The layers are written down once, here (:data:`LAYERS`, bottom to top), and README's Architecture section
draws them. A *room* is a top-level module of ``auvsim`` (``auvsim/runner``) or one of its subpackages
(``auvsim/remus/``); ``controllers/`` is one room. A room may import only rooms of strictly lower layers, so
the graph has no cycle between rooms and is at most ``len(LAYERS)`` deep; inside every package no two modules
import each other, directly or around a loop. Every ``import`` statement counts, at module level or inside a
function (a lazy import is a dependency too), and so does ``importlib.import_module`` called with a literal name.
Not seen are lookups by a name held as data: an old import path kept alive as a deprecated alias (:mod:`auvsim.moved`:
one table of the names that moved up a layer, one warning naming the new import) and ``Trajectory.plot``'s figure
backend (``PLOT_BACKEND``: the module that registers a plotter, loaded on first use as pandas loads its plotting
backend) point up, and are no dependency of their layer; the dispatch tables of the CLI's benchmarks, of
``bench qp``'s methods and of the package's lazy API (``auvsim/__init__.py``) point down.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("auvsim", "controllers")

#: the layers, bottom to top: each room imports only rooms of the layers below it
LAYERS: tuple[tuple[str, ...], ...] = (
    # 1 the ground: the control library, errors, terminal tables, progress bars, timing, the moved names
    ("controllers/", "auvsim/errors", "auvsim/progress", "auvsim/tables", "auvsim/timing", "auvsim/moved"),
    # 2 the plant protocol and the thesis plants; the one closed-loop sample order (loop); set-point schedules;
    #   atomic outputs; user-code loading; the library's examples
    ("auvsim/plants/", "auvsim/loop", "auvsim/schedule", "auvsim/outputs", "auvsim/plugins", "auvsim/examples/"),
    # 3 the vehicle's models (forces, MuJoCo plant, batched plant and dynamics, currents); trajectories; reference
    #   models
    ("auvsim/remus/", "auvsim/trajectory", "auvsim/reference_model"),
    # 4 the scenario schema; guidance; the vehicle's autopilots; the batched loop; figures and recordings
    ("auvsim/schema/", "auvsim/guidance", "auvsim/autopilot/", "auvsim/batch/", "auvsim/plotting", "auvsim/recording/"),
    # 5 scenario files; the registry of plants and controllers (and the ch. 5 builders); the single-run loop;
    #   sensors; the environments
    ("auvsim/scenario", "auvsim/registry", "auvsim/nmpc_factories", "auvsim/runner", "auvsim/sensors", "auvsim/envs/"),
    # 6 the builders (one scenario, a batch of them); sweep grids and executors
    ("auvsim/build", "auvsim/sweepgrid"),
    # 7 front ends over one run or many: the Python API, sensitivity, sweeps, campaigns, benchmarks
    ("auvsim/api", "auvsim/sensitivity", "auvsim/sweep", "auvsim/campaign/", "auvsim/bench/"),
    # 8 the command line
    ("auvsim/cli",),
)
#: at most this many layers (issue "One house": the import graph at most 8 layers deep)
MAX_DEPTH = 8


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            out[_module_name(f)] = f
    return out


def _imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules that ``name`` imports (every import statement, lazy ones included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            cands = [a.name for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            cands = [node.args[0].value]  # importlib.import_module("a.b"): an import written as a call
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            cands = [f"{mod}.{a.name}" for a in node.names] + [mod]
        else:
            continue
        for c in cands:
            # the longest project module that the dotted name names (a submodule, else its package)
            while c and c not in known:
                c = c.rpartition(".")[0]
            if c and c != name:
                found.add(c)
                break
    return found


def _room(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] == "controllers":
        return "controllers/"
    if len(parts) == 1:
        return None  # the package's face (auvsim/__init__.py hands the public names on)
    return f"auvsim/{parts[1]}/" if (ROOT / "auvsim" / parts[1]).is_dir() else f"auvsim/{parts[1]}"


def _graph() -> dict[str, set[str]]:
    known = _modules()
    return {m: _imports(m, p, known) for m, p in known.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_module_imports_itself_around_a_loop() -> None:
    assert _cycles(_graph()) == []


def test_every_room_has_a_layer_and_imports_only_below_it() -> None:
    layer = {room: i for i, rooms in enumerate(LAYERS, start=1) for room in rooms}
    graph = _graph()
    rooms = {r for m in graph if (r := _room(m))}
    assert sorted(rooms - set(layer)) == [], "rooms without a layer: add each to LAYERS"
    bad = sorted(
        f"{m} (layer {layer[a]}) imports {t} (layer {layer[b]})"
        for m, targets in graph.items()
        if (a := _room(m))
        for t in targets
        if (b := _room(t)) and b != a and layer[b] >= layer[a]
    )
    assert bad == []


def test_the_layers_are_at_most_max_depth_and_name_only_rooms_that_exist() -> None:
    assert len(LAYERS) <= MAX_DEPTH
    rooms = {r for m in _graph() if (r := _room(m))}
    assert sorted({r for layer in LAYERS for r in layer} - rooms) == []


def test_the_checks_see_a_cycle_and_an_import_up() -> None:
    """The rules themselves, on a toy graph: a loop is found, and so is an import from a lower layer up."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    layer = {room: i for i, rooms in enumerate(LAYERS, start=1) for room in rooms}
    assert layer[_room("auvsim.remus.vehicle")] < layer[_room("auvsim.runner")] < layer[_room("auvsim.cli")]
    assert _room("controllers.qp.pdip") == "controllers/" and _room("auvsim") is None
