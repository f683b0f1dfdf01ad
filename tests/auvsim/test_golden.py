"""Golden regression tests: every shipped scenario's ``--json`` metrics, and the result tables README prints.

The golden files under ``tests/golden/`` hold what the code computed when they were written (the scenario
metrics and tables were first written from the code *before* the layout refactor of issue 12, so these tests show
that the refactor changed no result). They are rewritten by one command (README, "Golden files")::

    python -m pytest tests/auvsim/test_golden.py -m "slow or not slow" --update-golden

Two checks per README table: the numbers computed now equal the golden numbers (``RTOL``/``ATOL``), and the numbers
README prints are the golden numbers rounded as printed (half a unit of the last printed digit).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auvsim.api import list_scenarios, load_scenario
from auvsim.build import build, run_config, run_spec
from auvsim.cli import main
from auvsim.sweep import grid, scenario_sweep

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden"
README = ROOT / "README.md"

#: The same code on the same machine gives bit-identical floats (measured: two runs of every scenario agree
#: exactly); 1e-6 leaves room for the last-bit differences of another BLAS build or CPU (a dot product summed in a
#: different order) amplified by a closed loop, and is still far below any change of result worth a README line.
RTOL = 1e-6
#: Absolute floor for quantities that are zero up to rounding (limit violations of 1e-16, final errors of 1e-12).
ATOL = 1e-9
#: Per-scenario relative tolerance where the run amplifies rounding. ``remusvehicle_nmpcfl_case1`` is the documented
#: divergent case (p = 1/15 on the MuJoCo vehicle leaves the depth by 21 m): after its first infeasible QP at
#: t = 89.45 s the loop magnifies last-bit differences, and an extra LAPACK call elsewhere in the process (an
#: eigvalsh whose result is discarded) was measured to move its final depth error by 7.7e-5 relative and its IAE by
#: 3.3e-7; 1e-3 keeps the check meaningful (a different divergence moves these by tens of per cent).
SCENARIO_RTOL = {"remusvehicle_nmpcfl_case1": 1e-3}
#: Wall-clock figures in the JSON: they differ from run to run and are not results.
TIMING_KEYS = frozenset({"median_us", "p99_us"})
#: Scenarios whose run takes more than ~4 s here (the copolymer's pole placement, the ball and beam at 10 ms,
#: Shor's r-algorithm and PDIP at every sample (21 s and 11 s), the long REMUS missions): in the slow set.
#: Every other scenario is checked in the default run.
SLOW_SCENARIOS = frozenset(
    {
        "copolymer_cmpc_case1a",
        "copolymer_cmpc_case2a",
        "copolymer_cmpc_case3a",
        "ballbeam_nmpcfl_constrained",
        "extruder_cmpc_qpcase2",
        "extruder_cmpc_qpcase4",
    }
)


# ------------------------------------------------------------------------------------------------ helpers
def _write(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    tmp.replace(path)


def _compare(golden: Any, now: Any, where: str, bad: list[str], rtol: float = RTOL) -> None:
    """Collect every difference between two JSON-like values (floats to rtol/ATOL, the rest exactly)."""
    if isinstance(golden, dict) and isinstance(now, dict):
        if set(golden) != set(now):
            bad.append(f"{where}: keys differ: {sorted(set(golden) ^ set(now))}")
            return
        for k in golden:
            if k not in TIMING_KEYS:
                _compare(golden[k], now[k], f"{where}.{k}", bad, rtol)
    elif isinstance(golden, list) and isinstance(now, list):
        if len(golden) != len(now):
            bad.append(f"{where}: {len(golden)} entries golden, {len(now)} now")
            return
        for i, (g, n) in enumerate(zip(golden, now, strict=True)):
            _compare(g, n, f"{where}[{i}]", bad, rtol)
    elif isinstance(golden, bool) or isinstance(now, bool) or not isinstance(golden, int | float):
        if golden != now:
            bad.append(f"{where}: golden {golden!r}, now {now!r}")
    elif not isinstance(now, int | float) or not math.isclose(golden, now, rel_tol=rtol, abs_tol=ATOL):
        bad.append(f"{where}: golden {golden!r}, now {now!r}")


def _check_or_update(path: Path, now: Any, update: bool, rtol: float = RTOL) -> None:
    if update:
        _write(path, now)
        return
    assert path.exists(), f"{path.relative_to(ROOT)} missing: regenerate with --update-golden (README)"
    bad: list[str] = []
    _compare(json.loads(path.read_text(encoding="utf-8")), now, path.stem, bad, rtol)
    assert not bad, f"{len(bad)} difference(s) from {path.relative_to(ROOT)}:\n" + "\n".join(bad[:20])


# ------------------------------------------------------------------------------------- scenario metrics
def _scenario_params() -> list[Any]:
    return [
        pytest.param(n, marks=pytest.mark.slow) if n in SLOW_SCENARIOS else n
        for n in list_scenarios()
        if not n.startswith("remus_impc_")
        or n in ("remus_impc_dive10", "remus_impc_dive10noisy", "remus_impc_dive10fossen")
    ] + [
        pytest.param(n, marks=pytest.mark.slow)
        for n in (
            "remus_impc_dive20",
            "remus_impc_heading",
            "remus_impc_turn",
            "remus_impc_lawnmower",
            "remus_impc_lawnmowercurrent",
        )
    ]


@pytest.mark.parametrize("name", _scenario_params())
def test_scenario_json_metrics_match_golden(name: str, capsys: pytest.CaptureFixture[str], update_golden: bool) -> None:
    """``auvsim run NAME --json`` (through the CLI's own code) against ``tests/golden/scenarios/NAME.json``."""
    assert main(["run", name, "--json"]) == 0
    now = json.loads(capsys.readouterr().out)
    for key in TIMING_KEYS:  # keep the golden files free of wall-clock noise
        now.get("qp", {}).pop(key, None)
    _check_or_update(GOLDEN / "scenarios" / f"{name}.json", now, update_golden, SCENARIO_RTOL.get(name, RTOL))


def test_every_shipped_scenario_has_a_golden_file() -> None:
    have = {p.stem for p in (GOLDEN / "scenarios").glob("*.json")}
    assert set(list_scenarios()) <= have, sorted(set(list_scenarios()) - have)


# ------------------------------------------------------------------------------------------ README tables
#: one README table: rows of cells, each cell a list of numbers (README writes several as "a · b · c")
Rows = list[list[list[float]]]


@dataclass(frozen=True)
class Table:
    header: str  #: the table's header line in README, verbatim
    columns: tuple[int, ...]  #: the measured columns (0-based), compared with the computed cells in this order
    compute: Callable[[], Rows]


def _sweep_metrics(name: str) -> list[dict]:
    """Metrics of every grid point of a shipped scenario's ``[sweep]``, in grid order."""
    points = grid(scenario_sweep(name)) if scenario_sweep(name) else [[]]
    return [run_config(load_scenario(name, pt).config).metrics() for pt in points]


def _out(metrics: dict, i: int, key: str) -> float:
    v = metrics["outputs"][i][key]
    return float("nan") if v is None else float(v)


def _chapter2_extruder() -> Rows:
    rows = []
    for name in ("extruder_cmpc_case1", "extruder_cmpc_case2", "extruder_cmpc_case3"):
        ms = _sweep_metrics(name)
        rows.append(
            [[_out(m, i, key) for m in ms] for i, key in ((0, "rise_time"), (0, "iae"), (1, "rise_time"), (1, "iae"))]
        )
    return rows


def _chapter4_tanks() -> Rows:
    rows = []
    names = ["tanks_cmpc_baseline"] + [f"tanks_impc_case{i}" for i in range(1, 9)]
    for name in names:
        ms = _sweep_metrics(name)
        rows.append(
            [
                [_out(m, i, key) for m in ms]
                for i, key in ((0, "iae"), (1, "iae"), (0, "rise_time"), (1, "rise_time"), (1, "overshoot"))
            ]
        )
    return rows


def _remus_validation(hydrodynamics: str = "prestero") -> Rows:
    from auvsim.remus.validate import validate

    rows = []
    for e in validate(hydrodynamics=hydrodynamics)["manoeuvres"]:
        pct = 100 * e["position_error_m"] / e["distance_m"]
        rows.append([[e["distance_m"]], [pct], [e["attitude_error_deg"]], [100 * e["speed_error_rel"]]])
    return rows


def _remus_missions() -> Rows:
    rows = []
    for name in (
        "remus_impc_dive10",
        "remus_impc_dive10fossen",
        "remus_impc_dive20",
        "remus_impc_heading",
        "remus_impc_turn",
    ):
        spec = build(load_scenario(name).config)
        tr = run_spec(spec)
        p = spec.plant
        if name.startswith("remus_impc_dive"):
            lo, hi = np.degrees(p.fin_min), np.degrees(p.fin_max_seen)
            result = [float(tr.x[2, -1]), float(tr.t[-1])]
            fins = [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])]
            if name.endswith("dive20"):  # README writes the stern plane's lowest angle only
                fins = [float(lo[1])]
            rows.append([result, fins, [math.degrees(p.fin_margin())], [math.degrees(float(np.abs(tr.udot).max()))]])
        elif name.endswith("heading"):
            rows.append([[math.degrees(float(tr.x[5, -1])), float(tr.t[-1])], [], [], []])
        else:
            rows.append([[float(tr.x[1, -1]), float(tr.t[-1])], [], [], []])
    return rows


TABLES: dict[str, Table] = {
    "chapter2_extruder": Table(
        "| case | value | rise y1 | IAE y1 | rise y2 | IAE y2 |", (2, 3, 4, 5), _chapter2_extruder
    ),
    "chapter4_tanks": Table(
        "| case | value | IAE h1 | IAE h2 | rise h1 | rise h2 | overshoot h2 % | cost µs/sim-s |",
        (2, 3, 4, 5, 6),
        _chapter4_tanks,
    ),
    "remus_validation": Table(
        "| manoeuvre | distance | position | attitude | speed |", (1, 2, 3, 4), _remus_validation
    ),
    "fossen_validation": Table(
        "| manoeuvre (Fossen) | distance | position | attitude | speed |",
        (1, 2, 3, 4),
        lambda: _remus_validation("fossen"),
    ),
    "remus_missions": Table(
        "| mission | result | fins applied (every physics step) | margin to ±15° | peak fin rate |",
        (1, 2, 3, 4),
        _remus_missions,
    ),
}
#: the tables whose computation takes more than a few seconds
SLOW_TABLES = frozenset({"chapter4_tanks", "remus_validation", "fossen_validation", "remus_missions"})

_NUMBER = re.compile(r"[-−]?\d[\d,]*(?:\.\d+)?(?:e[-−+]?\d+)?")


def readme_table(header: str) -> list[list[str]]:
    """The body rows (cells as text) of the README table that starts with ``header``."""
    lines = README.read_text(encoding="utf-8").splitlines()
    assert header in lines, f"README has no table with the header {header!r}"
    i = lines.index(header) + 2  # skip the |---| line
    rows = []
    while i < len(lines) and lines[i].startswith("|"):
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", lines[i])[1:-1]])
        i += 1
    return rows


def printed_numbers(cell: str) -> list[tuple[float, float]]:
    """(value, half a unit of its last printed digit) for each number written in a README cell."""
    out = []
    for m in _NUMBER.finditer(cell):
        text = m.group().replace("−", "-").replace(",", "")
        mant = text.split("e")[0]
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        exp = int(text.split("e")[1]) if "e" in text else 0
        out.append((float(text), 0.5 * 10.0 ** (exp - decimals)))
    return out


def _table_params() -> list[Any]:
    return [pytest.param(k, marks=pytest.mark.slow) if k in SLOW_TABLES else k for k in TABLES]


@pytest.mark.parametrize("key", _table_params())
def test_readme_table_matches_golden(key: str, update_golden: bool) -> None:
    table = TABLES[key]
    rows = table.compute()
    _check_or_update(GOLDEN / "tables" / f"{key}.json", rows, update_golden)
    golden = json.loads((GOLDEN / "tables" / f"{key}.json").read_text(encoding="utf-8"))
    printed = readme_table(table.header)
    assert len(printed) == len(golden), f"README's {key} table has {len(printed)} rows, golden {len(golden)}"
    bad = []
    for r, (prow, grow) in enumerate(zip(printed, golden, strict=True)):
        for c, gcell in zip(table.columns, grow, strict=True):
            nums = printed_numbers(prow[c])
            if len(nums) != len(gcell):
                bad.append(f"row {r + 1} column {c + 1}: README prints {prow[c]!r}, golden has {len(gcell)} numbers")
                continue
            for (v, half), g in zip(nums, gcell, strict=True):
                if not (math.isnan(g) and prow[c].count("–")) and abs(v - g) > half * (1 + 1e-9):
                    bad.append(f"row {r + 1} column {c + 1}: README prints {v:g}, measured {g:.6g}")
    assert not bad, f"README's {key} table differs from what the code computes:\n" + "\n".join(bad)


def test_printed_numbers_reads_readme_notation() -> None:
    assert printed_numbers("16.5 · 14.0 · 13.1") == [(16.5, 0.05), (14.0, 0.05), (13.1, 0.05)]
    assert printed_numbers("rudder −5.4…1.8°") == [(-5.4, 0.05), (1.8, 0.05)]
    assert printed_numbers("1,517") == [(1517.0, 0.5)]
    assert printed_numbers("3.4e-14")[0][0] == pytest.approx(3.4e-14)
