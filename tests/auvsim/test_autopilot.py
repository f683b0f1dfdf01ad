"""The autopilot layer: one package of vehicle controllers below the envs, the old bench paths re-exported."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import auvsim.autopilot as ap
from auvsim.autopilot import base, laguerre, nmpc, pid
from auvsim.autopilot.peers import discrete_mpc, dompc, pycontrol
from auvsim.remus.params import RemusParams


def test_the_autopilots_import_nothing_of_envs_or_bench() -> None:
    code = (
        "import sys, auvsim.autopilot, auvsim.autopilot.nmpc, auvsim.autopilot.peers.discrete_mpc, "
        "auvsim.autopilot.peers.dompc, auvsim.autopilot.peers.pycontrol\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('auvsim.envs', 'auvsim.bench')))\n"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_old_paths_are_the_new_objects() -> None:
    import auvsim.bench.envelope as be
    import auvsim.bench.envs as bench_envs
    import auvsim.bench.nmpc_agent as na
    import auvsim.bench.vector_env as ve
    from auvsim.bench import peer_controllers
    from auvsim.bench.peer_controllers import discrete_mpc as old_dmpc
    from auvsim.bench.peer_controllers import dompc as old_dompc
    from auvsim.bench.peer_controllers import pycontrol as old_pyc
    from auvsim.envs import dmc

    assert old_dmpc is discrete_mpc and old_dompc is dompc and old_pyc is pycontrol
    assert peer_controllers.dompc is dompc
    for name in ("MPCAgent", "IMPCAgent", "MPC_TUNING", "MPC_PITCH_MAX", "MPC_PITCH_CONSTRAINT", "IMPC_TUNING"):
        assert getattr(bench_envs, name) is getattr(laguerre, name), name
    for name in ("PIDAgent", "EnvelopePIDAgent", "PID_TUNING", "PID_TASK_GAINS", "PID_ENVELOPE_GAINS"):
        assert getattr(bench_envs, name) is getattr(pid, name), name
    assert bench_envs.make_agent is ap.make_agent and bench_envs.AGENTS is ap.AGENTS
    assert bench_envs.RandomAgent is base.RandomAgent
    assert na.NMPCAgent is nmpc.NMPCAgent and na.NMPC_TUNING is nmpc.NMPC_TUNING
    assert ve.BatchPIDAgent is pid.BatchPIDAgent and ve.FLAT_SLICES is pid.FLAT_SLICES
    assert be.PitchProfileAgent is pid.PitchProfileAgent
    assert dmc.trim_point is base.trim_point
    assert dmc.DEFAULT_CONTROL_TIMESTEP == base.DEFAULT_CONTROL_TIMESTEP  # the agents' default is the env's


@pytest.mark.parametrize("name", ["mpc", "impc", "pid", "pid30"])
def test_make_agent_gives_an_agent_that_acts_on_an_observation(name: str) -> None:
    params = RemusParams()
    trim = base.trim_point(params)
    x = trim.state.copy()
    x[2] = 10.0
    obs = {k: v[0] for k, v in base.observation(x[None], trim.fins[None], np.array([12.0])).items()}
    agent = ap.make_agent(name, "depth", params, 0.05)
    assert isinstance(agent, ap.Agent)
    agent.reset(obs)
    u = agent.act(obs)
    assert u.shape == (2,) and np.all(np.abs(u) <= params.fin_max)


def test_make_agent_refuses_unknown_names_and_random_without_env() -> None:
    with pytest.raises(ValueError, match="unknown agent"):
        ap.make_agent("lqr", "depth", RemusParams())
    with pytest.raises(ValueError, match="needs env"):
        ap.make_agent("random", "depth", RemusParams())
