"""Bad input never reaches the run: exit 2 with the file, the key, what was expected and what came.

One test per defect class the "runs you can trust" review found; each runs the CLI in-process.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import tomli_w
from bad_input import exit2 as _exit2
from bad_input import scenario_file as _file

from auvsim.cli import main
from auvsim.scenario import SCENARIO_DIR, _read, load_scenario

SHORT_RUN = "extrudersiso_cmpc_qpcase1"


@pytest.mark.parametrize(
    ("doc", "key", "expected"),
    [
        ({"simulation.seed": -1}, "[simulation.seed]", "integer ≥ 0"),
        ({"simulation.duration": 1e9}, "[simulation]", "at most 2,000,000"),
        ({"simulation.dt": 1e-9}, "[simulation]", "at most 2,000,000"),
        ({"simulation.noise_std": float("nan")}, "[simulation.noise_std]", "NaN"),
        ({"simulation.noise_std": -0.1}, "[simulation.noise_std]", "≥ 0"),
        ({"simulation.r": [float("nan"), 1.0]}, "[simulation.r]", "NaN"),
        (
            {"simulation.disturbances": [{"kind": "input", "magnitude": float("inf"), "start": 1.0}]},
            "[simulation.disturbances[0].magnitude]",
            "finite",
        ),
        (
            {"simulation.disturbances": [{"kind": "input", "magnitude": float("nan"), "start": 1.0}]},
            "[simulation.disturbances[0].magnitude]",
            "NaN",
        ),
        ({"controller.N": 2.5}, "[controller.N]", "expected an integer"),
        ({"controller.N": "100 deg"}, "[controller.N]", "expected an integer"),
        ({"simulation.duration": "30 deg"}, "[simulation.duration]", "takes no unit"),
        ({"qp.options": {"bogus": 1}}, "[qp.options.bogus]", "unknown option 'bogus'"),
        ({"qp.method": "nope"}, "[qp.method]", "expected one of"),
        ({"controller.Tp": True}, "[controller.Tp]", "boolean"),
        ({"simulation.setpoint": [{"t": 0.0, "r": [1.0, 1.0]}]}, "[simulation]", "not both"),
        ({"controller.R": 0.0}, "[controller.R]", "> 0"),
        ({"constraints.u_min": [0.1, 0.1], "constraints.u_max": [0.0, 0.2]}, "[constraints]", "above"),
    ],
)
def test_bad_values_are_exit_2_before_the_run(doc, key, expected, tmp_path, capsys) -> None:
    path = _file(tmp_path, "extruder_cmpc_case6", doc)
    for cmd in ("run", "show", "design"):
        _exit2([cmd, str(path)], capsys, str(path), key, expected)


def test_angle_units_only_where_the_channel_is_an_angle(tmp_path, capsys) -> None:
    # extruder inputs have no angle: "15 deg" is refused when the plant is known (design and run)
    path = _file(tmp_path, "extruder_cmpc_case6", {"constraints.u_max": ["15 deg", 0.002]})
    _exit2(["design", str(path)], capsys, str(path), "[constraints.u_max[0]]", "not given")
    # a heading set-point written as a rate
    path = _file(tmp_path, "remus_impc_heading", {"simulation.setpoint": [{"t": 0.0, "r": [0.0, 0.0, "20 deg/s"]}]})
    _exit2(["design", str(path)], capsys, "[simulation.setpoint[0].r[2]]", "[rad/s]")
    # the fin-rate limit is a rate: "20 deg" (an angle) is refused by the schema itself
    path = _file(tmp_path, "remus_impc_dive10", {"constraints.udot_max": ["20 deg", "20 deg"]})
    _exit2(["show", str(path)], capsys, "[constraints.udot_max]", "deg/s")


def test_remus_limits_outside_the_fin_travel_and_depth_above_the_surface(tmp_path, capsys) -> None:
    path = _file(tmp_path, "remus_impc_dive10", {"constraints.u_max": ["20 deg", "15 deg"]})
    _exit2(["run", str(path)], capsys, str(path), "[constraints.u_max[0]]", "outside the actuator's range")
    path = _file(tmp_path, "remus_impc_dive10", {"simulation.setpoint": [{"t": 0.0, "r": [-10.0, 0.0, 0.0]}]})
    _exit2(["run", str(path)], capsys, str(path), "[simulation.setpoint]", "must lie in [0, inf]")


def test_file_level_problems(tmp_path, capsys) -> None:
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('description = "caf\xe9"\n'.encode("latin-1"))
    _exit2(["show", str(bad)], capsys, str(bad), "not a UTF-8")
    long = tmp_path / ("x" * 300 + ".toml")
    _exit2(["run", str(long)], capsys, "cannot use the path")
    _exit2(["run", str(tmp_path)], capsys, "directory")
    # output paths the file system refuses: exit 2 before the run, no traceback
    too_long = tmp_path / ("y" * 300)
    _exit2(["run", SHORT_RUN, "--out", str(too_long)], capsys, "File name too long")
    _exit2(["run", SHORT_RUN, "--record", f"{too_long}.rrd"], capsys, "File name too long")
    _exit2(["run", SHORT_RUN, "--plot", f"{too_long}.png"], capsys, "File name too long")
    _exit2(
        ["sweep", SHORT_RUN, "--vary", "simulation.seed=1,2", "--record-dir", str(too_long)],
        capsys,
        "File name too long",
    )


def test_extends_is_resolved_beside_the_file_and_a_missing_parent_is_named(tmp_path, capsys, monkeypatch) -> None:
    sub = tmp_path / "mine"
    sub.mkdir()
    (sub / "base.toml").write_text(tomli_w.dumps(_read(SCENARIO_DIR / "extrudersiso_cmpc_qpcase1.toml")))
    (sub / "child.toml").write_text('extends = "base"\n[controller]\np = 0.2\n')
    (sub / "other.toml").write_text('extends = "../mine/base.toml"\n[controller]\np = 0.3\n')
    monkeypatch.chdir(tmp_path)  # a working directory that holds no base.toml
    assert load_scenario(str(sub / "child.toml"))["controller"]["p"] == 0.2
    assert load_scenario(str(sub / "other.toml"))["controller"]["p"] == 0.3
    (sub / "orphan.toml").write_text('extends = "no_such_parent"\n')
    _exit2(["show", str(sub / "orphan.toml")], capsys, str(sub / "orphan.toml"), "[extends]", "no_such_parent")


def test_a_child_of_another_design_does_not_inherit_keys_it_does_not_read() -> None:
    cfg = load_scenario("tanks_cmpc_baseline")  # extends the IMPC case 1 with type = "cmpc"
    assert cfg["controller"]["type"] == "cmpc" and "open_loop_interval" not in cfg["controller"]


def test_overrides_that_conflict_or_that_nothing_reads(capsys) -> None:
    _exit2(
        ["run", "remus_impc_dive10", "--set", "simulation.r=[5, 0, 0]"],
        capsys,
        "remus_impc_dive10.toml",
        "simulation.r / simulation.setpoint",
        "conflicts",
    )
    _exit2(
        ["run", "extruder_cmpc_case6", "--set", "extends=extruder_cmpc_case2"],
        capsys,
        "[extends]",
        "cannot be overridden",
    )
    _exit2(
        ["run", "extruder_cmpc_case6", "--set", "controller.open_loop_interval=1"],
        capsys,
        "[controller.open_loop_interval]",
        "unknown key",
    )
    _exit2(
        ["run", "mimo515_nmpcfl_constrained", "--set", "constraints.udot_max=[1, 1]"],
        capsys,
        "[constraints.udot_max]",
        "not used by controller type 'nmpcfl'",
    )
    _exit2(["run", "mimo515_nmpcfl_constrained", "--set", "qp.shortcut=false"], capsys, "[qp.shortcut]")


def test_show_into_a_closed_pipe_is_quiet() -> None:
    env = dict(os.environ, MUJOCO_GL="disable")
    p = subprocess.run(
        f"{sys.executable} -m auvsim.cli show remus_impc_dive10 --toml | head -c 10",
        shell=True,
        capture_output=True,
        env=env,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr


def test_the_resolved_scenario_round_trips_through_toml(capsys) -> None:
    for name in ("remus_impc_dive10", "mimo515_nmpcfl_constrained", "cstr_nmpctaylor_outputlimits"):
        assert main(["show", name, "--toml"]) == 0
        text = capsys.readouterr().out
        import tomllib

        from auvsim.scenario import validate

        again = validate(tomllib.loads(text))
        cfg = load_scenario(name)
        assert again == {k: v for k, v in cfg.items() if k not in ("name", "source")}


def test_a_numerical_failure_inside_the_loop_stops_the_run_with_its_partial(tmp_path, capsys) -> None:
    """An extreme tuning that overflows inside the controller (found by the fuzz test: p = 1e300 on the
    r-algorithm NMPC) is a stopped run (exit 3, partial saved), never a traceback."""
    assert (
        main(
            [
                "run",
                "mimo515_nmpcfl_constrainedshor",
                "--set",
                "controller.p=1e300",
                "--out",
                str(tmp_path),
                "--set",
                "simulation.duration=0.05",
            ]
        )
        == 3
    )
    err = capsys.readouterr().err
    # where the overflow surfaces depends on the numpy/scipy versions: as an exception inside the controller (the
    # runner's "numerical failure") or as an inf in the input it returns (numpy 2.4, scipy 1.17: the runner's
    # non-finite-input guard); either is a stopped run with its reason
    assert "Traceback" not in err
    assert "numerical failure" in err or "controller returned a non-finite input" in err, err
    assert (tmp_path / "mimo515_nmpcfl_constrainedshor.partial.npz").exists()
