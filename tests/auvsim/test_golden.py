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
from auvsim.sensitivity import ABS_FLOOR, GOAL, SENSITIVE, flatten
from auvsim.sensitivity import TIMING_KEYS as SENSITIVITY_TIMING_KEYS
from auvsim.sweep import grid, scenario_sweep

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden"
SENSITIVITY = GOLDEN / "sensitivity"
README = ROOT / "README.md"

#: The README tables' tolerance (their runs are sweeps of the shipped scenarios and the validation manoeuvres,
#: all measured to move by < 1e-10 relative when x0 or the design model moves by 1e-12 and across BLAS kernels);
#: README prints 3-4 digits, so 1e-6 is still far below any change worth a README line.
RTOL = 1e-6
#: Absolute floor for quantities that are zero up to rounding (limit violations of 1e-16, final errors of 1e-12);
#: the same floor as auvsim.sensitivity.ABS_FLOOR.
ATOL = ABS_FLOOR
#: A scenario metric's tolerance is derived from its measured sensitivity (``tests/golden/sensitivity/NAME.json``,
#: written by ``test_sensitivity.py --update-golden``): SAFETY × the larger of its absolute changes when x0 or the
#: design model is perturbed by a relative 1e-12, and never below RTOL_FLOOR relative. Why that is enough, measured:
#: another BLAS kernel moves the observer gains by <= 4e-10 relative (the Fossen dive; <= 5e-11 elsewhere), less
#: than the 1e-12 design perturbation does (it moves a gain by up to its eigenvector condition times 1e-12);
#: SAFETY covers a perturbation in another direction than the one sign pattern measured.
SAFETY = 100.0
#: the goal of a well-posed scenario (auvsim.sensitivity.GOAL): a metric that moves by less is held to this
RTOL_FLOOR = GOAL
#: Wall-clock figures in the JSON: they differ from run to run and are not results.
TIMING_KEYS = SENSITIVITY_TIMING_KEYS
#: Scenarios whose run takes more than ~4 s here (the copolymer, the ball and beam at 10 ms,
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


def _compare(
    golden: Any,
    now: Any,
    where: str,
    bad: list[str],
    rtol: Callable[[str], float | None],
    path: str = "",
    atol: float = ATOL,
) -> None:
    """Collect every difference between two JSON-like values (floats to ``rtol(path)``/ATOL, the rest exactly).

    ``path`` is the leaf's dotted path below the file's root (``outputs[0].iae``), as auvsim.sensitivity names it.
    """
    if isinstance(golden, dict) and isinstance(now, dict):
        if set(golden) != set(now):
            bad.append(f"{where}: keys differ: {sorted(set(golden) ^ set(now))}")
            return
        for k in golden:
            if k not in TIMING_KEYS:
                sub = f"{path}.{k}" if path else str(k)
                _compare(golden[k], now[k], f"{where}.{k}", bad, rtol, sub, atol)
    elif isinstance(golden, list) and isinstance(now, list):
        if len(golden) != len(now):
            bad.append(f"{where}: {len(golden)} entries golden, {len(now)} now")
            return
        for i, (g, n) in enumerate(zip(golden, now, strict=True)):
            _compare(g, n, f"{where}[{i}]", bad, rtol, f"{path}[{i}]", atol)
    elif (tol := rtol(path)) is None:
        return  # measured discontinuous (see derived_rtol): not a golden number
    elif isinstance(golden, bool) or isinstance(now, bool) or not isinstance(golden, int | float):
        if golden != now:
            bad.append(f"{where}: golden {golden!r}, now {now!r}")
    elif not isinstance(now, int | float) or not math.isclose(golden, now, rel_tol=tol, abs_tol=atol):
        bad.append(f"{where}: golden {golden!r}, now {now!r} (rtol {tol:.1e})")


def derived_rtol(name: str) -> Callable[[str], float | None]:
    """The per-metric relative tolerance of scenario ``name``, from its measured sensitivity (see SAFETY).

    The record holds each metric's largest absolute change |Δ| under the two perturbations; the tolerance is
    SAFETY·|Δ| relative to the golden value's size (returned as a relative tolerance of the value), never below
    RTOL_FLOOR. A metric whose measured change is infinite (a rise time that exists in one run and not in the
    other) is not a continuous function of the run: None, and it is not compared. Only a scenario listed with its
    reason in auvsim.sensitivity.SENSITIVE may have one (measured: the interior point method's knife edge,
    ``extruder_cmpc_qpcase4``).
    """
    record = SENSITIVITY / f"{name}.json"
    assert record.exists(), f"{record.relative_to(ROOT)} missing: measure it (test_sensitivity.py --update-golden)"
    deltas = json.loads(record.read_text(encoding="utf-8"))["deltas"]
    golden_path = GOLDEN / "scenarios" / f"{name}.json"
    golden = flatten(json.loads(golden_path.read_text(encoding="utf-8"))) if golden_path.exists() else {}

    def rtol(path: str) -> float | None:
        d = deltas.get(path, 0.0)
        if d == "inf":
            assert name in SENSITIVE, f"{name}: {path} is discontinuous in the run (measured) but {name} is not marked"
            return None
        size = abs(golden.get(path, 0.0)) if isinstance(golden.get(path), int | float) else 0.0
        return max(RTOL_FLOOR, SAFETY * float(d) / max(size, ATOL))

    return rtol


def _check_or_update(
    path: Path, now: Any, update: bool, rtol: Callable[[str], float | None] = lambda _: RTOL, atol: float = ATOL
) -> None:
    if update:
        _write(path, now)
        return
    assert path.exists(), f"{path.relative_to(ROOT)} missing: regenerate with --update-golden (README)"
    bad: list[str] = []
    _compare(json.loads(path.read_text(encoding="utf-8")), now, path.stem, bad, rtol, "", atol)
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
    _check_or_update(GOLDEN / "scenarios" / f"{name}.json", now, update_golden, derived_rtol(name))


def test_a_one_percent_weight_change_is_caught(capsys: pytest.CaptureFixture[str]) -> None:
    """The derived tolerances still see a real change of behaviour: the main job with its input weight R
    raised by 1 % differs from its golden file, in the tracking metrics too."""
    name = "remus_impc_dive10"
    cfg = load_scenario(name).config
    R = [1.01 * float(v) for v in np.atleast_1d(cfg["controller"]["R"])]
    assert main(["run", name, "--json", "--set", f"controller.R={R}"]) == 0
    now = json.loads(capsys.readouterr().out)
    bad: list[str] = []
    golden = json.loads((GOLDEN / "scenarios" / f"{name}.json").read_text(encoding="utf-8"))
    _compare(golden, now, name, bad, derived_rtol(name))
    assert any(".iae:" in b for b in bad), bad
    assert len(bad) >= 5, bad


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
#: (rtol, atol) of the tables that are not RTOL/ATOL. The validation tables are differences between the MuJoCo run
#: and the reference ODE, which DOP853 integrates adaptively (rtol 1e-9): its accepted steps are a discontinuous
#: function of rounding, so another BLAS kernel moves the differences by up to 2.9e-5 relative (measured, Prescott
#: against Haswell: Fossen's turn; 8e-6 on Prestero's) and a zero difference (the straight run's attitude) by 1.2e-6
#: (° or %). 10× that; README prints them to 2-3 digits.
TABLE_TOL: dict[str, tuple[float, float]] = {"remus_validation": (3e-4, 1e-5), "fossen_validation": (3e-4, 1e-5)}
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
    rtol, atol = TABLE_TOL.get(key, (RTOL, ATOL))
    _check_or_update(GOLDEN / "tables" / f"{key}.json", rows, update_golden, lambda _: rtol, atol)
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
