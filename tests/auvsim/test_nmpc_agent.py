"""The bench's shooting NMPC on the depth tasks (agent ``nmpc``, :mod:`auvsim.bench.nmpc_agent`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.bench.envs import EnvelopePIDAgent, make_agent, run_episode
from auvsim.bench.nmpc_agent import NMPC_TUNING, NMPCAgent
from auvsim.envs.dmc import load
from auvsim.remus.fossen import FossenParams
from auvsim.remus.params import RemusParams

#: the current estimate's error, m/s: at the start exact to round-off (measured 7e-16); refined every 0.25 s in a
#: constant current it wanders by the model's error (measured ≤ 0.0064 over 4 s); in the Gauss–Markov current of
#: seed 2 over 10 s the refined estimate's mean error is 0.023 against the held one's 0.060 (measured)
CURRENT_START_TOL, CURRENT_CONSTANT_TOL, CURRENT_TRACKING_RATIO = 1e-12, 0.02, 0.5
#: the NMPC's prediction (RK4 at 0.1 s, the policy closed at 0.1 s) against the MuJoCo plant flying the same
#: candidate at its 0.05 s control step (fins slewed per 0.01 s physics step), over 5 s of a pitch-over to 28°:
#: measured 0.017 m and 0.19° on seed 2 (the 0.3° of pitch the NMPC keeps below 30° covers this error)
PRED_TOL_Z, PRED_TOL_TH_DEG = 0.03, 0.3
#: the same for the heading in a 60° turn (heading seed 2, 5 s): measured 0.45°
TURN_PRED_TOL_DEG = 1.0


@pytest.mark.parametrize("task", ["depth", "heading", "path", "depth_current"])
def test_switch_at_zero_is_pid30(task):
    """With t_s = 0 as the only candidate the NMPC flies pid30's law: the same episode to round-off."""
    p = RemusParams()
    base = {"switch_max": 0.0, "horizon": 1.0, "tail_gains": NMPC_TUNING[task]["tail_gains"][:1]}  # the PID's
    if task in ("depth", "depth_current"):
        tu = {**base, "holds_deg": (28.0,), "hold_gains": ((2.0, 1.5),)}
    else:
        tu = {**base, "rate_holds_deg": (8.0,), "rate_gains": (1.0,)}
    env = load("remus", task, task_kwargs={"params": p}, random=2, environment_kwargs={"time_limit": 8.0})
    got = run_episode(env, NMPCAgent(task, p, tuning=tu))
    env.task.random.seed(2)
    want = run_episode(env, EnvelopePIDAgent(task, p))
    assert got["return"] == pytest.approx(want["return"], abs=1e-9)
    np.testing.assert_allclose(got["errors"], want["errors"], atol=1e-9)


def test_prediction_matches_the_plant():
    """One solve at t = 0, then the chosen candidate flown closed-loop for 5 s: the plant follows the prediction."""
    p = RemusParams()
    env = load("remus", "depth", task_kwargs={"params": p}, random=2, environment_kwargs={"time_limit": 5.0})
    agent = NMPCAgent("depth", p, tuning={"replan": 5.0})
    ts = env.reset()
    agent.reset(ts.observation)
    o = ts.observation
    S0 = np.array([0.0, 0.0, o["depth"][0], agent.phi, o["pitch"][0], o["heading"][0], *o["velocity"]])
    fins0 = np.asarray(o["fins"], dtype=float)
    zs, ths = [], []
    while not ts.last():
        ts = env.step(agent.act(ts.observation))
        zs.append(float(ts.observation["depth"][0]))
        ths.append(float(ts.observation["pitch"][0]))
    assert agent.solves == 1
    hold, _, _, ts_switch, _, _ = agent.candidate
    assert hold > 0 and ts_switch > 0  # a pitch-over, not pid30
    agent.iz = 0.0
    _, traj = agent.rollout(np.array(agent.candidate)[:, None], S0, fins0, keep=True)
    n = len(zs) // 2  # prediction step 0.1 s = 2 control steps
    pz, pth = traj[0, 2, :n], traj[0, 4, :n]
    assert np.max(np.abs(pz - np.array(zs)[1::2][:n])) < PRED_TOL_Z
    assert math.degrees(np.max(np.abs(pth - np.array(ths)[1::2][:n]))) < PRED_TOL_TH_DEG
    assert max(abs(t) for t in ths) > math.radians(20.0)  # the comparison covers the pitch-over


def test_nmpc_holds_the_envelope_and_leads_pid30_on_a_climb():
    """Seed 2 (a 4.5 m climb), the first 16 s: |θ| ≤ 30° and a return no lower than pid30's on the same episode."""
    p = RemusParams()
    env = load("remus", "depth", task_kwargs={"params": p}, random=2, environment_kwargs={"time_limit": 16.0})
    got = run_episode(env, NMPCAgent("depth", p))
    env.task.random.seed(2)
    base = run_episode(env, EnvelopePIDAgent("depth", p))
    assert got["max_abs_pitch"] <= math.radians(30.0)
    assert got["return"] > base["return"]


def test_nmpc_refuses_bad_settings():
    p = RemusParams()
    with pytest.raises(ValueError, match="defined on depth, depth_current, heading, path"):
        make_agent("nmpc", "swim", p)
    with pytest.raises(ValueError, match="multiple of the control step"):
        NMPCAgent("depth", p, tuning={"replan": 0.07})
    with pytest.raises(ValueError, match=r"unknown NMPC tuning key\(s\) \['pitch_max'\]"):
        NMPCAgent("depth", p, tuning={"pitch_max": 0.5})  # a misspelt key is refused, not ignored
    with pytest.raises(ValueError, match=r"unknown NMPC tuning key\(s\) \['holds_deg'\]"):
        NMPCAgent("heading", p, tuning={"holds_deg": (20.0,)})  # the depth tasks' key on a turn task


def test_nmpc_path_leads_the_pid():
    """The first 12 s of seed 1 of ``path`` (a 9 m cross-track start): above the PID, within 30° of pitch."""
    p = RemusParams()
    env = load("remus", "path", task_kwargs={"params": p}, random=1, environment_kwargs={"time_limit": 12.0})
    got = run_episode(env, NMPCAgent("path", p))
    env.task.random.seed(1)
    base = run_episode(env, make_agent("pid", "path", p))
    assert got["max_abs_pitch"] <= math.radians(30.0)
    assert got["return"] > base["return"]


def test_turn_prediction_matches_the_plant():
    """``heading``, seed 2 (a 60° turn in 5 s): one solve, the chosen candidate flown for 5 s, the plant's heading
    within TURN_PRED_TOL_DEG of the prediction."""
    p = RemusParams()
    env = load("remus", "heading", task_kwargs={"params": p}, random=2, environment_kwargs={"time_limit": 5.0})
    agent = NMPCAgent("heading", p, tuning={"replan": 5.0})
    ts = env.reset()
    agent.reset(ts.observation)
    S0, fins0 = agent._state(ts.observation), np.asarray(ts.observation["fins"], dtype=float)
    psi = []
    while not ts.last():
        ts = env.step(agent.act(ts.observation))
        psi.append(float(ts.observation["heading"][0]))
    agent.iz = 0.0  # the rollout starts from the integral the solve saw
    _, traj = agent.rollout(np.array(agent.candidate)[:, None], S0, fins0, keep=True)
    n = len(psi) // 2
    d = traj[0, 5, :n] - np.array(psi)[1::2][:n]
    d = d - 2 * math.pi * np.round(d / (2 * math.pi))
    assert math.degrees(abs(psi[-1] - psi[0])) > 45.0  # the comparison covers the turn
    assert math.degrees(np.max(np.abs(d))) < TURN_PRED_TOL_DEG


def test_nmpc_runs_on_fossen():
    p = FossenParams()
    env = load("remus", "depth", task_kwargs={"params": p}, random=0, environment_kwargs={"time_limit": 4.0})
    res = run_episode(env, make_agent("nmpc", "depth", p))
    assert np.isfinite(res["return"]) and res["max_abs_pitch"] <= math.radians(30.0)


def _current_errors(sigma: float, gain: float, seconds: float) -> tuple[float, list[float], NMPCAgent]:
    p = RemusParams()
    kw = {"params": p, "current_sigma": sigma}
    env = load("remus", "depth_current", task_kwargs=kw, random=2, environment_kwargs={"time_limit": seconds})
    agent = NMPCAgent("depth_current", p, tuning={"current_gain": gain})
    ts = env.reset()
    agent.reset(ts.observation)
    cur = env.physics.current
    start = float(np.max(np.abs(agent.current - cur.velocity(0.0))))
    errs, k = [], 0
    while not ts.last():
        ts = env.step(agent.act(ts.observation))
        k += 1
        errs.append(float(np.max(np.abs(agent.current - cur.velocity(k * 0.05)))))
    return start, errs, agent


def test_current_estimate_at_the_start_is_the_current():
    start, errs, agent = _current_errors(0.0, 0.3, 4.0)
    assert start < CURRENT_START_TOL
    assert agent.solves == 16 and max(errs) < CURRENT_CONSTANT_TOL
    p = RemusParams()
    env = load("remus", "depth", task_kwargs={"params": p}, random=2)
    still = NMPCAgent("depth", p)
    still.reset(env.reset().observation)
    assert still.current is None  # still water: the still-water prediction


def test_refined_current_tracks_a_varying_current():
    _, held, _ = _current_errors(0.05, 0.0, 10.0)
    _, refined, _ = _current_errors(0.05, 0.3, 10.0)
    assert np.mean(refined) < CURRENT_TRACKING_RATIO * np.mean(held)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["depth", "path", "depth_current"])
def test_nmpc_beats_the_pid_on_the_bench_seeds(task):
    """The goal where the NMPC meets it: a higher mean return than ``pid`` on seeds 0, 1, 2 with |θ| ≤ 30°, no seed
    more than 2 % below (4–5 minutes per task)."""
    from auvsim.bench.envs import bench_envs

    rows = {r["agent"]: r for r in bench_envs(agents=("nmpc", "pid"), tasks=(task,))["envs"]}
    nmpc, pid = rows["nmpc"], rows["pid"]
    assert nmpc["seed_mean_return"] > pid["seed_mean_return"]
    assert nmpc["max_abs_pitch_deg"] <= 30.0
    assert all(a >= 0.98 * b for a, b in zip(nmpc["returns"], pid["returns"], strict=True))
