"""Campaigns (issue 14): draws by seed, bad input, identical metrics serial / pool / Dask, resume, a killed worker."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from auvsim.campaign import load_campaign, make_plan, read_rows, run_campaign
from auvsim.campaign.execute import DaskExecutor, PoolExecutor, SerialExecutor
from auvsim.campaign.worker import TIMING_COLUMNS, run_batch
from auvsim.cli import main

SMALL = """scenario = "extrudersiso_cmpc_qpcase1"
set = ["simulation.duration={duration}"]
samples = {samples}
seed = 7
batch_size = {batch}
[vary]
"controller.N" = [2, 3]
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
[[draw]]
key = "controller.R"
dist = "truncnormal"
mean = 0.01
std = 0.002
low = 0.005
high = 0.02
"""


def _write(
    tmp_path: Path,
    name: str = "small",
    *,
    duration: float = 20,
    samples: int = 4,
    batch: int = 2,
    text: str | None = None,
) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(text if text is not None else SMALL.format(duration=duration, samples=samples, batch=batch))
    return p


def _metrics(out: Path) -> dict:
    t = read_rows(out)
    return {
        c: t.column(c).to_pylist()
        for c in t.column_names
        if c not in TIMING_COLUMNS and not c.startswith("timing.") and c != "worker"
    }


@pytest.fixture(scope="module")
def dask2():
    ex = DaskExecutor(workers=2)
    yield ex
    ex.close()


def test_draws_reproducible_by_seed(tmp_path):
    p = _write(tmp_path)
    c, path = load_campaign(p)
    a, b = make_plan(c, path), make_plan(c, path)
    assert [r.values for r in a.runs] == [r.values for r in b.runs]
    # draw j of sample s comes from SeedSequence(seed).spawn by sample index, then by draw
    ss = np.random.SeedSequence(7).spawn(4)[2].spawn(3)[0]
    assert a.runs[2].values["simulation.noise_std"] == np.random.default_rng(ss).uniform(0.0, 0.01)
    # sample s does not depend on the total, nor on the grid point (common random numbers)
    c8, _ = load_campaign(p, samples=8)
    big = make_plan(c8, path)
    assert big.campaign_id == a.campaign_id
    assert [r.values for r in big.runs[:4]] == [r.values for r in a.runs[:4]]
    assert a.runs[1].values["simulation.seed"] == a.runs[5].values["simulation.seed"]
    assert all(0.005 <= r.values["controller.R"] <= 0.02 for r in big.runs)
    other = _write(tmp_path, "other", text=p.read_text().replace("seed = 7", "seed = 8"))
    c2, path2 = load_campaign(other)
    assert [r.values for r in make_plan(c2, path2).runs] != [r.values for r in a.runs]


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (('key = "simulation.noise_std"', 'key = "simulation.noise_stdd"'), "noise_stdd"),
        (('"controller.N" = [2, 3]', '"controller.NN" = [2, 3]'), "NN"),
        (("std = 0.002", "std = -0.1"), "std"),
        (("low = 0.0\nhigh = 0.01", "low = 0.02\nhigh = 0.01"), "low"),
        (("samples = 4", "samples = 0"), "samples"),
        (('dist = "uniform"', 'dist = "gamma"'), "dist"),
        (("seed = 7", "seed = 7\nsamplez = 3"), "samplez"),
        # an integers bound past int64 passed the check, then failed inside numpy after the plan was made
        (("low = 0\nhigh = 100000", "low = 0\nhigh = 1e30"), "int64"),
    ],
)
def test_bad_input_exit_2_naming_the_key(tmp_path, capsys, edit, needle):
    p = _write(tmp_path)
    p.write_text(p.read_text().replace(*edit, 1))
    out = tmp_path / "out"
    assert main(["campaign", "run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and str(p) in err, err
    assert not (out / "parts").exists()


def test_scheduler_not_answering_and_foreign_out(tmp_path, capsys, monkeypatch):
    from auvsim import sweepgrid  # where the executors live (auvsim.campaign.execute re-exports them)

    monkeypatch.setattr(sweepgrid, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = _write(tmp_path)
    addr = f"tcp://127.0.0.1:{port}"
    assert main(["campaign", "run", str(p), "--scheduler", addr, "--out", str(tmp_path / "o")]) == 2
    assert addr in capsys.readouterr().err
    assert main(["campaign", "run", str(p), "--scheduler", "local:0", "--out", str(tmp_path / "o")]) == 2
    out = tmp_path / "o2"
    run_campaign(p, out, samples=1, progress=False)
    other = _write(tmp_path, "other", text=p.read_text().replace("seed = 7", "seed = 9"))
    assert main(["campaign", "run", str(other), "--out", str(out)]) == 2
    assert "another campaign" in capsys.readouterr().err


def test_identical_metrics_serial_pool_dask(tmp_path, dask2):
    p = _write(tmp_path)
    s = run_campaign(p, tmp_path / "s", executor=SerialExecutor(), progress=False)
    pool = PoolExecutor(2)
    try:
        run_campaign(p, tmp_path / "p", executor=pool, progress=False)
    finally:
        pool.close()
    run_campaign(p, tmp_path / "d", executor=dask2, progress=False)
    a, b, c = _metrics(tmp_path / "s"), _metrics(tmp_path / "p"), _metrics(tmp_path / "d")
    assert s["ok"] == 8 and a["run"] == list(range(8))
    assert "iae.SME" in a and "timing.qp_median_us" in read_rows(tmp_path / "s").column_names
    assert a == b == c  # bit for bit, every metric (QP wall-clock timings excepted)


def _kill_once(task: dict, marker: str) -> dict:
    """Kill this worker process the first time it gets run 3 (a marker file fires it once)."""
    marker = Path(marker)
    if any(r[0] == 3 for r in task["runs"]) and not marker.exists():
        marker.write_text("killed")
        os._exit(1)
    return run_batch(task)


def test_worker_killed_mid_campaign_loses_nothing(tmp_path, dask2):
    import functools

    p = _write(tmp_path)
    marker = tmp_path / "marker"
    s = run_campaign(
        p, tmp_path / "k", executor=dask2, task_fn=functools.partial(_kill_once, marker=str(marker)), progress=False
    )
    assert marker.exists()
    assert s["ok"] == 8
    rows = read_rows(tmp_path / "k").to_pylist()
    assert sorted(r["run"] for r in rows) == list(range(8))
    run_campaign(p, tmp_path / "ref", executor=SerialExecutor(), progress=False)
    assert _metrics(tmp_path / "k") == _metrics(tmp_path / "ref")


def test_resume_after_interrupt_runs_only_what_is_missing(tmp_path):
    p = _write(tmp_path, duration=800, samples=4, batch=1)  # 8 runs of ~0.4 s
    out = tmp_path / "out"
    env = {**os.environ, "MUJOCO_GL": "disable"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "auvsim.cli", "campaign", "run", str(p), "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t0 = time.time()
    while time.time() - t0 < 60 and len(list((out / "parts").glob("part-*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    first = read_rows(out).to_pylist()
    assert 2 <= len(first) < 8, err
    s = run_campaign(p, out, progress=False)
    assert s["skipped"] == len(first) and s["ran"] == 8 - len(first)
    rows = read_rows(out).to_pylist()
    assert sorted(r["run"] for r in rows) == list(range(8))  # no duplicate, none missing
    assert len({r["run_hash"] for r in rows}) == 8
    assert main(["campaign", "run", str(p), "--out", str(out)]) == 0  # nothing left: runs none


def test_report_status_and_keep(tmp_path, capsys):
    import json

    p = _write(tmp_path)
    out = tmp_path / "out"
    assert main(["campaign", "run", str(p), "--out", str(out), "--keep", "worst:1,best:1,0"]) == 0
    capsys.readouterr()
    assert main(["campaign", "report", str(out), "--json", "--plot", str(tmp_path / "r.png")]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["runs"] == 8 and rep["ok"] == 8 and rep["stopped"] == 0
    assert [g["values"] for g in rep["groups"]] == [{"controller.N": 2}, {"controller.N": 3}]
    q = rep["groups"][0]["metrics"]["iae.SME"]
    assert q["q05"] <= q["q50"] <= q["q95"]
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    kept = sorted(x.name for x in (out / "runs").iterdir())
    assert "run-000000.npz" in kept and any(k.endswith(".rrd") for k in kept)
    npz = np.load(out / "runs" / "run-000000.npz", allow_pickle=False)
    assert npz["t"].size > 0
    assert main(["campaign", "status", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["missing"] == 0
