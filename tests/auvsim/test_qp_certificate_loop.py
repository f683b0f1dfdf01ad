"""The fast QP certificate on CMPC's hot path (extruder_cmpc_case6): "optimal" only for certified answers, the
closed loop that of the uncertified hot path, and a refused answer solved again by the general path. The
certificate itself (identity, rigour, acceptance) is tested in tests/controllers/test_qp_certificate.py."""

from __future__ import annotations

import numpy as np

from auvsim.build import run_config
from auvsim.scenario import load_scenario
from controllers.qp import problem as P

#: the same closed loop (the hot path's answer is the same array whether or not it is certified)
SAME_LOOP_TOL = 1e-9


def _case6(monkeypatch, check=None):
    """extruder_cmpc_case6 for 30 s; ``check`` replaces GapCertifier.check; returns (trajectory, verdicts)."""
    verdicts: list[bool] = []
    orig = P.GapCertifier.check

    def wrapped(self, x, lam, *gamma_F):
        b, ok = (check or orig)(self, x, lam, *gamma_F)
        verdicts.append(ok)
        return b, ok

    with monkeypatch.context() as mp:
        mp.setattr(P.GapCertifier, "check", wrapped)
        tr = run_config(load_scenario("extruder_cmpc_case6", ["simulation.duration=30"]))
    return tr, verdicts


def test_cmpc_case6_optimal_only_when_certified(monkeypatch) -> None:
    tr, verdicts = _case6(monkeypatch)
    status = np.asarray(tr.qp_status)
    solved = np.asarray(tr.qp_solved, dtype=bool)
    # every QP solved (solve time > 0; the shortcut's exact unconstrained optimum takes none) went through
    # the certificate, and DAQP's optima are all certified on this loop: none needed the fallback
    assert len(verdicts) == int(np.count_nonzero(solved & (np.asarray(tr.qp_time) > 0))) > 0
    assert all(verdicts)
    assert np.all(status[solved] == "optimal")
    # the uncertified hot path (DAQP's flag 1 taken as optimal, as before the certificate) gives the same loop
    old, _ = _case6(monkeypatch, check=lambda self, x, lam, *gF: (0.0, True))
    for name in ("y", "u", "udot"):
        np.testing.assert_allclose(getattr(tr, name), getattr(old, name), rtol=0, atol=SAME_LOOP_TOL, err_msg=name)


def test_cmpc_refused_answer_takes_the_general_path(monkeypatch) -> None:
    """A refused DAQP answer is solved again by the general path (polished or refused there): still
    "optimal" here, the same loop to SAME_LOOP_TOL, and solved through the method and finish."""
    from controllers.qp.solver import QPSolver

    calls = {"solve": 0}
    orig_general = QPSolver._general

    def counted(self, qp):
        calls["solve"] += 1
        return orig_general(self, qp)

    monkeypatch.setattr(QPSolver, "_general", counted)
    ref, _ = _case6(monkeypatch)
    n_ref = calls["solve"]
    tr, verdicts = _case6(monkeypatch, check=lambda self, x, lam, *gF: (float("inf"), False))
    assert calls["solve"] - n_ref == len(verdicts) > 0
    solved = np.asarray(tr.qp_solved, dtype=bool)
    assert np.all(np.asarray(tr.qp_status)[solved] == "optimal")
    for name in ("y", "u", "udot"):
        np.testing.assert_allclose(getattr(tr, name), getattr(ref, name), rtol=0, atol=SAME_LOOP_TOL, err_msg=name)
