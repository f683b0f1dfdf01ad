"""``auvsim bench batch``: how the batch path scales with B, each figure against its single baseline of the same run.

:func:`bench_batch` gathers four benchmarks, each measuring its single-loop baseline in the same call:

- ``rows``: the linear closed loops (:func:`auvsim.bench.batch_linear.bench_batch_linear`): extruder ``case2``
  (unconstrained) and ``case6`` (constrained, a QP at every sample), µs per sample-step of the batch against
  µs per step of the single loop;
- ``vehicle``: B REMUS vehicles' physics steps per second (:func:`auvsim.bench.batch_vehicle.bench_batch_vehicle`)
  against one vehicle's;
- ``vector_env``: environment steps per second of the vector environment with the batched PID agent on the
  depth task (:func:`auvsim.bench.vector_env.bench_vector_env`) against one ``RemusEnv`` with one PID agent;
- ``mission``: the REMUS dive mission's whole closed loop (vehicles, hydrodynamics, added mass, observer, IMPC with
  its 80 constraint rows, reference model; :func:`mission_rows`) on the batch path, vehicle physics steps per
  second, against one ``auvsim run`` of the same mission.

B = 10,000 vehicles take about a minute to build (and as much per vector environment): the vehicle and vector
environment rows stop at B = :data:`VEHICLE_CAP` unless ``large=True`` (``--large``); the linear rows take every B.
:func:`plot_bench_batch` draws the three figures against B (log-log) with the baselines as horizontal lines.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvsim.errors import AuvsimError

__all__ = ["DEFAULT_BS", "MISSION", "VEHICLE_CAP", "bench_batch", "mission_rows", "plot_bench_batch"]

#: the batch sizes of ``auvsim bench batch``
DEFAULT_BS = (1, 10, 100, 1000, 10000)
#: the largest B of the vehicle and vector environment rows without ``large=True`` (B = 10,000 builds for ≈ 60 s)
VEHICLE_CAP = 1000
#: the closed loop of the ``mission`` rows: the 10 m dive, its first 20 s (descent, IMPC constraints active)
MISSION = ("remus_impc_dive10", ("simulation.duration=20",))


def mission_rows(Bs: Sequence[int], repeats: int = 1) -> list[dict[str, Any]]:
    """The dive mission's closed loop on the batch path against one single run of it, measured in this call.

    Each of the B runs has its own descent rate (the reference model's ``rate_max``: 0.10–0.15 m/s), so no two
    runs are the same; no trajectories are kept. Building the B scenarios (trim, linearisation, design per
    vehicle) is timed apart (``build_s``) and not counted.

    Returns
    -------
    list of dict
        ``{B, vehicle_steps_per_s, us_per_vehicle_step, single_vehicle_steps_per_s, ratio, build_s, stopped}``:
        vehicle physics steps (B × duration / physics step) per second of the loop's wall time, the single
        run's (``auvsim.build.run_config``), their ratio, and how many runs stopped (0 expected).
    """
    from auvsim.bench.timing import median_time, ratio, stopwatch
    from auvsim.build import build, build_batch, run_spec
    from auvsim.scenario import load_scenario

    name, base = MISSION
    cfg0 = load_scenario(name, list(base))
    sim_s = float(cfg0["simulation"]["duration"])
    steps = round(sim_s / float(cfg0["plant"].get("physics_dt", 0.01)))
    # the single run's loop only (its build is not counted, as the batch's is not), after one warm-up run (the
    # process's first MuJoCo step, imports and caches are not per-run costs); median of three
    spec0 = build(cfg0)
    run_spec(spec0)
    single = steps / median_time(lambda: run_spec(spec0), max(3, repeats))[0]
    build_batch([cfg0, load_scenario(name, list(base))]).run(keep_trajectories=False)  # the batch path's warm-up
    out = []
    for B in Bs:
        cfgs = [
            load_scenario(name, [*base, f"simulation.reference_model.z={{omega=0.15, rate_max={0.10 + 0.05 * i / B}}}"])
            for i in range(B)
        ]
        with stopwatch() as sw:
            spec = build_batch(cfgs)
        last: list = []  # the results of the last timed run

        def run_once(spec=spec, last=last) -> None:
            last[:] = spec.run(keep_trajectories=False)

        rate = B * steps / median_time(run_once, max(1, repeats))[0]
        out.append(
            {
                "B": int(B),
                "vehicle_steps_per_s": rate,
                "us_per_vehicle_step": 1e6 / rate,
                "single_vehicle_steps_per_s": single,
                "ratio": ratio(rate, single),
                "build_s": sw.seconds,
                "stopped": sum(r.status != "ok" for r in last),
            }
        )
    return out


def bench_batch(
    repeats: int = 3,
    Bs: Sequence[int] = DEFAULT_BS,
    *,
    large: bool = False,
    sample_steps: float = 3e6,
    vehicle_steps: int = 200,
    env_steps: int = 100,
    env_single_steps: int = 1000,
    mission: bool = True,
) -> dict[str, list[dict[str, Any]]]:
    """The batch path's figures per B, each with its single baseline measured in this call.

    Parameters
    ----------
    repeats : int
        Timed repeats of the linear and vehicle figures (medians); the vector environment is timed once per B.
    Bs : sequence of int
        Batch sizes (positive).
    large : bool
        Also run the vehicle and vector environment at B > :data:`VEHICLE_CAP` (slow to build).
    sample_steps : float
        Linear rows: at most this many sample-steps (B × K) per measured batch run (large B run the first
        samples of the scenario only).
    vehicle_steps : int
        Physics steps per timed repeat of the vehicle batch (the single baseline runs 20× as many).
    env_steps, env_single_steps : int
        Vector steps timed per B, and steps of the single environment's baseline.
    mission : bool
        Also the ``mission`` rows (:func:`mission_rows`, one timed run per B ≤ :data:`VEHICLE_CAP`, also with
        ``large``: B = 1,000 builds for ≈ 30 s).

    Returns
    -------
    dict
        ``rows``: ``{case, B, us_per_sample_step, single_us_per_step, ratio, samples}`` (``ratio`` = single µs
        over batch µs; ``samples`` the K of the batch run); ``vehicle``: ``{B, vehicle_steps_per_s,
        us_per_vehicle_step, single_vehicle_steps_per_s, ratio, build_s, rss_growth_mb}``; ``vector_env``:
        ``{B, vector_env_steps_per_s, single_env_steps_per_s, ratio, backend}``; ``mission``: :func:`mission_rows`.

    Raises
    ------
    AuvsimError
        A batch size or count that is not a positive integer.
    """
    sizes = []
    for B in Bs:
        if isinstance(B, bool) or not isinstance(B, int) or B < 1:
            raise AuvsimError(f"bench batch: batch sizes must be positive integers, got {B!r}")
        sizes.append(int(B))
    for what, v in (("repeats", repeats), ("vehicle_steps", vehicle_steps), ("env_steps", env_steps)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise AuvsimError(f"bench batch: {what} must be a positive integer, got {v!r}")
    from auvsim.bench.batch_linear import bench_batch_linear
    from auvsim.bench.batch_vehicle import bench_batch_vehicle
    from auvsim.bench.vector_env import bench_vector_env

    bodies = [B for B in sizes if large or B <= VEHICLE_CAP]
    rows = bench_batch_linear(Bs=sizes, repeats=repeats, sample_steps=sample_steps)
    vehicle = bench_batch_vehicle(Bs=bodies, steps=vehicle_steps, repeats=repeats) if bodies else []
    env = bench_vector_env(Bs=bodies, steps=env_steps, single_steps=env_single_steps) if bodies else []
    # the mission rows stop at VEHICLE_CAP even with ``large``: 10,000 missions are built from 10,000 single plants
    # and designs (≈ 1.1 MB and 25 ms each: 11 GB, 4 min) before the batch exists
    flights = [B for B in bodies if B <= VEHICLE_CAP]
    missions = mission_rows(flights) if flights and mission else []
    return {"rows": rows, "vehicle": list(vehicle), "vector_env": env, "mission": missions}


def plot_bench_batch(result: dict[str, list[dict[str, Any]]], path: str | Path, dpi: float | None = None) -> Path:
    """Draw how each figure of :func:`bench_batch` scales with B (log-log), written atomically.

    Three panels: µs per sample-step of each linear case (its single loop's µs per step as a dashed horizontal
    line of the same colour), vehicle physics steps per second and vector environment steps per second (the
    single baseline dashed). The format follows the suffix (.png, .pdf, .svg).

    Parameters
    ----------
    result : dict
        :func:`bench_batch`'s (``rows``, ``vehicle``, ``vector_env``).
    path : str or Path
        The figure file.
    dpi : float, optional
        PNG resolution.

    Returns
    -------
    Path
        The file written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from auvsim.outputs import figure_format
    from auvsim.plotting import _save

    figure_format(path)  # an unknown suffix is refused before anything is drawn
    fig = Figure(figsize=(13.0, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    ax = axes[0]
    cases = list(dict.fromkeys(r["case"] for r in result.get("rows", [])))
    for j, case in enumerate(cases):
        rs = sorted((r for r in result["rows"] if r["case"] == case), key=lambda r: r["B"])
        color = f"C{j}"
        ax.plot([r["B"] for r in rs], [r["us_per_sample_step"] for r in rs], "o-", color=color, label=f"{case} batch")
        ax.axhline(rs[0]["single_us_per_step"], color=color, linestyle="--", linewidth=1.0, label=f"{case} single")
    ax.set_ylabel("µs per sample-step")
    ax.set_title("linear closed loops")
    for ax, key, rate, single, title in (
        (axes[1], "vehicle", "vehicle_steps_per_s", "single_vehicle_steps_per_s", "REMUS physics"),
        (axes[2], "vector_env", "vector_env_steps_per_s", "single_env_steps_per_s", "vector env, depth task, PID"),
    ):
        rs = sorted(result.get(key, []), key=lambda r: r["B"])
        if rs:
            ax.plot([r["B"] for r in rs], [r[rate] for r in rs], "o-", color="C0", label="batch")
            ax.axhline(rs[0][single], color="C0", linestyle="--", linewidth=1.0, label="single")
        ms = sorted(result.get("mission", []), key=lambda r: r["B"]) if key == "vehicle" else []
        if ms:  # the whole closed loop of the dive mission, on the same axes
            ax.plot([r["B"] for r in ms], [r[rate] for r in ms], "s-", color="C1", label="mission closed loop")
            ax.axhline(ms[0][single], color="C1", linestyle="--", linewidth=1.0, label="mission, single run")
        if not rs and not ms:
            ax.text(0.5, 0.5, "not measured", transform=ax.transAxes, ha="center", va="center")
        ax.set_ylabel("steps per second")
        ax.set_title(title)
    for ax in axes:
        if ax.has_data():
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.legend(fontsize="small")
        ax.set_xlabel("B (runs in the batch)")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("auvsim bench batch: scaling with B (dashed: the single baseline of the same run)")
    return _save(fig, path, dpi)
