"""Every shipped scenario damps rounding: its metrics move by ≤ GOAL when x0 or the design model moves by 1e-12.

One scenario of each plant and controller family runs in the default suite, every scenario under ``-m slow``.
With ``--update-golden`` the measurements are written to ``tests/golden/sensitivity/NAME.json``: the golden
metric tests (``test_golden.py``) derive their per-metric tolerances from them.

A scenario that cannot meet :data:`auvsim.sensitivity.GOAL` is listed in :data:`auvsim.sensitivity.SENSITIVE`
with its reason; for it the test holds the measured sensitivity instead (times :data:`MARKED_MARGIN`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from auvsim.api import list_scenarios, load_scenario
from auvsim.sensitivity import GOAL, SENSITIVE, change, flatten, measure

ROOT = Path(__file__).resolve().parents[2]
SENSITIVITY = ROOT / "tests" / "golden" / "sensitivity"

#: one of each plant and controller family, each a few seconds: linear plant + CMPC, nonlinear tanks + IMPC,
#: the MuJoCo REMUS + IMPC (the main job), the linear REMUS + IMPC, the CSTR + Taylor NMPC, the MIMO plant +
#: feedback-linearising NMPC, a user (python) controller, the Kalman observer
FAMILIES = (
    "extruder_cmpc_case1",
    "tanks_impc_case1",
    "remus_impc_dive10",
    "remus_linear_impc_case1",
    "cstr_nmpctaylor_inputlimits",
    "mimo517_nmpcfl_constrained",
    "extruder_python_pid",
    "remus_impc_dive10noisy",
)
#: a marked scenario's sensitivity is measured with one sign pattern of the perturbation; another pattern (or a
#: machine's rounding) moves it by a different amount of the same order: a factor of 10 holds that spread
MARKED_MARGIN = 10.0


def _params() -> list:
    return [n if n in FAMILIES else pytest.param(n, marks=pytest.mark.slow) for n in list_scenarios()]


def _write(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    tmp.replace(path)


def _record(res: dict) -> dict:
    """What the golden tests read: per metric, the larger of its two changes (x0, model)."""
    per: dict[str, float] = {}
    dif: dict[str, float] = {}
    for kind in ("x0", "model"):
        for k, v in res[kind]["changes"].items():
            per[k] = max(per.get(k, 0.0), v)
        for k, v in res[kind]["deltas"].items():
            dif[k] = max(dif.get(k, 0.0), v)
    return {
        "rel": res["rel"],
        "x0": res["x0"]["max"],
        "model": res["model"]["max"],
        "perturbed": [res["x0"]["perturbed"], res["model"]["perturbed"]],
        "metrics": {k: (v if math.isfinite(v) else "inf") for k, v in sorted(per.items())},
        "deltas": {k: (v if math.isfinite(v) else "inf") for k, v in sorted(dif.items())},
    }


@pytest.mark.parametrize("name", _params())
def test_scenario_damps_rounding(name: str, update_golden: bool) -> None:
    res = measure(load_scenario(name).config)
    assert res["x0"]["perturbed"] is not None, "every shipped plant has an initial state to perturb"
    if update_golden:
        _write(SENSITIVITY / f"{name}.json", _record(res))
    peaks = {k: res[k]["max"] for k in ("x0", "model") if res[k]["max"] is not None}
    if name in SENSITIVE:
        recorded = json.loads((SENSITIVITY / f"{name}.json").read_text(encoding="utf-8"))
        for kind, peak in peaks.items():
            assert peak <= MARKED_MARGIN * max(recorded[kind], GOAL), (kind, res[kind]["worst"], peak)
        assert max(recorded[k] for k in peaks) > GOAL, f"{name} meets the goal now: take it off SENSITIVE"
    else:
        for kind, peak in peaks.items():
            assert peak <= GOAL, f"{name}: the {kind} perturbation moves {res[kind]['worst']} by {peak:.2e}"


def test_every_shipped_scenario_has_a_sensitivity_record() -> None:
    have = {p.stem for p in SENSITIVITY.glob("*.json")}
    assert set(list_scenarios()) <= have, sorted(set(list_scenarios()) - have)


def test_change_and_flatten() -> None:
    assert change(1.0, 1.0 + 1e-12) == pytest.approx(1e-12)
    assert change(0.0, 1e-12) == pytest.approx(1e-3)  # below ABS_FLOOR, relative to the floor
    assert change(3, 4) == pytest.approx(1 / 3) and change(None, None) == 0.0 and change(None, 1.0) == math.inf
    assert change("a", "b") == math.inf and change(True, True) == 0.0
    flat = flatten({"outputs": [{"iae": 1.0, "name": "y"}], "qp": {"solves": 3, "median_us": 9.0}})
    assert flat == {"outputs[0].iae": 1.0, "outputs[0].name": "y", "qp.solves": 3}


def test_a_perturbation_is_seen() -> None:
    """The harness is not blind: a relative 1e-3 perturbation of x0 and the model moves the IAE by more than 1e-6."""
    res = measure(load_scenario("extruder_cmpc_case1").config, rel=1e-3)
    assert res["x0"]["max"] > 1e-6 and res["model"]["max"] > 1e-6


def test_cli_prints_and_dumps(capsys: pytest.CaptureFixture[str]) -> None:
    from auvsim.cli import main

    args = ["sensitivity", "extrudersiso_cmpc_qpcase1", "--set", "simulation.duration=20"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "extrudersiso_cmpc_qpcase1" in out and " ok " in out
    assert main([*args, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res[0]["x0"]["perturbed"] == "x0" and res[0]["model"]["perturbed"] == "model"
    assert res[0]["x0"]["max"] <= GOAL
    assert main(["sensitivity", "extruder_cmpc_case1", "--rel", "0.5"]) == 2  # a perturbation that is not small


def test_design_json_reports_the_observer_conditioning(capsys: pytest.CaptureFixture[str]) -> None:
    """``auvsim design --json`` reports the observer gain's norm, its eigenvector condition and the pole residual,
    and the norm is the printed gain's."""
    import numpy as np

    from auvsim.cli import main

    assert main(["design", "remus_impc_dive10", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    L = np.array(d["observer_gain"])
    assert d["observer_gain_norm"] == pytest.approx(np.linalg.norm(L, 2), rel=1e-12)
    assert 1.0 <= d["observer_eigenvector_condition"] < 1e9
    assert d["observer_pole_residual"] < 1e-9
    assert main(["design", "remus_impc_dive10"]) == 0
    assert "eigenvector condition" in capsys.readouterr().out


def test_cli_refuses_names_with_all(capsys: pytest.CaptureFixture[str]) -> None:
    from auvsim.cli import main

    assert main(["sensitivity", "extruder_cmpc_case1", "--all"]) == 2
    assert "not both" in capsys.readouterr().err
