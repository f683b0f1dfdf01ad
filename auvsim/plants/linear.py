"""A linear plant: ẋ = Ax + Bu, y = Cx, advanced by its exact zero-order-hold discretisation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from auvsim.errors import PlantError
from auvsim.plants.base import PlantBase
from controllers.errors import ModelError
from controllers.models import LinearModel, tf2ss

__all__ = ["LinearPlant", "lti_model"]


def _check_continuous(sys: Any, kind: str) -> None:
    dt = getattr(sys, "dt", None)
    if dt is not None and dt is not False and dt != 0:
        raise PlantError(
            f"from_lti: the {kind} is discrete-time (dt = {dt!r}); a LinearPlant needs a "
            f"continuous-time system (convert it, e.g. with d2c, or build a discrete plant yourself)"
        )


def _no_feedthrough(D: Any, kind: str) -> None:
    D = np.atleast_2d(np.asarray(D, dtype=float))
    if D.size and np.any(D != 0):
        raise PlantError(
            f"from_lti: the {kind} has a direct feedthrough D = {D.tolist()}; the MPC designs need "
            f"a strictly proper plant (D = 0)"
        )


def lti_model(sys: Any) -> LinearModel:
    """The :class:`~controllers.models.LinearModel` of a continuous-time LTI object (see
    :meth:`LinearPlant.from_lti`)."""
    mod = type(sys).__module__ or ""
    cls = type(sys).__name__
    try:
        if mod.startswith("control"):
            _check_continuous(sys, f"python-control {cls}")
            if cls == "TransferFunction":
                G = [
                    [
                        (np.asarray(sys.num[i][j], dtype=float), np.asarray(sys.den[i][j], dtype=float))
                        for j in range(sys.ninputs)
                    ]
                    for i in range(sys.noutputs)
                ]
                for i, row in enumerate(G):
                    for j, (num, den) in enumerate(row):
                        if np.trim_zeros(num, "f").size >= np.trim_zeros(den, "f").size and np.any(num):
                            raise PlantError(
                                f"from_lti: element ({i}, {j}) of the transfer function is not "
                                f"strictly proper (a direct feedthrough); the MPC designs need D = 0"
                            )
                return tf2ss(G)
            if cls == "StateSpace":
                _no_feedthrough(sys.D, "python-control StateSpace")
                return LinearModel(np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C))
        if mod.startswith("scipy.signal"):
            _check_continuous(sys, f"scipy.signal {cls}")
            if cls.startswith("TransferFunction"):
                num = np.atleast_2d(np.asarray(sys.num, dtype=float))
                den = np.asarray(sys.den, dtype=float)
                if num.shape[1] >= np.trim_zeros(den, "f").size and np.any(num[:, 0]):
                    raise PlantError(
                        "from_lti: the transfer function is not strictly proper (a direct "
                        "feedthrough); the MPC designs need D = 0"
                    )
                return tf2ss([[(row, den)] for row in num])
            ss = sys.to_ss() if hasattr(sys, "to_ss") else sys
            _no_feedthrough(ss.D, f"scipy.signal {cls}")
            return LinearModel(np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C))
    except ModelError as exc:
        raise PlantError(f"from_lti: {exc}") from None
    raise PlantError(
        f"from_lti: expected a python-control TransferFunction/StateSpace or a scipy.signal "
        f"lti/TransferFunction/StateSpace, got {mod}.{cls}"
    )


class LinearPlant(PlantBase):
    """An LTI plant, exact at any step (the (Φ, Γ) pair is cached per Δt).

    Parameters
    ----------
    model : LinearModel
        n states, r inputs, q outputs.
    name : str
    input_names, output_names : sequence of str, optional
    x0 : array_like, shape (n,), optional
        Initial state (default 0).
    u0 : array_like, shape (r,), optional
        Initial input (default 0). The model is in deviation variables: y = Cx with u − 0.
    """

    def __init__(
        self,
        model: LinearModel,
        name: str = "linear",
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        x0: np.ndarray | None = None,
        u0: np.ndarray | None = None,
    ) -> None:
        self._model = model
        self.name = name
        self.input_names = tuple(input_names or (f"u{i + 1}" for i in range(model.r)))
        self.output_names = tuple(output_names or (f"y{i + 1}" for i in range(model.q)))
        self.state_names = tuple(f"x{i + 1}" for i in range(model.n))
        if len(self.input_names) != model.r or len(self.output_names) != model.q:
            raise PlantError(
                f"{name}: {len(self.input_names)} input names / {len(self.output_names)} output names "
                f"for a model with r={model.r}, q={model.q}"
            )
        self.x0 = np.zeros(model.n) if x0 is None else np.asarray(x0, dtype=float).reshape(model.n)
        self.u0 = np.zeros(model.r) if u0 is None else np.asarray(u0, dtype=float).reshape(model.r)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._x = self.x0.copy()

    @classmethod
    def from_lti(
        cls,
        sys: Any,
        name: str = "linear",
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        x0: np.ndarray | None = None,
        u0: np.ndarray | None = None,
    ) -> LinearPlant:
        """A linear plant from a continuous-time LTI object.

        Parameters
        ----------
        sys : control.TransferFunction, control.StateSpace, scipy.signal.lti, TransferFunction or StateSpace
            Continuous time, strictly proper (D = 0), r inputs and q outputs. A transfer function (matrix)
            is realised by :func:`controllers.models.tf2ss` (the minimal realisation the shipped plants use,
            element by element); a state-space object keeps its (A, B, C).
        name, input_names, output_names, x0, u0
            As for :class:`LinearPlant` (``x0`` has the realisation's n states).

        Returns
        -------
        LinearPlant

        Raises
        ------
        PlantError
            A discrete-time system (``dt`` set), a direct feedthrough D ≠ 0 or an improper transfer
            function, or an object that is none of the above.
        """
        return cls(lti_model(sys), name=name, input_names=input_names, output_names=output_names, x0=x0, u0=u0)

    def reset(self) -> np.ndarray:
        self._x = self.x0.copy()
        return self._model.C @ self._x

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        u = self._check_input(u, dt)
        key = float(dt)
        pair = self._cache.get(key)
        if pair is None:
            pair = self._model.discretize(key)
            self._cache[key] = pair
        Phi, Gam = pair
        self._x = Phi @ self._x + Gam @ u
        return self._model.C @ self._x

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()

    def model(self) -> LinearModel:
        return self._model
