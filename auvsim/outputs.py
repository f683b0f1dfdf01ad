"""Output files you can trust: atomic writes, checks before a run, SIGINT/SIGTERM handling.

Atomic writes
-------------
Every output (``.npz``, ``.rrd``, figures) is written to a temporary file in the same
directory (``.<name>.tmp-<pid>-<random>``, which never looks like a final output), flushed
and fsynced, then moved over the final name with :func:`os.replace`. A process killed while
writing leaves the previous version (or nothing) under the final name, never a truncated file;
on any exception (also :class:`KeyboardInterrupt`) the temporary file is removed.

Checks before a run
-------------------
:func:`check_output` and :func:`check_output_dir` create the directories, probe that files
can be created there and refuse to overwrite an input (the scenario being run) or an existing
file whose content is of another kind than what would be written (a ``.rrd`` that does not
start with Rerun's magic bytes, a ``.npz`` that is not a zip, …). They raise
:class:`~auvsim.errors.OutputError`, so the CLI exits 2 before anything runs.

Signals
-------
:func:`interrupt_signals` makes SIGTERM (``kill``, ``timeout``, job schedulers) behave like
SIGINT (Ctrl-C): both raise :class:`Interrupted`, a :class:`KeyboardInterrupt`, so the
runner's interrupt path saves the partial trajectory. Inside :func:`deferred_interrupts`
(while outputs are written) a signal is only noted, and acted on afterwards.
"""

from __future__ import annotations

import contextlib
import functools
import os
import secrets
import signal
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from auvsim.errors import OutputError

__all__ = [
    "FIGURE_FORMATS",
    "KINDS",
    "InterruptState",
    "Interrupted",
    "atomic_file",
    "atomic_path",
    "check_output",
    "check_output_dir",
    "commit_temp",
    "deferred_interrupts",
    "discard_temp",
    "figure_format",
    "interrupt_signals",
    "is_temp_name",
    "kind_of_file",
    "temp_path",
]

#: ``--plot`` suffix -> matplotlib ``savefig`` format
FIGURE_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}

#: kind -> human description
KINDS = {
    "npz": "a NumPy .npz archive (zip)",
    "rrd": "a Rerun recording (.rrd)",
    "png": "a PNG image",
    "pdf": "a PDF document",
    "svg": "an SVG image",
}

_TMP_MARK = ".tmp-"


# ------------------------------------------------------------------------------ temporary names
def temp_path(final: str | Path) -> Path:
    """A fresh temporary name next to ``final``: ``.<name>.tmp-<pid>-<random>``.

    Parameters
    ----------
    final : str or Path
        The final output path.

    Returns
    -------
    Path
        In the same directory (so :func:`os.replace` is atomic), hidden, not ending in the
        final suffix.
    """
    final = Path(final)
    return final.with_name(f".{final.name}{_TMP_MARK}{os.getpid()}-{secrets.token_hex(4)}")


def is_temp_name(name: str) -> bool:
    """True for a name made by :func:`temp_path`."""
    return name.startswith(".") and _TMP_MARK in name


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def commit_temp(tmp: str | Path, final: str | Path) -> Path:
    """fsync ``tmp`` and move it over ``final`` (atomic); removes ``tmp`` when that fails.

    Parameters
    ----------
    tmp, final : str or Path
        Both in the same directory.

    Returns
    -------
    Path
        ``final``.

    Raises
    ------
    OSError
        When the file cannot be synced or replaced (``tmp`` is removed).
    """
    tmp, final = Path(tmp), Path(final)
    try:
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    except BaseException:
        discard_temp(tmp)
        raise
    _fsync_dir(final.parent)
    return final


def discard_temp(tmp: str | Path) -> None:
    """Remove a temporary file if it exists (never raises)."""
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(final: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``final`` atomically.

    Parameters
    ----------
    final : str or Path
        The output; its directory must exist.

    Yields
    ------
    Path
        A temporary file name in the same directory (not created yet).

    Notes
    -----
    On any exception in the block, also :class:`KeyboardInterrupt`, the temporary file is
    removed and ``final`` is left as it was.
    """
    final = Path(final)
    tmp = temp_path(final)
    try:
        yield tmp
    except BaseException:
        discard_temp(tmp)
        raise
    commit_temp(tmp, final)


@contextlib.contextmanager
def atomic_file(final: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Yield an open temporary file; on success it is flushed, fsynced and replaces ``final``.

    Parameters
    ----------
    final : str or Path
    mode : str
        ``"wb"`` or ``"w"``.

    Yields
    ------
    file object
    """
    with atomic_path(final) as tmp, open(tmp, mode) as fh:
        yield fh
        fh.flush()


# ------------------------------------------------------------------------------ kinds
def kind_of_file(path: str | Path) -> str:
    """What an existing file holds, from its first bytes.

    Returns
    -------
    str
        ``"empty"``, one of :data:`KINDS` (``npz`` for any zip), ``"text"`` or ``"binary"``.
    """
    with open(path, "rb") as fh:
        head = fh.read(512)
    if not head:
        return "empty"
    if head.startswith(b"RRF") or head.startswith(b"RRIS"):
        return "rrd"
    if head.startswith(b"PK\x03\x04") or head.startswith(b"PK\x05\x06"):
        return "npz"
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head.startswith(b"%PDF"):
        return "pdf"
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if text.startswith(b"<svg") or (text.startswith(b"<?xml") and b"<svg" in head):
        return "svg"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary"
    return "text"


def _describe(kind: str) -> str:
    return KINDS.get(
        kind,
        {"empty": "an empty file", "text": "a text file", "binary": "a binary file of unknown kind"}.get(kind, kind),
    )


def _first_file_component(d: Path) -> Path | None:
    """The first existing non-directory among ``d`` and its parents, if any."""
    for c in [*reversed(d.parents), d]:
        if c.exists() and not c.is_dir():
            return c
    return None


def _make_dir(d: Path, what: str) -> None:
    blocker = None if d.is_dir() else _first_file_component(d)
    if blocker is not None:
        raise OutputError(f"cannot create {what} {d}: {blocker} is a file, not a directory")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {what} {d}: {exc.strerror or exc}") from None


def _probe_dir(d: Path, what: str) -> None:
    probe = temp_path(d / "probe")
    try:
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except OSError as exc:
        raise OutputError(f"cannot write files in {what} {d}: {exc.strerror or exc}") from None
    os.close(fd)
    discard_temp(probe)


def _refuse_os_errors(fn):
    """An OS error while inspecting an output path (a name too long, a permission, a loop of links) is an
    OutputError naming the path, never a traceback."""

    @functools.wraps(fn)
    def wrapper(path, *args, **kwargs):
        try:
            return fn(path, *args, **kwargs)
        except OutputError:
            raise
        except OSError as exc:
            shown = str(path) if len(str(path)) <= 160 else str(path)[:157] + "..."
            raise OutputError(f"cannot use the output path {shown}: {exc.strerror or exc}") from None

    return wrapper


@_refuse_os_errors
def check_output_dir(directory: str | Path) -> Path:
    """Create ``directory`` (with parents) and check that files can be created in it.

    Parameters
    ----------
    directory : str or Path

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        When the path or one of its parents is a regular file, it cannot be created, or it
        is not writable; the message names the offending path.
    """
    d = Path(directory).expanduser()
    if d.exists() and not d.is_dir():
        raise OutputError(f"cannot use the output directory {d}: it is a file, not a directory")
    _make_dir(d, "the output directory")
    _probe_dir(d, "the output directory")
    return d


@_refuse_os_errors
def check_output(path: str | Path, kind: str | None = None, *, inputs: Iterable[str | Path] = ()) -> Path:
    """Check before a run that ``path`` can receive an output of ``kind``.

    Creates the parent directories; probes that a file can be created there (without
    creating anything under ``path``); refuses ``path`` when it is one of ``inputs`` (compared
    with :func:`os.path.samefile`), a directory, read-only, or an existing non-empty file
    whose content is not of ``kind``.

    Parameters
    ----------
    path : str or Path
        The output file.
    kind : str, optional
        One of :data:`KINDS`; ``None`` skips the content check.
    inputs : iterable of path
        Files this run reads (the scenario file).

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        Naming the path, what was expected there and what is there.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputError(f"cannot write {p}: it is a directory (give a file name, e.g. {p / 'run.rrd'})")
    if p.exists():
        for src in inputs:
            try:
                same = os.path.samefile(p, src)
            except OSError:
                same = False
            if same:
                raise OutputError(f"refusing to overwrite {p}: it is an input of this run ({src})")
        if kind is not None:
            try:
                found = kind_of_file(p)
            except OSError as exc:
                raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from None
            if found not in (kind, "empty"):
                raise OutputError(
                    f"refusing to overwrite {p}: expected {_describe(kind)} there, found {_describe(found)}"
                )
        if not os.access(p, os.W_OK):
            raise OutputError(f"cannot write {p}: the existing file is read-only")
    _make_dir(p.parent, "the directory")
    _probe_dir(p.parent, "the directory")
    return p


def figure_format(path: str | Path) -> str:
    """The matplotlib format for a figure path, from its suffix.

    Raises
    ------
    OutputError
        For a suffix other than those of :data:`FIGURE_FORMATS`.
    """
    suffix = Path(path).suffix.lower()
    fmt = FIGURE_FORMATS.get(suffix)
    if fmt is None:
        raise OutputError(
            f"cannot write the figure {path}: unsupported suffix {suffix or '(none)'!r}; "
            f"use one of {', '.join(FIGURE_FORMATS)}"
        )
    return fmt


# ------------------------------------------------------------------------------ signals
class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM received; ``str()`` is the signal's name.

    Attributes
    ----------
    signum : int
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class InterruptState:
    """What :func:`interrupt_signals` saw.

    Attributes
    ----------
    received : list of int
        Every signal number received, in order.
    deferred : int
        Nesting depth of :func:`deferred_interrupts`.
    pending : int or None
        The last signal received while deferred and not acted on yet.
    """

    def __init__(self) -> None:
        self.received: list[int] = []
        self.deferred = 0
        self.pending: int | None = None


_state: InterruptState | None = None
_SIGNALS = ("SIGINT", "SIGTERM")


def _handler(signum: int, frame: object) -> None:
    st = _state
    if st is None:
        raise Interrupted(signum)
    st.received.append(signum)
    if st.deferred:
        st.pending = signum
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def interrupt_signals() -> Iterator[InterruptState]:
    """Within the block SIGINT and SIGTERM both raise :class:`Interrupted`.

    Outside the main thread this does nothing (signals can only be handled there). The
    previous handlers are restored on exit. Nested use shares the outer state.

    Yields
    ------
    InterruptState
    """
    global _state
    if threading.current_thread() is not threading.main_thread():
        yield InterruptState()
        return
    if _state is not None:
        yield _state
        return
    st = InterruptState()
    old = {}
    for name in _SIGNALS:
        num = getattr(signal, name, None)
        if num is not None:
            old[num] = signal.getsignal(num)
    _state = st
    try:
        for num in old:
            signal.signal(num, _handler)
        yield st
    finally:
        for num, h in old.items():
            signal.signal(num, h if h is not None else signal.SIG_DFL)
        _state = None


@contextlib.contextmanager
def deferred_interrupts(*, raise_pending: bool = True) -> Iterator[InterruptState | None]:
    """Within the block a SIGINT/SIGTERM (under :func:`interrupt_signals`) is noted, not raised.

    Parameters
    ----------
    raise_pending : bool
        On leaving the outermost deferral, raise :class:`Interrupted` for a signal that came
        in the block; with False it stays pending (``state.pending``) for the caller.

    Yields
    ------
    InterruptState or None
        None when no :func:`interrupt_signals` is active (the block then runs unprotected:
        Python's own SIGINT handler still raises).
    """
    st = _state
    if st is None:
        yield None
        return
    st.deferred += 1
    try:
        yield st
    finally:
        st.deferred -= 1
    if raise_pending and st.deferred == 0 and st.pending is not None:
        signum, st.pending = st.pending, None
        raise Interrupted(signum)
