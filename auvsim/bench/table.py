"""The benchmarks' rendering of their results, through :mod:`auvsim.tables` (the one table writer).

A table is rendered to plain text (no colour, no box-drawing characters, never wrapped or truncated:
the console is as wide as the table) unless stdout is a terminal, where the header is bold. Cells are
the strings given; :func:`cell` is the number format of ``auvsim bench`` (4 significant digits).
"""

from __future__ import annotations

from auvsim.tables import cell, make_table, render, rows_table

__all__ = ["cell", "format_result", "make_table", "render", "rows_table"]


def format_result(what: str, result: dict, *, terminal: bool | None = None) -> str:
    """A human-readable rendering of a bench result: one ``[what: key]`` table per list of row dicts.

    The columns are every key whose value is neither a list nor a dict, in first-seen order; any other
    entry is printed as ``[what: key] value``.
    """
    parts = []
    for key, rows in result.items():
        if isinstance(rows, list) and rows and isinstance(rows[0], dict):
            cols = list(dict.fromkeys(k for r in rows for k in r if not isinstance(r[k], list | dict)))
            parts.append(f"[{what}: {key}]\n" + rows_table(rows, cols, terminal=terminal))
        else:
            parts.append(f"[{what}: {key}] {rows}")
    return "\n\n".join(parts)
