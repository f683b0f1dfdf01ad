"""Speed of the batched REMUS (:class:`~auvsim.remus.batch_vehicle.BatchVehicle`) against the single vehicle.

Each row times B bodies' physics steps (fin rate limit, ``mj_step1``, vectorised hydrodynamics and added mass,
``mj_step2``, the bounds test) and, as the baseline of the same call, :meth:`RemusVehicle.physics_step` of one
vehicle: ``ratio`` is the batch's vehicle steps per second over the single vehicle's.
"""

from __future__ import annotations

import resource
from collections.abc import Sequence

import numpy as np

from auvsim.bench.timing import median_time, ratio, stopwatch
from auvsim.remus.batch_vehicle import BatchVehicle
from auvsim.remus.vehicle import RemusVehicle

__all__ = ["bench_batch_vehicle"]


def _resident_mb() -> float:
    """The process's resident memory now, MB (``VmRSS``); its peak (``ru_maxrss``) where /proc is absent."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def bench_batch_vehicle(
    Bs: Sequence[int] = (1, 10, 100, 1000),
    steps: int = 200,
    repeats: int = 5,
    *,
    hydrodynamics: str = "prestero",
    include_10000: bool = False,
) -> list[dict[str, float]]:
    """Vehicle physics steps per second of a batch of B vehicles, one row per B.

    Parameters
    ----------
    Bs : sequence of int
        Batch sizes.
    steps : int
        Physics steps per timed repeat (the single baseline: 20× as many).
    repeats : int
        Timed repeats; each figure is the median.
    hydrodynamics : {"prestero", "fossen"}
        The force model of both the batch and the baseline.
    include_10000 : bool
        Add B = 10000 (under 1 GB of memory, but about a minute to build).

    Returns
    -------
    list of dict
        ``B``; ``vehicle_steps_per_s`` (B × physics steps per second of wall time), ``us_per_vehicle_step`` (µs),
        ``single_vehicle_steps_per_s`` (:meth:`RemusVehicle.physics_step`, same call), ``ratio`` (batch over
        single), ``build_s`` (building the model, s) and ``rss_growth_mb`` (growth of the process's resident memory
        from before the build to after the stepping, with the batch alive, MB: its footprint; on a system without
        ``/proc/self/status``, the growth of the peak, which stays 0 when an earlier peak was higher).
    """
    single = RemusVehicle(hydrodynamics=hydrodynamics)
    fins = (0.05, 0.02)
    n1 = 20 * steps

    def run_single() -> None:
        for _ in range(n1):
            single.physics_step(fins)

    sizes = [*Bs, 10000] if include_10000 and 10000 not in Bs else list(Bs)
    rows: list[dict[str, float]] = []
    for B in sizes:
        rss0 = _resident_mb()
        with stopwatch() as sw:
            bv = BatchVehicle(B, hydrodynamics=hydrodynamics)
        t_build = sw.seconds
        cmd = np.ascontiguousarray(np.tile(fins, (B, 1)).T)

        def run_batch(bv: BatchVehicle = bv, cmd: np.ndarray = cmd) -> None:
            for _ in range(steps):
                bv._physics_step(cmd)

        run_batch()  # warm-up
        t_batch, _ = median_time(run_batch, repeats)
        rss_mb = _resident_mb() - rss0
        single.reset()
        t_single, _ = median_time(run_single, repeats)
        batch_rate = B * steps / t_batch
        single_rate = n1 / t_single
        rows.append(
            {
                "B": B,
                "vehicle_steps_per_s": batch_rate,
                "us_per_vehicle_step": 1e6 / batch_rate,
                "single_vehicle_steps_per_s": single_rate,
                "ratio": ratio(batch_rate, single_rate),
                "build_s": t_build,
                "rss_growth_mb": rss_mb,
            }
        )
        del bv
    return rows
