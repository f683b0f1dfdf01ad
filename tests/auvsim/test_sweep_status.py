"""Sweep rows carry a status: a run that stopped early is marked "stopped" with its reason, its partial
metrics are not offered as comparable numbers (table, JSON, figure), and the sweep exits 3."""

from __future__ import annotations

import json

import pytest

import auvsim.plotting as plotting
from auvsim.cli import main
from auvsim.sweep import STATUSES, run_sweep

# tanks_impc_case1 for 40 s; the second point pours 5 L/s into tank 1 from t = 5 s: it overflows at 6.62 s
SCENARIO = "tanks_impc_case1"
BASE = ["simulation.duration=40"]
VARY = (
    'simulation.disturbances=[{kind = "input", magnitude = [0.0, 0.0], start = 5.0}],'
    '[{kind = "input", magnitude = [5.0, 0.0], start = 5.0}]'
)
STOP_T = 6.62
SET = [a for b in BASE for a in ("--set", b)]


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    return run_sweep(SCENARIO, [VARY], base=BASE)


def test_rows_carry_status_and_a_stopped_run_has_no_comparable_metrics(rows) -> None:
    ok, stopped = rows
    assert STATUSES == ("ok", "stopped", "error")
    assert ok["status"] == "ok" and ok["stop_reason"] is None and ok["error"] is None
    assert ok["metrics"]["outputs"][0]["iae"] > 0 and ok["partial_metrics"] is None
    assert ok["stopped_at"] is None and ok["samples"] == ok["trajectory"].n_samples == 2001
    assert stopped["status"] == "stopped"
    assert "overflowed" in stopped["stop_reason"] and stopped["error"] == stopped["stop_reason"]
    assert stopped["metrics"] is None  # a careless script cannot compare it
    assert stopped["stopped_at"] == pytest.approx(STOP_T, abs=0.02)
    assert 300 < stopped["samples"] == stopped["trajectory"].n_samples < 400
    # the partial IAE looks better than the finished run's: that is why it is kept apart
    part = stopped["partial_metrics"]["outputs"][0]["iae"]
    assert part < ok["metrics"]["outputs"][0]["iae"]
    for r in rows:  # the old keys are all still there
        assert {"overrides", "label", "metrics", "trajectory", "error", "recording"} <= set(r)


def test_sweep_table_marks_the_stopped_run_and_exits_3(capsys) -> None:
    rc = main(["sweep", SCENARIO, "--vary", VARY, *SET])
    out, err = capsys.readouterr()
    assert rc == 3
    lines = out.splitlines()
    assert "IAE y1" in lines[0]
    stopped = [ln for ln in lines if "stopped at t = 6.6" in ln]
    assert len(stopped) == 1 and "overflowed" in stopped[0]
    ok = lines[2]
    assert "stopped" not in ok and len(ok.split()) >= 5  # label plus four numbers
    assert "1 of 2 runs did not finish" in err


def test_sweep_json_marks_the_stopped_run_and_exits_3(capsys) -> None:
    rc = main(["sweep", SCENARIO, "--vary", VARY, "--json", *SET])
    assert rc == 3
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["status"] for r in runs] == ["ok", "stopped"]
    ok, stopped = runs
    assert ok["stop_reason"] is None and ok["outputs"][0]["iae"] > 0 and "partial_metrics" not in ok
    assert "outputs" not in stopped and "constraints" not in stopped  # no comparable numbers
    assert "overflowed" in stopped["stop_reason"]
    assert stopped["stopped_at"] == pytest.approx(STOP_T, abs=0.02) and stopped["samples"] > 300
    assert stopped["partial_metrics"]["outputs"][0]["iae"] > 0


def test_sweep_figure_draws_the_stopped_run_dashed_and_labelled(rows, monkeypatch, tmp_path) -> None:
    seen = {}

    def capture(fig, path, dpi=None):
        seen["fig"] = fig
        return path

    monkeypatch.setattr(plotting, "_save", capture)
    plotting.plot_sweep(
        [r["trajectory"] for r in rows],
        [r["label"] for r in rows],
        tmp_path / "s.png",
        stopped=[r["stopped_at"] for r in rows],
    )
    ax = seen["fig"].axes[0]
    styles = {ln.get_label(): ln.get_linestyle() for ln in ax.get_lines()}
    stop_label = f"{rows[1]['label']} (stopped at t = {rows[1]['stopped_at']:.4g} s)"
    assert styles[rows[0]["label"]] == "-" and styles[stop_label] == "--"
    with pytest.raises(plotting.AuvsimError, match="stopped"):
        plotting.plot_sweep([rows[0]["trajectory"]], ["a"], tmp_path / "x.png", stopped=[None, 1.0])


def test_sweep_plot_written_with_a_stopped_run(tmp_path, capsys) -> None:
    png = tmp_path / "sweep.png"
    rc = main(["sweep", SCENARIO, "--vary", VARY, "--plot", str(png), *SET])
    capsys.readouterr()
    assert rc == 3 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
