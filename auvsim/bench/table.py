"""The one table writer of the benchmarks, built on :class:`rich.table.Table`.

A table is rendered to plain text (no colour, no box-drawing characters, never wrapped or truncated:
the console is as wide as the table) unless stdout is a terminal, where the header is bold. Cells are
the strings given; :func:`cell` is the number format of ``auvsim bench`` (4 significant digits).
"""

from __future__ import annotations

import io
import sys
from collections.abc import Iterable, Sequence

from rich import box
from rich.console import Console
from rich.table import Table

__all__ = ["cell", "format_result", "make_table", "render", "rows_table"]

#: a header rule of dashes and nothing else (plain ASCII: the output is read in logs and diffs)
_RULE = box.Box("    \n    \n -  \n    \n    \n    \n    \n    \n", ascii=True)


def cell(v: object) -> str:
    """The text of one value: floats to 4 significant digits, anything else ``str``."""
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def make_table(columns: Sequence[str], rows: Iterable[Sequence[str]], *, justify: str = "right") -> Table:
    """A rich table of string cells, one column per name, every column justified the same way.

    Parameters
    ----------
    columns : sequence of str
        Column headers.
    rows : iterable of sequence of str
        One sequence of ``len(columns)`` cells per row.
    justify : {"right", "left"}
        Justification of headers and cells.
    """
    t = Table(box=_RULE, show_edge=False, pad_edge=False, padding=(0, 1, 0, 0), header_style="bold", highlight=False)
    for c in columns:
        t.add_column(c, justify=justify, no_wrap=True)  # type: ignore[arg-type]
    for r in rows:
        t.add_row(*r)
    return t


def render(table: Table, *, terminal: bool | None = None) -> str:
    """The table as text: plain (no styles) unless ``terminal`` (default: whether stdout is a terminal).

    The console is made as wide as the table, so no cell is ever wrapped or cut; trailing blanks are
    stripped from each line.
    """
    if terminal is None:
        terminal = sys.stdout.isatty()
    width = Console(width=1_000_000).measure(table).maximum
    buf = io.StringIO()
    con = Console(
        file=buf,
        width=max(1, width),
        force_terminal=bool(terminal),
        color_system="standard" if terminal else None,
        no_color=not terminal,
        highlight=False,
        emoji=False,
        legacy_windows=False,
    )
    con.print(table, crop=False)
    return "\n".join(line.rstrip() for line in buf.getvalue().rstrip("\n").split("\n"))


def rows_table(rows: list[dict], columns: Sequence[str], *, terminal: bool | None = None) -> str:
    """A list of row dicts as right-justified text, one column per key of ``columns`` (missing: blank)."""
    return render(make_table(columns, ([cell(r.get(c, "")) for c in columns] for r in rows)), terminal=terminal)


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
