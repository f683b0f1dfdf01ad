"""A bank of QPs with known character (and, where cheap, a known solution) for the QP tests.

Every builder takes a ``numpy.random.Generator`` and sizes and returns a
:class:`BankQP`. The solution is known by construction where it says so: x* and
λ* are drawn first and F, γ are built to make them a KKT pair, so the
expectation is not computed by any solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.qp import QP

#: smallest eigenvalue of every bank Hessian: keeps ‖x − x*‖ ≤ ‖KKT residual‖/0.5, so the 1e-6
#: agreement in x asked of the methods is meaningful
EIG_MIN = 0.5


@dataclass
class BankQP:
    """A bank problem.

    Attributes
    ----------
    qp : QP
    kind : str
        Which builder made it.
    feasible : bool
        False when {x : Mx ≤ γ} is empty by construction.
    x_star : ndarray, shape (n,) or None
        The minimiser when known by construction.
    """

    qp: QP
    kind: str
    feasible: bool = True
    x_star: np.ndarray | None = None


def hessian(rng: np.random.Generator, n: int, cond: float = 50.0) -> np.ndarray:
    """SPD matrix with eigenvalues in [EIG_MIN, EIG_MIN·cond], shape (n, n)."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    eig = EIG_MIN * np.exp(rng.uniform(0.0, np.log(cond), n))
    eig[0] = EIG_MIN
    E = (Q * eig) @ Q.T
    return 0.5 * (E + E.T)


def random_qp(rng: np.random.Generator, n: int, m: int, active: bool) -> BankQP:
    """Random strictly convex QP; with ``active`` the unconstrained optimum violates row 0."""
    E = hessian(rng, n)
    F = 3.0 * rng.standard_normal(n)
    M = rng.standard_normal((m, n))
    x_unc = -np.linalg.solve(E, F)
    if active:
        # row 0 cuts off x_unc by 1; x_feas sits strictly inside row 0, the others are built around it
        g0 = float(M[0] @ x_unc) - 1.0
        x_feas = x_unc - 2.0 * M[0] / float(M[0] @ M[0])
        gamma = M @ x_feas + rng.uniform(0.0, 1.0, m) * (rng.random(m) < 0.7)
        gamma[0] = g0
    else:
        gamma = M @ x_unc + rng.uniform(0.1, 2.0, m)
    return BankQP(
        QP(E, F, M, gamma), "random_active" if active else "random_inactive", x_star=None if active else x_unc
    )


def kkt_built(rng: np.random.Generator, n: int, m_active: int, m_weak: int, m_inactive: int) -> BankQP:
    """Known solution x* with ``m_active`` strictly active rows (λ > 0), ``m_weak`` weakly active
    rows (λ = 0, Mx* = γ) and ``m_inactive`` slack rows; degenerate when m_active + m_weak > n."""
    E = hessian(rng, n)
    x_star = rng.standard_normal(n)
    m = m_active + m_weak + m_inactive
    M = rng.standard_normal((m, n))
    lam = np.zeros(m)
    lam[:m_active] = rng.uniform(0.2, 3.0, m_active)
    gamma = M @ x_star
    gamma[m_active + m_weak :] += rng.uniform(0.2, 2.0, m_inactive)
    F = -(E @ x_star) - M.T @ lam
    perm = rng.permutation(m)
    kind = "degenerate" if m_active + m_weak > n else "kkt_built"
    return BankQP(QP(E, F, M[perm], gamma[perm]), kind, x_star=x_star)


def redundant(rng: np.random.Generator, n: int, m: int) -> BankQP:
    """A random active QP whose rows are repeated exactly, scaled by 2 and loosened by 0.5."""
    base = random_qp(rng, n, m, active=True).qp
    M = np.vstack([base.M, base.M, 2.0 * base.M, base.M])
    gamma = np.concatenate([base.gamma, base.gamma, 2.0 * base.gamma, base.gamma + 0.5])
    return BankQP(QP(base.E, base.F, M, gamma), "redundant")


def equality_like(rng: np.random.Generator, n: int, m: int, gap: float = 1e-9) -> BankQP:
    """Pairs a ≤ xᵢ ≤ a + gap on the first ⌈n/2⌉ variables plus ``m`` loose random rows."""
    E = hessian(rng, n)
    F = 3.0 * rng.standard_normal(n)
    k = (n + 1) // 2
    a = rng.uniform(-1.0, 1.0, k)
    rows = []
    rhs = []
    for i in range(k):
        e = np.zeros(n)
        e[i] = 1.0
        rows += [e, -e]
        rhs += [a[i] + gap, -a[i]]
    Mr = rng.standard_normal((m, n))
    x_in = np.zeros(n)
    x_in[:k] = a
    M = np.vstack([np.array(rows), Mr])
    gamma = np.concatenate([np.array(rhs), Mr @ x_in + rng.uniform(0.0, 2.0, m)])
    return BankQP(QP(E, F, M, gamma), "equality_like")


def infeasible(rng: np.random.Generator, n: int, m: int) -> BankQP:
    """Random rows plus one Farkas row −Σyᵢmᵢ ≤ −Σyᵢγᵢ − 1 (y ≥ 0), so no x satisfies all."""
    E = hessian(rng, n)
    F = 3.0 * rng.standard_normal(n)
    M = rng.standard_normal((m, n))
    gamma = rng.standard_normal(m)
    y = rng.uniform(0.1, 1.0, m)
    M = np.vstack([M, -(y @ M)])
    gamma = np.concatenate([gamma, [-(y @ gamma) - 1.0]])
    return BankQP(QP(E, F, M, gamma), "infeasible", feasible=False)


def contradictory_bounds(rng: np.random.Generator, n: int) -> BankQP:
    """x₀ ≤ 0 and −x₀ ≤ −1: the textbook empty set."""
    E = hessian(rng, n)
    F = rng.standard_normal(n)
    M = np.zeros((2, n))
    M[0, 0], M[1, 0] = 1.0, -1.0
    return BankQP(QP(E, F, M, np.array([0.0, -1.0])), "infeasible_bounds", feasible=False)


def with_infinite_rows(rng: np.random.Generator, n: int, m: int) -> BankQP:
    """A random active QP with some rows switched off by γ = +inf."""
    base = random_qp(rng, n, m, active=True).qp
    gamma = base.gamma.copy()
    off = rng.random(m) < 0.4
    off[0] = False
    gamma[off] = np.inf
    return BankQP(QP(base.E, base.F, base.M, gamma), "inf_rows")


def with_zero_rows(rng: np.random.Generator, n: int, m: int, infeasible: bool = False) -> BankQP:
    """A random active QP plus rows 0ᵀx ≤ 0 and 0ᵀx ≤ 1 (and 0ᵀx ≤ −1 when ``infeasible``)."""
    base = random_qp(rng, n, m, active=True).qp
    extra = [0.0, 1.0] + ([-1.0] if infeasible else [])
    M = np.vstack([base.M, np.zeros((len(extra), n))])
    gamma = np.concatenate([base.gamma, extra])
    return BankQP(QP(base.E, base.F, M, gamma), "zero_rows", feasible=not infeasible)


def degenerate_vertex(rng: np.random.Generator, n: int, m: int) -> BankQP:
    """All m > n rows pass through one point x₀ (a maximally degenerate vertex, no row redundant): the primal
    active set must not cycle there (rows in the span of its working set are never added), and PDIP's
    residuals have a rounding floor there that its refinement past tol cannot beat."""
    E = hessian(rng, n)
    F = 3.0 * rng.standard_normal(n)
    x0 = rng.standard_normal(n)
    M = rng.standard_normal((m, n))
    return BankQP(QP(E, F, M, M @ x0), "degenerate_vertex")


def quadprog_cycle() -> BankQP:
    """The ``redundant`` draw (one row, repeated, scaled by 2, loosened by 0.5; n = 6) on which quadprog 0.1.13
    and 0.1.14 loop forever: kept to the last digit, as the hang depends on it."""
    a = [-2.2972997330999165, -2.299755598074889, -1.7346425688578466, -0.9806797640038227, -2.9216714351610804]
    a.append(-1.7563645914380865)
    E = np.array(
        [
            [
                4.94943150297532,
                -2.899141725084051,
                -0.27772278647621673,
                0.37425969415659766,
                1.2378514442553454,
                0.31116194669714015,
            ],
            [
                -2.899141725084051,
                3.845363475165213,
                -1.9715500312787235,
                0.18889969934597087,
                1.3941378189454035,
                -2.540881277089496,
            ],
            [
                -0.27772278647621673,
                -1.9715500312787235,
                6.004561655696369,
                0.6379913195502107,
                -3.949045206515142,
                2.8649997646092027,
            ],
            [
                0.37425969415659766,
                0.18889969934597087,
                0.6379913195502107,
                2.0064648687311526,
                1.63677737260845,
                0.11995141355133952,
            ],
            [
                1.2378514442553454,
                1.3941378189454035,
                -3.949045206515142,
                1.63677737260845,
                8.079511507970777,
                1.7244448077250285,
            ],
            [
                0.31116194669714015,
                -2.540881277089496,
                2.8649997646092027,
                0.11995141355133952,
                1.7244448077250285,
                12.509452260030299,
            ],
        ]
    )
    F = np.array(
        [
            -5.419979483249594,
            -0.03461757947726704,
            -0.7572426132462404,
            -4.846692570957759,
            2.660437083241825,
            1.505415074576621,
        ]
    )
    row = np.array(a)
    g = -9.907781903965166
    M = np.vstack([row, row, 2.0 * row, row])
    return BankQP(QP(E, F, M, np.array([g, g, 2.0 * g, g + 0.5])), "redundant")
