"""Thesis-style figures and parameter sweeps (``auvsim sweep``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import auvsim.sweep as sweep_mod
from auvsim.build import run_config
from auvsim.errors import AuvsimError, RecordingError, ScenarioError, SimulationError
from auvsim.plotting import plot_sweep, plot_trajectory
from auvsim.scenario import load_scenario
from auvsim.sweep import grid, labels, parse_vary, run_sweep, scenario_sweep

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCENARIO = "extruder_cmpc_case1"
SHORT = ["simulation.duration=8"]
VARY = ["controller.p=1/20,1/15,1/10"]


def assert_png(path: Path, min_bytes: int = 10_000) -> None:
    data = Path(path).read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > min_bytes


def _no_run(*args, **kwargs):
    raise AssertionError("a run started although the input was bad")


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory) -> tuple[list[dict], Path]:
    rec_dir = tmp_path_factory.mktemp("records") / "new" / "dir"
    return run_sweep(SCENARIO, VARY, workers=1, record_dir=rec_dir, base=SHORT), rec_dir


# ----------------------------------------------------------------------------- figures
def test_plot_trajectory_writes_a_png(tmp_path: Path) -> None:
    cfg = load_scenario(SCENARIO, [*SHORT, "constraints.udot_max=[0.05, 0.05]", "constraints.u_min=[-1, -1]"])
    traj = run_config(cfg)
    path = tmp_path / "figs" / "run.png"
    fig = plot_trajectory(traj, path)
    assert_png(path)
    # units on every y axis, channel names in the legends, the limits once, time in seconds
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_ylabel() for ax in axes[:2]] == ["SME [–]", "torque [–]"]
    assert all(ax.get_ylabel().endswith("]") for ax in axes)
    assert any(ax.get_ylabel() == "d/dt screw speed [1/s]" for ax in axes)
    for ax in axes:
        labels = ax.get_legend_handles_labels()[1]
        assert "y" not in labels and "u" not in labels
        assert labels.count("limits") <= 1
    assert "SME" in axes[0].get_legend_handles_labels()[1]
    assert fig.get_suptitle() == SCENARIO
    # no path: the Figure only, no file (what Trajectory.plot() builds on); tmax zooms on the transient
    zoom = plot_trajectory(traj, None, tmax=3.0, title="zoomed")
    assert isinstance(zoom, Figure) and zoom.get_suptitle() == "zoomed"
    assert zoom.axes[0].get_xlim() == (0.0, 3.0)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["figs", "run.png"]


@pytest.mark.parametrize(("suffix", "magic"), [(".pdf", b"%PDF-"), (".svg", b"<svg")])
def test_plot_writes_vector_formats_by_suffix(suffix, magic, serial_rows, tmp_path: Path) -> None:
    rows, _ = serial_rows
    traj = rows[0]["trajectory"]
    path = tmp_path / f"run{suffix}"
    plot_trajectory(traj, path)
    data = path.read_bytes()
    assert magic in data[:400] and PNG_SIGNATURE not in data[:16]
    sweep = plot_sweep([r["trajectory"] for r in rows], [r["label"] for r in rows], tmp_path / f"sweep{suffix}")
    assert magic in sweep.read_bytes()[:400]


def test_plot_refuses_an_unknown_suffix_and_bad_options(serial_rows, tmp_path: Path) -> None:
    traj = serial_rows[0][0]["trajectory"]
    with pytest.raises(AuvsimError, match=r"\.jpg"):
        plot_trajectory(traj, tmp_path / "run.jpg")
    with pytest.raises(AuvsimError, match="tmax"):
        plot_trajectory(traj, None, tmax=-1)
    with pytest.raises(AuvsimError, match="dpi"):
        plot_trajectory(traj, tmp_path / "run.png", dpi=0)
    assert list(tmp_path.iterdir()) == []


def test_dpi_sets_the_png_resolution(serial_rows, tmp_path: Path) -> None:
    traj = serial_rows[0][0]["trajectory"]
    lo, hi = tmp_path / "lo.png", tmp_path / "hi.png"
    plot_trajectory(traj, lo, dpi=50)
    plot_trajectory(traj, hi, dpi=150)
    width = [int.from_bytes(p.read_bytes()[16:20], "big") for p in (lo, hi)]
    assert width[1] == pytest.approx(3 * width[0], rel=0.02)


def test_plot_sweep_writes_a_png(serial_rows, tmp_path: Path) -> None:
    rows, _ = serial_rows
    path = plot_sweep(
        [r["trajectory"] for r in rows],
        [r["label"] for r in rows],
        tmp_path / "sweep.png",
        title="case 1: effect of p",
    )
    assert_png(path)


def test_plot_errors(serial_rows, tmp_path: Path) -> None:
    rows, _ = serial_rows
    traj = rows[0]["trajectory"]
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RecordingError, match="file"):
        plot_trajectory(traj, blocker / "run.png")
    with pytest.raises(RecordingError):
        plot_sweep([traj], ["a"], blocker / "sweep.png")
    with pytest.raises(AuvsimError, match="2 labels"):
        plot_sweep([traj], ["a", "b"], tmp_path / "x.png")
    with pytest.raises(AuvsimError, match="no trajectories"):
        plot_sweep([], [], tmp_path / "x.png")


# ----------------------------------------------------------------------------- parsing
def test_parse_vary_grid_and_labels() -> None:
    vary = parse_vary(["controller.p=1/20,1/15", "controller.N=3,5", "constraints.u_max=[1, 2],[3, 4]"])
    assert vary == {
        "controller.p": ["1/20", "1/15"],
        "controller.N": [3, 5],
        "constraints.u_max": [[1, 2], [3, 4]],
    }
    points = grid(vary)
    assert len(points) == 8
    assert points[0] == ["controller.p=1/20", "controller.N=3", "constraints.u_max=[1, 2]"]
    assert points[-1] == ["controller.p=1/15", "controller.N=5", "constraints.u_max=[3, 4]"]
    assert labels(vary)[1] == "p=1/20, N=3, u_max=[3, 4]"
    # every grid point loads back to the intended values
    cfg = load_scenario(SCENARIO, points[-1])
    assert cfg["controller"]["p"] == pytest.approx(1 / 15)
    assert cfg["controller"]["N"] == 5
    assert cfg["constraints"]["u_max"] == [3.0, 4.0]


def test_scenario_sweep_table() -> None:
    assert scenario_sweep(SCENARIO) == {"controller.p": ["1/20", "1/15", "1/10"]}


@pytest.mark.parametrize(
    ("items", "match"),
    [
        (["controller.pp=1,2"], "unknown key 'pp'"),
        (["control.p=1,2"], "unknown section 'control'"),
        (["p=1,2"], "unknown key 'p'"),
        (["controller.p=1/20,fast"], r"\[controller.p\] expected a number"),
        (["simulation.seed=1,2.5"], r"\[simulation.seed\] expected an integer"),
        (["qp.method=daqp,3"], r"\[qp.method\] expected a string"),
        (["controller.p"], "KEY=V1,V2"),
        (["controller.p=1,,2"], "empty value"),
        (["controller.p=1", "controller.p=2"], "given twice"),
    ],
)
def test_bad_vary_is_a_clear_error_before_any_run(items, match, monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setattr(sweep_mod, "_run_point", _no_run)
    with pytest.raises(ScenarioError, match=match):
        parse_vary(items)
    with pytest.raises(ScenarioError, match=match):
        run_sweep(SCENARIO, items, record_dir=tmp_path)


def test_bad_grid_point_and_record_dir_fail_before_any_run(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setattr(sweep_mod, "_run_point", _no_run)
    # a bad value anywhere in the grid is reported, naming the key, before the first run
    with pytest.raises(ScenarioError, match=r"simulation\.dt"):
        run_sweep(SCENARIO, ["simulation.dt=0.1,-0.1"])
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RecordingError, match="file"):
        run_sweep(SCENARIO, VARY, record_dir=blocker)
    with pytest.raises(AuvsimError, match="workers"):
        run_sweep(SCENARIO, VARY, workers=0)


# ----------------------------------------------------------------------------- running
def test_serial_sweep_rows_and_recordings(serial_rows) -> None:
    rows, rec_dir = serial_rows
    assert [r["label"] for r in rows] == ["p=1/20", "p=1/15", "p=1/10"]
    assert [r["overrides"] for r in rows] == [
        ["controller.p=1/20"],
        ["controller.p=1/15"],
        ["controller.p=1/10"],
    ]
    for r in rows:
        assert r["error"] is None
        assert r["trajectory"].n_samples == 81
        assert r["metrics"] == r["trajectory"].metrics()
        assert Path(r["recording"]).parent == rec_dir and Path(r["recording"]).stat().st_size > 0
    assert sorted(p.name for p in rec_dir.glob("*.rrd")) == [
        "00_p=1_20.rrd",
        "01_p=1_15.rrd",
        "02_p=1_10.rrd",
    ]
    # a larger p gives a faster response of SME at this horizon (thesis Fig. 2.4)
    iae = [r["metrics"]["outputs"][0]["iae"] for r in rows]
    assert iae[0] > iae[1] > iae[2]


def _deterministic(metrics: dict) -> dict:
    """Metrics without wall-clock timings (QP solve times differ from run to run)."""
    out = {k: v for k, v in metrics.items() if k != "qp"}
    out["qp"] = {k: v for k, v in metrics["qp"].items() if k not in ("median_us", "p99_us")}
    return out


def test_parallel_sweep_equals_serial(serial_rows) -> None:
    rows, _ = serial_rows
    par = run_sweep(SCENARIO, VARY, workers=2, base=SHORT)
    assert [r["label"] for r in par] == [r["label"] for r in rows]
    for a, b in zip(rows, par, strict=True):
        assert _deterministic(a["metrics"]) == _deterministic(b["metrics"])
        for name in ("t", "y", "r", "u", "udot", "xhat", "x", "qp_iterations", "qp_active"):
            np.testing.assert_array_equal(getattr(a["trajectory"], name), getattr(b["trajectory"], name))
        assert b["recording"] is None


def test_a_failing_point_gives_an_error_row_and_the_others_run() -> None:
    # a point that passes the schema but cannot be built (three N for two inputs; an unknown plant name is
    # now rejected before any run, test_bad_vary_is_a_clear_error_before_any_run)
    rows = run_sweep(SCENARIO, ["controller.N=[3, 3, 3],3"], base=SHORT)
    assert [r["label"] for r in rows] == ["N=[3, 3, 3]", "N=3"]
    assert rows[0]["trajectory"] is None and rows[0]["metrics"] is None
    assert "one value per input" in rows[0]["error"]
    assert rows[1]["error"] is None and rows[1]["trajectory"].n_samples == 81
    assert [r["status"] for r in rows] == ["error", "ok"]
    assert rows[0]["stop_reason"] is None and rows[0]["samples"] == 0 and rows[0]["partial_metrics"] is None
    assert rows[1]["stop_reason"] is None and rows[1]["stopped_at"] is None and rows[1]["samples"] == 81


def test_ctrl_c_stops_the_whole_sweep(monkeypatch) -> None:
    import auvsim.build

    calls = []

    def interrupted(scenario, **kw):  # a sweep point hands the build its typed scenario
        calls.append(scenario.controller.p)
        raise SimulationError("interrupted at t = 0 s", quantity="interrupt")

    monkeypatch.setattr(auvsim.build, "run_config", interrupted)
    with pytest.raises(KeyboardInterrupt):  # the single path (the batch path: tests/auvsim/test_batch_cli.py)
        run_sweep(SCENARIO, VARY, base=SHORT, batch="off")
    assert len(calls) == 1


def test_figure_title_is_the_name_and_the_first_sentence_of_the_description() -> None:
    from auvsim.plotting import TITLE_CHARS, figure_title

    assert figure_title("s", "First part, thesis ch. 4 and 6. Second sentence.") == "s: First part, thesis ch. 4 and 6."
    long = figure_title("remus_impc_dive10", load_scenario("remus_impc_dive10")["description"])
    assert long.startswith("remus_impc_dive10: REMUS 100 mission") and len(long) <= TITLE_CHARS + 2
    assert figure_title("s", "", "diverged") == "s (stopped: diverged)"
