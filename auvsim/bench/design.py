"""``auvsim bench design``: the exact (Gramian) Laguerre design against Wang's Riemann sum."""

from __future__ import annotations

import functools

import numpy as np

from auvsim.bench.timing import median_time, ratio

__all__ = ["bench_design"]


def bench_design(repeats: int = 5) -> dict:
    """Exact (Gramian) vs Riemann-sum design (step 0.001/p) of the copolymer and extruder controllers.

    Goal: exact ≥ 1000× faster and < 5 ms.

    Parameters
    ----------
    repeats : int
        Sets the timed calls: ``4·max(repeats, 5)`` exact designs and ``max(1, repeats // 3)`` Riemann sums
        per plant (medians).

    Returns
    -------
    dict
        ``{"design": [row, ...]}``, one row per plant: ``plant``, ``n_states``, ``eta`` (decision
        variables), ``exact_ms``, ``riemann_ms`` (medians, ms), ``speedup`` (Riemann over exact, same run),
        ``omega_rel_diff`` and ``psi_rel_diff`` (largest difference of Ω and Ψ, relative to their largest
        entry).
    """
    from auvsim.plants.copolymer import copolymer_model
    from auvsim.plants.extruder import extruder_model
    from controllers.cmpc import design
    from controllers.cmpc_riemann import riemann_design
    from controllers.models import LinearModel

    rows = []
    cases: tuple[tuple[str, LinearModel, float, int, float], ...] = (
        ("copolymer", copolymer_model(), 0.1, 3, 100.0),
        ("extruder", extruder_model(), 1 / 15, 3, 150.0),
    )
    for name, model, p, N, Tp in cases:
        exact, _ = median_time(functools.partial(design, model, p, N, Tp), max(repeats, 5) * 4)
        riem, _ = median_time(functools.partial(riemann_design, model, p, N, Tp), max(1, repeats // 3))
        d = design(model, p, N, Tp)
        om, ps = riemann_design(model, p, N, Tp)
        rows.append(
            {
                "plant": name,
                "n_states": model.n,
                "eta": int(d.n_eta),
                "exact_ms": exact * 1e3,
                "riemann_ms": riem * 1e3,
                "speedup": ratio(riem, exact),
                "omega_rel_diff": float(np.max(np.abs(om - d.omega)) / np.max(np.abs(d.omega))),
                "psi_rel_diff": float(np.max(np.abs(ps - d.psi)) / np.max(np.abs(d.psi))),
            }
        )
    return {"design": rows}
