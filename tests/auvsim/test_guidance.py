"""LOS/ILOS waypoint guidance (auvsim.guidance): convergence against analytic steady states, leg switching and
path metrics on a hand-computed case, the heading wrap, bad [guidance] input, and the shipped lawnmower mission.

The convergence tests fly a kinematic vehicle written here (independent of the REMUS model): constant speed U
through the water, a first-order heading response ψ̇ = (ψ_d − ψ)/T to the guidance's set-point, and a constant
current V_c perpendicular to the leg, integrated by an explicit small-step loop.
"""

from __future__ import annotations

import math
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import tomli_w
from bad_input import scenario_file

from auvsim import runner
from auvsim.build import build, run_config, run_spec
from auvsim.cli import main
from auvsim.guidance import PATH_ROWS, Guidance, path_metrics, wrap_angle
from auvsim.scenario import SCENARIO_DIR, _read, load_scenario
from auvsim.trajectory import Trajectory

#: kinematic vehicle: speed through the water (m/s), heading time constant (s), cross current (m/s)
U, T_HEADING, V_C = 1.5, 2.0, 0.3
#: guidance sample (s) and integration sub-steps per sample
DT, SUBSTEPS = 0.05, 10
#: the steady state is an exact equilibrium of the sampled loop (all rates vanish there, whatever the step), so
#: after the transient has decayed (e^-20 and smaller at the times simulated) the residual is rounding and the
#: slowest mode's tail: 1 mm
STEADY_TOL = 1e-3


class _Vehicle:
    """Position (x, y) NED, heading ψ (continuous); ẋ = U cos ψ + c_x, ẏ = U sin ψ + c_y, ψ̇ = (ψ_d − ψ)/T."""

    def __init__(self, x: float, y: float, psi: float, current: tuple[float, float]) -> None:
        self.x, self.y, self.psi = x, y, psi
        self.cx, self.cy = current

    def position(self) -> tuple[float, float]:
        return self.x, self.y

    def advance(self, psi_d: float, dt: float) -> None:
        h = dt / SUBSTEPS
        for _ in range(SUBSTEPS):
            self.x += h * (U * math.cos(self.psi) + self.cx)
            self.y += h * (U * math.sin(self.psi) + self.cy)
            self.psi += h * (psi_d - self.psi) / T_HEADING


def _fly(g: Guidance, v: _Vehicle, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the loop; returns the guidance log (len(PATH_ROWS), K), the heading set-points and headings (K,)."""
    g.reset()
    K = round(duration / DT) + 1
    psi_d, psi = np.zeros(K), np.zeros(K)
    for k in range(K):
        psi[k] = v.psi
        r = g.reference(k * DT, np.array([v.psi]), None)
        psi_d[k] = r[0]
        v.advance(r[0], DT)
    return g.log(K), psi_d, psi


def _leg_guidance(law: str, kappa: float = 0.0, lookahead: float = 20.0, **kw) -> tuple[Guidance, _Vehicle]:
    # a 5 km leg due north; the current sets east (+y), i.e. toward positive cross-track error
    v = _Vehicle(0.0, 10.0, 0.0, (0.0, V_C))
    g = Guidance(
        [[0.0, 0.0], [5000.0, 0.0]],
        lookahead=lookahead,
        acceptance_radius=5.0,
        base=lambda t: np.zeros(1),
        psi_index=0,
        law=law,
        kappa=kappa,
        position=v.position,
        **kw,
    )
    return g, v


def test_los_under_a_cross_current_settles_at_the_analytic_offset() -> None:
    # steady state: ė = U sin(ψ − π_p) + V_c = 0 with ψ − π_p = −atan(e/Δ) ⇒ sin(atan(e/Δ)) = V_c/U
    # ⇒ e_ss = Δ tan(asin(V_c/U)), on the side the current pushes to (+)
    delta = 20.0
    g, v = _leg_guidance("los", lookahead=delta)
    log, _, _ = _fly(g, v, 600.0)
    e_ss = delta * math.tan(math.asin(V_C / U))
    assert e_ss == pytest.approx(4.0825, abs=1e-4)  # 20 tan(asin 0.2): the number the test is about
    assert log[0, -1] == pytest.approx(e_ss, abs=STEADY_TOL)
    # and it is a steady state, not a pass through that value
    assert np.ptp(log[0, -2000:]) < STEADY_TOL


def test_ilos_under_a_cross_current_removes_the_offset() -> None:
    delta, kappa = 20.0, 0.5
    g, v = _leg_guidance("ilos", kappa=kappa, lookahead=delta)
    log, _, _ = _fly(g, v, 1500.0)
    assert abs(log[0, -1]) < STEADY_TOL
    assert np.max(np.abs(log[0, -2000:])) < STEADY_TOL
    # the integral holds the crab angle: κ y_int = Δ tan(asin(V_c/U)) (the same equilibrium with e = 0)
    assert kappa * log[6, -1] == pytest.approx(delta * math.tan(math.asin(V_C / U)), abs=STEADY_TOL)
    # the heading set-point is crabbed into the current by asin(V_c/U)
    assert log[5, -1] == pytest.approx(-math.asin(V_C / U), abs=1e-4)


def test_without_current_both_laws_converge_to_the_leg() -> None:
    for law, kappa in (("los", 0.0), ("ilos", 0.5)):
        g, v = _leg_guidance(law, kappa=kappa)
        v.cy = 0.0
        log, _, _ = _fly(g, v, 800.0)
        assert abs(log[0, -1]) < STEADY_TOL, law


def _scripted(
    points: list[tuple[float, float]], waypoints, radius: float = 2.0, lookahead: float = 5.0
) -> tuple[Guidance, np.ndarray, list]:
    """Guidance driven through given positions at t = 0, 1, 2, …; returns it, its log and the set-points."""
    it = iter(points)
    pos = [(0.0, 0.0)]

    def position() -> tuple[float, float]:
        return pos[0]

    g = Guidance(
        waypoints,
        lookahead=lookahead,
        acceptance_radius=radius,
        base=lambda t: np.zeros(1),
        psi_index=0,
        law="los",
        position=position,
    )
    refs = []
    for k in range(len(points)):
        pos[0] = next(it)
        refs.append(g.reference(float(k), np.zeros(1), None)[0])
    return g, g.log(len(points)), refs


def test_leg_switching_and_metrics_on_a_hand_computed_case() -> None:
    # legs (0,0)→(10,0) (north) and (10,0)→(10,10) (east), total 20 m, R = 2 m, Δ = 5 m
    pts = [(0.0, 1.0), (5.0, -1.0), (9.0, 0.5), (10.5, 9.0)]
    g, log, refs = _scripted(pts, [[0, 0], [10, 0], [10, 10]])
    # t=0: leg 0, s = 0, e = +1 (east of a northbound leg); t=1: s = 5, e = −1
    # t=2: 1.118 m from (10, 0) ≤ R → leg 1 (π_p = 90°), from (10, 0): s = 0.5, e = −dx sin π_p + dy cos π_p = 1
    # t=3: 1.118 m from (10, 10) → the last waypoint is reached; on leg 1: s = 9, e = −0.5
    np.testing.assert_allclose(log[0], [1.0, -1.0, 1.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(log[2], [0, 0, 1, 2])
    np.testing.assert_allclose(log[1], [0.0, 5 / 20, 10.5 / 20, 1.0], atol=1e-12)
    # the LOS course χ_d = π_p − atan(e/Δ)
    np.testing.assert_allclose(
        refs, [-math.atan(1 / 5), math.atan(1 / 5), math.pi / 2 - math.atan(1 / 5), math.pi / 2 + math.atan(0.5 / 5)]
    )
    # the look-ahead point: Δ ahead of the projection on the leg
    np.testing.assert_allclose(log[3:5, 0], [5.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(log[3:5, 2], [10.0, 5.5], atol=1e-12)
    m = path_metrics(np.arange(4.0), log, 2)
    assert m["completion_time"] == 3.0 and m["completed"]
    assert m["cross_track_rms"] == pytest.approx(math.sqrt((1 + 1 + 1 + 0.25) / 4))
    assert m["cross_track_max"] == 1.0
    assert m["along_track_progress"] == 1.0
    assert g.completion_time == 3.0


def test_a_waypoint_passed_wide_switches_by_along_track_and_the_last_one_must_be_inside_the_circle() -> None:
    # t=1 passes the end of leg 0 3.16 m from (10, 0) (outside R = 2): switched by the along-track test
    # t=2, t=3 pass (10, 10) 4 m to the east: outside the circle, so the mission is not complete
    pts = [(0.0, 0.0), (11.0, 3.0), (14.0, 10.0), (14.0, 12.0)]
    _, log, _ = _scripted(pts, [[0, 0], [10, 0], [10, 10]])
    np.testing.assert_allclose(log[2], [0, 1, 1, 1])
    m = path_metrics(np.arange(4.0), log, 2)
    assert m["completion_time"] is None and not m["completed"]
    # the cross-track statistics cover the whole run when it was not completed; at t=1 the vehicle is on leg 1
    # already, 1 m to port of it (from (10, 0): dx = 1, dy = 3, e = −dx sin 90° + dy cos 90° = −1)
    np.testing.assert_allclose(log[0], [0.0, -1.0, -4.0, -4.0], atol=1e-12)
    assert m["cross_track_max"] == pytest.approx(4.0)
    # progress: leg 0 (10 m) + the along-track 10 m of leg 1 clipped to its length: the path's end was passed
    assert m["along_track_progress"] == pytest.approx(1.0)


def test_heading_set_point_is_the_shortest_turn_from_the_continuous_heading() -> None:
    # a southbound leg (π_p = π), on it: χ_d = π; the vehicle's heading output counts turns
    g = Guidance(
        [[10.0, 0.0], [0.0, 0.0]],
        lookahead=5.0,
        acceptance_radius=1.0,
        base=lambda t: np.zeros(1),
        psi_index=0,
        law="los",
        position=lambda: (5.0, 0.0),
    )
    for psi in (3 * math.pi, -math.pi + 0.01, math.pi - 0.01, 7 * math.pi + 0.3, -5 * math.pi - 0.2):
        g.reset()
        psi_d = g.reference(0.0, np.array([psi]), None)[0]
        assert abs(psi_d - psi) <= math.pi + 1e-12
        assert wrap_angle(psi_d - math.pi) == pytest.approx(0.0, abs=1e-12)  # the same direction as χ_d
        assert psi_d - psi == pytest.approx(wrap_angle(math.pi - psi), abs=1e-12)


def test_lawnmower_turns_give_no_2pi_jump_and_the_turn_rate_bounds_the_set_point() -> None:
    # a kinematic lawnmower with 180° turns flown from a heading already 2 turns round (ψ = 4π)
    wps = [[0, 0], [100, 0], [100, 30], [0, 30], [0, 60], [100, 60]]
    for rate in (None, math.radians(6.0)):
        v = _Vehicle(0.0, 0.0, 4 * math.pi, (0.0, 0.0))
        g = Guidance(
            wps,
            lookahead=15.0,
            acceptance_radius=5.0,
            base=lambda t: np.zeros(1),
            psi_index=0,
            law="ilos",
            kappa=0.3,
            position=v.position,
            turn_rate=rate,
        )
        _, psi_d, psi = _fly(g, v, 500.0)
        assert g.completion_time is not None
        jumps = np.abs(np.diff(psi_d))
        if rate is None:
            assert jumps.max() < math.pi  # leg switches jump by ≤ 90° + atan, never by 2π
        else:
            assert jumps.max() <= rate * DT + 1e-12
        # the error the heading controller sees is a turn of at most half a revolution, and the vehicle
        # really turned: it ends heading north on the last leg, counted from where it started (4π)
        assert np.all(np.abs(psi_d - psi) <= math.pi + 1e-12)
        assert wrap_angle(psi[-1]) == pytest.approx(0.0, abs=0.05)
        assert abs(psi[-1] - 4 * math.pi) < 2 * math.pi


# ------------------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("doc", "key", "expected"),
    [
        ({"guidance.waypoints": [[0.0, 0.0]]}, "[guidance.waypoints]", "at least two waypoints"),
        ({"guidance.waypoints": [[0.0, 0.0], [1.0]]}, "[guidance.waypoints]", "[x, y] or [x, y, z]"),
        ({"guidance.waypoints": [[0.0, 0.0], [50.0, float("nan")]]}, "[guidance.waypoints]", "NaN"),
        ({"guidance.waypoints": [[0.0, 0.0], [float("inf"), 0.0]]}, "[guidance.waypoints]", "finite"),
        ({"guidance.waypoints": [[0.0, 0.0], [50.0, 0.0], [55.0, 0.0]]}, "[guidance.waypoints]", "5 m apart"),
        ({"guidance.waypoints": [[0.0, 0.0, 5.0], [50.0, 0.0, -1.0]]}, "[guidance.waypoints]", "above the surface"),
        ({"guidance.lookahead": 0.0}, "[guidance.lookahead]", "> 0"),
        ({"guidance.lookahead": -5.0}, "[guidance.lookahead]", "> 0"),
        ({"guidance.acceptance_radius": float("nan")}, "[guidance.acceptance_radius]", "NaN"),
        ({"guidance.kappa": None}, "[guidance.kappa]", "needs kappa"),
        ({"guidance.law": "los"}, "[guidance.kappa]", "not used"),
        ({"guidance.law": "pure_pursuit"}, "[guidance.law]", "expected one of"),
        ({"guidance.turn_rate": "5 deg"}, "[guidance.turn_rate]", "deg/s"),
        ({"guidance.bogus": 1}, "[guidance.bogus]", "unknown key"),
        ({"plant.outputs": ["z", "theta"], "controller.Q": [1.0, 1.0]}, "[plant.outputs]", "'psi'"),
    ],
)
def test_bad_guidance_input_is_exit_2_before_the_run(doc, key, expected, tmp_path, capsys) -> None:
    path = _file(tmp_path, doc)
    refused = AssertionError("the closed loop started on an input that should have been refused")
    with mock.patch.object(runner, "_run", side_effect=refused):
        assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for needle in (key, expected):
        assert needle in err, f"{needle!r} not in {err!r}"


def test_guidance_on_a_plant_without_position_is_refused(tmp_path, capsys) -> None:
    raw = _read(SCENARIO_DIR / "extruder_cmpc_case6.toml")
    raw["guidance"] = {"law": "los", "lookahead": 10.0, "acceptance_radius": 1.0, "waypoints": [[0, 0], [10, 0]]}
    path = tmp_path / "e.toml"
    path.write_text(tomli_w.dumps(raw))
    assert main(["show", str(path)]) == 2
    err = capsys.readouterr().err
    assert "[guidance]" in err and "horizontal position" in err and "Traceback" not in err


# ------------------------------------------------------------------------------------- the shipped mission
#: measured on remus_impc_lawnmower: cross-track RMS 4.21 m, max 9.97 m, completed at 211.85 s. The RMS is set by
#: the corners: at each switch the new leg's cross-track error starts at about the acceptance radius (10 m) and
#: decays in ≈ 20 s; 5 m bounds it with 20 % margin and fails if the guidance or the heading loop degrades (with
#: the rudder chattering at ±15°, the unlimited set-point, it was measured at 3.3–4.9 m *and* with sustained fin
#: oscillation, which the fin check below catches).
LAWNMOWER_RMS_BOUND = 5.0
#: the largest error is the jump at a switch: the acceptance radius, plus 1 % for the sample's motion
LAWNMOWER_MAX_BOUND = 10.1
#: after the descent (t > 75 s: the reference model's dive at ≤ 0.15 m/s enters the band for good at 69.2 s) the
#: depth stays within ±5 cm of 5 m
DEPTH_BAND = 0.05
#: no 10 s window after the descent shows more than 12° of rudder peak to peak (measured 9.3°, in a turn at the
#: 5°/s set-point rate; the ±15° chatter of an IMPC asked for the unlimited 90° step is 30°)
RUDDER_P2P_DEG = 12.0


def test_the_lawnmower_mission_completes_and_round_trips(tmp_path) -> None:
    spec = build(load_scenario("remus_impc_lawnmower"))
    traj = run_spec(spec)
    m = traj.metrics()["path"]
    assert m["completed"] and m["completion_time"] is not None and m["completion_time"] < 230.0
    assert m["along_track_progress"] == 1.0
    assert m["cross_track_rms"] < LAWNMOWER_RMS_BOUND
    assert m["cross_track_max"] < LAWNMOWER_MAX_BOUND
    t, z = traj.t, traj.y[0]
    assert np.all(np.abs(z[t > 75] - 5.0) < DEPTH_BAND)
    w = round(10.0 / (t[1] - t[0]))
    rudder = np.degrees(traj.u[0])
    i0 = int(np.searchsorted(t, 40.0))
    assert max(np.ptp(rudder[i : i + w]) for i in range(i0, t.size - w, w // 4)) < RUDDER_P2P_DEG
    assert traj.names["path"] == list(PATH_ROWS)
    assert traj.meta["guidance"]["legs"] == 4
    # the guidance record goes with the trajectory: the metrics are the same after an .npz round trip
    back = Trajectory.load(traj.save(tmp_path / "lm.npz"))
    assert back.metrics()["path"] == traj.metrics()["path"]
    np.testing.assert_array_equal(back.path, traj.path)


def test_the_recorded_set_point_is_what_the_controller_got() -> None:
    cfg = load_scenario("remus_impc_lawnmower", ["simulation.duration=20.0"])
    spec = build(cfg)
    seen: list[np.ndarray] = []
    step = spec.controller.step

    def spy(meas, r):
        seen.append(np.array(r, dtype=float))
        return step(meas, r)

    spec.controller.step = spy
    traj = run_spec(spec)
    np.testing.assert_array_equal(np.array(seen).T, traj.r)
    # ψ_d is the guidance's (not the schedule's 0); z is the schedule's 5 m smoothed by the reference model
    # remus_impc_dive10 gives the mission (from 0 m at rest, rising), θ the schedule's
    assert np.any(traj.r[2] != 0.0)
    assert traj.r[0, 0] == 0.0 and np.all(np.diff(traj.r[0]) >= 0.0) and 0.0 < traj.r[0, -1] < 5.0


#: LOS's steady offset on the 100 m legs in the 0.3 m/s cross current: Δ·tan(asin(V_c/U)) = 25·tan(asin(0.3/1.48))
#: = 5.2 m (the kinematic result above; measured on the vehicle with law = "los": 5.3 and 5.8 m)
LOS_OFFSET = 25.0 * math.tan(math.asin(0.3 / 1.48))
#: ILOS (κ = 1 m/s) at the end of the long legs: measured 1.5 m (north leg, still converging after 68 s) and 0.05 m
#: (south leg); the bound is 40 % of LOS's offset
ILOS_END_BOUND = 0.4 * LOS_OFFSET


def test_lawnmower_in_a_cross_current_ilos_removes_the_offset() -> None:
    traj = run_config(load_scenario("remus_impc_lawnmowercurrent"))
    m = traj.metrics()["path"]
    assert m["completed"] and m["along_track_progress"] == 1.0
    rows = dict(zip(traj.names["path"], traj.path, strict=True))
    leg, e = rows["leg"], rows["cross_track [m]"]
    for k in (0, 2):  # the 100 m legs, across the current
        last = np.flatnonzero(leg == k)[-int(20.0 / traj.meta["dt"]) :]
        assert abs(float(np.mean(e[last]))) < ILOS_END_BOUND, f"leg {k}: mean cross-track {np.mean(e[last]):.2f} m"


def _file(tmp_path: Path, doc: dict) -> Path:
    return scenario_file(tmp_path, "remus_impc_lawnmower", doc, "g.toml")
