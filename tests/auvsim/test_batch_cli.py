"""``--batch auto|off`` for sweeps and campaigns: the batch path gives the single path's rows (issue 15)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import auvsim.campaign.worker as worker_mod
from auvsim.campaign import read_rows, run_campaign
from auvsim.campaign.execute import SerialExecutor
from auvsim.campaign.worker import TIMING_COLUMNS
from auvsim.cli import main
from auvsim.sweep import run_sweep, scenario_sweep

#: batch against single runs: the same arithmetic summed in another order (batched matmul vs mat-vec) and
#: certified QP optima (KKT to 1e-9 relative) over a stable closed loop, as tests/auvsim/test_batch_runner.py
REL_TOL = 1e-9
#: wall-clock QP timings differ between any two runs; the QP iteration count is the solver's own (the batch
#: path's constrained steps are solved by the batched dual active-set iteration, not the run's DAQP): not compared
TIMING_KEYS = ("median_us", "p99_us", "mean_iterations")
ARRAYS = ("t", "y", "r", "u", "udot", "xhat", "x", "u_cmd")

SHORT = ["simulation.duration=10"]
NOISE = ["simulation.seed=1,2", "simulation.noise_std=0.0,0.01"]
#: the second point's input disturbance makes the plant diverge at t ≈ 2 s; the first runs to the end
DIVERGE = (
    'simulation.disturbances=[{kind = "input", magnitude = [0.0, 0.0], start = 2.0}],'
    '[{kind = "input", magnitude = [1e12, 0.0], start = 2.0}]'
)


def _close(a, b, where: str) -> None:
    """Nested metrics equal, floats to REL_TOL relative (QP wall-clock timings skipped)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            if k not in TIMING_KEYS:
                _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert isinstance(b, float), where
        assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= REL_TOL * max(1.0, abs(a)), where
    else:
        assert a == b, where


def _same_rows(single: list[dict], batched: list[dict]) -> None:
    assert [r["path"] for r in single] == ["single"] * len(single)
    assert [r["path"] for r in batched] == ["batch"] * len(batched)
    assert all(r["not_batched"] is None for r in batched + single)
    for a, b in zip(single, batched, strict=True):
        assert set(a) == set(b)
        for k in ("overrides", "label", "status", "stop_reason", "samples", "error", "recording"):
            assert a[k] == b[k], k
        assert (a["stopped_at"] is None) == (b["stopped_at"] is None)
        if a["stopped_at"] is not None:
            assert b["stopped_at"] == pytest.approx(a["stopped_at"], rel=1e-12)
        _close(a["metrics"], b["metrics"], "metrics")
        _close(a["partial_metrics"], b["partial_metrics"], "partial_metrics")
        ta, tb = a["trajectory"], b["trajectory"]
        for name in ARRAYS:
            x, y = getattr(ta, name), getattr(tb, name)
            assert x.shape == y.shape, name
            assert np.max(np.abs(x - y), initial=0.0) <= REL_TOL * (1.0 + np.max(np.abs(x), initial=0.0)), name
        assert ta.qp_status == tb.qp_status and ta.meta.get("stopped") == tb.meta.get("stopped")


# ----------------------------------------------------------------------------- sweeps


def test_sweep_batch_auto_equals_off_noise_and_seeds() -> None:
    off = run_sweep("extruder_cmpc_case2", NOISE, base=SHORT, batch="off")
    auto = run_sweep("extruder_cmpc_case2", NOISE, base=SHORT)
    _same_rows(off, auto)
    assert len(auto) == 4 and all(r["status"] == "ok" for r in auto)
    # the noisy points differ from the noiseless ones: the seeds and noise reached each sample
    iae = [r["metrics"]["outputs"][0]["iae"] for r in auto]
    assert iae[0] == iae[2] and iae[1] != iae[3] and iae[0] != iae[1]


def test_sweep_batch_constrained_with_a_stopped_point() -> None:
    vary = ["simulation.r=[0.5, 1.0],[1.0, 1.0]"]
    off = run_sweep("extruder_cmpc_case6", vary, base=SHORT, batch="off")
    _same_rows(off, run_sweep("extruder_cmpc_case6", vary, base=SHORT))
    off = run_sweep("extruder_cmpc_case2", [DIVERGE], base=SHORT, batch="off")
    auto = run_sweep("extruder_cmpc_case2", [DIVERGE], base=SHORT, batch="auto")
    _same_rows(off, auto)
    assert [r["status"] for r in auto] == ["ok", "stopped"]
    st = auto[1]
    assert "diverged" in st["stop_reason"] and st["error"] == st["stop_reason"] and st["metrics"] is None
    assert st["partial_metrics"]["outputs"][0]["iae"] > 0 and 0 < st["samples"] < auto[0]["samples"]


def test_sweep_over_qp_methods_keeps_each_method() -> None:
    # a sweep comparing the thesis's QP methods runs on the batch path, but each run keeps its own method: its
    # QP statistics (iterations, failures, held samples) are the single run's exactly, not the batched solver's
    vary = scenario_sweep("extruder_cmpc_qpcase1")
    off = run_sweep("extruder_cmpc_qpcase1", vary, base=SHORT, batch="off")
    auto = run_sweep("extruder_cmpc_qpcase1", vary, base=SHORT)
    _same_rows(off, auto)
    for a, b in zip(off, auto, strict=True):
        assert a["metrics"]["qp"]["mean_iterations"] == pytest.approx(b["metrics"]["qp"]["mean_iterations"], rel=0)
        assert a["metrics"]["qp"]["solves"] > 0


def test_sweep_not_batchable_falls_back_and_says_why() -> None:
    rows = run_sweep("extruder_cmpc_case2", ["controller.N=2,3"], base=SHORT)
    assert [r["path"] for r in rows] == ["single", "single"]
    assert all("not batchable" in r["not_batched"] and "dimensions" in r["not_batched"] for r in rows)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    # a point that cannot be built: the single path names it in an error row
    rows = run_sweep("extruder_cmpc_case2", ["controller.N=[3, 3, 3],3"], base=SHORT)
    assert [r["status"] for r in rows] == ["error", "ok"] and rows[0]["path"] == "single"
    assert "one value per input" in rows[0]["error"]


def test_sweep_ctrl_c_inside_a_batch_stops_the_sweep(monkeypatch) -> None:
    import auvsim.build as br

    def interrupted(self, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(br.BatchSpec, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep("extruder_cmpc_case2", NOISE, base=SHORT)


def test_sweep_cli_batch_flag(capsys) -> None:
    args = ["sweep", "extruder_cmpc_case2", "--vary", NOISE[0], "--set", SHORT[0], "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["path"] == "batch" and out["not_batched"] is None and {r["path"] for r in out["runs"]} == {"batch"}
    assert main([*args, "--batch", "off"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert off["path"] == "single" and off["not_batched"] is None
    _close(
        [{k: v for k, v in r.items() if k != "path"} for r in out["runs"]],
        [{k: v for k, v in r.items() if k != "path"} for r in off["runs"]],
        "runs",
    )
    with pytest.raises(SystemExit) as exc:
        main([*args, "--batch", "maybe"])
    assert exc.value.code == 2
    assert "invalid choice: 'maybe'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["campaign", "run", "x.toml", "--batch", "maybe"])
    assert exc.value.code == 2
    with pytest.raises(Exception, match="batch"):
        run_sweep("extruder_cmpc_case2", NOISE, base=SHORT, batch="maybe")


# ----------------------------------------------------------------------------- campaigns

CAMPAIGN = """scenario = "{scenario}"
set = ["simulation.duration=10"]
samples = {samples}
seed = 11
batch_size = {batch}
[vary]
"{key}" = {values}
[[draw]]
key = "simulation.noise_std"
dist = "uniform"
low = 0.0
high = 0.01
[[draw]]
key = "simulation.seed"
dist = "integers"
low = 0
high = 100000
"""


def _campaign(tmp_path: Path, name: str, **kw) -> Path:
    fields = {"scenario": "extruder_cmpc_case6", "samples": 3, "batch": 3, "key": "controller.p"}
    fields["values"] = "[0.1, 0.12]"
    fields.update(kw)
    p = tmp_path / f"{name}.toml"
    p.write_text(CAMPAIGN.format(**fields))
    return p


def _table(out: Path) -> dict:
    t = read_rows(out)
    return {c: t.column(c).to_pylist() for c in t.column_names}


def _same_tables(a: dict, b: dict) -> None:
    assert set(a) == set(b)  # the same columns
    for c in a:
        if c in TIMING_COLUMNS or c.startswith("timing.") or c in ("worker", "qp.mean_iterations", "path"):
            continue
        _close(a[c], b[c], c)


def test_campaign_batch_auto_equals_off(tmp_path) -> None:
    p = _campaign(tmp_path, "c6")
    off = run_campaign(p, tmp_path / "off", executor=SerialExecutor(), progress=False, batch="off")
    auto = run_campaign(p, tmp_path / "auto", executor=SerialExecutor(), progress=False)
    assert off["ok"] == auto["ok"] == 6 and off["batched"] == 0 and auto["batched"] == 6
    assert auto["batch"] == "auto" and auto["not_batched"] is None
    a, b = _table(tmp_path / "off"), _table(tmp_path / "auto")
    _same_tables(a, b)
    assert set(a["path"]) == {"single"} and set(b["path"]) == {"batch"}  # each row says which loop computed it
    assert len(set(b["iae.SME"])) == 6  # every draw reached its run
    assert all(w > 0 for w in b["wall_time_s"])


def test_campaign_not_batchable_runs_one_by_one(tmp_path) -> None:
    # one task of 4 runs mixing N = 2 and N = 3: the controller dimensions differ
    p = _campaign(
        tmp_path, "mix", scenario="extruder_cmpc_case2", samples=2, batch=4, key="controller.N", values="[2, 3]"
    )
    auto = run_campaign(p, tmp_path / "auto", executor=SerialExecutor(), progress=False)
    assert auto["batched"] == 0 and "not batchable" in auto["not_batched"] and auto["ok"] == 4
    off = run_campaign(p, tmp_path / "off", executor=SerialExecutor(), progress=False, batch="off")
    assert off["not_batched"] is None
    _same_tables(_table(tmp_path / "off"), _table(tmp_path / "auto"))


def test_interrupted_batched_campaign_resumes(tmp_path, monkeypatch) -> None:
    p = _campaign(tmp_path, "int", samples=4, batch=2)  # 8 runs in 4 tasks of 2
    real = worker_mod.run_batched
    calls = []

    def second_interrupted(task):
        calls.append(task["runs"][0][0])
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(worker_mod, "run_batched", second_interrupted)
    s = run_campaign(p, tmp_path / "out", executor=SerialExecutor(), progress=False)
    assert s["interrupted"] and s["ran"] == 2 and s["batched"] == 2
    assert sorted(r["run"] for r in read_rows(tmp_path / "out").to_pylist()) == [0, 1]  # the batch kept nothing
    monkeypatch.setattr(worker_mod, "run_batched", real)
    s = run_campaign(p, tmp_path / "out", executor=SerialExecutor(), progress=False)
    assert not s["interrupted"] and s["skipped"] == 2 and s["ran"] == 6 and s["batched"] == 6
    rows = read_rows(tmp_path / "out").to_pylist()
    assert sorted(r["run"] for r in rows) == list(range(8)) and len({r["run_hash"] for r in rows}) == 8
    run_campaign(p, tmp_path / "ref", executor=SerialExecutor(), progress=False, batch="off")
    _same_tables(_table(tmp_path / "ref"), _table(tmp_path / "out"))


def test_campaign_cli_batch_flag(tmp_path, capsys) -> None:
    p = _campaign(tmp_path, "cli", samples=2, batch=2)
    assert main(["campaign", "run", str(p), "--out", str(tmp_path / "o"), "--batch", "off", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["batch"] == "off" and out["batched"] == 0
    assert main(["campaign", "run", str(p), "--out", str(tmp_path / "a"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["batch"] == "auto" and out["batched"] == 4
    with pytest.raises(Exception, match="--batch"):
        run_campaign(p, tmp_path / "b", batch="maybe")


# ----------------------------------------------------------------------------- auvsim bench batch

#: a bench figure's ratio is computed from the two rates it reports: equal to rounding
RATIO_REL = 1e-12


def test_bench_batch_keys_ratios_and_plot(tmp_path) -> None:
    from auvsim.bench.batch import bench_batch, plot_bench_batch

    res = bench_batch(repeats=1, Bs=(1, 2), sample_steps=20, vehicle_steps=5, env_steps=5, env_single_steps=20)
    assert list(res) == ["rows", "vehicle", "vector_env", "mission"]
    assert [(r["case"], r["B"]) for r in res["rows"]] == [
        (c, B) for c in ("extruder_cmpc_case2", "extruder_cmpc_case6") for B in (1, 2)
    ]
    for r in res["rows"]:
        assert {"case", "B", "us_per_sample_step", "single_us_per_step", "ratio"} <= set(r)
        assert r["ratio"] == pytest.approx(r["single_us_per_step"] / r["us_per_sample_step"], rel=RATIO_REL)
        assert r["us_per_sample_step"] > 0 and r["samples"] <= 20
    assert [r["B"] for r in res["vehicle"]] == [1, 2] == [r["B"] for r in res["vector_env"]]
    for r in res["vehicle"]:
        assert r["ratio"] == pytest.approx(r["vehicle_steps_per_s"] / r["single_vehicle_steps_per_s"], rel=RATIO_REL)
    for r in res["vector_env"]:
        assert r["ratio"] == pytest.approx(r["vector_env_steps_per_s"] / r["single_env_steps_per_s"], rel=RATIO_REL)
    assert [r["B"] for r in res["mission"]] == [1, 2]
    for r in res["mission"]:
        assert r["stopped"] == 0
        assert r["ratio"] == pytest.approx(r["vehicle_steps_per_s"] / r["single_vehicle_steps_per_s"], rel=RATIO_REL)
    png = plot_bench_batch(res, tmp_path / "b.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(Exception, match="positive"):
        bench_batch(Bs=(0,))


def test_bench_batch_caps_the_vehicles_unless_large(monkeypatch) -> None:
    import auvsim.bench.batch as bb
    import auvsim.bench.batch_linear as bl
    import auvsim.bench.batch_vehicle as bv
    import auvsim.bench.vector_env as ve
    from auvsim.bench.batch import VEHICLE_CAP, bench_batch

    seen: dict[str, list] = {}
    monkeypatch.setattr(bl, "bench_batch_linear", lambda Bs, **kw: seen.setdefault("linear", list(Bs)) and [])
    monkeypatch.setattr(bv, "bench_batch_vehicle", lambda Bs, **kw: seen.setdefault("vehicle", list(Bs)) and [])
    monkeypatch.setattr(ve, "bench_vector_env", lambda Bs, **kw: seen.setdefault("env", list(Bs)) and [])
    monkeypatch.setattr(bb, "mission_rows", lambda Bs, **kw: seen.setdefault("mission", list(Bs)) and [])
    bench_batch(Bs=(1, VEHICLE_CAP, 10000))
    cap = [1, VEHICLE_CAP]
    assert seen == {"linear": [1, VEHICLE_CAP, 10000], "vehicle": cap, "env": cap, "mission": cap}
    seen.clear()
    bench_batch(Bs=(1, 10000), large=True)
    assert seen == {"linear": [1, 10000], "vehicle": [1, 10000], "env": [1, 10000], "mission": [1]}


def test_bench_batch_cli(monkeypatch, capsys, tmp_path) -> None:
    from auvsim.bench import batch as bb

    seen = {}

    def fake(**kw):
        seen.update(kw)
        return {
            "rows": [{"case": "c", "B": 1, "us_per_sample_step": 2.0, "single_us_per_step": 4.0, "ratio": 2.0}],
            "vehicle": [{"B": 1, "vehicle_steps_per_s": 10.0, "single_vehicle_steps_per_s": 5.0, "ratio": 2.0}],
            "vector_env": [{"B": 1, "vector_env_steps_per_s": 3.0, "single_env_steps_per_s": 1.5, "ratio": 2.0}],
        }

    monkeypatch.setattr(bb, "bench_batch", fake)
    png = tmp_path / "bench.png"
    assert main(["bench", "batch", "--json", "--repeats", "1", "--large", "--plot", str(png)]) == 0
    assert set(json.loads(capsys.readouterr().out)) == {"rows", "vehicle", "vector_env"}
    assert seen == {"repeats": 1, "large": True} and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["bench", "batch"]) == 0 and seen["large"] is False
    assert "[batch: rows]" in capsys.readouterr().out
    assert main(["bench", "design", "--large"]) == 2
    assert "bench batch" in capsys.readouterr().err
