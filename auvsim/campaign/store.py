"""A campaign's directory: ``campaign.json`` (what it is) and ``parts/*.parquet`` (one row per run).

Each part is written to a temporary name and renamed (:func:`auvsim.outputs.atomic_file`); a part
holds complete rows only. The results open without auvsim::

    import glob, pandas as pd
    df = pd.concat(map(pd.read_parquet, sorted(glob.glob("out/parts/*.parquet"))))

(parts may differ in columns: a batch whose runs all failed has no metric columns, so read them one
by one and concatenate, as above, or with ``polars.concat(..., how="diagonal")``). When a run
appears more than once (an ``error`` row rerun by a later invocation) its ``ok``/``stopped`` row wins,
else the latest; :func:`read_rows` does this.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from auvsim.errors import OutputError

__all__ = ["FINISHED", "read_manifest", "read_rows", "write_manifest", "write_part"]

#: statuses of a finished run (skipped on resume); ``error`` rows and missing runs are run again
FINISHED = ("ok", "stopped")
MANIFEST = "campaign.json"


def read_manifest(out: str | Path) -> dict | None:
    """``<out>/campaign.json``, or None when there is none."""
    p = Path(out) / MANIFEST
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise OutputError(f"{p}: not a campaign manifest ({exc})") from None


def prepare_out(out: str | Path, campaign_id: str, name: str) -> Path:
    """Check ``out`` is writable and empty or holds this same campaign; refuse another campaign."""
    from auvsim.outputs import check_output_dir

    d = check_output_dir(out)
    man = read_manifest(d)
    if man is not None:
        if man.get("campaign_id") != campaign_id:
            raise OutputError(
                f"{d} holds another campaign ({man.get('name')!r}, id {man.get('campaign_id')}), "
                f"not {name!r} (id {campaign_id}); give another --out — results are never mixed"
            )
    elif (d / "parts").exists() or any(p for p in d.iterdir() if not p.name.startswith(".")):
        raise OutputError(f"{d} is not empty and holds no {MANIFEST}; give an empty or new --out directory")
    (d / "parts").mkdir(exist_ok=True)
    return d


def write_manifest(out: Path, manifest: dict) -> None:
    """Write ``campaign.json`` atomically."""
    from auvsim.outputs import atomic_file

    with atomic_file(out / MANIFEST, "w") as fh:
        json.dump(manifest, fh, indent=1, default=str)


def write_part(out: Path, first_run: int, data: bytes, nonce: str) -> Path:
    """Write one part's Parquet bytes atomically as ``parts/part-<first run>-<hash>.parquet``."""
    import hashlib

    from auvsim.outputs import atomic_file

    h = hashlib.sha256(data + nonce.encode()).hexdigest()[:12]
    path = out / "parts" / f"part-{first_run:06d}-{h}.parquet"
    with atomic_file(path) as fh:
        fh.write(data)
    return path


def read_rows(out: str | Path, hashes: set[str] | None = None):
    """Every run's row (deduplicated by ``run_hash``) as a ``pyarrow.Table`` sorted by ``run``.

    Parameters
    ----------
    hashes : set of str, optional
        Keep only these runs (the current plan's).
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from auvsim.outputs import is_temp_name

    parts = sorted(p for p in (Path(out) / "parts").glob("*.parquet") if not is_temp_name(p.name))
    parts.sort(key=lambda p: p.stat().st_mtime_ns)
    tables = [pq.read_table(p) for p in parts]
    if not tables:
        return pa.table(
            {
                "run": pa.array([], pa.int64()),
                "status": pa.array([], pa.string()),
                "run_hash": pa.array([], pa.string()),
            }
        )
    t = pa.concat_tables(tables, promote_options="permissive")
    rh = t.column("run_hash").to_pylist()
    st = t.column("status").to_pylist()
    best: dict[str, int] = {}
    for i, h in enumerate(rh):
        if hashes is not None and h not in hashes:
            continue
        j = best.get(h)
        if j is None or st[j] not in FINISHED:
            best[h] = i  # a finished row wins; otherwise the latest
    t = t.take(pa.array(sorted(best.values()), pa.int64()))
    return t.take(pc.sort_indices(t, sort_keys=[("run", "ascending")]))


def nonce() -> str:
    """A per-invocation string that keeps part names of two invocations apart."""
    return f"{os.getpid()}-{time.time_ns()}"


def manifest_for(plan: Any) -> dict:
    """What ``campaign.json`` records of a plan."""
    return {
        "format": 1,
        "campaign_id": plan.campaign_id,
        "name": Path(plan.source).stem,
        "source": plan.source,
        "scenario": plan.scenario_path,
        "scenario_hash": plan.scenario_hash,
        "campaign": plan.campaign.model_dump(),
        "samples": plan.campaign.samples,
        "runs": len(plan.runs),
        "grid_keys": plan.grid_keys,
        "draw_keys": plan.draw_keys,
        "run_hashes": [r.hash for r in plan.runs],
    }
