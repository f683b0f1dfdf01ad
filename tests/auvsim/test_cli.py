"""The `auvsim` command line end to end (short runs)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from auvsim.cli import main
from auvsim.scenario import list_scenarios, load_scenario


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_list_names_every_shipped_scenario(capsys):
    assert main(["list", "--json"]) == 0
    rows = _json(capsys)
    assert [r["name"] for r in rows] == list_scenarios()
    assert all(r["description"] and not r["description"].startswith("(invalid") for r in rows)


def test_show_toml_runs_as_a_scenario(tmp_path, capsys):
    assert main(["show", "extruder_cmpc_case6", "--toml", "--set", "controller.p=0.2"]) == 0
    path = tmp_path / "mine.toml"
    path.write_text(capsys.readouterr().out)
    cfg = load_scenario(str(path))
    assert cfg["controller"]["p"] == 0.2 and cfg["constraints"]["u_max"] == [0.079, 0.002]


def test_default_run_is_the_remus_dive(capsys):
    assert main(["run", "--json", "--set", "simulation.duration=5"]) == 0
    out = _json(capsys)
    assert out["scenario"] == "remus_impc_dive10"
    assert out["outputs"][0]["name"].startswith("z")


def test_run_writes_npz_recording_and_figure(tmp_path, capsys):
    rc = main(
        [
            "run",
            "extruder_cmpc_case6",
            "--set",
            "simulation.duration=20",
            "--out",
            str(tmp_path),
            "--record",
            str(tmp_path / "r.rrd"),
            "--plot",
            str(tmp_path / "f.png"),
        ]
    )
    assert rc == 0
    assert "scenario extruder_cmpc_case6" in capsys.readouterr().out
    from auvsim.trajectory import Trajectory

    tr = Trajectory.load(tmp_path / "extruder_cmpc_case6.npz")
    assert tr.n_samples == 201 and np.all(np.isfinite(tr.y))
    assert (tmp_path / "r.rrd").stat().st_size > 1000
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_that_stops_early_exits_3_and_keeps_the_partial_run(tmp_path, capsys):
    # 5 L/s poured into tank 1 from t = 5 s overflows it within seconds: the plant stops the run
    rc = main(
        [
            "run",
            "tanks_impc_case1",
            "--out",
            str(tmp_path),
            "--record",
            str(tmp_path / "p.rrd"),
            "--set",
            'simulation.disturbances=[{kind = "input", magnitude = [5.0, 0.0], start = 5.0}]',
        ]
    )
    err = capsys.readouterr().err
    assert rc == 3
    assert "overflowed" in err and "partial trajectory" in err
    from auvsim.trajectory import Trajectory

    part = Trajectory.load(tmp_path / "tanks_impc_case1.partial.npz")
    assert not (tmp_path / "tanks_impc_case1.npz").exists()  # a partial result never takes the complete name
    assert 250 < part.n_samples < 1000 and part.meta["stopped"]
    assert (tmp_path / "p.rrd").stat().st_size > 1000  # the recording of what was computed


def test_sweep_json_from_the_scenario_table(capsys):
    rc = main(["sweep", "extruder_cmpc_case1", "--json", "--set", "simulation.duration=30"])
    assert rc == 0
    out = _json(capsys)
    assert [r["label"] for r in out["runs"]] == ["p=1/20", "p=1/15", "p=1/10"]
    iae = [r["outputs"][0]["iae"] for r in out["runs"]]
    assert iae[0] > iae[2]  # larger p is faster on y1


def test_bad_input_exit_2_with_a_message(capsys):
    for argv, msg in (
        (["run", "no_such_scenario"], "unknown scenario"),
        (["run", "extruder_cmpc_case1", "--set", "controller.p"], "KEY=VALUE"),
        (["sweep", "extruder_cmpc_case1", "--vary", "controller.nope=1,2"], "nope"),
        (["run", "extruder_cmpc_case1", "--record", "/proc/x.rrd"], "cannot write"),
    ):
        assert main(argv) == 2, argv
        assert msg in capsys.readouterr().err, argv


@pytest.mark.parametrize("what", ["design"])
def test_bench_prints_a_table(what, capsys):
    assert main(["bench", what, "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "copolymer" in out and "speedup" in out


def test_validate_one_manoeuvre_json(capsys):
    assert main(["validate", "remus", "--manoeuvre", "straight", "--json"]) == 0
    out = _json(capsys)
    m = out["manoeuvres"][0]
    assert m["name"] == "straight" and m["position_error_m"] < 0.01 * m["distance_m"]
    assert set(m["final_mujoco"]) == set("x y z phi theta psi u v w p q r".split())


def test_json_stdout_survives_compiled_code_printing_to_fd_1(tmp_path) -> None:
    """A C solver printing to the process's stdout (OSQP's "Polishing not needed …") during a --json run goes
    to stderr; stdout stays one JSON document."""
    import subprocess
    import sys

    code = (
        "import ctypes, sys\n"
        "import auvsim.cli as cli\n"
        "orig = cli.cmd_run\n"
        "def noisy(args):\n"
        "    libc = ctypes.CDLL(None)\n"
        "    libc.puts(b'C noise on fd 1')\n"
        "    libc.fflush(None)\n"
        "    return orig(args)\n"
        "cli.cmd_run = noisy\n"
        "sys.exit(cli.main(['run', 'extruder_cmpc_case2', '--set', 'simulation.duration=5', '--json']))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["scenario"] == "extruder_cmpc_case2"
    assert "C noise on fd 1" in out.stderr


def test_interrupt_inside_a_compiled_import_is_exit_130_not_a_traceback(monkeypatch, capsys) -> None:
    """Ctrl-C while scipy's HiGHS module initialises arrives as ImportError('initialization failed') caused by
    the KeyboardInterrupt (seen by the kill test): exit 130 with 'interrupted', like any interruption before
    the loop; an ImportError of its own is still an error."""
    import auvsim.cli as cli

    def interrupted_import(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(cli, "cmd_list", interrupted_import)
    assert cli.main(["list"]) == 130
    assert "interrupted" in capsys.readouterr().err

    def broken_import(args):
        raise ImportError("no module named nothing")

    monkeypatch.setattr(cli, "cmd_list", broken_import)
    with pytest.raises(ImportError, match="nothing"):
        cli.main(["list"])
