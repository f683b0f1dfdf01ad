"""auvsim: a MuJoCo REMUS 100 and the thesis plants under continuous-time MPC.

BLAS threads: every matrix here is small (≤ 80×80), where OpenBLAS's threads cost more than
they give (the copolymer design takes 7.8 ms with 2 threads on a busy 2-core machine, 0.9 ms
with one). Importing auvsim before numpy defaults OPENBLAS/OMP/MKL threads to 1; the runner and
the benchmarks also limit them with threadpoolctl. Set ``AUVSIM_BLAS_THREADS`` to change it.
"""

import os as _os

_threads = _os.environ.get("AUVSIM_BLAS_THREADS", "1")
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, _threads)

__version__ = "0.1.0"

#: the public API (imported lazily, so that ``import auvsim`` stays light and sets the BLAS threads first)
_API = {
    "Scenario": "auvsim.api",
    "load_scenario": "auvsim.api",
    "list_scenarios": "auvsim.api",
    "load_trajectory": "auvsim.api",
    "run": "auvsim.api",
    "Trajectory": "auvsim.trajectory",
    "LinearPlant": "auvsim.plants.linear",
    "Plant": "auvsim.plants.base",
    "Controller": "controllers.base",
    "Measurement": "controllers.base",
    "Move": "controllers.base",
    "AuvsimError": "auvsim.errors",
    "ScenarioError": "auvsim.errors",
    "SimulationError": "auvsim.errors",
    "PlantError": "auvsim.errors",
    "OutputError": "auvsim.errors",
    "ControllerError": "auvsim.plugins",
}
__all__ = sorted([*_API, "blas_threads"])


def __getattr__(name: str):
    mod = _API.get(name)
    if mod is None:
        raise AttributeError(f"module 'auvsim' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_API})


def blas_threads() -> int:
    """The BLAS thread limit auvsim applies (``AUVSIM_BLAS_THREADS``, default 1)."""
    try:
        return max(1, int(_os.environ.get("AUVSIM_BLAS_THREADS", "1")))
    except ValueError:
        return 1
