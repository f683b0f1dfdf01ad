"""Per-QP micro-benchmark of the QP methods (pure measurement; the CLI prints it).

Each method solves every QP ``repeats`` times through the same front door the
controllers use (:func:`controllers.qp.solve`), after one untimed warm-up call
per method (imports, factor caches of the first QP). The time is the wall time of
the whole call, ``time.perf_counter`` around it, so wrapper overhead counts.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable

import numpy as np

from controllers.errors import ProblemError, SolverNotFound
from controllers.qp.problem import QP, QPResult, Status

__all__ = ["bench_methods"]


def _solver(method: str) -> Callable[[QP], QPResult]:
    """``qp -> QPResult`` for a registered method, or for a module ``controllers.qp.<method>``."""
    from controllers.qp import available_methods, solve

    if method in available_methods():
        return lambda qp: solve(qp, method=method)
    try:
        mod = importlib.import_module(f"controllers.qp.{method}")
    except ImportError:
        mod = None
    fn = getattr(mod, "solve", None) if mod is not None else None
    if fn is None:
        raise SolverNotFound(f"bench_methods: unknown QP method {method!r}; available: {available_methods()}")
    return fn


def bench_methods(qps: list[QP], methods: list[str], repeats: int = 5) -> list[dict]:
    """Time every method on every QP.

    Parameters
    ----------
    qps : list of QP
        The problems (e.g. captured from closed loops).
    methods : list of str
        Method names accepted by :func:`controllers.qp.solve` (or a module name under
        ``controllers.qp`` exposing ``solve``, e.g. ``"daqp_native"``).
    repeats : int
        Timed solves per QP.

    Returns
    -------
    list of dict
        One dict per method with keys ``method``, ``n_qps``, ``median_us``, ``p99_us``
        (over all ``len(qps)·repeats`` timed calls), ``mean_iterations``, ``failures``
        (QPs whose status is not optimal), ``statuses`` (count per status) and
        ``max_kkt`` (largest KKT residual over the QPs a method called optimal; nan if none).
    """
    if repeats < 1:
        raise ProblemError(f"bench_methods: repeats must be >= 1, got {repeats}")
    out: list[dict] = []
    for method in methods:
        fn = _solver(method)
        if qps:
            fn(qps[0])
        times = np.empty(len(qps) * repeats)
        iters = []
        failures = 0
        statuses: dict[str, int] = {}
        max_kkt = float("nan")
        k = 0
        for qp in qps:
            t = time.perf_counter()
            res = fn(qp)
            times[k] = time.perf_counter() - t
            k += 1
            for _ in range(repeats - 1):
                t = time.perf_counter()
                fn(qp)
                times[k] = time.perf_counter() - t
                k += 1
            iters.append(res.iterations)
            statuses[str(res.status)] = statuses.get(str(res.status), 0) + 1
            if res.status != Status.OPTIMAL:
                failures += 1
            else:
                kkt = max(res.primal_residual, res.dual_residual, res.complementarity)
                max_kkt = kkt if np.isnan(max_kkt) else max(max_kkt, kkt)
        us = times * 1e6
        out.append(
            {
                "method": method,
                "n_qps": len(qps),
                "median_us": float(np.median(us)) if us.size else float("nan"),
                "p99_us": float(np.percentile(us, 99)) if us.size else float("nan"),
                "mean_iterations": float(np.mean(iters)) if iters else float("nan"),
                "failures": failures,
                "statuses": statuses,
                "max_kkt": max_kkt,
            }
        )
    return out
