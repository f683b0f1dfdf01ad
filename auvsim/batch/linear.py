"""B linear plants ẋ = Ax + Bu, y = Cx advanced together by their exact zero-order-hold discretisation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auvsim.errors import AuvsimError
from auvsim.plants.bounds import input_bounds
from auvsim.plants.linear import LinearPlant
from controllers.batch import stack

__all__ = ["BatchLinearPlant"]


def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    out: np.ndarray = x @ A.T if A.ndim == 2 else np.matmul(A, x[:, :, None])[:, :, 0]
    return out


class BatchLinearPlant:
    """B LTI plants with x (B, n): x ← Φx + Γu, y = Cx per sample (Φ, Γ, C shared or stacked (B, …)).

    Parameters
    ----------
    Phi, Gamma, C : ndarray
        (n, n), (n, r), (q, n), each shared or stacked (B, …): the ZOH at the run's Δt.
    x0 : ndarray, shape (B, n)
        Initial states.
    u0 : ndarray, shape (B, r)
        Initial inputs.
    input_range : ndarray, shape (B, r, 2), optional
        (lo, hi) per sample and input (±inf where unbounded): the input is clipped there before the step, as a
        plant that declares ``input_range`` saturates itself (the runner records the clip).
    dt : float
        The Δt the discretisation is for, s.
    names : dict, optional
        ``inputs``, ``outputs``, ``states`` channel names (shared).
    """

    def __init__(
        self,
        Phi: np.ndarray,
        Gamma: np.ndarray,
        C: np.ndarray,
        x0: np.ndarray,
        u0: np.ndarray,
        *,
        dt: float,
        input_range: np.ndarray | None = None,
        names: dict | None = None,
    ) -> None:
        self.Phi, self.Gamma, self.C = Phi, Gamma, C
        self.x0 = np.asarray(x0, dtype=float)
        self.u0 = np.asarray(u0, dtype=float)
        self.dt = float(dt)
        self.input_range = None if input_range is None else np.asarray(input_range, dtype=float)
        self.names = dict(names or {})
        self.x = self.x0.copy()
        self._all = (Phi, Gamma, C, self.x0, self.u0, self.input_range)  # restored by reset()

    @property
    def n_samples(self) -> int:
        """B (the current samples)."""
        return int(self.x.shape[0])

    @classmethod
    def from_plants(cls, plants: Sequence[LinearPlant], dt: float) -> BatchLinearPlant:
        """The batch of B :class:`~auvsim.plants.linear.LinearPlant` (x0, u0 and the model per sample).

        Raises
        ------
        AuvsimError
            Not all linear plants (a subclass must not change ``step``), or their dimensions differ.
        """
        plants = list(plants)
        if not plants:
            raise AuvsimError("batch plant: no plants")
        for p in plants:
            if not isinstance(p, LinearPlant) or (
                type(p).step is not LinearPlant.step and getattr(p, "input_range", None) is None
            ):
                raise AuvsimError(f"batch plant: only linear plants are batched, got {type(p).__name__}")
        dims = {(p.model().n, p.model().r, p.model().q) for p in plants}
        if len(dims) != 1:
            raise AuvsimError(f"batch plant: dimensions (n, r, q) differ: {sorted(dims)}")
        pairs = [p.model().discretize(float(dt)) for p in plants]
        r = plants[0].model().r
        bounds = [input_bounds(p, r) for p in plants]
        rng = None
        if any(b is not None for b in bounds):
            rng = np.empty((len(plants), r, 2))
            rng[:, :, 0], rng[:, :, 1] = -np.inf, np.inf
            for i, b in enumerate(bounds):
                if b is not None:
                    rng[i, :, 0], rng[i, :, 1] = b
        p0 = plants[0]
        return cls(
            stack([a for a, _ in pairs]),
            stack([b for _, b in pairs]),
            stack([p.model().C for p in plants]),
            np.stack([p.x0 for p in plants]),
            np.stack([p.u0 for p in plants]),
            dt=dt,
            input_range=rng,
            names={
                "outputs": list(p0.output_names),
                "inputs": list(p0.input_names),
                "states": list(p0.state_names),
            },
        )

    def select(self, idx: np.ndarray) -> None:
        """Keep only the current samples ``idx`` (int array), in place."""
        for name in ("Phi", "Gamma", "C"):
            a = getattr(self, name)
            if a.ndim == 3:
                setattr(self, name, a[idx])
        self.x, self.x0, self.u0 = self.x[idx], self.x0[idx], self.u0[idx]
        if self.input_range is not None:
            self.input_range = self.input_range[idx]

    def reset(self) -> np.ndarray:
        """All samples (also those :meth:`select` dropped) back to x = x0; returns y(0), shape (B, q)."""
        self.Phi, self.Gamma, self.C, self.x0, self.u0, self.input_range = self._all
        self.x = self.x0.copy()
        return _mv(self.C, self.x)

    def step(self, U: np.ndarray, dt: float) -> np.ndarray:
        """Hold U (B, r) (clipped to ``input_range``) for Δt; returns y (B, q)."""
        if float(dt) != self.dt:
            raise AuvsimError(f"batch plant: discretised for dt = {self.dt}, stepped with {dt}")
        if self.input_range is not None:
            U = np.minimum(np.maximum(U, self.input_range[:, :, 0]), self.input_range[:, :, 1])
        self.x = _mv(self.Phi, self.x) + _mv(self.Gamma, U)
        return _mv(self.C, self.x)

    @property
    def state(self) -> np.ndarray:
        """x, shape (B, n)."""
        return self.x
