"""Kill test: ``auvsim run --out --record --plot`` killed by SIGINT, SIGTERM and SIGKILL at seeded random moments.

Whatever the moment, every file under a final name is absent, byte-identical to the previous
version, or complete and readable (``numpy.load`` of every key, ``rerun.chunk.RrdReader``
without warnings, ``PIL.Image.verify``). SIGINT and SIGTERM delivered once the closed loop
runs always exit 3 and leave a readable ``<name>.partial.npz`` (or, when the signal came after
the loop finished, the complete ``<name>.npz``), and no temporary file.
"""

from __future__ import annotations

import io
import os
import random
import signal
import subprocess
import sys
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from auvsim.outputs import is_temp_name

SCENARIO = "extruder_cmpc_case2"
#: s of simulated time (dt = 0.1 s). SIGKILL runs are short so that kills land in every phase, also
#: while the outputs are written; SIGINT/SIGTERM runs are long so the signal usually lands in the loop
DURATION_KILL = 150
DURATION_SIGNAL = 1000
MARKER = "auvsim run: loop started"
FINAL = (f"{SCENARIO}.npz", f"{SCENARIO}.partial.npz", "x.rrd", "x.png")


def _previous_versions() -> dict[str, bytes]:
    """Small valid files of each kind, standing for the outputs of an earlier run."""
    import rerun as rr
    from PIL import Image

    out: dict[str, bytes] = {}
    buf = io.BytesIO()
    np.savez(buf, old=np.arange(3))
    out[f"{SCENARIO}.npz"] = buf.getvalue()
    buf = io.BytesIO()
    np.savez(buf, older=np.arange(4))
    out[f"{SCENARIO}.partial.npz"] = buf.getvalue()
    buf = io.BytesIO()
    Image.new("RGB", (4, 4), (255, 0, 0)).save(buf, format="PNG")
    out["x.png"] = buf.getvalue()
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        rec = rr.RecordingStream("previous")
        rec.save(os.path.join(d, "p.rrd"))
        rec.log("a", rr.Scalars([1.0]))
        rec.flush()
        rec.disconnect()
        out["x.rrd"] = Path(d, "p.rrd").read_bytes()
    return out


def _readable(path: Path) -> str | None:
    """None when ``path`` is a complete, readable file of its kind, else what is wrong."""
    try:
        if path.suffix == ".npz":
            from auvsim.trajectory import Trajectory

            with np.load(path, allow_pickle=False) as z:
                for k in z.files:
                    z[k]
            tr = Trajectory.load(path)
            if tr.n_samples == 0 and not path.name.endswith(".partial.npz"):
                return "no samples"
        elif path.suffix == ".rrd":
            from rerun.chunk import RrdReader

            with warnings.catch_warnings():
                warnings.simplefilter("error")  # "no footer/manifest": a truncated file
                reader = RrdReader(path)
                if not reader.recordings():
                    return "no recording"
                if not list(reader.stream()):
                    return "no chunks"
        elif path.suffix == ".png":
            from PIL import Image

            with Image.open(path) as im:
                im.verify()
        else:
            return "unexpected file"
    except Exception as exc:  # any failure to read is the finding
        return f"{type(exc).__name__}: {exc}"
    return None


@dataclass
class Outcome:
    sig: str
    when: str  # "before-loop", "in-run", "kill", "finished-first"
    rc: int | None = None
    result: str = ""
    problems: list[str] = field(default_factory=list)


def _trial(i: int, seed: int, root: Path, prev: dict[str, bytes]) -> Outcome:
    rng = random.Random(seed * 1000 + i)
    sig = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)[i % 3]
    d = root / f"t{i:03d}"
    d.mkdir()
    written: dict[str, bytes] = {}
    if rng.random() < 0.5:
        for name, data in prev.items():
            if name.endswith(".partial.npz") and rng.random() < 0.5:
                continue
            (d / name).write_bytes(data)
            written[name] = data
    env = {k: v for k, v in os.environ.items() if k != "AUVSIM_PROGRESS"}
    env.update(MUJOCO_GL="disable", AUVSIM_TEST_READY="1", PYTHONUNBUFFERED="1")
    duration = DURATION_KILL if sig == signal.SIGKILL else DURATION_SIGNAL
    cmd = [
        sys.executable,
        "-m",
        "auvsim.cli",
        "run",
        SCENARIO,
        "--set",
        f"simulation.duration={duration}",
        "--out",
        str(d),
        "--record",
        str(d / "x.rrd"),
        "--plot",
        str(d / "x.png"),
    ]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    ready = threading.Event()
    err_lines: list[str] = []

    def read_err() -> None:
        assert p.stderr is not None
        for line in p.stderr:
            err_lines.append(line)
            if line.strip() == MARKER:
                ready.set()

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    out = Outcome(signal.Signals(sig).name, "in-run")
    if sig == signal.SIGKILL:
        out.when = "kill"
        time.sleep(rng.uniform(0.0, 4.0))
    elif rng.random() < 0.15:
        out.when = "before-loop"
        time.sleep(rng.uniform(0.0, 1.0))
    else:
        if not ready.wait(60):
            p.kill()
            p.wait()
            out.problems.append("no loop-started marker within 60 s")
            return out
        time.sleep(rng.uniform(0.0, 1.0))
    if p.poll() is None:
        p.send_signal(sig)
        if out.when == "before-loop" and ready.is_set():
            out.when = "in-run"
    else:
        out.when = "finished-first"
    try:
        p.wait(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        out.problems.append("did not stop within 120 s of the signal")
    reader.join(10)
    out.rc = p.returncode
    stderr = "".join(err_lines)

    names = sorted(f.name for f in d.iterdir())
    temps = [n for n in names if is_temp_name(n)]
    for n in names:
        if is_temp_name(n):
            continue
        if n not in FINAL:
            out.problems.append(f"unexpected file {n}")
            continue
        if n in written and (d / n).read_bytes() == written[n]:
            continue
        why = _readable(d / n)
        if why is not None:
            out.problems.append(f"{n} is neither the previous version nor complete: {why}")
    if sig == signal.SIGKILL or out.when == "finished-first":
        out.result = f"rc={out.rc}"
        return out
    if temps:
        out.problems.append(f"temporary files left after {out.sig}: {temps}")
    partial = d / f"{SCENARIO}.partial.npz"
    complete = d / f"{SCENARIO}.npz"
    fresh_partial = partial.exists() and partial.read_bytes() != written.get(partial.name)
    fresh_complete = complete.exists() and complete.read_bytes() != written.get(complete.name)
    if out.when == "before-loop":
        out.result = f"rc={out.rc}"
        # nothing computed yet: Python's startup (killed by the signal), main's 130, or the loop's 3
        if out.rc not in (3, 130, -signal.SIGINT, -signal.SIGTERM):
            out.problems.append(f"{out.sig} before the loop: exit {out.rc}\n{stderr}")
        return out
    if out.rc != 3:
        out.problems.append(f"{out.sig} during the run: exit {out.rc}, expected 3\n{stderr}")
    if "received after the run completed" in stderr:
        out.result = "completed"
        if not fresh_complete:
            out.problems.append("signal after the loop: no fresh complete npz")
    else:
        out.result = "partial"
        if not fresh_partial:
            out.problems.append(f"{out.sig} during the run left no fresh {partial.name}\n{stderr}")
        elif complete.exists() and complete.read_bytes() != written.get(complete.name):
            out.problems.append("a partial run replaced the complete npz")
    return out


def _kill_trials(tmp_path: Path, n: int, seed: int, workers: int = 2) -> list[Outcome]:
    prev = _previous_versions()
    with ThreadPoolExecutor(workers) as ex:
        outcomes = list(ex.map(lambda i: _trial(i, seed, tmp_path, prev), range(n)))
    problems = [f"trial {i} {o.sig} {o.when}: {p}" for i, o in enumerate(outcomes) for p in o.problems]
    assert not problems, "\n".join(problems)
    return outcomes


def _summary(outcomes: list[Outcome]) -> str:
    from collections import Counter

    c = Counter((o.sig, o.when, o.result) for o in outcomes)
    return ", ".join(f"{s}/{w}/{r}: {k}" for (s, w, r), k in sorted(c.items()))


def test_kill_at_random_moments_never_loses_or_corrupts_an_output(tmp_path: Path) -> None:
    t0 = time.monotonic()
    outcomes = _kill_trials(tmp_path, 30, seed=1)
    print(f"\n30 kill trials in {time.monotonic() - t0:.1f} s: {_summary(outcomes)}")
    in_run = [o for o in outcomes if o.sig != "SIGKILL" and o.when == "in-run"]
    assert len(in_run) >= 10  # the strict case (exit 3, a fresh partial) is exercised


@pytest.mark.slow
def test_kill_many_more_trials(tmp_path: Path) -> None:
    t0 = time.monotonic()
    outcomes = _kill_trials(tmp_path, 120, seed=2)
    print(f"\n120 kill trials in {time.monotonic() - t0:.1f} s: {_summary(outcomes)}")
