"""What a user sees: recordings read back (``rerun.chunk.RrdReader``), side-by-side runs, --view fallback."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from auvsim.build import run_config
from auvsim.cli import main
from auvsim.recording import record_runs, record_trajectory
from auvsim.scenario import load_scenario

SHORT = ["simulation.duration=6"]


def _entities(path: Path) -> dict[str, int]:
    """entity path -> rows (temporal chunks only), and the union of timeline names under key ``#timelines``."""
    rows: dict[str, int] = {}
    timelines: set[str] = set()
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        rows[chunk.entity_path.lstrip("/")] = rows.get(chunk.entity_path.lstrip("/"), 0) + chunk.num_rows
        timelines |= set(chunk.timeline_names)
    return rows, timelines


def _blueprint_rows(path: Path) -> list[dict]:
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    out = []
    for chunk in reader.stream(store=bp):
        out += [{"entity": chunk.entity_path, **row} for row in chunk.to_record_batch().to_pylist()]
    return out


def _static_names(path: Path) -> dict[str, list]:
    names = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            cols = chunk.to_record_batch().to_pydict()
            if "SeriesLines:names" in cols:
                names[chunk.entity_path.lstrip("/")] = cols["SeriesLines:names"][0]
    return names


@pytest.fixture(scope="module")
def dive():
    cfg = load_scenario("remus_impc_dive10", SHORT)
    return cfg, run_config(cfg)


def test_entities_are_named_by_quantity_and_views_cover_the_run(dive, tmp_path: Path) -> None:
    cfg, traj = dive
    path = record_trajectory(traj, tmp_path / "dive.rrd", info={"description": cfg["description"], "parameters": cfg})
    rows, timelines = _entities(path)
    assert timelines == {"sim_time", "sample"}  # no stray log_time
    for p in rows:
        assert not any(part.isdigit() for part in p.split("/")), f"an index, not a quantity: {p}"
    for p in (
        "outputs/z/y",
        "outputs/theta/y_deg",
        "inputs/delta_r/udot_deg",
        "plant/x/theta",
        "plant/x/q_deg",
        "observer/xhat/y/z",
        "world/trail",
    ):
        assert p in rows, p
    K = traj.n_samples
    assert rows["outputs/z/y"] == K
    # limits: lines over the run, not one row per sample
    lims = {p: n for p, n in rows.items() if p.startswith("limits/")}
    assert lims and all(n == 2 for n in lims.values())
    # the trail is columns at most TRAIL_ROWS rows
    assert 2 <= rows["world/trail"] <= 301
    names = _static_names(path)
    assert names["outputs/theta/y_deg"] == ["theta [deg]"]
    assert names["inputs/delta_r/udot_deg"] == ["d/dt delta_r [deg/s]"]
    assert names["observer/xhat/y/z"] == ["y[z] [m]"]
    bp = _blueprint_rows(path)
    view_names = [str(n) for r in bp for n in (r.get("ViewBlueprint:display_name") or [])]
    text = " ".join(view_names)
    assert "rate of delta_r [deg/s]" in text and "output theta [deg]" in text
    assert "plant: angles [deg]" in text and "plant: angular velocities [deg/s]" in text
    assert "REMUS chase (follows the vehicle)" in text and "run info" in text
    ranges = [r["VisibleTimeRanges:ranges"] for r in bp if r.get("VisibleTimeRanges:ranges")]
    assert ranges
    for rng in ranges:
        (tr,) = rng
        assert tr["timeline"] == "sim_time"
        assert tr["range"]["start"] <= traj.t[0] * 1e9 and tr["range"]["end"] >= traj.t[-1] * 1e9 - 1
    # every time-series view's contents: no x, y position series (they are in the 3D view)
    contents = " ".join(str(r.get("ViewContents:query", "")) for r in bp)
    assert "/plant/x/z" in contents and "/plant/x/x " not in contents + " "
    info = [c for c in RrdReader(path).stream() if c.entity_path == "/run/info"]
    doc = info[0].to_record_batch().to_pydict()["TextDocument:text"][0][0]
    assert cfg["description"] in doc and "## metrics" in doc and "resolved parameters" in doc


def test_qp_panels_only_when_a_qp_was_solved(tmp_path: Path) -> None:
    traj = run_config(load_scenario("extruder_cmpc_case1", SHORT))
    assert not traj.qp_solved.any()
    path = record_trajectory(traj, tmp_path / "noqp.rrd")
    names = {str(n) for r in _blueprint_rows(path) for n in (r.get("ViewBlueprint:display_name") or [])}
    assert "output SME" in names and "QP iterations" not in names


def test_several_runs_in_one_recording_one_labelled_subtree_each(tmp_path: Path) -> None:
    trajs = [run_config(load_scenario("extruder_cmpc_case1", [*SHORT, f"controller.p={p}"])) for p in ("0.05", "0.1")]
    path = record_runs(trajs, tmp_path / "cmp.rrd", labels=["p=1/20", "p=1/10"])
    rows, _ = _entities(path)
    runs = {p.split("/")[1] for p in rows}
    assert {p.split("/")[0] for p in rows} == {"runs"} and runs == {"p_1_20", "p_1_10"}
    for r in runs:
        assert f"runs/{r}/outputs/SME/y" in rows
    names = _static_names(path)
    assert names["runs/p_1_20/outputs/SME/y"] == ["p=1/20: SME"]
    # the output view overlays both runs
    contents = [str(r.get("ViewContents:query")) for r in _blueprint_rows(path) if r.get("ViewContents:query")]
    assert any("/runs/p_1_20/outputs/SME/y" in c and "/runs/p_1_10/outputs/SME/y" in c for c in contents)


def test_cli_run_several_and_sweep_record_side_by_side(tmp_path: Path, capsys) -> None:
    rec = tmp_path / "cmp.rrd"
    rc = main(
        [
            "run",
            "extruder_cmpc_case1",
            "extruder_cmpc_case2",
            "--set",
            "simulation.duration=4",
            "--record",
            str(rec),
            "--plot",
            str(tmp_path / "cmp.svg"),
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["scenario"] for r in out] == ["extruder_cmpc_case1", "extruder_cmpc_case2"]
    assert all(r["status"] == "ok" and "outputs" in r for r in out)
    rows, _ = _entities(rec)
    assert {p.split("/")[1] for p in rows} == {"extruder_cmpc_case1", "extruder_cmpc_case2"}
    assert b"<svg" in (tmp_path / "cmp.svg").read_bytes()[:400]
    sweep = tmp_path / "sweep.rrd"
    rc = main(
        [
            "sweep",
            "extruder_cmpc_case1",
            "--set",
            "simulation.duration=4",
            "--vary",
            "controller.p=1/20,1/10",
            "--record",
            str(sweep),
            "--json",
        ]
    )
    assert rc == 0
    rows, _ = _entities(sweep)
    assert {p.split("/")[1] for p in rows} == {"p_1_20", "p_1_10"}


def test_view_without_a_display_falls_back_to_the_file(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("auvsim.recording.stream.VIEWER_PORT", 1)  # nothing listens there: no viewer
    monkeypatch.setattr("sys.platform", "linux")
    rec = tmp_path / "v.rrd"
    rc = main(["run", "extruder_cmpc_case1", "--set", "simulation.duration=3", "--record", str(rec), "--view"])
    assert rc == 0
    err = capsys.readouterr().err
    assert re.search(r"--view: no display .* falls back to the file", err)
    assert rec.stat().st_size > 0 and RrdReader(rec).recordings()


def test_view_streams_sample_by_sample_to_a_listening_viewer(tmp_path: Path, monkeypatch, capsys) -> None:
    """A gRPC server on loopback stands in for the viewer: every sample goes to it during the run."""
    import socket
    import subprocess
    import sys
    import time

    import auvsim.recording as recording

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import time, rerun as rr; rr.init('viewer-stand-in'); rr.serve_grpc(grpc_port={port}); time.sleep(60)",
        ]
    )
    try:
        deadline = time.monotonic() + 30
        while True:  # wait (bounded) for the stand-in to listen
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    pytest.fail("the rerun gRPC stand-in did not start")
                time.sleep(0.1)
        monkeypatch.setattr(recording.stream, "VIEWER_PORT", port)
        seen: list[int] = []
        original = recording.LiveView.__call__

        def spy(self, k, sample):
            seen.append(k)
            return original(self, k, sample)

        monkeypatch.setattr(recording.LiveView, "__call__", spy)
        rec = tmp_path / "v.rrd"
        rc = main(["run", "extruder_cmpc_case1", "--set", "simulation.duration=3", "--record", str(rec), "--view"])
        assert rc == 0
        err = capsys.readouterr().err
        assert f"streaming to the Rerun viewer at 127.0.0.1:{port}" in err
        assert seen == list(range(31))  # every sample, in order, while the run computed
        assert RrdReader(rec).recordings()  # and the file as without --view
    finally:
        server.kill()
        server.wait(timeout=10)
