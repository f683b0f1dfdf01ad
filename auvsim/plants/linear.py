"""A linear plant: ẋ = Ax + Bu, y = Cx, advanced by its exact zero-order-hold discretisation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auvsim.errors import PlantError
from auvsim.plants.base import PlantBase
from controllers.models import LinearModel

__all__ = ["LinearPlant"]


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

    def __init__(self, model: LinearModel, name: str = "linear", input_names: Sequence[str] | None = None,
                 output_names: Sequence[str] | None = None, x0: np.ndarray | None = None,
                 u0: np.ndarray | None = None) -> None:
        self._model = model
        self.name = name
        self.input_names = tuple(input_names or (f"u{i + 1}" for i in range(model.r)))
        self.output_names = tuple(output_names or (f"y{i + 1}" for i in range(model.q)))
        self.state_names = tuple(f"x{i + 1}" for i in range(model.n))
        if len(self.input_names) != model.r or len(self.output_names) != model.q:
            raise PlantError(f"{name}: {len(self.input_names)} input names / {len(self.output_names)} output names "
                             f"for a model with r={model.r}, q={model.q}")
        self.x0 = np.zeros(model.n) if x0 is None else np.asarray(x0, dtype=float).reshape(model.n)
        self.u0 = np.zeros(model.r) if u0 is None else np.asarray(u0, dtype=float).reshape(model.r)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._x = self.x0.copy()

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
