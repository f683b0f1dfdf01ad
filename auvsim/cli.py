"""The ``auvsim`` command line: run | list | show | design | sweep | campaign | bench | sensitivity | validate.

Every command that prints a table takes ``--json`` for one machine-readable object.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from auvsim.errors import AuvsimError, SimulationError
from auvsim.progress import ProgressBar
from controllers.errors import ControllersError

if TYPE_CHECKING:
    from auvsim.trajectory import Trajectory

os.environ.setdefault("MUJOCO_GL", "disable")

#: `auvsim run` with no scenario runs the REMUS 10 m dive mission
DEFAULT_SCENARIO = "remus_impc_dive10"


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=2, default=_json_default))


def _positive_int(text: str) -> int:
    """An argparse type: an integer ≥ 1 (argparse turns the error into a usage message and exit 2)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {v}")
    return v


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _metrics_table(name: str, metrics: dict) -> str:
    from auvsim.tables import text_table

    lines = [f"scenario {name}", ""]
    keys = ("rise_time", "settling_time", "overshoot", "iae", "final_error")
    lines.append(
        text_table(
            ["output", "rise [s]", "settle [s]", "overshoot %", "IAE", "final err"],
            ([o["name"], *(o[k] for k in keys)] for o in metrics["outputs"]),
        )
    )
    if metrics["constraints"]:
        worst = ", ".join(f"{k} {v:.3g}" for k, v in metrics["constraints"].items())
        lines += ["", "largest limit violation: " + worst]
    path = metrics.get("path")
    if path is not None:
        done = (
            f"completed at {path['completion_time']:.1f} s"
            if path["completed"]
            else f"NOT completed (the last waypoint was not reached; {path['along_track_progress']:.0%} of the path)"
        )
        lines += [
            "",
            f"path: {done}; cross-track RMS {_fmt(path['cross_track_rms'])} m, max {_fmt(path['cross_track_max'])} m",
        ]
    qp = metrics["qp"]
    if qp["solves"]:
        lines += [
            "",
            f"QP: {qp['solves']} solves ({qp['qp_calls']} needed the solver), "
            f"median {qp['median_us']:.1f} µs, p99 {qp['p99_us']:.1f} µs, {qp['failures']} failures",
        ]
    return "\n".join(lines)


def _load(name: str | None, overrides: list[str]):
    from auvsim.scenario import load_scenario

    return load_scenario(DEFAULT_SCENARIO if name is None else name, overrides)


#: ``auvsim run`` exit code when the run completed but an output (recording, figure) could not be written
EXIT_OUTPUT_FAILED = 4
#: with this environment variable set to 1, ``auvsim run`` writes READY_MARKER to stderr once the loop runs
READY_ENV = "AUVSIM_TEST_READY"
READY_MARKER = "auvsim run: loop started"


def _run_info(cfg: dict) -> dict:
    """What a recording's ``run/info`` shows beyond the trajectory: the description and the resolved scenario."""
    return {"description": cfg.get("description", ""), "parameters": cfg}


def _title(cfg: dict) -> str:
    from auvsim.plotting import figure_title

    return figure_title(cfg["name"], cfg.get("description"))


def cmd_run(args) -> int:
    """``auvsim run [NAME ...]``: one scenario (the default with none) or several side by side.

    With several, ``--record`` holds every run under ``runs/<scenario>/`` and ``--plot`` overlays
    them; ``--json`` prints a list with one object per scenario.
    """
    names = list(args.scenario or [None])
    if len(names) == 1:
        args.scenario = names[0]
        return _cmd_run_one(args)
    return _cmd_run_many(args, names)


def _load_typed(name: str | None, overrides: list[str]):
    """The typed scenario (:func:`auvsim.scenario.load`): validated once, built as it is."""
    from auvsim.scenario import load

    return load(DEFAULT_SCENARIO if name is None else name, overrides)


@dataclass
class _Outputs:
    """Where ``auvsim run`` writes one run's files (every location checked before the run)."""

    out_dir: Path
    npz: Path
    partial: Path
    save: bool
    record: Any
    plot: Any
    view: bool


def _run_outputs(args, cfg: dict) -> _Outputs:
    """The output locations of one run, each created and checked before anything runs (an OutputError: exit 2)."""
    from auvsim.errors import OutputError
    from auvsim.outputs import check_output, check_output_dir, figure_format
    from auvsim.runner import partial_path

    name = cfg["name"]
    out_cfg = cfg.get("output", {})
    record = args.record or out_cfg.get("record")
    plot = args.plot or out_cfg.get("plot")
    save = bool(args.out or out_cfg.get("save", False))
    out_dir = Path(args.out or out_cfg.get("dir", "out")).expanduser()
    view = bool(getattr(args, "view", False))
    if view and not record:  # --view alone: the file it falls back to (and keeps) is <out>/<scenario>.rrd
        record = out_dir / f"{name}.rrd"
    npz = out_dir / f"{name}.npz"
    partial = partial_path(out_dir, {"scenario": name})
    inputs = [cfg["source"]] if cfg.get("source") else []
    if save:
        check_output_dir(out_dir)
        check_output(npz, "npz", inputs=inputs)
        check_output(partial, "npz", inputs=inputs)
    if record:
        record = check_output(record, "rrd", inputs=inputs)
    if plot:
        plot = check_output(plot, figure_format(plot), inputs=inputs)
    seen: dict[str, str] = {}
    for what, p in (
        ("--out", npz if save else None),
        ("--out", partial if save else None),
        ("--record", record),
        ("--plot", plot),
    ):
        if p is None:
            continue
        key = os.path.realpath(p)
        if key in seen:
            raise OutputError(f"{what} {p} is also the {seen[key]} output: give each output its own file")
        seen[key] = what
    return _Outputs(out_dir, npz, partial, save, record, plot, view)


def _progress(name: str, args) -> tuple[ProgressBar, Callable[[int, int], None]]:
    """The progress bar of one run, and the callback that also writes READY_MARKER once the loop runs."""
    prog = ProgressBar(name, enabled=not args.json)
    ready = os.environ.get(READY_ENV) == "1"
    started = False

    def progress(k: int, K: int) -> None:
        nonlocal started
        if not started:
            started = True
            if ready:
                sys.stderr.write(READY_MARKER + "\n")
                sys.stderr.flush()
        prog(k, K)

    return prog, progress


def _write_run_outputs(
    args, cfg: dict, o: _Outputs, traj, err: SimulationError | None, failures: list[str]
) -> str | None:
    """Save the npz (or the partial one), the recording and the figure of a finished or stopped run; what cannot be
    written goes to ``failures``. Returns the path the trajectory is saved in (None when it is not)."""
    saved: str | None = None
    if traj is not None and err is None and o.save:
        try:
            saved = str(traj.save(o.npz))
        except Exception as exc:
            failures.append(f"cannot save the trajectory to {o.npz}: {exc}")
    elif traj is not None and err is not None:
        saved = err.partial_path
        if saved is None and o.save:
            try:
                saved = str(traj.save(o.partial))
            except Exception as exc:
                failures.append(f"cannot save the partial trajectory to {o.partial}: {exc}")
    if traj is None or not traj.n_samples:
        return saved
    if o.record:
        from auvsim.recording import record_partial, record_trajectory

        try:
            if err is not None:
                record_partial(err, o.record, info=_run_info(cfg), view=o.view)
            else:
                record_trajectory(traj, o.record, info=_run_info(cfg), view=o.view)
        except Exception as exc:
            failures.append(f"the recording {o.record} was not written: {exc}")
    if o.plot:
        from auvsim.plotting import plot_trajectory

        try:
            title = _title(cfg) + (f" (stopped: {err})" if err is not None else "")
            plot_trajectory(traj, o.plot, title=title, tmax=getattr(args, "tmax", None), dpi=getattr(args, "dpi", None))
        except Exception as exc:
            failures.append(f"the figure {o.plot} was not written: {exc}")
    return saved


def _cmd_run_one(args) -> int:
    """``auvsim run``: check every output location, run, then save npz, recording, figure (in that order).

    Exit codes: 0 done; 2 bad input or an unusable output location (before anything runs);
    3 stopped early (divergence, plant error, SIGINT or SIGTERM; the partial trajectory is in
    ``<out>/<scenario>.partial.npz``, never over a complete ``<scenario>.npz``); 4 the run completed
    but a recording or figure could not be written (the trajectory is saved). Signals that come
    while the outputs are written are deferred until they are all written, then exit 3.
    """
    from auvsim.build import run_config
    from auvsim.outputs import deferred_interrupts, interrupt_signals
    from auvsim.scenario import to_config

    scenario = _load_typed(args.scenario, args.set or [])  # validated once; run_config builds this one
    cfg = to_config(scenario)  # the same scenario as a mapping, for the outputs and the recording's info
    name = cfg["name"]
    o = _run_outputs(args, cfg)
    prog, progress = _progress(name, args)
    err: SimulationError | None = None
    traj = None
    failures: list[str] = []
    live = None
    if o.view:  # stream to a viewer as the run goes; without one, say so and keep to the file
        from auvsim.recording import LiveView

        live = LiveView(info=_run_info(cfg), t_range=(0.0, float(cfg["simulation"]["duration"])))
        print(
            f"auvsim run: --view: {live.message}" + ("" if live.active else f"; falls back to the file {o.record}"),
            file=sys.stderr,
        )
    # SIGTERM (kill, timeout, schedulers) behaves like Ctrl-C: the runner saves the partial trajectory
    with interrupt_signals() as sig:
        try:
            traj = run_config(
                scenario,
                progress=progress,
                partial_dir=o.out_dir,
                on_sample=live if live is not None and live.active else None,
            )
        except SimulationError as exc:
            err = exc
            traj = exc.trajectory
        finally:
            prog.close()
            if live is not None:
                try:
                    live.close()
                except Exception as exc:  # the viewer went away: the file is still written below
                    print(f"auvsim run: --view: the live stream ended with {exc}", file=sys.stderr)
        o.view = False  # the live stream (or its fallback message) is done: the file is written alone
        # from here on a signal only takes effect once every output is written
        with deferred_interrupts(raise_pending=False):
            saved = _write_run_outputs(args, cfg, o, traj, err, failures)
        late = sig.pending
    return _run_one_report(args, name, o, traj, err, failures, saved, late)


def _run_one_report(args, name: str, o: _Outputs, traj, err, failures: list[str], saved, late) -> int:
    """Print what went wrong, the metrics (table or ``--json``) and return ``auvsim run``'s exit code."""
    for msg in failures:
        print(f"auvsim run: {msg}", file=sys.stderr)
    if failures and saved:
        print(f"auvsim run: the trajectory is saved in {saved}", file=sys.stderr)
    if err is not None:
        print(f"auvsim run: {err}", file=sys.stderr)
        return 3
    if o.save and saved and o.partial.exists():
        print(
            f"auvsim run: note: {o.partial} is from an earlier run that stopped early; "
            f"this run's complete result is {o.npz}",
            file=sys.stderr,
        )
    metrics = traj.metrics()
    if args.json:
        _print_json({"scenario": name, **metrics})
    else:
        print(_metrics_table(name, metrics))
    if late is not None:
        import signal

        print(
            f"auvsim run: {signal.Signals(late).name} received after the run completed; "
            "every output was written before stopping",
            file=sys.stderr,
        )
        return 3
    return EXIT_OUTPUT_FAILED if failures else 0


def _cmd_run_many(args, names: list[str]) -> int:
    """Several scenarios side by side: each run's npz as for one; one recording, one overlaid figure.

    Exit codes as for one run: 2 before anything runs, 3 when any run stopped early (the
    remaining ones are not started after SIGINT/SIGTERM), 4 when an output was not written.
    """
    from auvsim.build import run_config
    from auvsim.errors import OutputError
    from auvsim.outputs import check_output, check_output_dir, deferred_interrupts, figure_format, interrupt_signals
    from auvsim.runner import partial_path
    from auvsim.scenario import to_config

    scenarios = [_load_typed(n, args.set or []) for n in names]  # each validated once, built as it is
    cfgs = [to_config(sc) for sc in scenarios]
    out_dir = Path(args.out or "out").expanduser()
    inputs = [c["source"] for c in cfgs if c.get("source")]
    record = args.record
    view = bool(getattr(args, "view", False))
    if view and not record:
        record = out_dir / "runs.rrd"
    if args.out:
        check_output_dir(out_dir)
        for c in cfgs:
            check_output(out_dir / f"{c['name']}.npz", "npz", inputs=inputs)
    if record:
        record = check_output(record, "rrd", inputs=inputs)
    if args.plot:
        args.plot = check_output(args.plot, figure_format(args.plot), inputs=inputs)
    if record and args.plot and os.path.realpath(record) == os.path.realpath(args.plot):
        raise OutputError(f"--plot {args.plot} is also the --record output: give each output its own file")
    results: list[tuple[dict, Trajectory | None, SimulationError | None]] = []
    failures: list[str] = []
    with interrupt_signals() as sig:
        for sc, cfg in zip(scenarios, cfgs, strict=True):
            prog = ProgressBar(cfg["name"], enabled=not args.json)
            try:
                traj, err = run_config(sc, progress=prog, partial_dir=out_dir if args.out else None), None
            except SimulationError as exc:
                traj, err = exc.trajectory, exc
            finally:
                prog.close()
            results.append((cfg, traj, err))
            if args.out and traj is not None and err is None:
                try:
                    traj.save(out_dir / f"{cfg['name']}.npz")
                except Exception as exc:
                    failures.append(f"cannot save the trajectory to {out_dir / (cfg['name'] + '.npz')}: {exc}")
            elif args.out and traj is not None and err is not None and err.partial_path is None:
                try:
                    traj.save(partial_path(out_dir, {"scenario": cfg["name"]}))
                except Exception as exc:
                    failures.append(f"cannot save the partial trajectory of {cfg['name']}: {exc}")
            if sig.pending is not None:
                break
        with deferred_interrupts(raise_pending=False):
            _record_and_plot_many(args, results, record, view, failures)
    for msg in failures:
        print(f"auvsim run: {msg}", file=sys.stderr)
    out = []
    for cfg, done, err in results:
        if err is not None:
            print(f"auvsim run: {cfg['name']}: {err}", file=sys.stderr)
        row = {
            "scenario": cfg["name"],
            "status": "ok" if err is None else "stopped",
            "stop_reason": None if err is None else str(err),
        }
        if err is None:
            assert done is not None  # run_config returned it
            row.update(done.metrics())
        out.append(row)
    if args.json:
        _print_json(out)
    else:
        print("\n\n".join(_metrics_table(r["scenario"], r) for r in out if r["status"] == "ok"))
    if any(e is not None for _, _, e in results) or len(results) < len(cfgs):
        return 3
    return EXIT_OUTPUT_FAILED if failures else 0


def _record_and_plot_many(args, results: list, record: Any, view: bool, failures: list[str]) -> None:
    """The one recording and the one overlaid figure of several runs (what cannot be written goes to
    ``failures``)."""
    drawn = [(c, t, e) for c, t, e in results if t is not None and t.n_samples]
    if record and drawn:
        from auvsim.recording import record_runs

        try:
            record_runs(
                [e if e is not None else t for _, t, e in drawn],
                record,
                labels=[c["name"] for c, _, _ in drawn],
                infos=[_run_info(c) for c, _, _ in drawn],
                view=view,
            )
        except Exception as exc:
            failures.append(f"the recording {record} was not written: {exc}")
    if args.plot and drawn:
        from auvsim.plotting import plot_sweep

        try:
            plot_sweep(
                [t for _, t, _ in drawn],
                [c["name"] for c, _, _ in drawn],
                args.plot,
                title="side by side: " + ", ".join(c["name"] for c, _, _ in drawn),
                stopped=[None if e is None else float(t.t[-1]) for _, t, e in drawn],
                tmax=getattr(args, "tmax", None),
                dpi=getattr(args, "dpi", None),
            )
        except Exception as exc:
            failures.append(f"the figure {args.plot} was not written: {exc}")


def cmd_list(args) -> int:
    from auvsim.scenario import list_scenarios, load_scenario

    rows = []
    for n in list_scenarios():
        try:
            desc = load_scenario(n).get("description", "")
        except AuvsimError as exc:
            desc = f"(invalid: {exc})"
        rows.append({"name": n, "description": desc})
    if args.json:
        _print_json(rows)
    else:
        w = max(len(r["name"]) for r in rows) if rows else 10
        for r in rows:
            print(f"{r['name']:<{w}}  {r['description'][:100]}")
    return 0


def cmd_show(args) -> int:
    cfg = _load(args.scenario, args.set or [])
    if args.toml:
        from auvsim.scenario import dump_scenario

        print(dump_scenario(cfg), end="")
    else:
        _print_json(cfg)
    return 0


def cmd_design(args) -> int:
    from auvsim.build import build, controller_summary

    scenario = _load_typed(args.scenario, args.set or [])
    summary = controller_summary(build(scenario))
    if args.json:
        _print_json(summary)
        return 0
    np.set_printoptions(precision=5, suppress=False, linewidth=140)
    print(f"scenario {scenario.name}")
    if "laguerre" not in summary:
        _print_json(summary)
        return 0
    m, lg = summary["model"], summary["laguerre"]
    print(f"model: n = {m['n']} states, r = {m['r']} inputs, q = {m['q']} outputs; augmented n + q = {m['n'] + m['q']}")
    print(f"Laguerre: p = {lg['p']}, N = {lg['N']}, Tp = {lg['Tp']}, alpha = {lg['alpha']}")
    if "relative_degrees" in summary:
        print(f"designed on the {summary['design_model']} model; relative degrees {summary['relative_degrees']}")
    print(f"\nOmega ({len(summary['omega'])}×{len(summary['omega'])}, cond {summary['omega_condition']:.3g}):")
    print(np.array(summary["omega"]))
    print("\nPsi:")
    print(np.array(summary["psi"]))
    if "observer_gain" in summary:
        print("\nobserver gain L (sampled current estimator):")
        print(np.array(summary["observer_gain"]))
        print("observer poles (continuous equivalent):", np.round([complex(*e) for e in summary["observer_poles"]], 4))
        if "observer_gain_norm" in summary:
            line = (
                f"observer gain norm ‖L‖₂ {summary['observer_gain_norm']:.6g}, "
                f"eigenvector condition {summary['observer_eigenvector_condition']:.3g}"
            )
            if "observer_pole_residual" in summary:
                line += f", pole residual {summary['observer_pole_residual']:.1e}"
            print(line)
    eig = np.round([complex(*e) for e in summary["closed_loop_eigenvalues"]], 5)
    print("\nunconstrained closed-loop eigenvalues:", eig)
    print("stable:", summary["stable"])
    print(f"constraint rows: {summary['constraints']['rows']}")
    return 0


def cmd_bench(args) -> int:
    import importlib

    from auvsim.bench.table import format_result

    module, name = {
        "design": ("auvsim.bench.design", "bench_design"),
        "loop": ("auvsim.bench.loop", "bench_loop"),
        "qp": ("auvsim.bench.qp", "bench_qp"),
        "envs": ("auvsim.bench.envs", "bench_envs"),
        "envelope": ("auvsim.bench.envelope", "bench_envelope"),
        "peers": ("auvsim.bench.peers", "bench_peers"),
        "campaign": ("auvsim.campaign.benchmark", "bench_campaign"),
        "batch": ("auvsim.bench.batch", "bench_batch"),
    }[args.what]
    mod = importlib.import_module(module)
    kwargs = {}
    if args.what == "peers" and args.plant:
        kwargs["plant"] = args.plant
    if args.repeats:
        kwargs["repeats"] = args.repeats
    if args.what == "campaign" and args.runs:
        kwargs["runs"] = args.runs
    if args.hydrodynamics is not None:
        if args.what not in ("envs", "envelope"):
            print(
                f"auvsim bench: --hydrodynamics applies to `bench envs` and `bench envelope` only, not {args.what!r}",
                file=sys.stderr,
            )
            return 2
        kwargs["hydrodynamics"] = args.hydrodynamics
    for flag, given in (("--large", args.large), ("--plot", args.plot)):
        if given and args.what != "batch":
            print(f"auvsim bench: {flag} applies to `bench batch` only, not {args.what!r}", file=sys.stderr)
            return 2
    if args.what == "batch":
        kwargs["large"] = args.large
        if args.plot:
            from auvsim.outputs import check_output, figure_format

            check_output(args.plot, figure_format(args.plot))  # before the benchmark runs
    result = getattr(mod, name)(**kwargs)
    if args.plot:
        mod.plot_bench_batch(result, args.plot)
    if args.json:
        _print_json(result)
    elif args.what == "peers":
        print(mod.format_peers(result))
    elif args.what == "envelope":
        print(mod.format_envelope(result))
    else:
        print(format_result(args.what, result))
    return 0


def cmd_sensitivity(args) -> int:
    """``auvsim sensitivity``: per scenario, the largest metric change under each perturbation (exit 0)."""
    from auvsim.sensitivity import GOAL, SENSITIVE, measure

    if not 0 < args.rel < 1e-3:
        raise AuvsimError(f"--rel must be in (0, 1e-3), got {args.rel!r}")
    if args.all:
        from auvsim.api import list_scenarios

        if args.scenario:
            raise AuvsimError(f"give scenario names or --all, not both (got {', '.join(args.scenario)} and --all)")
        names = list_scenarios()
    else:
        names = args.scenario or [DEFAULT_SCENARIO]
    cfgs = [_load(n, args.set or []) for n in names]  # every file is read and checked before anything runs
    results = []
    if not args.json:
        print(f"{'scenario':36s} {'x0':>9s}  {'model':>9s}  {f'≤ {GOAL:g}':10s} worst metric")
    for cfg in cfgs:
        res = measure(cfg, rel=args.rel, seed=args.seed)
        results.append(res)
        if args.json:
            continue
        cells, worst, peak = [], "", -1.0
        for kind in ("x0", "model"):
            m = res[kind]["max"]
            cells.append("n/a" if m is None else f"{m:.1e}")
            if m is not None and m > peak:
                worst, peak = res[kind]["worst"], m
        verdict = "ok" if peak <= GOAL else ("marked" if cfg["name"] in SENSITIVE else "ABOVE GOAL")
        print(f"{cfg['name']:36s} {cells[0]:>9s}  {cells[1]:>9s}  {verdict:10s} {worst}")
    if args.json:
        _print_json(results)
    return 0


def cmd_validate(args) -> int:
    from auvsim.remus.validate import format_open_loop, format_table, open_loop, validate

    result = validate(names=args.manoeuvre or None, physics_dt=args.physics_dt, hydrodynamics=args.hydrodynamics)
    result["open_loop"] = open_loop(hydrodynamics=args.hydrodynamics)
    if args.json:
        _print_json(result)
    else:
        print(format_table(result))
        print(format_open_loop(result["open_loop"]))
    return 0


def cmd_sweep(args) -> int:
    """``auvsim sweep``: one table row (or JSON run) per grid point.

    Every row has a ``status``: ``ok``, ``stopped`` (stopped early: shown as "stopped at t = … s:
    reason", no numbers; in JSON ``partial_metrics`` instead of the metrics) or ``error`` (could not be
    built). Exit 0 when every run finished, 3 when any stopped or errored.
    """
    from auvsim.outputs import check_output, figure_format, interrupt_signals
    from auvsim.scenario import resolve_path
    from auvsim.sweep import parse_vary, run_sweep

    if args.plot:
        # before any run: a figure path that is the scenario itself, of another kind or unwritable
        check_output(args.plot, figure_format(args.plot), inputs=[resolve_path(args.scenario)])
    if args.record:
        check_output(args.record, "rrd", inputs=[resolve_path(args.scenario)])
    if args.vary:
        vary = parse_vary(args.vary)
    else:
        from auvsim.sweep import scenario_sweep

        vary = scenario_sweep(args.scenario)
    with interrupt_signals():  # SIGTERM stops the sweep exactly like Ctrl-C
        rows = run_sweep(
            args.scenario, vary, workers=args.workers, record_dir=args.record_dir, base=args.set or [], batch=args.batch
        )
    rows_ok = [r for r in rows if r["status"] == "ok"]
    rc = 0 if len(rows_ok) == len(rows) else 3
    _sweep_figures(args, rows)
    if args.json:
        _print_json(_sweep_json(args.scenario, rows))
        return rc
    _print_sweep_table(rows, rows_ok)
    if rc:
        bad = len(rows) - len(rows_ok)
        print(f"auvsim sweep: {bad} of {len(rows)} runs did not finish (exit 3)", file=sys.stderr)
    return rc


def _sweep_figures(args, rows: list[dict]) -> None:
    """``auvsim sweep --plot`` (the runs overlaid) and ``--record`` (one recording of every run)."""
    drawn = [r for r in rows if r["status"] != "error" and r["samples"] > 0]
    if args.plot or args.record:
        from auvsim.scenario import load_scenario

        cfg = load_scenario(args.scenario, args.set or [])
    if args.plot:
        if drawn:
            from auvsim.plotting import plot_sweep

            plot_sweep(
                [r["trajectory"] for r in drawn],
                [r["label"] for r in drawn],
                args.plot,
                title=_title(cfg),
                stopped=[None if r["status"] == "ok" else (r["stopped_at"] or 0.0) for r in drawn],
                tmax=getattr(args, "tmax", None),
                dpi=getattr(args, "dpi", None),
            )
        else:
            print(f"auvsim sweep: no run to draw, {args.plot} not written", file=sys.stderr)
    if args.record:
        if drawn:
            from auvsim.recording import record_runs

            record_runs(
                [r["trajectory"] for r in drawn],
                args.record,
                labels=[r["label"] for r in drawn],
                infos=[_run_info(cfg)] * len(drawn),
            )
        else:
            print(f"auvsim sweep: no run to record, {args.record} not written", file=sys.stderr)


def _sweep_json(scenario: str, rows: list[dict]) -> dict:
    """``auvsim sweep --json``: the scenario, the path the runs took and one object per run."""
    runs = []
    for r in rows:
        run = {
            "overrides": r["overrides"],
            "label": r["label"],
            "status": r["status"],
            "stop_reason": r["stop_reason"],
            "error": r.get("error"),
            "stopped_at": r["stopped_at"],
            "samples": r["samples"],
            "path": r["path"],
        }
        if r["status"] == "ok":
            run.update(r["metrics"])  # outputs, constraints, qp, ... at the top level, as before
        else:
            run["partial_metrics"] = r["partial_metrics"]
        runs.append(run)
    path = rows[0]["path"] if rows else "single"
    not_batched = rows[0]["not_batched"] if rows else None
    return {"scenario": scenario, "path": path, "not_batched": not_batched, "runs": runs}


def _print_sweep_table(rows: list[dict], rows_ok: list[dict]) -> None:
    """``auvsim sweep``'s table: rise time and IAE per output, or why a run did not finish."""
    from auvsim.tables import text_table

    q = len(rows_ok[0]["metrics"]["outputs"]) if rows_ok else 0
    columns = ["run", *(h for i in range(q) for h in (f"rise y{i + 1}", f"IAE y{i + 1}"))]
    table: list[list[object]] = []
    for r in rows:
        if r["status"] == "stopped":
            when = "?" if r["stopped_at"] is None else f"{r['stopped_at']:.4g}"
            note = f"stopped at t = {when} s: {r['stop_reason']}"
        elif r["status"] != "ok":
            note = f"error: {r.get('error')}"
        else:
            table.append([r["label"], *(v for o in r["metrics"]["outputs"] for v in (o["rise_time"], o["iae"]))])
            continue
        table.append([r["label"], note, *([""] * (2 * q - 1))] if q else [r["label"]])
    print(text_table(columns, table))


def cmd_campaign(args) -> int:
    """``auvsim campaign run|status|report``: Monte-Carlo draws and grids, serial, pool or Dask (README "Campaigns").

    ``run`` exits 0 when every run finished ``ok``, 3 when any stopped, errored or the campaign was
    interrupted (every finished run is kept: the same command resumes), 2 on bad input before anything ran.
    """
    from auvsim import campaign as cp

    if args.action == "run":
        if args.workers is not None and args.scheduler:
            from auvsim.errors import ScenarioError

            raise ScenarioError("give --workers N or --scheduler, not both", key="--workers / --scheduler")
        if args.scheduler:
            cp.parse_scheduler(args.scheduler)  # a malformed address is bad input before anything else
        out = args.out or str(Path("out") / "campaigns" / Path(args.campaign).stem)
        s = cp.run_campaign(
            args.campaign,
            out,
            workers=args.workers or 1,
            scheduler=args.scheduler,
            samples=args.samples,
            keep=args.keep,
            keep_by=args.keep_by,
            batch=args.batch,
        )
        st = cp.campaign_status(s["out"])
        s["status"] = st
        if args.json:
            _print_json(s)
        else:
            print(
                f"campaign {st['name']} -> {s['out']}: ran {s['ran']} ({s['ok']} ok, {s['stopped']} stopped, "
                f"{s['error']} error) on {s['executor']} in {s['wall_s']:.1f} s; skipped {s['skipped']} "
                f"finished before; {st['ok'] + st['stopped']}/{st['runs']} finished, {st['missing']} missing"
            )
            for k in s["kept"]:
                print(f"kept {k}")
        if s["interrupted"]:
            print(
                f"auvsim campaign: interrupted; {st['ok'] + st['stopped']} of {st['runs']} runs are saved, "
                "the same command resumes (exit 3)",
                file=sys.stderr,
            )
            return 3
        return 0 if st["complete"] and st["stopped"] == 0 else 3
    if args.action == "status":
        st = cp.campaign_status(args.campaign)
        if args.json:
            _print_json(st)
        else:
            print(
                f"campaign {st['name']} ({st['campaign_id']}): {st['runs']} runs, {st['ok']} ok, "
                f"{st['stopped']} stopped, {st['error']} error, {st['missing']} missing"
            )
        return 0
    rep = cp.campaign_report(args.campaign)
    if args.plot:
        from auvsim.outputs import check_output, figure_format

        check_output(args.plot, figure_format(args.plot))
        cp.plot_report(args.campaign, args.plot, dpi=args.dpi)
    if args.json:
        _print_json(rep)
    else:
        print(cp.format_report(rep))
    return 0


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _figure_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tmax", type=_positive_float, metavar="SECONDS", help="figure: show only t <= SECONDS")
    p.add_argument("--dpi", type=_positive_float, metavar="N", help="figure: PNG resolution (default 110)")


def _batch_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--batch",
        choices=["auto", "off"],
        default="auto",
        help=f"auto (default): run {what} as one batch when the runs share a structure, else one by one; "
        "off: one by one",
    )


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="auvsim", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    _scenario_parsers(sub)
    _campaign_parser(sub)
    _tool_parsers(sub)
    return ap


def _scenario_parsers(sub) -> None:
    """``run``, ``list``, ``show``, ``design`` and ``sweep``: the commands on scenarios."""
    p = sub.add_parser("run", help="run a scenario (default: the REMUS 10 m dive), or several side by side")
    p.add_argument(
        "scenario",
        nargs="*",
        help="shipped names (auvsim list) or .toml paths; several: one recording/figure of them all",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key, e.g. controller.p=0.1")
    p.add_argument("--json", action="store_true", help="print one JSON object with the metrics")
    p.add_argument("--out", metavar="DIR", help="save the trajectory as DIR/<scenario>.npz")
    p.add_argument("--record", metavar="PATH.rrd", help="write a headless Rerun recording")
    p.add_argument("--plot", metavar="PATH.png|.pdf|.svg", help="the thesis-style figure (format from the suffix)")
    _figure_options(p)
    p.add_argument(
        "--view",
        action="store_true",
        help="also stream the recording to a local Rerun viewer (spawned or already running on "
        "127.0.0.1:9876); without a display or viewer: a message, and the file only",
    )
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("list", help="list the shipped scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_list)

    p = sub.add_parser("show", help="print a scenario's resolved configuration")
    p.add_argument("scenario", nargs="?")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--toml", action="store_true", help="as a runnable TOML file (extends and --set applied)")
    p.set_defaults(fn=cmd_show)

    p = sub.add_parser("design", help="Laguerre set-up, Ω, Ψ, observer gain, closed-loop eigenvalues")
    p.add_argument("scenario", nargs="?")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_design)

    p = sub.add_parser("sweep", help="run a scenario over a grid of values in parallel")
    p.add_argument("scenario")
    p.add_argument(
        "--vary",
        action="append",
        metavar="KEY=V1,V2,...",
        help="values to vary (default: the scenario's [sweep] table)",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="PATH.png|.pdf|.svg", help="the runs overlaid (format from the suffix)")
    p.add_argument("--record-dir", metavar="DIR", help="one recording per run")
    p.add_argument("--record", metavar="PATH.rrd", help="one recording with every run side by side")
    _batch_option(p, "the grid")
    _figure_options(p)
    p.set_defaults(fn=cmd_sweep)


def _campaign_parser(sub) -> None:
    """``campaign run|status|report``."""
    p = sub.add_parser("campaign", help="Monte-Carlo and grid campaigns: serial, process pool or Dask; resumable")
    csub = p.add_subparsers(dest="action", required=True)
    c = csub.add_parser("run", help="run (or resume) a campaign into --out")
    c.add_argument("campaign", help="a shipped campaign (scenarios/campaigns/NAME.toml) or a .toml path")
    c.add_argument("--workers", type=_positive_int, help="local worker processes (default 1: serial)")
    c.add_argument(
        "--scheduler",
        metavar="local:N|tcp://HOST:8786",
        help="Dask: a LocalCluster of N processes on 127.0.0.1, or a running scheduler",
    )
    c.add_argument("--samples", type=_positive_int, help="samples per grid point (default: the file's)")
    c.add_argument("--out", metavar="DIR", help="results directory (default out/campaigns/NAME)")
    c.add_argument("--keep", metavar="worst:N,best:N,K", help="save these runs' .npz and .rrd in DIR/runs/")
    c.add_argument("--keep-by", default="iae", metavar="METRIC", help="metric ranking worst/best (default iae)")
    _batch_option(c, "each task's runs")
    c.add_argument("--json", action="store_true")
    c.set_defaults(fn=cmd_campaign)
    c = csub.add_parser("status", help="what a campaign directory holds")
    c.add_argument("campaign", metavar="DIR")
    c.add_argument("--json", action="store_true")
    c.set_defaults(fn=cmd_campaign)
    c = csub.add_parser("report", help="quantiles per grid point, failure counts, box plots")
    c.add_argument("campaign", metavar="DIR")
    c.add_argument("--plot", metavar="PATH.png|.pdf|.svg")
    c.add_argument("--dpi", type=_positive_float, metavar="N")
    c.add_argument("--json", action="store_true")
    c.set_defaults(fn=cmd_campaign)


def _tool_parsers(sub) -> None:
    """``bench``, ``sensitivity`` and ``validate``."""
    p = sub.add_parser("bench", help="benchmarks (medians; ratios against a baseline of the same run)")
    p.add_argument("what", choices=["design", "loop", "qp", "envs", "envelope", "peers", "campaign", "batch"])
    p.add_argument("--json", action="store_true")
    p.add_argument("--repeats", type=_positive_int)
    p.add_argument("--plant", choices=["extruder", "tanks", "copolymer"])
    p.add_argument("--runs", type=_positive_int, help="bench campaign: runs per executor (default 200)")
    p.add_argument(
        "--hydrodynamics",
        choices=["prestero", "fossen"],
        help="bench envs and envelope: the vehicle's force model (default prestero)",
    )
    p.add_argument(
        "--large",
        action="store_true",
        help="bench batch: also B = 10,000 vehicles and vector envs (about a minute each to build)",
    )
    p.add_argument("--plot", metavar="PATH.png|.pdf|.svg", help="bench batch: the figures against B (log-log)")
    p.set_defaults(fn=cmd_bench)

    p = sub.add_parser(
        "sensitivity",
        help="how far each metric moves when x0 or the design model is perturbed by a relative 1e-12",
    )
    p.add_argument("scenario", nargs="*", help="shipped names or .toml paths (default: the REMUS 10 m dive)")
    p.add_argument("--all", action="store_true", help="every shipped scenario")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--rel", type=float, default=1e-12, help="relative size of the perturbations (default 1e-12)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbations' signs (default 0)")
    p.add_argument("--json", action="store_true", help="one JSON list, every metric's change included")
    p.set_defaults(fn=cmd_sensitivity)

    p = sub.add_parser("validate", help="the MuJoCo REMUS against the independent reference ODE")
    p.add_argument("target", choices=["remus"])
    p.add_argument("--manoeuvre", action="append", help="run only these (default: all)")
    p.add_argument("--physics-dt", type=float, default=0.005, help="MuJoCo step, s (default 0.005)")
    p.add_argument(
        "--hydrodynamics",
        choices=["prestero", "fossen"],
        default="prestero",
        help="the force model, each against its own reference ODE (default prestero)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_validate)


@contextlib.contextmanager
def _c_stdout_to_stderr() -> Iterator[None]:
    """While ``--json`` work runs, what compiled code prints to file descriptor 1 goes to stderr.

    Solvers written in C (OSQP prints "Polishing not needed …" whatever its ``verbose``) write straight to the
    process's stdout, which would break the one JSON document ``--json`` promises there. Python's own
    ``sys.stdout`` keeps pointing at the real stdout (or at a test's capture), so the JSON still lands there.
    """
    try:
        sys.stdout.flush()
        on_fd1 = sys.stdout.fileno() == 1
    except (AttributeError, OSError, ValueError):  # captured (a test) or closed: the descriptor is still moved
        on_fd1 = False
    try:
        saved = os.dup(1)
    except OSError:  # no descriptor 1 at all: nothing to protect
        yield
        return
    old = sys.stdout
    try:
        os.dup2(2, 1)
        if on_fd1:
            sys.stdout = open(saved, "w", encoding=old.encoding, errors=old.errors, closefd=False)
        yield
    finally:
        try:
            sys.stdout.flush()
        finally:
            if sys.stdout is not old:
                sys.stdout.close()
                sys.stdout = old
            os.dup2(saved, 1)
            os.close(saved)


def main(argv: list[str] | None = None) -> int:
    from threadpoolctl import threadpool_limits

    from auvsim import blas_threads

    args = build_parser().parse_args(argv)
    guard = _c_stdout_to_stderr() if getattr(args, "json", False) else contextlib.nullcontext()
    try:
        with guard, threadpool_limits(limits=blas_threads(), user_api="blas"):
            return int(args.fn(args) or 0)
    except (AuvsimError, ControllersError) as exc:
        print(f"auvsim {args.command}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (`auvsim show X | head`): nothing left to say, and no traceback
        _silence_stdout()
        return 0
    except KeyboardInterrupt:
        print(f"auvsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except ImportError as exc:
        # Ctrl-C/SIGTERM while a compiled module initialises (scipy's HiGHS, MuJoCo) surfaces as
        # "ImportError: initialization failed" caused by the KeyboardInterrupt: an interruption, not a crash
        if isinstance(exc.__cause__, KeyboardInterrupt) or isinstance(exc.__context__, KeyboardInterrupt):
            print(f"auvsim {args.command}: interrupted", file=sys.stderr)
            return 130
        raise


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not fail again on the closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # not a real file descriptor (e.g. captured by a test)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
