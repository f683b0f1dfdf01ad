"""The pitch envelope of the depth tasks: ``pid30`` holds it, the frontier's pitch and return grow with the
pitch authority, and the trajectory optimum is a feasible profile that starts as ``pid30`` flies."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "disable")

import numpy as np
import pytest

pytest.importorskip("dm_control")

from auvsim.bench.envelope import PitchProfileAgent, bench_envelope, format_envelope, pitch_frontier, pitch_optimum
from auvsim.bench.envs import MPC_PITCH_MAX, EnvelopePIDAgent, PIDAgent, run_episode
from auvsim.envs.dmc import load
from auvsim.remus.params import RemusParams

#: the transit to the new depth is over within 10–12 s on the bench seeds, so 15 s episodes hold every pitch peak
TRANSIT_SECONDS = 15.0
#: the optimiser's start profile is pid30's own pitch command sampled at its knots and linear between them; on
#: depth seed 1 over 15 s it flies to within 0.01 of pid30's return (measured 0.004 with 0.5 s knots)
START_RETURN_TOL = 0.05


def _episode(task: str, seed: int, agent) -> dict:
    return run_episode(load("remus", task, environment_kwargs={"time_limit": TRANSIT_SECONDS}, random=seed), agent)


@pytest.mark.parametrize("task", ["depth", "depth_current"])
def test_pid30_holds_the_envelope_the_pid_leaves(task: str) -> None:
    """On the bench seeds pid30's true pitch stays within 30°; the bench's pid passes it on seed 1 (32.5°)."""
    for seed in (0, 1, 2):
        assert _episode(task, seed, EnvelopePIDAgent(task))["max_abs_pitch"] <= MPC_PITCH_MAX
    assert _episode(task, 1, PIDAgent(task))["max_abs_pitch"] > math.radians(32.0)


def test_frontier_pitch_and_return_grow_with_the_pitch_authority() -> None:
    rows = pitch_frontier(
        tasks=("depth",),
        seeds=(1,),
        mpc_limits_deg=(27.5, 31.5),
        pid_limits_deg=(26.0, 30.0),
        episode_seconds=15.0,
        pid30=False,
    )
    assert [(r["agent"], r["limit_deg"]) for r in rows] == [("mpc", 27.5), ("mpc", 31.5), ("pid", 26.0), ("pid", 30.0)]
    for lo, hi in (rows[0:2], rows[2:4]):
        assert hi["max_abs_pitch_deg"] > lo["max_abs_pitch_deg"]
        assert hi["seed_mean_return"] > lo["seed_mean_return"]
    for r in rows:
        assert r["within_envelope"] == (r["max_abs_pitch_deg"] <= 30.0)
        assert r["returns"] == [r["seed_mean_return"]] and r["seeds"] == [1]
    assert not rows[1]["within_envelope"] and rows[0]["within_envelope"]  # 31.5° lets the MPC past 30°
    with pytest.raises(ValueError, match="depth tasks"):
        pitch_frontier(tasks=("heading",))


def test_pitch_optimum_is_feasible_and_no_worse_than_its_start() -> None:
    res = pitch_optimum("depth", 1, max_evaluations=12, episode_seconds=TRANSIT_SECONDS, horizon=6.0)
    assert res["max_abs_pitch_deg"] <= 30.0
    assert res["return"] >= res["start_return"]
    assert res["start_return"] == pytest.approx(res["reference"]["pid30"], abs=START_RETURN_TOL)
    assert len(res["knots_s"]) == len(res["pitch_command_deg"]) == 13
    assert res["evaluations"] >= 12
    assert set(res["reference"]) == {"mpc", "pid", "pid30"}
    # the profile it reports flies to the return and pitch it reports (the episode is deterministic)
    agent = PitchProfileAgent("depth", RemusParams(), 0.05, res["knots_s"], np.radians(res["pitch_command_deg"]))
    replay = _episode("depth", 1, agent)
    assert replay["return"] == pytest.approx(res["return"], rel=1e-12)
    assert math.degrees(replay["max_abs_pitch"]) == pytest.approx(res["max_abs_pitch_deg"], rel=1e-12)
    with pytest.raises(ValueError, match="depth tasks"):
        pitch_optimum("path", 0)
    with pytest.raises(ValueError, match="knot_spacing"):
        pitch_optimum("depth", 0, knot_spacing=0.0)


def test_bench_envelope_summary_reads_its_frontier() -> None:
    res = bench_envelope(seeds=(1,), episode_seconds=10.0)
    assert [s["task"] for s in res["summary"]] == ["depth", "depth_current"]
    for s in res["summary"]:
        mine = [r for r in res["frontier"] if r["task"] == s["task"]]
        inside = [r["seed_mean_return"] for r in mine if r["within_envelope"]]
        assert s["best_within_return"] == max(inside)
        # the rows run the MPC's limits, the PID's, then pid30: the first is the bench's MPC (27°), the one
        # before pid30 the bench's PID (30°)
        assert [r["agent"] for r in mine] == ["mpc"] * 5 + ["pid"] * 4 + ["pid30"]
        assert (mine[0]["limit_deg"], mine[-2]["limit_deg"], mine[-1]["limit_deg"]) == (27.0, 30.0, 28.0)
        assert s["mpc_return"] == mine[0]["seed_mean_return"]
        assert s["pid_return"] == mine[-2]["seed_mean_return"]
    text = format_envelope(res, terminal=False)
    assert text.startswith("[envelope: frontier]") and "[envelope: summary]" in text
    # returns to 0.1 (the families differ by tenths; the bench's 4 significant digits would show 1102 and 1103)
    assert f"{res['frontier'][0]['seed_mean_return']:.1f}" in text


def test_bench_flags_name_the_benchmarks_they_apply_to(capsys) -> None:
    from auvsim.cli import main

    assert main(["bench", "qp", "--hydrodynamics", "fossen"]) == 2
    assert "applies to `bench envs` and `bench envelope` only" in capsys.readouterr().err


def test_at_envelope_interpolates_between_the_rows_that_bracket_30_degrees() -> None:
    from auvsim.bench.envelope import _at_envelope

    rows = [{"max_abs_pitch_deg": p, "seed_mean_return": r} for p, r in ((33.0, 120.0), (29.0, 100.0), (31.0, 110.0))]
    assert _at_envelope(rows) == pytest.approx(105.0, abs=1e-12)  # halfway between 29° and 31°
    assert math.isnan(_at_envelope(rows[:1]))  # one row above 30°: nothing brackets it
    assert math.isnan(_at_envelope([]))
