"""Plain-text tables, drawn by :class:`rich.table.Table`: the one table writer of ``auvsim`` (run metrics, sweeps,
campaign reports, the REMUS validation, the benchmarks).

A table is rendered to plain text (no colour, no box-drawing characters, never wrapped or truncated: the console
is as wide as the table) unless stdout is a terminal, where the header is bold. Cells are the strings given;
:func:`cell` is the number format (4 significant digits, ``-`` for a missing value).
"""

from __future__ import annotations

import io
import sys
from collections.abc import Iterable, Sequence

from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

__all__ = ["cell", "make_table", "render", "rows_table", "text_table"]

#: a header rule of dashes and nothing else (plain ASCII: the output is read in logs and diffs)
_RULE = box.Box("    \n    \n -  \n    \n    \n    \n    \n    \n", ascii=True)


def cell(v: object, digits: int = 4) -> str:
    """The text of one value: floats to ``digits`` significant digits, None as ``-``, anything else ``str``."""
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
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
        t.add_column(Text(c), justify=justify, no_wrap=True)  # type: ignore[arg-type]
    for r in rows:
        t.add_row(*(Text(c) for c in r))  # Text: a cell's '[rad]' is text, not rich markup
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


def text_table(
    columns: Sequence[str],
    rows: Iterable[Sequence[object]],
    *,
    first_left: bool = True,
    terminal: bool | None = None,
) -> str:
    """Rows of values as text: numbers through :func:`cell`, the first column left-justified (a label).

    Parameters
    ----------
    columns : sequence of str
        Column headers.
    rows : iterable of sequence
        One sequence of ``len(columns)`` values per row (str kept as given).
    first_left : bool
        Left-justify the first column (names), right-justify the others (numbers).
    terminal : bool, optional
        See :func:`render`.
    """
    t = make_table(columns, ([cell(v) for v in r] for r in rows))
    if first_left and t.columns:
        t.columns[0].justify = "left"
    return render(t, terminal=terminal)
