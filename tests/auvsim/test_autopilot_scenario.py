"""``[controller] type = "autopilot"``: the vehicle's autopilots (auvsim.autopilot) fly scenarios too."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.build import run_config
from auvsim.errors import ScenarioError
from auvsim.scenario import validate_scenario

#: a 10 m dive from the surface trim at constant heading, 40 s
DIVE = {
    "name": "autopilot_dive",
    "plant": {"name": "remus_mission", "outputs": ["z", "theta", "psi"]},
    "controller": {"type": "autopilot", "agent": "pid", "task": "depth"},
    "simulation": {"duration": 40.0, "dt": 0.05, "setpoint": [{"t": 0.0, "r": [10.0, 0.0, 0.0]}]},
}


def test_the_bench_pid_flies_a_dive_scenario() -> None:
    traj = run_config(validate_scenario(DIVE))
    z, psi = traj.y[0], traj.y[2]
    assert z[0] < 0.5 and abs(z[-1] - 10.0) < 1.0  # measured: 0.674 m from 10 m at 40 s (rise 33 s)
    assert np.max(z) < 10.5  # no overshoot past the band
    assert np.max(np.abs(psi)) < 0.1  # the heading held
    assert np.max(np.abs(traj.u)) <= math.radians(15.0) + 1e-12  # within the fins' travel


def test_an_autopilot_needs_a_vehicle_and_its_target_output() -> None:
    extruder = {**DIVE, "plant": {"name": "extruder"}}
    extruder["simulation"] = {**DIVE["simulation"], "setpoint": [{"t": 0.0, "r": [1.0, 1.0]}]}
    with pytest.raises(ScenarioError, match="flies a REMUS vehicle"):
        run_config(validate_scenario(extruder))
    no_psi = {**DIVE, "plant": {"name": "remus_mission", "outputs": ["z", "theta"]}}
    no_psi["controller"] = {**DIVE["controller"], "task": "heading"}
    no_psi["simulation"] = {**DIVE["simulation"], "setpoint": [{"t": 0.0, "r": [10.0, 0.0]}]}
    with pytest.raises(ScenarioError, match="'psi'"):
        run_config(validate_scenario(no_psi))
    with pytest.raises(ScenarioError, match="agent"):
        validate_scenario({**DIVE, "controller": {**DIVE["controller"], "agent": "lqr"}})


def test_agent_and_task_take_effect() -> None:
    """Another agent, or another task's tuning and target, flies the same scenario differently."""
    short = {**DIVE, "simulation": {**DIVE["simulation"], "duration": 10.0}}
    base = run_config(validate_scenario(short))
    for key, value in (("agent", "pid30"), ("task", "heading")):
        other = run_config(validate_scenario({**short, "controller": {**short["controller"], key: value}}))
        assert not np.array_equal(other.u, base.u), key
