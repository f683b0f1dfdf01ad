"""Outputs you can trust: atomic writes, checks before the run, partial names, SIGTERM like SIGINT."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from auvsim import runner
from auvsim.cli import main
from auvsim.errors import OutputError
from auvsim.outputs import (
    Interrupted,
    atomic_file,
    check_output,
    check_output_dir,
    deferred_interrupts,
    figure_format,
    interrupt_signals,
    is_temp_name,
)
from auvsim.runner import partial_path
from auvsim.trajectory import Trajectory

SHORT = ["--set", "simulation.duration=5"]


def test_atomic_writer_keeps_the_old_file_when_the_write_raises(tmp_path: Path) -> None:
    f = tmp_path / "a.npz"
    f.write_bytes(b"old")
    for exc in (RuntimeError, KeyboardInterrupt):
        with pytest.raises(exc), atomic_file(f) as fh:
            fh.write(b"half")
            raise exc
        assert f.read_bytes() == b"old"
        assert os.listdir(tmp_path) == ["a.npz"]  # the temporary file is gone
    with atomic_file(f) as fh:
        fh.write(b"new")
    assert f.read_bytes() == b"new" and os.listdir(tmp_path) == ["a.npz"]


def test_out_under_a_regular_file_is_exit_2_before_anything_runs(tmp_path: Path, capsys, monkeypatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")

    def loop_started(*args, **kwargs):
        raise AssertionError("the closed loop started although the output location is unusable")

    monkeypatch.setattr(runner, "_run", loop_started)
    rc = main(["run", "extruder_cmpc_case2", "--out", str(blocker / "sub"), "--plot", str(tmp_path / "f.png")])
    assert rc == 2
    err = capsys.readouterr().err
    assert str(blocker) in err and "not a directory" in err
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_record_onto_the_scenario_file_is_refused(tmp_path: Path, capsys) -> None:
    scen = tmp_path / "mine.rrd"  # a scenario whose name ends like a recording
    scen.write_text('extends = "extruder_cmpc_case2"\n[simulation]\nduration = 5.0\n')
    before = scen.read_bytes()
    assert main(["run", str(scen), "--record", str(scen)]) == 2
    assert "input of this run" in capsys.readouterr().err and scen.read_bytes() == before


def test_outputs_of_another_kind_are_refused(tmp_path: Path, capsys) -> None:
    toml = tmp_path / "notes.png"
    toml.write_text("a text file")
    assert main(["run", "extruder_cmpc_case2", *SHORT, "--plot", str(toml)]) == 2
    err = capsys.readouterr().err
    assert "expected a PNG image" in err and "text file" in err and toml.read_text() == "a text file"
    with pytest.raises(OutputError, match="Rerun recording"):
        (tmp_path / "x.rrd").write_bytes(b"PK\x03\x04zip")
        check_output(tmp_path / "x.rrd", "rrd")
    with pytest.raises(OutputError, match="unsupported suffix"):
        figure_format(tmp_path / "x.jpg")
    assert main(["run", "extruder_cmpc_case2", *SHORT, "--plot", str(tmp_path / "x.gif")]) == 2
    assert check_output_dir(tmp_path / "a" / "b").is_dir()


def test_plot_suffix_picks_the_format(tmp_path: Path) -> None:
    rc = main(["run", "extruder_cmpc_case2", *SHORT, "--plot", str(tmp_path / "f.pdf")])
    assert rc == 0 and (tmp_path / "f.pdf").read_bytes()[:4] == b"%PDF"
    rc = main(["run", "extruder_cmpc_case2", *SHORT, "--plot", str(tmp_path / "f.svg")])
    head = (tmp_path / "f.svg").read_bytes()[:200]
    assert rc == 0 and (head.startswith(b"<?xml") or head.startswith(b"<svg")) and b"<svg" in head


def test_partial_names_never_replace_a_complete_run(tmp_path: Path, capsys) -> None:
    assert partial_path(tmp_path, {"scenario": "case"}) == tmp_path / "case.partial.npz"
    assert partial_path(tmp_path, None) == tmp_path / "run.partial.npz"
    # a complete earlier run of the same scenario
    good = tmp_path / "tanks_impc_case1.npz"
    assert main(["run", "tanks_impc_case1", "--set", "simulation.duration=5", "--out", str(tmp_path)]) == 0
    before = good.read_bytes()
    rc = main(
        [
            "run",
            "tanks_impc_case1",
            "--out",
            str(tmp_path),
            "--set",
            'simulation.disturbances=[{kind = "input", magnitude = [5.0, 0.0], start = 5.0}]',
        ]
    )
    assert rc == 3 and good.read_bytes() == before
    part = Trajectory.load(tmp_path / "tanks_impc_case1.partial.npz")
    assert part.meta["stopped"] and part.n_samples > 10
    assert not [n for n in os.listdir(tmp_path) if is_temp_name(n)]


def test_a_figure_that_fails_after_the_run_keeps_the_npz(tmp_path: Path, monkeypatch, capsys) -> None:
    import auvsim.plotting

    def boom(*a, **k):
        raise RuntimeError("the figure failed")

    monkeypatch.setattr(auvsim.plotting, "plot_trajectory", boom)
    rc = main(
        [
            "run",
            "extruder_cmpc_case2",
            *SHORT,
            "--out",
            str(tmp_path),
            "--record",
            str(tmp_path / "r.rrd"),
            "--plot",
            str(tmp_path / "f.png"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 4 and "the figure failed" in err and "saved in" in err
    assert Trajectory.load(tmp_path / "extruder_cmpc_case2.npz").n_samples == 51
    assert (tmp_path / "r.rrd").read_bytes()[:3] == b"RRF" and not (tmp_path / "f.png").exists()


def test_sigterm_is_handled_like_sigint() -> None:
    previous = signal.getsignal(signal.SIGTERM)
    with interrupt_signals() as st:
        with pytest.raises(KeyboardInterrupt) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
        assert isinstance(info.value, Interrupted) and str(info.value) == "SIGTERM"
        with deferred_interrupts(raise_pending=False):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # noted, not raised
        assert st.pending == signal.SIGINT
    assert signal.getsignal(signal.SIGTERM) == previous


def test_save_is_atomic_and_never_leaves_a_temp(tmp_path: Path, monkeypatch) -> None:
    f = tmp_path / "t.npz"
    f.write_bytes(b"PK\x03\x04previous")
    tr = Trajectory(
        np.arange(3.0),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((0, 3)),
        np.zeros((1, 3)),
        np.zeros(3, bool),
        np.zeros(3, int),
        np.zeros(3),
        np.zeros(3, int),
        np.ones(3, bool),
        ["x"] * 3,
    )

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(KeyboardInterrupt):
        tr.save(f)
    assert f.read_bytes() == b"PK\x03\x04previous" and os.listdir(tmp_path) == ["t.npz"]
