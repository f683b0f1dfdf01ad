"""``auvsim campaign status|report``: counts, quantiles per grid point, and a box-plot figure."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.campaign.store import read_manifest, read_rows
from auvsim.campaign.worker import TIMING_COLUMNS
from auvsim.errors import OutputError
from auvsim.tables import text_table

__all__ = ["METRIC_PREFIXES", "campaign_report", "campaign_status", "format_report", "plot_report"]

#: the columns that are metrics (quantiles in the report); ``timing.*`` and ``wall_time_s`` are not
METRIC_PREFIXES = (
    "iae.",
    "rise_time.",
    "settling_time.",
    "overshoot.",
    "final_error.",
    "violation.",
    "qp.",
    "input_applied.",
)
QUANTILES = {"q05": 0.05, "q50": 0.5, "q95": 0.95}


def _load(out: str | Path) -> tuple[dict, Any]:
    man = read_manifest(out)
    if man is None:
        raise OutputError(f"{out}: no campaign.json here; is it the --out of `auvsim campaign run`?")
    return man, read_rows(out, set(man["run_hashes"]))


def campaign_status(out: str | Path) -> dict[str, Any]:
    """``runs`` planned, ``ok``, ``stopped``, ``error``, ``missing``, ``complete`` (every run finished)."""
    man, t = _load(out)
    st = t.column("status").to_pylist() if t.num_rows else []
    counts = {k: st.count(k) for k in ("ok", "stopped", "error")}
    missing = man["runs"] - len(st)
    return {
        "campaign_id": man["campaign_id"],
        "name": man["name"],
        "runs": man["runs"],
        **counts,
        "missing": missing,
        "complete": missing == 0 and counts["error"] == 0,
    }


def _quantiles(x: list) -> dict[str, float] | None:
    a = np.array([v for v in x if v is not None], dtype=float)
    a = a[np.isfinite(a)]
    if not a.size:
        return None
    return {k: float(np.quantile(a, q)) for k, q in QUANTILES.items()}


def campaign_report(out: str | Path) -> dict[str, Any]:
    """Quantiles (5/50/95 %) of every metric of the ``ok`` runs per grid point, and the counts.

    Returns
    -------
    dict
        ``campaign_id``, ``name``, ``runs``, ``ok``, ``stopped``, ``error``, ``missing``, ``grid_keys``,
        ``groups``: ``[{"values": {key: value}, "runs", "ok", "stopped", "error", "metrics": {NAME: {q05,
        q50, q95}}}]``; ``timing`` holds the wall-clock quantiles (not comparable between runs).
    """
    man, t = _load(out)
    rep = campaign_status(out)
    rows = t.to_pylist()
    cols = t.column_names
    metrics = [c for c in cols if c.startswith(METRIC_PREFIXES)]
    timing = [c for c in cols if c in TIMING_COLUMNS or c.startswith("timing.")]
    groups: dict[int, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["grid"], []).append(r)
    out_groups = []
    for g in sorted(groups):
        rs = groups[g]
        ok = [r for r in rs if r["status"] == "ok"]
        m = {c: q for c in metrics if (q := _quantiles([r.get(c) for r in ok])) is not None}
        tm = {c: q for c in timing if (q := _quantiles([r.get(c) for r in ok])) is not None}
        out_groups.append(
            {
                "values": {k: rs[0].get(f"value.{k}") for k in man["grid_keys"]},
                "grid": g,
                "runs": len(rs),
                "ok": len(ok),
                "stopped": sum(r["status"] == "stopped" for r in rs),
                "error": sum(r["status"] == "error" for r in rs),
                "metrics": m,
                "timing": tm,
            }
        )
    rep.update({"grid_keys": man["grid_keys"], "draw_keys": man["draw_keys"], "groups": out_groups})
    return rep


def _label(values: dict) -> str:
    return ", ".join(f"{k.split('.')[-1]}={v}" for k, v in values.items()) or "all runs"


def format_report(rep: dict[str, Any], columns: list[str] | None = None) -> str:
    """A text table: per group, q05 / q50 / q95 of the main metrics."""
    lines = [
        f"campaign {rep['name']} ({rep['campaign_id']}): {rep['runs']} runs, {rep['ok']} ok, "
        f"{rep['stopped']} stopped, {rep['error']} error, {rep['missing']} missing"
    ]
    for g in rep["groups"]:
        lines.append(f"\n[{_label(g['values'])}] {g['ok']}/{g['runs']} ok, {g['stopped']} stopped, {g['error']} error")
        names = columns or [
            c for c in g["metrics"] if c.startswith(("iae.", "overshoot.", "violation.max", "qp.failures"))
        ]
        table = [[c, q["q05"], q["q50"], q["q95"]] for c in names if (q := g["metrics"].get(c))]
        if table:
            lines += ["  " + line for line in text_table(["metric", "q05", "q50", "q95"], table).splitlines()]
    return "\n".join(lines)


def plot_report(out: str | Path, path: str | Path, dpi: float | None = None) -> Path:
    """Box plots per grid point of IAE (each output), overshoot (each output) and the largest
    constraint violation (a point per grid point when each has one run; one wide panel per metric
    when there are more than 8 grid points); written atomically in the format of the suffix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from auvsim.outputs import atomic_path, figure_format

    fmt = figure_format(path)
    man, t = _load(out)
    rows = [r for r in t.to_pylist() if r["status"] == "ok"]
    cols = [c for c in t.column_names if c.startswith(("iae.", "overshoot."))] + ["violation.max"]
    cols = [c for c in cols if any(r.get(c) is not None for r in rows)]
    groups = sorted({r["grid"] for r in rows})
    labels = []
    for g in groups:
        r0 = next(r for r in rows if r["grid"] == g)
        labels.append(_label({k: r0.get(f"value.{k}") for k in man["grid_keys"]}))
    n = max(1, len(cols))
    many = len(groups) > 8  # a grid of many points: one wide panel per metric, labels upright
    ncol = 1 if many else min(3, n)
    nrow = (n + ncol - 1) // ncol
    width = max(8.0, 0.32 * len(groups) + 1.5) if many else 4.2 * ncol
    height = (2.4 * nrow + 1.6) if many else (3.2 * nrow + 0.6 * (len(groups) > 4))
    fig, axes = plt.subplots(nrow, ncol, figsize=(width, height), squeeze=False, sharex=many)
    for ax, c in zip(axes.flat, cols, strict=False):
        data = [[r[c] for r in rows if r["grid"] == g and r.get(c) is not None] for g in groups]
        pos = range(1, len(groups) + 1)
        if all(len(d) <= 1 for d in data):  # one run per grid point (no draws): its value, not a box
            ax.plot([p for p, d in zip(pos, data, strict=True) if d], [d[0] for d in data if d], "o", ms=4)
        else:
            ax.boxplot(data, whis=(5, 95), showfliers=True)
        ax.set_xticks(
            pos,
            labels,
            rotation=90 if many else (30 if len(groups) > 3 else 0),
            ha="center" if many else "right",
            fontsize=6 if many else 7,
        )
        ax.set_title(c, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(cols) :]:
        ax.set_visible(False)
    single = all(sum(1 for r in rows if r["grid"] == g) <= 1 for g in groups)
    what = "one run per grid point" if single else "boxes: quartiles, whiskers 5–95 %"
    fig.suptitle(f"{man['name']}: {len(rows)} ok runs ({what})", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi or 110)
    plt.close(fig)
    return path


def to_json(rep: dict[str, Any]) -> str:
    """The report as JSON text."""
    return json.dumps(rep, indent=2, default=str)
