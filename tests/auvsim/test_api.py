"""The Python API (issue 17): auvsim.load_scenario/run/list_scenarios/load_trajectory, Trajectory's data
frames, user controllers and plants (objects and ``type = "python"`` / ``name = "python"`` scenarios), the
errors they give, and ``LinearPlant.from_lti``."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import auvsim
import controllers
from auvsim.cli import main
from auvsim.errors import ScenarioError, SimulationError
from auvsim.scenario import SCENARIO_DIR, _read
from controllers.base import Move

#: one scenario per shipped family, shortened
FAMILIES = {
    "extruder_cmpc_case6": ["simulation.duration=20.0"],
    "copolymer_cmpc_case1a": ["simulation.duration=2.0"],
    "tanks_impc_case1": ["simulation.duration=10.0"],
    "mimo515_nmpcfl_constrained": ["simulation.duration=1.0"],
    "cstr_nmpctaylor_inputlimits": ["simulation.duration=0.3"],
    "remus_linear_impc_case2": ["simulation.duration=1.0"],
    "remus_impc_dive10": ["simulation.duration=3.0"],
    "extruder_python_pid": ["simulation.duration=20.0"],
    "remus_python_lqr": ["simulation.duration=3.0"],
}
#: wall-clock QP timing keys (differ between two runs of the same loop)
TIMING = ("median_us", "p99_us")


def _without_timing(m: dict) -> dict:
    m = json.loads(json.dumps(m))
    for k in TIMING:
        m["qp"].pop(k, None)
    return m


def test_public_names() -> None:
    for name in (
        "load_scenario",
        "run",
        "list_scenarios",
        "load_trajectory",
        "Trajectory",
        "LinearPlant",
        "Scenario",
        "Controller",
        "Move",
        "Measurement",
        "Plant",
    ):
        assert name in auvsim.__all__ and getattr(auvsim, name) is not None
    assert set(controllers.__all__) >= {"Controller", "Measurement", "Move"}
    assert "extruder_python_pid" in auvsim.list_scenarios()


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_run_equals_cli_json(name: str, capsys) -> None:
    ov = FAMILIES[name]
    assert main(["run", name, "--json", *[a for o in ov for a in ("--set", o)]]) == 0
    cli = json.loads(capsys.readouterr().out)
    traj = auvsim.run(auvsim.load_scenario(name, ov))
    assert _without_timing({"scenario": name, **traj.metrics()}) == _without_timing(cli)


def test_load_scenario_is_typed_and_frozen() -> None:
    sc = auvsim.load_scenario("extruder_cmpc_case2", {"simulation.duration": 5.0, "controller.p": "1/10"})
    assert sc.name == "extruder_cmpc_case2" and sc.source.endswith("extruder_cmpc_case2.toml")
    assert sc.overrides == ("simulation.duration=5.0", 'controller.p="1/10"')
    assert sc.model.controller.p == pytest.approx(0.1) and sc.model.simulation.duration == 5.0
    assert sc.as_dict()["controller"]["p"] == pytest.approx(0.1)
    with pytest.raises(AttributeError):
        sc.name = "x"  # type: ignore[misc]
    d = sc.as_dict()
    d["simulation"]["duration"] = 1.0
    assert sc.config["simulation"]["duration"] == 5.0  # as_dict is a copy
    assert sc.with_overrides({"simulation.duration": 2.0}).config["simulation"]["duration"] == 2.0
    # run accepts the object, a name and a mapping alike
    a = auvsim.run(sc)
    b = auvsim.run(sc.as_dict())
    np.testing.assert_array_equal(a.y, b.y)
    with pytest.raises(ScenarioError, match=r"\[simulation.duration\]"):
        auvsim.load_scenario("extruder_cmpc_case2", {"simulation.duration": -1.0})


def test_pandas_and_xarray_round_trip_the_saved_npz(tmp_path: Path) -> None:
    traj = auvsim.run(auvsim.load_scenario("remus_linear_impc_case2", ["simulation.duration=1.0"]), out=tmp_path)
    path = tmp_path / "remus_linear_impc_case2.npz"
    back = auvsim.load_trajectory(path)
    for t in (traj, back):
        df = t.to_pandas()
        assert df.shape[0] == traj.n_samples
        np.testing.assert_array_equal(df.index.to_numpy(), traj.t)
        np.testing.assert_array_equal(df["y"].to_numpy().T, traj.y)
        np.testing.assert_array_equal(df["u"].to_numpy().T, traj.u)
        np.testing.assert_array_equal(df["udot"].to_numpy().T, traj.udot)
        np.testing.assert_array_equal(df["x"].to_numpy().T, traj.x)
        np.testing.assert_array_equal(df["xhat"].to_numpy().T, traj.xhat)
        assert list(df["y"].columns) == list(traj.names["outputs"])
        assert list(df[("qp", "status")]) == traj.qp_status
        ds = t.to_xarray()
        np.testing.assert_array_equal(ds["t"].to_numpy(), traj.t)
        np.testing.assert_array_equal(ds["y"].to_numpy().T, traj.y)
        np.testing.assert_array_equal(ds["u"].to_numpy().T, traj.u)
        assert list(ds["output"].to_numpy()) == list(traj.names["outputs"])
        assert ds["t"].attrs["units"] == "s"
    df = back.to_pandas()
    units = df.attrs["units"]
    ch = traj.names["outputs"][0]
    assert units[("y", ch)] == ch[ch.rindex("[") + 1 : -1]
    assert traj.to_pandas().equals(df)
    assert traj.to_xarray()["y"].attrs["units"] == back.to_xarray()["y"].attrs["units"]


def test_missing_optional_dependency_names_the_extra(monkeypatch) -> None:
    traj = auvsim.run(auvsim.load_scenario("extrudersiso_cmpc_qpcase1", ["simulation.duration=0.5"]))
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(auvsim.AuvsimError, match=r"auvsim\[api\]"):
        traj.to_xarray()


def test_plot_returns_a_figure(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    traj = auvsim.run(auvsim.load_scenario("extrudersiso_cmpc_qpcase1", ["simulation.duration=0.5"]))
    fig = traj.plot(tmp_path / "f.png")
    assert isinstance(fig, Figure)
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    assert isinstance(traj.plot(), Figure)  # no file


class _Hold:
    """A controller that holds u at u0 (returns ``bad`` from the ``at``-th step on when given)."""

    def __init__(self, bad=None, at: int = 0) -> None:
        self.bad, self.at, self.k = bad, at, 0

    def reset(self, y0, u0) -> None:
        self.u0 = np.asarray(u0, dtype=float)
        self.k = 0

    def step(self, meas, r):
        self.k += 1
        if self.bad is not None and self.k > self.at:
            return self.bad
        return Move(udot=np.zeros_like(self.u0))


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (Move(udot=np.zeros(3)), r"shape \(3,\); expected \(2,\)"),
        (np.zeros(2), r"returned a ndarray; expected a controllers.base.Move"),
        (Move(), r"neither udot nor u"),
        (Move(u=np.array([np.nan, 0.0])), r"not finite; nothing was applied"),
    ],
)
def test_bad_moves_stop_the_run_with_the_package_error(bad, match) -> None:
    sc = auvsim.load_scenario("extruder_cmpc_case2", ["simulation.duration=2.0"])
    for at in (0, 5):
        with pytest.raises(SimulationError, match=match) as info:
            auvsim.run(sc, controller=_Hold(bad, at))
        traj = info.value.trajectory
        assert traj.n_samples == at  # nothing of the bad move reached the plant
        assert np.all(np.isfinite(traj.u)) and np.all(np.isfinite(traj.x))
        assert "the controller object _Hold" in str(info.value)


def test_a_user_object_that_is_not_a_controller_is_refused_before_the_run() -> None:
    with pytest.raises(ScenarioError, match=r"not a controller: it has no step method"):
        auvsim.run("extruder_cmpc_case2", controller=type("C", (), {"reset": lambda self, y, u: None})())


def _module(tmp_path: Path, monkeypatch, name: str, body: str) -> None:
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(name, None)


def _scenario_file(tmp_path: Path, raw: dict, name: str = "mine") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(tomli_w.dumps(raw))
    return p


def test_user_controller_from_a_temporary_module_runs_through_the_cli(tmp_path: Path, monkeypatch, capsys) -> None:
    _module(
        tmp_path,
        monkeypatch,
        "my_ctrl",
        """
        import numpy as np
        from controllers.base import Move

        class Gain:
            def __init__(self, k, r):
                self.k, self.r = k, r
            def reset(self, y0, u0):
                self.u0 = np.asarray(u0, dtype=float)
            def step(self, meas, r):
                return Move(udot=self.k * (r - meas.y)[: self.r])

        def make(model, *, k=1.0):
            return Gain(k, model.r)
        """,
    )
    raw = {
        "plant": {"name": "extruder_siso"},
        "controller": {"type": "python", "factory": "my_ctrl:make", "options": {"k": 0.5}},
        "simulation": {"duration": 5.0, "dt": 0.1, "r": 1.0},
    }
    path = _scenario_file(tmp_path, raw)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(path), "--json", "--out", "o", "--plot", "o/f.png"]) == 0
    cli = json.loads(capsys.readouterr().out)
    assert (tmp_path / "o" / "mine.npz").exists() and (tmp_path / "o" / "f.png").exists()
    traj = auvsim.run(auvsim.load_scenario(path))
    assert _without_timing({"scenario": "mine", **traj.metrics()}) == _without_timing(cli)
    assert traj.meta["controller"] == "python"
    assert main(["sweep", str(path), "--vary", "controller.options.k=0.2,0.5", "--json"]) == 0
    capsys.readouterr()


def test_plant_factory_from_a_temporary_module_runs_through_the_cli(tmp_path: Path, monkeypatch, capsys) -> None:
    _module(
        tmp_path,
        monkeypatch,
        "my_plant",
        """
        from auvsim.examples.ode import Pendulum

        def make(**kw):
            return Pendulum(**kw)
        """,
    )
    raw = {
        "plant": {"name": "python", "factory": "my_plant:make", "options": {"damping": 0.5}},
        "controller": {"type": "cmpc", "p": 2.0, "N": 3, "Tp": 5.0, "R": 0.01},
        "simulation": {"duration": 3.0, "dt": 0.05, "r": 0.5},
    }
    path = _scenario_file(tmp_path, raw)
    assert main(["run", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert abs(out["outputs"][0]["final_error"]) < 0.05
    # the same plant passed as an object: the scenario's CMPC is designed on its model()
    from auvsim.examples.ode import Pendulum

    raw2 = dict(raw, plant={"name": "extruder_siso"})
    traj = auvsim.run(raw2, plant=Pendulum(damping=0.5))
    assert traj.metrics()["outputs"] == out["outputs"]


@pytest.mark.parametrize(
    ("section", "factory", "body", "match"),
    [
        ("controller", "no_such_module_xyz:make", None, r"cannot import module 'no_such_module_xyz'"),
        ("controller", "bad_f1:missing", "def make(model):\n    return None\n", r"has no attribute 'missing'"),
        ("controller", "bad_f2:make", "def make(model):\n    return 3\n", r"returned a int, which is not a controller"),
        (
            "controller",
            "bad_f3:make",
            "def make(model):\n    raise RuntimeError('boom')\n",
            r"raised RuntimeError: boom",
        ),
        ("controller", "bad_f4:X", "X = 3\n", r"is a int, not a callable"),
        ("plant", "bad_p1:make", "def make():\n    return object()\n", r"which is not a plant: it lacks input_names"),
        ("plant", "no_such_module_xyz:make", None, r"cannot import module"),
    ],
)
def test_factory_errors_name_the_factory_before_the_run(
    tmp_path: Path, monkeypatch, capsys, section, factory, body, match
) -> None:
    if body is not None:
        _module(tmp_path, monkeypatch, factory.split(":")[0], body)
    raw = {
        "plant": {"name": "extruder_siso"},
        "controller": {"type": "cmpc", "p": 0.5, "N": 3, "Tp": 20.0},
        "simulation": {"duration": 1.0, "dt": 0.1, "r": 1.0},
    }
    if section == "controller":
        raw["controller"] = {"type": "python", "factory": factory}
    else:
        raw["plant"] = {"name": "python", "factory": factory}
    path = _scenario_file(tmp_path, raw)
    with pytest.raises(ScenarioError, match=match) as info:
        auvsim.run(auvsim.load_scenario(path))
    assert info.value.key == f"{section}.factory" and info.value.source == str(path)
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"[{section}.factory]" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_python_scenario_keys_are_checked() -> None:
    base = {"plant": {"name": "extruder_siso"}, "simulation": {"duration": 1.0, "dt": 0.1, "r": 1.0}}
    for ctrl, match in (
        ({"type": "python"}, r"\[controller.factory\] missing"),
        ({"type": "python", "factory": "nocolon"}, r'expected "package.module:function"'),
        ({"type": "python", "factory": "a:b", "p": 1.0}, r"'p' is not used by controller type"),
        ({"type": "python", "factory": "a:b", "options": 3}, r"expected a table"),
    ):
        with pytest.raises(ScenarioError, match=match):
            auvsim.run(dict(base, controller=ctrl))
    with pytest.raises(ScenarioError, match=r"\[qp.method\]"):
        auvsim.run(
            dict(base, controller={"type": "python", "factory": "auvsim.examples.pid:make"}, qp={"method": "daqp"})
        )


def test_state_feedback_passes_the_plant_state(tmp_path: Path, monkeypatch) -> None:
    _module(
        tmp_path,
        monkeypatch,
        "sf_ctrl",
        """
        import numpy as np
        from controllers.base import Move

        class C:
            def reset(self, y0, u0):
                self.seen = []
            def step(self, meas, r):
                self.seen.append(meas.x)
                return Move(udot=np.zeros(1))

        LAST = []
        def make(model):
            LAST.append(C())
            return LAST[-1]
        """,
    )
    import importlib

    mod = importlib.import_module("sf_ctrl")
    raw = {
        "plant": {"name": "extruder_siso"},
        "controller": {"type": "python", "factory": "sf_ctrl:make"},
        "simulation": {"duration": 0.3, "dt": 0.1, "r": 1.0},
    }
    auvsim.run(raw)
    assert all(x is None for x in mod.LAST[-1].seen)
    raw["controller"]["state_feedback"] = True
    auvsim.run(raw)
    assert all(x is not None and x.shape == (2,) for x in mod.LAST[-1].seen)


def test_from_lti_gives_the_shipped_extruder_closed_loop() -> None:
    import control

    from auvsim.plants.extruder import EXTRUDER_TF

    G = control.tf(
        [[np.array(n) for n, _ in row] for row in EXTRUDER_TF], [[np.array(d) for _, d in row] for row in EXTRUDER_TF]
    )
    plant = auvsim.LinearPlant.from_lti(
        G, name="extruder", input_names=("screw speed", "pump speed"), output_names=("SME", "torque")
    )
    sc = auvsim.load_scenario("extruder_cmpc_case6", ["simulation.duration=60.0"])
    mine, shipped = auvsim.run(sc, plant=plant), auvsim.run(sc)
    for a in ("y", "u", "udot"):
        np.testing.assert_allclose(getattr(mine, a), getattr(shipped, a), rtol=0, atol=1e-9)


def test_from_lti_scipy_and_errors() -> None:
    import control
    import scipy.signal as sig

    from auvsim.errors import PlantError

    ref = auvsim.LinearPlant.from_lti(control.tf([2.0], [1.0, 3.0, 2.0]))
    for sys_ in (
        sig.lti([2.0], [1.0, 3.0, 2.0]),
        sig.TransferFunction([2.0], [1.0, 3.0, 2.0]),
        control.ss(control.tf([2.0], [1.0, 3.0, 2.0])),
        sig.lti([2.0], [1.0, 3.0, 2.0]).to_ss(),
    ):
        p = auvsim.LinearPlant.from_lti(sys_)
        p.reset(), ref.reset()
        ys = [p.step(np.ones(1), 0.1) for _ in range(30)]
        yr = [ref.step(np.ones(1), 0.1) for _ in range(30)]
        np.testing.assert_allclose(ys, yr, atol=1e-12)
    for bad, match in (
        (control.tf([1.0], [1.0, 1.0], 0.1), "discrete-time"),
        (sig.dlti([1.0], [1.0, 0.5]), "discrete-time"),
        (control.tf([1.0, 0.0], [1.0, 1.0]), "strictly proper"),
        (sig.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[1.0]]), "direct feedthrough"),
        ("G(s)", "expected a python-control"),
    ):
        with pytest.raises(PlantError, match=match):
            auvsim.LinearPlant.from_lti(bad)


def test_shipped_python_scenarios_say_they_execute_code() -> None:
    for name in ("extruder_python_pid", "remus_python_lqr"):
        raw = _read(SCENARIO_DIR / f"{name}.toml")
        assert raw["controller"]["type"] == "python"
        assert "executes Python code" in raw["description"]


def test_a_run_that_stops_early_keeps_its_partial_npz_and_recording(tmp_path) -> None:
    """As `auvsim run`: 5 L/s into tank 1 overflows it; the partial trajectory is saved and recorded."""
    from rerun.chunk import RrdReader

    from auvsim.errors import SimulationError

    sc = auvsim.load_scenario(
        "tanks_impc_case1", ['simulation.disturbances=[{kind = "input", magnitude = [5.0, 0.0], start = 5.0}]']
    )
    rec = tmp_path / "p.rrd"
    with pytest.raises(SimulationError) as exc:
        auvsim.run(sc, out=tmp_path, record=rec)
    n = exc.value.trajectory.n_samples
    assert 0 < n < 15001
    saved = auvsim.load_trajectory(tmp_path / "tanks_impc_case1.partial.npz")
    np.testing.assert_array_equal(saved.y, exc.value.trajectory.y)
    assert not (tmp_path / "tanks_impc_case1.npz").exists()
    assert RrdReader(rec).recordings()


def test_load_trajectory_names_what_is_wrong_with_a_file_that_is_not_one(tmp_path: Path) -> None:
    """A text file, a truncated archive, an archive without a trajectory and a missing file: each an AuvsimError
    naming the file (before: "pickled (object) data" for text, zipfile.BadZipFile for a truncated archive)."""
    from auvsim.errors import AuvsimError

    good = tmp_path / "run.npz"
    auvsim.run(auvsim.load_scenario("extruder_cmpc_case2", {"simulation.duration": 2.0})).save(good)
    assert auvsim.load_trajectory(good).n_samples > 0
    text = tmp_path / "text.npz"
    text.write_text("hello\n")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    other = tmp_path / "other.npz"
    np.savez(other, a=np.arange(3))
    for path, what in (
        (text, "not a trajectory file"),
        (cut, "truncated or damaged"),
        (other, "header"),
        (tmp_path / "none.npz", "No such file"),
    ):
        with pytest.raises(AuvsimError, match=what) as info:
            auvsim.load_trajectory(path)
        assert str(path) in str(info.value)
