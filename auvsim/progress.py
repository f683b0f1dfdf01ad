"""Progress bars on stderr, drawn by ``rich``: one class for the run loop and the campaign.

Shown only on a terminal and never under ``CI`` (``AUVSIM_PROGRESS=1`` forces them on, e.g. through a pipe), and
only for work that lasts longer than a second: a short run prints nothing. The bar never writes to stdout, so
``--json`` output stays machine-readable. Redraws are manual and at most ten per second (no refresh thread: the
loop's signal handling stays single-threaded).
"""

from __future__ import annotations

import os
import sys
import time
from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TaskProgressColumn, TextColumn, TimeRemainingColumn

__all__ = ["ProgressBar", "progress_enabled"]

#: seconds of work before a bar appears
DELAY_S = 1.0
#: seconds between redraws
REDRAW_S = 0.1


def progress_enabled(requested: bool | None = None) -> bool:
    """Whether a bar is drawn: ``requested`` (default: stderr is a terminal and ``CI`` is unset), or forced on."""
    if os.environ.get("AUVSIM_PROGRESS") == "1":
        return True
    if requested is None:
        return sys.stderr.isatty() and not os.environ.get("CI")
    return bool(requested) and sys.stderr.isatty() and not os.environ.get("CI")


class ProgressBar:
    """A labelled bar with a percentage, an ETA and an optional status text.

    Parameters
    ----------
    label : str
        Left of the bar (scenario name, ``campaign``).
    total : int
        Units of work (samples, runs).
    enabled : bool, optional
        See :func:`progress_enabled`.

    Examples
    --------
    As the runner's ``progress`` callback: ``bar = ProgressBar(name, K); run(..., progress=bar); bar.close()``.
    """

    def __init__(self, label: str, total: int = 0, enabled: bool | None = None) -> None:
        self.label, self.total = label, max(0, int(total))
        self.enabled = progress_enabled(enabled)
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._progress: Progress | None = None
        self._task: TaskID | None = None

    @property
    def shown(self) -> bool:
        """Whether the bar has been drawn."""
        return self._progress is not None

    def _start(self) -> None:
        console = Console(file=sys.stderr, force_terminal=os.environ.get("AUVSIM_PROGRESS") == "1" or None)
        self._progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(bar_width=30),
            TaskProgressColumn(),
            TextColumn("{task.fields[status]}"),
            TextColumn("eta"),
            TimeRemainingColumn(),
            console=console,
            auto_refresh=False,
            transient=False,
        )
        self._progress.start()
        self._task = self._progress.add_task(self.label, total=self.total or None, status="")

    def update(self, done: int, total: int | None = None, status: str = "") -> None:
        """Show ``done`` of ``total`` (default the constructor's) with an optional status text."""
        if not self.enabled:
            return
        if total is not None:
            self.total = int(total)
        now = time.perf_counter()
        finished = self.total > 0 and done >= self.total
        if now - self.t0 < DELAY_S or (now - self._last < REDRAW_S and not finished):
            return
        self._last = now
        if self._progress is None:
            self._start()
        if self._progress is not None and self._task is not None:
            self._progress.update(self._task, completed=done, total=self.total or None, status=status)
            self._progress.refresh()

    def __call__(self, k: int, K: int) -> None:
        """The runner's ``progress(k, K)`` callback."""
        self.update(k, K)

    def close(self) -> None:
        """End the line (leaves the last state of the bar on stderr)."""
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
