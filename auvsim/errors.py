"""The one exception tree of :mod:`auvsim`.

Errors from :mod:`controllers` keep their own tree (``controllers.errors``);
this one covers the simulation side: scenarios, plants, runs, recordings.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "AuvsimError",
    "OutputError",
    "PlantError",
    "RecordingError",
    "ScenarioError",
    "SimulationError",
]


class AuvsimError(Exception):
    """Base class of every error raised by :mod:`auvsim`."""


class ScenarioError(AuvsimError, ValueError):
    """A scenario file or override is malformed: names the file, the key, what was expected and what came."""

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None) -> None:
        where = ""
        if source:
            where += f"{source}: "
        if key:
            where += f"[{key}] "
        super().__init__(where + message)
        self.source = source
        self.key = key
        #: the message without the file and key
        self.detail = message


class PlantError(AuvsimError, ValueError):
    """A plant was given invalid parameters, inputs or reached an invalid state (e.g. an empty tank)."""


class SimulationError(AuvsimError, RuntimeError):
    """A closed-loop run stopped early (divergence, NaN, a raised QP policy, Ctrl-C).

    Attributes
    ----------
    time : float
        Simulated time at which the run stopped, s.
    quantity : str
        What went wrong (e.g. ``"y[0]"`` or ``"speed"``).
    trajectory : Trajectory or None
        Everything computed up to that point; also saved to ``partial_path`` when the runner had an output dir.
    partial_path : str or None
        Where the partial trajectory was written, if anywhere.
    """

    def __init__(
        self,
        message: str,
        *,
        time: float = float("nan"),
        quantity: str = "",
        trajectory: Any = None,
        partial_path: str | None = None,
    ) -> None:
        super().__init__(message)
        self.time = time
        self.quantity = quantity
        self.trajectory = trajectory
        self.partial_path = partial_path


class RecordingError(AuvsimError, OSError):
    """A recording or figure could not be written (unwritable path, missing rerun)."""


class OutputError(RecordingError):
    """An output location is unusable (a file in the way, not writable, an input, content of another kind)."""
