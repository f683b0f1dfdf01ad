"""Fossen's remus100 hydrodynamics (``[plant] hydrodynamics = "fossen"``): the MuJoCo plant against its own
independent reference ODE, the open-loop stability of both models, the Prestero path unchanged, bad input."""

from __future__ import annotations

import math
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import tomli_w

from auvsim import runner
from auvsim.cli import main
from auvsim.errors import PlantError
from auvsim.remus import reference
from auvsim.remus.current import make_current
from auvsim.remus.fossen import FossenModel, FossenParams
from auvsim.remus.fossen_reference import FossenDynamics
from auvsim.remus.missions import RemusMission
from auvsim.remus.params import RemusParams
from auvsim.remus.validate import MANOEUVRES, open_loop, reference_trim, run_pair, validate, validation_params
from auvsim.remus.vehicle import STATE_NAMES, RemusVehicle
from auvsim.scenario import SCENARIO_DIR, _read

# the validation tolerances of the Prestero model (tests/auvsim/test_remus.py): MuJoCo's semi-implicit Euler at
# 5-10 ms against an rtol 1e-9 ODE
POS_TOL_REL = 0.01  # position error / distance travelled
ATT_TOL_DEG = 0.5  # attitude error, degrees
SPEED_TOL_REL = 0.01  # speed error, relative
# MuJoCo's Ẋ (qacc with the implicit added mass) against the matrix-form ODE at the same state: both exact up to
# rounding of a 6×6 solve with entries up to ~30 (kg) and forces up to ~100 N
XDOT_TOL = 1e-10
# central differences (eps 1e-6) of two exact right-hand sides: truncation ~1e-12, rounding ~1e-10 / 1e-6
EIG_TOL = 1e-5
# a linearisation's eigenvalues that are "zero" (the kinematic integrators x, y, z, ψ): rounding of the differences
ZERO_TOL = 1e-8


def _random_state(rng: np.random.Generator) -> np.ndarray:
    x = np.zeros(12)
    x[:3] = rng.normal(0.0, 5.0, 3)
    x[3:6] = rng.normal(0.0, 0.3, 3)
    x[6] = rng.uniform(0.5, 2.0)
    x[7:12] = rng.normal(0.0, 0.2, 5)
    return x


@pytest.mark.parametrize("current", [None, [0.2, 0.3, 0.0]])
def test_plant_xdot_matches_the_reference_ode(current) -> None:
    """MuJoCo's acceleration (Fossen's forces, its M_A in the implicit added-mass step, MuJoCo's rigid body)
    equals the hand-written matrix-form ODE at random states and fins, in still water and a current."""
    p = FossenParams()
    cur = make_current(current, 0.01)
    veh = RemusVehicle(p, rate_limit=False, current=cur)
    dyn = FossenDynamics(p, cur)
    rng = np.random.default_rng(13)
    for _ in range(20):
        x, fins = _random_state(rng), rng.uniform(-0.25, 0.25, 2)
        assert np.max(np.abs(veh.xdot(x, fins) - dyn(x, fins))) < XDOT_TOL


def test_the_implicit_step_uses_fossens_added_mass() -> None:
    """The applier's M_A is the active model's (Lamb's k-factors: diagonal, A₂₂ ≈ 0.95 m), not Prestero's."""
    veh = RemusVehicle(hydrodynamics="fossen")
    p = veh.params
    assert isinstance(p, FossenParams) and isinstance(veh.applier.hydro, FossenModel)
    T6 = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
    MA = T6[:, None] * veh.applier.MA * T6[None, :]
    assert np.array_equal(MA, np.diag(p.added_mass_diagonal))
    assert MA[1, 1] == pytest.approx(0.9487 * p.m, rel=1e-4)  # k₂ of b/a = 0.11875
    assert veh.mj_model.body_mass[veh.applier.body_id] == pytest.approx(p.m)  # 4/3 π ρ a b² = 31.03 kg


@pytest.mark.parametrize("name", ["turn10", "dive5", "turn10_current"])
def test_plant_follows_the_reference_from_trim(name) -> None:
    """10 s of a validation manoeuvre (from the trim, fins trim + deflection), MuJoCo at 10 ms."""
    p = validation_params(hydrodynamics="fossen")
    _, Xm, Xr, fins = run_pair(MANOEUVRES[name], p, physics_dt=0.01, t_final=10.0)
    dist = float(np.sum(np.linalg.norm(np.diff(Xr[:3], axis=1), axis=0)))
    assert np.max(np.linalg.norm(Xm[:3] - Xr[:3], axis=0)) <= POS_TOL_REL * dist
    assert np.max(np.abs(np.degrees(Xm[3:6] - Xr[3:6]))) <= ATT_TOL_DEG
    sm, sr = np.linalg.norm(Xm[6:9], axis=0), np.linalg.norm(Xr[6:9], axis=0)
    assert np.max(np.abs(sm - sr) / sr) <= SPEED_TOL_REL
    assert np.allclose(fins[0], reference_trim(p).fins + np.radians([10.0, 0.0] if "turn" in name else [0, 5]))


def _reference_eigenvalues(params, states) -> np.ndarray:
    """Eigenvalues of the reference ODE's central-difference Jacobian at the reference trim (no MuJoCo)."""
    tr = reference_trim(params)
    dyn = reference.dynamics(params)
    idx = [STATE_NAMES.index(s) for s in states]
    A = np.zeros((len(idx), len(idx)))
    for k, j in enumerate(idx):
        h = 1e-6 * max(1.0, abs(tr.state[j]))
        xp, xm = tr.state.copy(), tr.state.copy()
        xp[j] += h
        xm[j] -= h
        A[:, k] = ((dyn(xp, tr.fins) - dyn(xm, tr.fins)) / (2 * h))[idx]
    return np.sort_complex(np.linalg.eigvals(A))


def test_open_loop_fossen_is_stable_and_prestero_is_not() -> None:
    """Fossen's remus100 (no Munk moment, yaw damping): every sway–yaw and heave–pitch eigenvalue in the left half
    plane, and nothing of the 12-state linearisation right of the kinematic zeros. Prestero's table: unstable in
    both planes. Each MuJoCo linearisation agrees with its reference ODE's."""
    fo, pr = open_loop(hydrodynamics="fossen"), open_loop(hydrodynamics="prestero")
    for plane in ("sway_yaw", "heave_pitch"):
        assert all(re < 0 for re, _ in fo["eigenvalues"][plane]), plane
        assert max(re for re, _ in pr["eigenvalues"][plane]) > 0.3, plane  # +0.85 and +0.37 ± 0.40j
    assert max(re for re, _ in fo["eigenvalues"]["all"]) < ZERO_TOL
    # yaw: N_r = −M₆₆/T_yaw alone at trim (cross-flow drag is quadratic, no Munk moment, no lift in yaw)
    assert min(re for re, _ in fo["eigenvalues"]["sway_yaw"]) == pytest.approx(-1.0 / FossenParams().T_yaw, rel=1e-4)
    for hyd, ol in (("fossen", fo), ("prestero", pr)):
        p = FossenParams() if hyd == "fossen" else RemusParams()
        for plane, states in (("sway_yaw", ("v", "r")), ("heave_pitch", ("w", "q", "theta"))):
            mine = np.sort_complex(np.array([complex(a, b) for a, b in ol["eigenvalues"][plane]]))
            assert np.allclose(mine, _reference_eigenvalues(p, states), atol=EIG_TOL), (hyd, plane)


def test_prestero_default_unchanged_bit_for_bit() -> None:
    """hydrodynamics absent, None or "prestero": the same plant, to the last bit (the golden files pin the rest)."""
    runs = []
    for kw in ({}, {"hydrodynamics": "prestero"}, {"params": RemusParams()}):
        veh = RemusVehicle(**kw)
        for _ in range(20):
            veh.step(np.radians([3.0, -9.0]), 0.1)
        runs.append(veh.state)
        assert veh.hydrodynamics == "prestero"
    assert all(np.array_equal(runs[0], r) for r in runs[1:])


def test_fossen_mission_designs_on_its_own_trim() -> None:
    """remus_mission on Fossen's model: trim level with neutral fins (W = B, symmetric hull), its design model
    stable (Fossen's vehicle holds depth and heading open loop)."""
    m = RemusMission(hydrodynamics="fossen", outputs=("z", "theta", "psi"))
    tr = m.trim_degrees()
    assert abs(tr["theta"]) < 1e-6 and abs(tr["delta_s"]) < 1e-6 and abs(tr["delta_r"]) < 1e-6
    assert tr["u"] == pytest.approx(FossenParams().trim_speed, rel=1e-6)
    assert np.max(np.linalg.eigvals(m.model().A).real) < ZERO_TOL


def test_library_errors() -> None:
    with pytest.raises(PlantError, match=r"plant\.hydrodynamics"):
        RemusVehicle(hydrodynamics="x")
    with pytest.raises(PlantError, match=r"plant\.hydro_scale"):
        RemusVehicle(hydrodynamics="fossen", hydro_scale={"lift": 1.1})
    with pytest.raises(PlantError, match="FossenParams"):
        RemusVehicle(RemusParams(), hydrodynamics="fossen")
    with pytest.raises(PlantError, match="unknown Fossen REMUS parameter"):
        RemusVehicle({"X_uu": -1.0}, hydrodynamics="fossen")
    with pytest.raises(PlantError, match="manoeuvre"):
        validate(["nope"], hydrodynamics="fossen")


def _scenario(tmp_path: Path, plant: dict) -> Path:
    raw = _read(SCENARIO_DIR / "remus_impc_dive10.toml")
    raw["plant"].update(plant)
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(raw))
    return path


@pytest.mark.parametrize(
    ("plant", "needles"),
    [
        ({"hydrodynamics": "x"}, ("plant.hydrodynamics", "'prestero', 'fossen'", "'x'")),
        ({"hydrodynamics": "fossen", "hydro_scale": {"lift": 1.2}}, ("plant.hydro_scale", "not defined")),
        ({"hydrodynamics": "fossen", "params": {"X_uu": -1.0}}, ("plant.params", "FossenParams", "X_uu")),
        ({"params": {"rpm": 900.0}}, ("plant.params", "RemusParams", "rpm")),
    ],
)
def test_bad_hydrodynamics_input_is_exit_2(plant, needles, tmp_path, capsys) -> None:
    path = _scenario(tmp_path, plant)
    refused = AssertionError("the closed loop started on an input that should have been refused")
    with mock.patch.object(runner, "_run", side_effect=refused):
        assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)


def test_fossen_params_from_a_scenario_take_effect(tmp_path) -> None:
    """``params`` with ``hydrodynamics = "fossen"`` are FossenParams overrides and reach the plant."""
    from auvsim.build import build
    from auvsim.scenario import load_scenario

    path = _scenario(tmp_path, {"hydrodynamics": "fossen", "params": {"rpm": 1000.0}})
    spec = build(load_scenario(str(path)))
    assert isinstance(spec.plant.params, FossenParams) and spec.plant.params.rpm == 1000.0
    assert spec.plant.trim_point.state[6] == pytest.approx(FossenParams(rpm=1000.0).trim_speed, rel=1e-6)


def test_dm_control_takes_the_model() -> None:
    from auvsim.envs.dmc import load

    env = load("remus", "depth", task_kwargs={"hydrodynamics": "fossen"}, random=3)
    env.reset()
    assert isinstance(env.physics.params, FossenParams)
    assert isinstance(env.physics.applier.hydro, FossenModel)
    ts = env.step(np.zeros(2))
    assert np.isfinite(ts.reward)
    with pytest.raises(ValueError, match=r"plant\.hydrodynamics"):
        load("remus", "depth", task_kwargs={"hydrodynamics": "x"})


def test_fin_signs_match_prestero() -> None:
    """The project's δr (positive turns to port, ψ decreasing) and δs (positive dives) on both models."""
    for p in (RemusParams(), FossenParams()):
        dyn = reference.dynamics(p)
        x = reference_trim(p).state
        f0 = reference_trim(p).fins
        rd = dyn(x, f0 + np.array([0.1, 0.0])) - dyn(x, f0)
        sd = dyn(x, f0 + np.array([0.0, 0.1])) - dyn(x, f0)
        assert rd[11] < 0, type(p).__name__  # ṙ < 0: toward port
        assert sd[10] < 0, type(p).__name__  # q̇ < 0: nose down


@pytest.mark.slow
def test_validate_fossen_all_manoeuvres() -> None:
    res = validate(hydrodynamics="fossen", physics_dt=0.005)
    for e in res["manoeuvres"]:
        assert e["position_error_m"] <= POS_TOL_REL * e["distance_m"], e["name"]
        assert e["attitude_error_deg"] <= ATT_TOL_DEG, e["name"]
        assert e["speed_error_rel"] <= SPEED_TOL_REL, e["name"]
    turn = res["steady"]["turn10"]
    # a level turn at constant speed: pitch and sink ≈ 0 (the Prestero vehicle spiral-dives instead)
    assert abs(turn["pitch_deg"]["reference"]) < 0.5 and abs(turn["depth_rate_m_s"]["reference"]) < 0.01
    assert math.isclose(turn["turning_diameter_m"]["mujoco"], turn["turning_diameter_m"]["reference"], rel_tol=1e-3)
