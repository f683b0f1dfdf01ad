"""The one registry (auvsim.registry) and the typed scenario all the way: validated once, built from its attributes."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import auvsim.scenario as scenario_mod
from auvsim.build import build, run_config
from auvsim.cli import main
from auvsim.errors import ScenarioError
from auvsim.registry import CONTROLLERS, PLANTS, controller_entry, make_plant, plant_entry
from auvsim.scenario import load, load_scenario, to_config
from auvsim.schema import CONTROLLER_MODELS, PLANT_BY_NAME, Scenario

ROOT = Path(__file__).resolve().parents[2]


def test_every_schema_type_and_plant_has_one_entry() -> None:
    assert set(CONTROLLERS) == set(CONTROLLER_MODELS)
    assert set(PLANTS) == set(PLANT_BY_NAME)
    for t, e in CONTROLLERS.items():
        assert e.section is CONTROLLER_MODELS[t] and callable(e.load())
    assert plant_entry("python").user_code and not plant_entry("remus").user_code
    assert controller_entry("python").load().__name__ == "make_python_controller"
    with pytest.raises(ScenarioError, match="unknown controller type 'nope'"):
        controller_entry("nope")
    with pytest.raises(ScenarioError, match="unknown plant 'nope'"):
        make_plant("nope")


def test_plants_package_knows_nothing_of_remus() -> None:
    src = (ROOT / "auvsim" / "plants" / "__init__.py").read_text()
    tree = ast.parse(src)
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    assert not any(s.startswith("auvsim.remus") for s in strings)
    with pytest.warns(DeprecationWarning, match=r"auvsim\.registry\.make_plant"):
        from auvsim.plants import make_plant as old

    assert old is make_plant
    assert old("extruder").output_names == make_plant("extruder").output_names


@pytest.fixture
def validations(monkeypatch) -> list:
    """The sources of every scenario validation from here on (scenario.validate_model, counted)."""
    calls: list = []
    real = scenario_mod.validate_model

    def counting(raw, source=None):
        calls.append(source)
        return real(raw, source)

    monkeypatch.setattr(scenario_mod, "validate_model", counting)
    return calls


def test_the_scenario_is_validated_once_on_the_command_line(validations, capsys) -> None:
    calls = validations
    assert main(["run", "extruder_cmpc_case2", "--json", "--set", "simulation.duration=5"]) == 0
    assert len(calls) == 1
    capsys.readouterr()


def test_build_reads_the_typed_scenario() -> None:
    overrides = ['controller.p="1/10"', "simulation.duration=5"]
    sc = load("extruder_cmpc_case1", overrides)
    assert isinstance(sc, Scenario) and sc.name == "extruder_cmpc_case1" and sc.source.endswith(".toml")
    assert sc.controller.p == pytest.approx(0.1)
    spec = build(sc)
    assert spec.scenario is sc
    assert (
        spec.cfg
        == to_config(sc)
        == load_scenario("extruder_cmpc_case1", ['controller.p="1/10"', "simulation.duration=5"])
    )
    assert spec.design.laguerre.p.tolist() == [0.1, 0.1]
    # the typed scenario and its mapping run the same loop, bit for bit
    a, b = run_config(sc), run_config(to_config(sc))
    assert (a.y == b.y).all() and (a.u == b.u).all()


def test_an_unknown_set_key_names_only_the_keys_of_this_type() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("extruder_cmpc_case1", ["controller.pp=1"])
    msg = str(info.value)
    assert "unknown key 'pp' in [controller] (controller type 'cmpc')" in msg and "observer_poles" in msg
    assert "factory" not in msg and "options" not in msg and "open_loop_interval" not in msg
    assert info.value.key == "controller.pp"
    # another type's key: the message of this type's section, as validation words it
    with pytest.raises(ScenarioError) as info:
        load_scenario("extruder_cmpc_case1", ["controller.open_loop_interval=1"])
    msg = str(info.value)
    assert "'open_loop_interval' is not used by controller type 'cmpc' (unknown key); valid keys: p, N, Tp" in msg
    assert "factory" not in msg and info.value.key == "controller.open_loop_interval"
    # a type set in the same command line: the keys of that type
    cfg = load_scenario("extruder_cmpc_case1", ["controller.type=impc", "controller.open_loop_interval=1"])
    assert cfg["controller"]["open_loop_interval"] == 1
    with pytest.raises(ScenarioError, match=r"plant 'extruder' takes no option 'x0'; it takes: none"):
        load_scenario("extruder_cmpc_case1", ["plant.x0=1"])
    with pytest.raises(ScenarioError, match=r"unknown key 'xx' in \[plant\] \(plant 'extruder'\); valid: \(none\)"):
        load_scenario("extruder_cmpc_case1", ["plant.xx=1"])


USER_TYPE = """
    from typing import Literal

    import numpy as np

    import auvsim
    from auvsim.errors import ScenarioError
    from auvsim.registry import register_controller
    from auvsim.schema.base import PosReal
    from auvsim.schema.controller import _Controller
    from controllers.base import Move


    class GainSection(_Controller):
        type: Literal["gain"]
        k: PosReal = 1.0


    class Gain:
        def __init__(self, k):
            self.k = k

        def reset(self, y0, u0):
            self.u = np.array(u0, dtype=float)

        def step(self, meas, r):
            return Move(u=self.u + self.k * (np.asarray(r) - meas.y)[: self.u.size])


    def make_gain(scenario, plant, spec):
        return Gain(scenario.controller.k)


    register_controller("gain", make_gain, GainSection)
    base = {"plant": {"name": "extruder_siso"}, "simulation": {"duration": 1.0, "dt": 0.1, "r": 1.0}}
    traj = auvsim.run(dict(base, controller={"type": "gain", "k": "1/10"}))
    print("ran", traj.n_samples, traj.meta["controller"])
    for ctrl in ({"type": "gain", "kk": 1}, {"type": "gain", "k": -1}):
        try:
            auvsim.run(dict(base, controller=ctrl))
        except ScenarioError as exc:
            print("error", exc.key, "|", exc.detail)
"""


def test_a_user_registered_controller_type_validates_builds_and_runs() -> None:
    # in a process of its own: registering changes the schema's unions for the rest of the process
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(USER_TYPE)], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "ran 11 gain"
    assert lines[1] == ("error controller.kk | 'kk' is not used by controller type 'gain' (unknown key); valid keys: k")
    assert lines[2].startswith("error controller.k | expected a finite number > 0")


def test_a_sweep_point_and_a_campaign_run_are_validated_once(validations) -> None:
    """The single-run paths of sweeps and campaigns hand the typed scenario to the build: one validation a run."""
    from auvsim.campaign.worker import run_one
    from auvsim.scenario import _read, resolve_path
    from auvsim.sweep import _run_point

    calls = validations
    status, traj, _, _ = _run_point("extruder_cmpc_case2", ["simulation.duration=2", "controller.p=0.5"])
    assert status == "ok" and traj is not None and len(calls) == 1
    path = resolve_path("extruder_cmpc_case2")
    status, traj, _, _ = run_one(_read(path), str(path), ["simulation.duration=2"])
    assert status == "ok" and traj is not None and len(calls) == 2
