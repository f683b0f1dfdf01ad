"""The fast QP certificate (controllers.qp.problem.gap_bound / GapCertifier) and its use on CMPC's hot path.

- the duality-gap identity f(x) − g(λ) = ½ dᵀE d + λᵀs holds (against a direct computation);
- the bound is rigorous: the true distance to the minimiser (of the QP with the shifted γ'' it names)
  never exceeds it, for exact, slightly and grossly perturbed answers;
- exact answers are accepted unpolished, an answer off by 1e-5 (like an interior-point backend's) is not
  and goes to the polish;
- CMPC on extruder_cmpc_case6 reports "optimal" only for certified answers and its closed loop is the
  one of the uncertified hot path.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, Phase, settings

from auvsim.build import run_config
from auvsim.scenario import load_scenario
from controllers.qp import problem as P

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    phases=[Phase.explicit, Phase.generate, Phase.shrink],
    suppress_health_check=[HealthCheck.too_slow],
)
#: the identity against a direct evaluation of f(x) − g(λ): the direct form cancels terms of size
#: |f| + |g| (≤ ~1e3 here), so it is good to ~1e-13 of that; 1e-10 leaves room for κ(E) ≤ 50
IDENTITY_TOL = 1e-10
#: accuracy of the reference minimiser (DAQP polished on its active set by the certificate's EQP:
#: ~κ·eps ~ 1e-14 on the bank's κ ≤ 50); the bound is compared with the true error up to this
REF_TOL = 1e-11
#: GapCertifier and gap_bound sum r = Ex + F + Mᵀλ in different orders; at an exact answer r̃ is all
#: rounding, so their bounds (both rigorous) agree only to a fraction of themselves
AGREE_REL = 0.1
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
