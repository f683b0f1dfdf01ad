"""The one exception tree of :mod:`controllers`.

Every error raised on bad input derives from :class:`ControllersError`; the
subclasses say which kind of input was wrong. Each also derives from the
builtin the caller would otherwise expect (``ValueError``), so that generic
handlers keep working.
"""

from __future__ import annotations

__all__ = [
    "ControllersError",
    "DesignError",
    "ModelError",
    "ObserverError",
    "ProblemError",
    "QPError",
    "QPFailure",
    "SolverNotFound",
]


class ControllersError(Exception):
    """Base class of every error raised by :mod:`controllers`."""


class ModelError(ControllersError, ValueError):
    """A model (matrices, transfer function) has the wrong shape or values."""


class DesignError(ControllersError, ValueError):
    """A controller design parameter (p, N, Tp, Q, R, limits) is invalid."""


class ObserverError(ControllersError, ValueError):
    """An observer cannot be built (unobservable pair, bad poles, bad noise weights)."""


class QPError(ControllersError):
    """Base class of the quadratic-programming errors."""


class SolverNotFound(QPError, ValueError):
    """The requested QP method is unknown or its backend is not installed."""


class ProblemError(QPError, ValueError):
    """A QP's matrices have inconsistent shapes, non-finite values or E is not positive definite."""


class QPFailure(QPError, RuntimeError):
    """A QP could not be solved and the caller's policy is ``raise``.

    Attributes
    ----------
    result : QPResult or None
        The solver's result (status, iterations, residuals) for inspection.
    """

    def __init__(self, message: str, result: object | None = None) -> None:
        super().__init__(message)
        self.result = result
