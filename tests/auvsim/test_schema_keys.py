"""Every key the schema accepts takes effect.

The test walks every field of every model of :mod:`auvsim.schema` (each plant, each controller type,
the options tables, constraints, QP, simulation, set-point and disturbance entries, output, top level)
and requires for each either a case below — a short closed loop with the key changed must differ from
the same loop without the change (the recorded outputs, inputs, estimates, QP statistics or how the run
ended), or, where the key acts only on the design, the named design quantity must differ — or an entry
of INFORMATIONAL / ELSEWHERE saying why not and where it is tested.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from auvsim import schema
from auvsim.build import build, run_config
from auvsim.errors import ScenarioError, SimulationError
from auvsim.scenario import SCENARIO_DIR, _read, load_scenario

SISO = "extrudersiso_cmpc_qpcase1"  # constrained CMPC, one input (builds in ms)
TANKS = "tanks_impc_case1"  # IMPC on the nonlinear tanks
FL = "mimo515_nmpcfl_constrained"  # feedback-linearisation NMPC
TAYLOR = "cstr_nmpctaylor_inputlimits"  # Taylor NMPC
MISSION = "remus_impc_dive10"  # IMPC on the MuJoCo vehicle in trim
DIVETURN = "remusvehicle_nmpcfl_case1"  # FL-NMPC on the MuJoCo vehicle, (6.16)'s channels

# a few self-made scenarios for the plants no shipped file uses with these keys
_CMPC = {"type": "cmpc", "p": 0.5, "N": 3, "Tp": 20.0, "R": 1.0}
CUSTOM = {
    "tanks_linear": {
        "plant": {"name": "tanks_linear"},
        "controller": dict(_CMPC, Tp=100.0, p="1/15"),
        "simulation": {"duration": 2.0, "dt": 0.1, "r": [2.0, 1.0]},
    },
    "remus": {
        "plant": {"name": "remus", "outputs": ["theta", "psi"], "physics_dt": 0.01},
        "controller": {"type": "cmpc", "p": 1.0, "N": 3, "Tp": 10.0, "R": 1.0, "alpha": 1.0},
        "simulation": {"duration": 0.6, "dt": 0.05, "r": [0.0, 0.1]},
    },
    "setpoint": {
        "plant": {"name": "extruder_siso"},
        "controller": dict(_CMPC, R=0.01),
        "simulation": {"duration": 3.0, "dt": 0.1, "setpoint": [{"t": 0.0, "r": 1.0}, {"t": 1.0, "r": 2.0}]},
    },
    "pyplant": {
        "plant": {"name": "python", "factory": "auvsim.examples.ode:pendulum", "options": {}},
        "controller": {"type": "python", "factory": "auvsim.examples.pid:make", "options": {"Kp": 5.0, "Ki": 2.0}},
        "simulation": {"duration": 2.0, "dt": 0.05, "r": 0.3},
    },
    # guidance: the vehicle starts 5 m to port of a 33 m leg whose end it reaches in ≈ 2 s (every key acts at once)
    "guided": {
        "extends": "remus_impc_dive10",
        "simulation": {"duration": 3.0},
        "guidance": {
            "law": "los",
            "lookahead": 20.0,
            "acceptance_radius": 4.0,
            "waypoints": [[-30.0, 5.0], [3.0, 5.0], [3.0, 60.0]],
        },
    },
    "dist": {
        "plant": {"name": "extruder"},
        "controller": dict(
            _CMPC, R=0.01, observer_poles=[-1, -1.1, -1.2, -1.3, -1.4, -1.5, -1.6, -1.7, -1.8, -1.9, -2.0]
        ),
        "simulation": {
            "duration": 3.0,
            "dt": 0.1,
            "r": [1.0, 1.0],
            "disturbances": [{"kind": "input", "magnitude": [0.01, 0.0], "start": 1.0, "stop": 2.0}],
        },
    },
}

#: (model, field) -> (scenario, overrides that change the key[, design quantity to compare])
CASES: dict[tuple[str, str], tuple] = {
    # ---------------------------------------------------------------- guidance
    ("GuidanceSection", "law"): ("guided", ['guidance.law="ilos"', "guidance.kappa=1.0"]),
    ("GuidanceSection", "lookahead"): ("guided", ["guidance.lookahead=8.0"]),
    ("GuidanceSection", "kappa"): ("guided", ['guidance.law="ilos"', "guidance.kappa=1.0"], ["guidance.kappa=3.0"]),
    ("GuidanceSection", "acceptance_radius"): ("guided", ["guidance.acceptance_radius=8.0"]),
    ("GuidanceSection", "waypoints"): ("guided", ["guidance.waypoints=[[-30.0, 8.0], [3.0, 8.0], [3.0, 60.0]]"]),
    ("GuidanceSection", "turn_rate"): ("guided", ['guidance.turn_rate="2 deg/s"']),
    # ---------------------------------------------------------------- plants
    ("TanksPlant", "levels0"): (TANKS, ["plant.levels0=[20.0, 20.0]"]),
    ("TanksPlant", "u0"): (TANKS, ["plant.u0=[0.2, 0.3]"]),
    ("TanksPlant", "design_level"): (TANKS, ["plant.design_level=40.0"]),
    ("TanksPlant", "linearization"): (TANKS, ['plant.linearization="operating_point"']),
    ("TanksPlant", "targets"): (TANKS, ["plant.targets=[30.0, 25.0]", 'plant.linearization="operating_point"']),
    ("TanksPlant", "params"): (TANKS, ["plant.params={area = 0.03}"]),
    ("TanksPlant", "max_substep"): (TANKS, ["plant.max_substep=0.02"]),
    ("TanksLinearPlant", "design_level"): ("tanks_linear", ["plant.design_level=30.0"]),
    ("TanksLinearPlant", "linearization"): ("tanks_linear", ['plant.linearization="operating_point"']),
    ("TanksLinearPlant", "targets"): (
        "tanks_linear",
        ['plant.linearization="operating_point"', "plant.targets=[30.0, 20.0]"],
    ),
    ("SymbolicPlantOptions", "x0"): (FL, ["plant.x0=[0.1, 0.2, 0.0]"]),
    ("BallBeamPlant", "x0"): ("ballbeam_nmpcfl_constrained", ["plant.x0=[0.1, 0.0, 0.0, 0.0]"]),
    ("BallBeamPlant", "B"): ("ballbeam_nmpcfl_constrained", ["plant.B=0.5"]),
    ("BallBeamPlant", "g"): ("ballbeam_nmpcfl_constrained", ["plant.g=5.0"]),
    ("CSTRPlant", "x0"): (TAYLOR, ["plant.x0=[0.5, 0.3]"]),
    ("CSTRPlant", "Cb1"): (TAYLOR, ["plant.Cb1=20.0"]),
    ("CSTRPlant", "Cb2"): (TAYLOR, ["plant.Cb2=0.2"]),
    ("CSTRPlant", "k1"): (TAYLOR, ["plant.k1=2.0"]),
    ("CSTRPlant", "k2"): (TAYLOR, ["plant.k2=2.0"]),
    ("DiveTurnNonlinearPlant", "x0"): ("remusdiveturn_nmpcfl_case1", ["plant.x0=[0.1, 0, 0, 0, 0, 0]"]),
    ("DiveTurnNonlinearPlant", "U"): ("remusdiveturn_nmpcfl_case1", ["plant.U=1.2"]),
    ("RemusLinearPlant", "coeffs"): ("remus_linear_impc_case2", ["plant.coeffs={M_q = -3.0}"]),
    ("RemusLinearPlant", "outputs"): ("remus_linear_impc_case2", ['plant.outputs=["y", "psi"]']),
    ("RemusLinearPlant", "x0"): ("remus_linear_impc_case2", ["plant.x0=[0, 0, 0.5, 0, 0, 0]"]),
    ("RemusPlant", "params"): ("remus", ["plant.params={M_qq = -10.0}"]),
    ("RemusPlant", "physics_dt"): ("remus", ["plant.physics_dt=0.005"]),
    ("RemusPlant", "outputs"): ("remus", ['plant.outputs=["theta", "phi"]']),
    ("RemusPlant", "x0"): ("remus", ["plant.x0=[0, 0, 1, 0, 0, 0, 1.2, 0, 0, 0, 0, 0]"]),
    ("RemusPlant", "rate_limit"): ("remus", ["plant.rate_limit=false"]),
    ("RemusPlant", "speed_bound"): ("remus", ["plant.speed_bound=1.0"]),
    ("RemusPlant", "rate_bound"): ("remus", ["plant.rate_bound=1e-4"]),
    ("RemusPlant", "xml"): ("remus", ["plant.xml=XML"]),
    ("RemusMissionPlant", "params"): (MISSION, ["plant.params={M_qq = -10.0}"]),
    ("RemusMissionPlant", "outputs"): (MISSION, ['plant.outputs=["z", "theta", "phi"]']),
    ("RemusMissionPlant", "physics_dt"): (MISSION, ["plant.physics_dt=0.005"]),
    ("RemusMissionPlant", "x0"): (MISSION, ["plant.x0=[0, 0, 0.5, 0, 0, 0, 1.4, 0, 0, 0, 0, 0]"]),
    ("RemusMissionPlant", "u0"): (MISSION, ["plant.u0=[0.0, -0.1]"]),
    ("RemusMissionPlant", "model"): (MISSION, ['plant.model="trim_full"']),
    ("RemusMissionPlant", "hydro_scale"): (MISSION, ["plant.hydro_scale={crossflow_drag = 1.5}"]),
    ("RemusPlant", "hydro_scale"): ("remus", ["plant.hydro_scale={buoyancy_offset = 5.0}"]),
    ("RemusMissionPlant", "hydrodynamics"): (MISSION, ['plant.hydrodynamics="fossen"']),
    ("RemusPlant", "hydrodynamics"): ("remus", ['plant.hydrodynamics="fossen"']),
    # ---------------------------------------------------------------- environment
    ("Environment", "current"): (MISSION, ["environment.current=[0.0, 0.3, 0.0]"]),
    ("Environment", "current_variation"): (
        MISSION,
        ["environment.current=[0.0, 0.3, 0.0]"],
        ["environment.current=[0.0, 0.3, 0.0]", "environment.current_variation={tau = 5.0, sigma = 0.1}"],
    ),
    **{
        ("CurrentVariation", k): (
            MISSION,
            ["environment.current=[0.0, 0.3, 0.0]", "environment.current_variation={tau = 5.0, sigma = 0.1}"],
            ["environment.current=[0.0, 0.3, 0.0]", f"environment.current_variation={v}"],
        )
        for k, v in (
            ("tau", "{tau = 2.0, sigma = 0.1}"),
            ("sigma", "{tau = 5.0, sigma = 0.2}"),
            ("seed", "{tau = 5.0, sigma = 0.1, seed = 9}"),
        )
    },
    ("RemusDiveTurnPlant", "params"): (DIVETURN, ["plant.params={M_qq = -10.0}"]),
    ("RemusDiveTurnPlant", "physics_dt"): (DIVETURN, ["plant.physics_dt=0.005"]),
    ("RemusDiveTurnPlant", "x0"): (DIVETURN, ["plant.x0=[0, 0, 0.5, 0, 0, 0, 1.4, 0, 0, 0, 0, 0]"]),
    ("RemusDiveTurnPlant", "U"): (DIVETURN, ["plant.U=1.3"]),
    ("RemusDiveTurnPlant", "model"): (DIVETURN, ['plant.model="velocity"']),
    ("RemusDiveTurnPlant", "outputs"): (DIVETURN, ['plant.outputs=["psi", "z"]']),
    # ------------------------------------------------------------ controllers
    **{
        (m, k): (base, [ov])
        for m, base in (("CMPCController", SISO), ("IMPCController", TANKS))
        for k, ov in (
            ("p", "controller.p=0.3"),
            ("N", "controller.N=2"),
            ("Tp", "controller.Tp=40"),
            ("Q", "controller.Q=5.0"),
            ("R", "controller.R=3.0"),
            ("alpha", "controller.alpha=0.05"),
            ("rbar", 'controller.rbar="horizon"'),
            ("observer", 'controller.observer="kalman"'),
        )
    },
    ("CMPCController", "observer_poles"): (SISO, ["controller.observer_poles=[-1.0, -1.5, -2.0, -2.5]"]),
    ("IMPCController", "observer_poles"): (TANKS, ["controller.observer_poles=[-0.3, -0.6, -0.9, -1.2]"]),
    **{
        (m, k): (base, ['controller.observer="kalman"'], [f"controller.{k}=50.0"])
        for m, base in (("CMPCController", SISO), ("IMPCController", TANKS))
        for k in ("kalman_process_noise", "kalman_measurement_noise")
    },
    ("IMPCController", "open_loop_interval"): (TANKS, ["controller.open_loop_interval=1.0"]),
    ("IMPCController", "predicted_steps"): (TANKS, ["controller.predicted_steps=2"]),
    # p, Tp and damping changed to values that keep the loop finite (p = 8, Tp = 0.5 and damping = 1 drove (5.15)
    # to overflow, whose numpy warnings are errors in the project's tests): the key must change a run, not break it
    ("FLController", "p"): (FL, ["controller.p=2.0"]),
    ("FLController", "N"): (FL, ["controller.N=2"]),
    ("FLController", "Tp"): (FL, ["controller.Tp=5.0"]),
    ("FLController", "Q"): (FL, ["controller.Q=[1.0, 10.0]"]),
    ("FLController", "R"): (FL, ["controller.R=1.0"]),
    ("FLController", "alpha"): (FL, ["controller.alpha=2.0"]),
    ("FLOptions", "constraint_method"): (FL, ['controller.options.constraint_method="nonlinear_slsqp"']),
    ("FLOptions", "solve_every"): (FL, ["controller.options.solve_every=3"]),
    ("FLOptions", "policy"): ("ballbeamthesis_nmpcfl_constrained", ['controller.options.policy="raise"']),
    ("FLOptions", "zdot"): (FL, ['controller.options.zdot="model"']),
    ("FLOptions", "theta"): (
        "ballbeamthesis_nmpcfl_constrained",
        ["plant.x0=[0.1, 0.2, 0.3, 0.4]"],
        ["controller.options.theta=0.5"],
    ),
    ("FLOptions", "design_model"): ("ballbeam_nmpcfl_constrained", ['controller.options.design_model="exact"']),
    ("FLOptions", "cond_max"): (FL, ["controller.options.cond_max=1.000001"]),
    ("FLOptions", "sigma_min"): (FL, ["controller.options.sigma_min=1e6"]),
    ("FLOptions", "damping"): (FL, ["controller.options.sigma_min=1e6"], ["controller.options.damping=0.1"]),
    ("FLOptions", "optimizer"): (
        FL,
        ['controller.options.constraint_method="nonlinear_slsqp"'],
        ["controller.options.optimizer={maxiter = 1}"],
    ),
    ("TaylorController", "Q"): (TAYLOR, ["controller.Q=[10.0, 1.0]"]),
    ("TaylorController", "R"): (TAYLOR, ["controller.R=1.0"]),
    ("TaylorOptions", "order"): (TAYLOR, ["controller.options.order=2"]),
    ("TaylorOptions", "Np"): (TAYLOR, ["controller.options.Np=2"]),
    ("TaylorOptions", "tau"): (TAYLOR, ["controller.options.tau=0.1"]),
    ("TaylorOptions", "relinearize"): (TAYLOR, ["controller.options.relinearize=0"]),
    ("TaylorOptions", "theta"): (TAYLOR, ["controller.options.theta=0.5"]),  # no θ in the CSTR: refused
    ("PythonController", "factory"): (
        "pyplant",
        ['controller.factory="auvsim.examples.lqr:make"', "controller.options={}"],
    ),
    ("PythonController", "options"): ("pyplant", ["controller.options={Kp = 1.0, Ki = 2.0}"]),
    ("PythonPlant", "options"): ("pyplant", ["plant.options={damping = 1.0}"]),
    # ------------------------------------------------------------ constraints
    ("Constraints", "udot_min"): (SISO, ["simulation.r=-1.0"], ["constraints.udot_min=-0.0001"]),
    ("Constraints", "udot_max"): (SISO, ["constraints.udot_max=0.0001"]),
    ("Constraints", "u_min"): (SISO, ["simulation.r=-1.0"], ["constraints.u_min=-0.001"]),
    ("Constraints", "u_max"): (SISO, ["constraints.u_max=0.001"]),
    ("Constraints", "y_min"): (SISO, ["constraints.y_min=-0.5"], ["constraints.y_min=0.0005"]),
    ("Constraints", "y_max"): (SISO, ["constraints.y_max=0.0001"]),
    ("Constraints", "instants"): (SISO, ["constraints.instants=[0.0, 1.0, 2.0]"]),
    ("Constraints", "output_instants"): (SISO, ["constraints.y_max=0.05"], ["constraints.output_instants=[5.0]"]),
    ("Constraints", "shrink_rate"): (
        SISO,
        ["constraints.instants=[0.0, 1.0, 2.0]"],
        ["constraints.shrink_rate=0.5"],
        "constraints.g0",
    ),
    ("Constraints", "shrink_amplitude"): (
        SISO,
        ["constraints.instants=[0.0, 1.0, 2.0]"],
        ["constraints.shrink_amplitude=0.5"],
        "constraints.g0",
    ),
    ("Constraints", "shrink_relative"): (
        SISO,
        ["constraints.instants=[0.0, 1.0, 2.0]", "constraints.shrink_rate=0.01"],
        ["constraints.shrink_relative=true"],
        "constraints.g0",
    ),
    ("Constraints", "amplitude"): (
        SISO,
        ["constraints.instants=[0.0, 1.0]"],
        ['constraints.amplitude="sampled"'],
        "constraints.M",
    ),
    ("Constraints", "policy"): (
        SISO,
        ["constraints.udot_max=0.0001", 'qp.method="active_set"', "qp.options={max_iter = 1}"],
        ['constraints.policy="soft"'],
    ),
    # ------------------------------------------------------------------- qp
    ("QPSection", "method"): (SISO, ['qp.method="active_set"']),
    ("QPSection", "options"): (SISO, ['qp.method="hildreth"'], ["qp.options={max_sweeps = 1}"]),
    ("QPSection", "shortcut"): (
        SISO,
        ["constraints.udot_min=-1.0", "constraints.udot_max=1.0"],
        ["qp.shortcut=false"],
    ),  # limits that never bind: the shortcut skips every QP
    # ------------------------------------------------------------ simulation
    ("Simulation", "duration"): (SISO, ["simulation.duration=1.0"]),
    ("Simulation", "dt"): (SISO, ["simulation.dt=0.05"]),
    ("Simulation", "r"): (SISO, ["simulation.r=2.0"]),
    ("Simulation", "setpoint"): ("setpoint", ["simulation.setpoint=[{t = 0.0, r = 1.0}, {t = 2.0, r = 2.0}]"]),
    ("Simulation", "disturbances"): (
        SISO,
        ['simulation.disturbances=[{kind = "output", magnitude = 0.1, start = 0.5}]'],
    ),
    ("Simulation", "noise_std"): (SISO, ["simulation.noise_std=0.01"]),
    ("Simulation", "seed"): (SISO, ["simulation.noise_std=0.01"], ["simulation.seed=7"]),
    ("Simulation", "reference_model"): ("setpoint", ["simulation.reference_model.SME.omega=2.0"]),
    ("ReferenceModelEntry", "omega"): (
        "setpoint",
        ["simulation.reference_model.SME.omega=2.0"],
        ["simulation.reference_model.SME.omega=3.0"],
    ),
    ("ReferenceModelEntry", "zeta"): (
        "setpoint",
        ["simulation.reference_model.SME.omega=2.0"],
        ["simulation.reference_model.SME.omega=2.0", "simulation.reference_model.SME.zeta=0.5"],
    ),
    ("ReferenceModelEntry", "rate_max"): (
        "setpoint",
        ["simulation.reference_model.SME.omega=2.0"],
        ["simulation.reference_model.SME.omega=2.0", "simulation.reference_model.SME.rate_max=0.2"],
    ),
    ("ReferenceModelEntry", "start"): (
        "setpoint",
        ["simulation.reference_model.SME.omega=2.0"],
        ["simulation.reference_model.SME.omega=2.0", "simulation.reference_model.SME.start=0.0"],
    ),
    # ---------------------------------------------------------------- sensors
    ("Scenario", "sensors"): (SISO, ["sensors.SME={sigma = 0.01}"]),
    ("Sensors", "seed"): (SISO, ["sensors.SME={sigma = 0.01}"], ["sensors.seed=7"]),
    ("SensorEntry", "sigma"): (SISO, ["sensors.SME={}"], ["sensors.SME.sigma=0.01"]),
    ("SensorEntry", "bias"): (SISO, ["sensors.SME={}"], ["sensors.SME.bias=0.05"]),
    ("SensorEntry", "rate"): (SISO, ["sensors.SME={sigma = 0.01}"], ["sensors.SME.rate=2.0"]),
    ("SetpointEntry", "t"): ("setpoint", ["simulation.setpoint=[{t = 0.0, r = 1.0}, {t = 1.5, r = 2.0}]"]),
    ("SetpointEntry", "r"): ("setpoint", ["simulation.setpoint=[{t = 0.0, r = 1.0}, {t = 1.0, r = 3.0}]"]),
    **{
        ("DisturbanceEntry", k): ("dist", [f"simulation.disturbances=[{{{d}}}]"])
        for k, d in (
            ("kind", 'kind = "output", magnitude = [0.01, 0.0], start = 1.0, stop = 2.0'),
            ("magnitude", 'kind = "input", magnitude = [0.02, 0.0], start = 1.0, stop = 2.0'),
            ("start", 'kind = "input", magnitude = [0.01, 0.0], start = 0.5, stop = 2.0'),
            ("stop", 'kind = "input", magnitude = [0.01, 0.0], start = 1.0, stop = 1.5'),
            ("channel", 'kind = "input", magnitude = 0.01, channel = 1, start = 1.0, stop = 2.0'),
        )
    },
}

#: keys that select a model (every other key is checked under it) or carry text only
INFORMATIONAL = {
    ("*", "name"): "plant.name selects the plant model; its effect is the whole plant",
    ("*", "type"): "controller.type selects the design; its effect is the whole controller",
    ("Scenario", "description"): "free text, shown by `auvsim list`",
}
#: keys whose effect is outside one closed loop, with the test that checks it
ELSEWHERE = {
    ("Scenario", "plant"): "the section",
    ("Scenario", "controller"): "the section",
    ("Scenario", "constraints"): "the section",
    ("Scenario", "qp"): "the section",
    ("Scenario", "simulation"): "the section",
    ("Scenario", "output"): "the section",
    ("Scenario", "guidance"): "the section",
    ("Scenario", "environment"): "the section",
    ("Scenario", "sweep"): "test_sweep_table_is_what_auvsim_sweep_runs",
    ("FLController", "options"): "the table",
    ("TaylorController", "options"): "the table",
    (
        "PythonPlant",
        "factory",
    ): "tests/auvsim/test_api.py::test_plant_factory_from_a_temporary_module_runs_through_the_cli",
    ("PythonController", "state_feedback"): "tests/auvsim/test_api.py::test_state_feedback_passes_the_plant_state",
    ("AutopilotController", "agent"): "tests/auvsim/test_autopilot_scenario.py::test_agent_and_task_take_effect",
    ("AutopilotController", "task"): "tests/auvsim/test_autopilot_scenario.py::test_agent_and_task_take_effect",
    **{("Output", k): "test_output_keys_take_effect" for k in ("dir", "save", "record", "plot")},
}
#: how long each short loop runs, s (a few dozen samples)
DURATION = {
    SISO: 3.0,
    TANKS: 4.0,
    FL: 2.0,
    TAYLOR: 0.4,
    MISSION: 1.0,
    DIVETURN: 1.0,
    "ballbeam_nmpcfl_constrained": 0.3,
    "ballbeamthesis_nmpcfl_constrained": 0.3,
    "remusdiveturn_nmpcfl_case1": 1.0,
    "remus_linear_impc_case2": 1.0,
}

MODELS = {
    m.__name__: m
    for m in (
        *schema.PLANT_MODELS,
        *schema.CONTROLLER_MODELS.values(),
        schema.FLOptions,
        schema.TaylorOptions,
        schema.Constraints,
        schema.QPSection,
        schema.Simulation,
        schema.SetpointEntry,
        schema.ReferenceModelEntry,
        schema.DisturbanceEntry,
        schema.Output,
        schema.GuidanceSection,
        schema.Sensors,
        schema.SensorEntry,
        schema.Environment,
        schema.CurrentVariation,
        schema.Scenario,
    )
}


def _xml(tmp: Path) -> str:
    """The vehicle MJCF with another integrator (mass and inertia are overwritten from the parameters, so
    a different integrator is a model change the plant must load)."""
    src = Path(__file__).resolve().parents[2] / "assets" / "remus100.xml"
    text = src.read_text()
    assert 'integrator="Euler"' in text
    out = tmp / "remus100_implicit.xml"
    out.write_text(text.replace('integrator="Euler"', 'integrator="implicitfast"'))
    return json.dumps(str(out))


def _scenario(name: str, tmp: Path) -> str:
    if name in CUSTOM:
        path = tmp / f"{name}.toml"
        path.write_text(tomli_w.dumps(CUSTOM[name]))
        return str(path)
    return name


def _attr(obj, path: str):
    for p in path.split("."):
        obj = getattr(obj, p)
    return np.asarray(obj, dtype=float)


def _outcome(name: str, overrides: list[str], tmp: Path, quantity: str | None) -> tuple:
    """What a short loop gives: the recorded arrays and how it ended (or the build error)."""
    overrides = [o.replace("plant.xml=XML", f"plant.xml={_xml(tmp)}") for o in overrides]
    if name == "remus":
        return _plant_outcome(name, overrides, tmp)
    dur = DURATION.get(name)
    ov = ([f"simulation.duration={dur}"] if dur else []) + overrides
    try:
        cfg = load_scenario(_scenario(name, tmp), ov)
        if quantity is not None:
            return ("design", _attr(build(cfg).controller, quantity).tobytes())
        traj = run_config(cfg)
        end = "ok"
    except SimulationError as exc:
        traj, end = exc.trajectory, f"stopped: {exc.quantity}"
    except ScenarioError as exc:
        return ("error", str(exc).split(": ", 1)[-1])
    arrays = tuple(
        np.asarray(getattr(traj, a)).tobytes()
        for a in ("t", "y", "r", "u", "udot", "xhat", "x", "qp_solved", "qp_iterations", "qp_ok")
    )
    return (end, arrays, tuple(traj.qp_status), (traj.qp_time > 0).tobytes())  # which samples ran the solver


def _plant_outcome(name: str, overrides: list[str], tmp: Path) -> tuple:
    """The bare vehicle's options act on the plant: 0.5 s open loop with the fins at (+0.1, −0.1) rad."""
    from auvsim.registry import make_plant

    try:
        pl = dict(load_scenario(_scenario(name, tmp), overrides)["plant"])
        plant = make_plant(pl.pop("name"), **pl)
        plant.reset()
        ys = [plant.step(np.array([0.1, -0.1]), 0.05) for _ in range(10)]
    except (SimulationError, ScenarioError) as exc:
        return ("stopped", str(exc).split(": ", 1)[-1])
    return ("ok", np.asarray(ys).tobytes(), np.asarray(plant.state).tobytes())


def _all_fields() -> list[tuple[str, str]]:
    return [(m, f) for m, model in MODELS.items() for f in model.model_fields]


def test_every_schema_key_has_an_effect_case_or_a_reason() -> None:
    missing = [
        (m, f)
        for m, f in _all_fields()
        if (m, f) not in CASES
        and (m, f) not in ELSEWHERE
        and ("*", f) not in INFORMATIONAL
        and (m, f) not in INFORMATIONAL
    ]
    assert not missing, f"schema keys with no effect test and no documented reason: {missing}"
    stale = [k for k in CASES if k not in _all_fields()]
    assert not stale, f"cases for keys the schema no longer has: {stale}"


@pytest.mark.parametrize("key", sorted(CASES), ids=lambda k: f"{k[0]}.{k[1]}")
def test_key_takes_effect(key, tmp_path: Path) -> None:
    case = CASES[key]
    name, changes = case[0], case[1]
    base: list[str] = []
    quantity = None
    if len(case) >= 3:
        base, changes = case[1], case[2]
        quantity = case[3] if len(case) > 3 else None
    first = _outcome(name, base, tmp_path, quantity)
    assert first[0] != "error", f"the base of {key} does not build: {first[1]}"
    again = _outcome(name, base, tmp_path, quantity)
    assert again == first, f"{key}: the same scenario gave two different runs (the comparison would mean nothing)"
    changed = _outcome(name, [*base, *changes], tmp_path, quantity)
    assert changed != first, f"{key}: setting {changes} changed nothing"


def test_sweep_table_is_what_auvsim_sweep_runs() -> None:
    from auvsim.sweep import scenario_sweep

    raw = _read(SCENARIO_DIR / "tanks_impc_case1.toml")
    assert scenario_sweep("tanks_impc_case1") == {k: v for k, v in raw["sweep"].items()}


def test_output_keys_take_effect(tmp_path: Path, monkeypatch) -> None:
    from auvsim.cli import main

    monkeypatch.chdir(tmp_path)
    raw = copy.deepcopy(_read(SCENARIO_DIR / f"{SISO}.toml"))
    raw["simulation"]["duration"] = 1.0
    raw["output"] = {"dir": "results", "save": False}
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(raw))
    assert main(["run", str(path)]) == 0
    assert not (tmp_path / "results" / "s.npz").exists()  # save = false: no trajectory file
    raw["output"] = {"dir": "results", "save": True, "record": "r.rrd", "plot": "f.png"}
    path.write_text(tomli_w.dumps(raw))
    assert main(["run", str(path)]) == 0
    assert (tmp_path / "results" / "s.npz").exists()  # dir and save
    assert (tmp_path / "r.rrd").read_bytes()[:3] == b"RRF"  # record
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # plot
