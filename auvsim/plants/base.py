"""The Plant protocol: what the runner needs from anything it controls.

A plant is given a control move and a time step and returns its measured
output; it knows nothing about controllers. Inputs are held constant over the
step (zero-order hold), as a sampled controller applies them.

Shapes: ``u`` is (r,), the returned ``y`` is (q,), ``state`` is (n,), for SISO
and MIMO alike.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from auvsim.errors import PlantError
from controllers.models import LinearModel

__all__ = ["Plant", "PlantBase"]


@runtime_checkable
class Plant(Protocol):
    """Anything the closed-loop runner can drive.

    Attributes
    ----------
    name : str
        Short name (``"extruder"``).
    input_names, output_names, state_names : tuple of str
        Channel names, with units in brackets where they have one (``"h1 [%]"``).
    u0 : ndarray, shape (r,)
        The input the plant is at when reset (its operating point); the runner integrates u̇ from it.
    """

    name: str
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_names: tuple[str, ...]
    u0: np.ndarray

    def reset(self) -> np.ndarray:
        """Return the plant to its initial state; returns y(0), shape (q,)."""
        ...

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold ``u`` (shape (r,)) for ``dt`` seconds; returns y at the end, shape (q,)."""
        ...

    @property
    def state(self) -> np.ndarray:
        """The plant's current state, shape (n,) (for logging)."""
        ...

    def model(self) -> LinearModel:
        """The linear model a controller is designed on (the plant itself, or its linearisation)."""
        ...


class PlantBase:
    """Shared checks for plants: names, sizes and input validation."""

    name: str = "plant"
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()

    @property
    def n_inputs(self) -> int:
        """r, the number of inputs."""
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        """q, the number of outputs."""
        return len(self.output_names)

    def _check_input(self, u: np.ndarray, dt: float) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != (len(self.input_names),):
            u = u.reshape(-1)
            if u.shape != (len(self.input_names),):
                raise PlantError(f"{self.name}: input must have shape ({len(self.input_names)},), got {u.shape}")
        chk = float(u.sum())  # NaN or inf if any entry is
        if chk != chk or chk in (np.inf, -np.inf):
            raise PlantError(f"{self.name}: non-finite input {u}")
        if not 0 < dt < np.inf:
            raise PlantError(f"{self.name}: time step must be positive and finite, got {dt!r}")
        return u
