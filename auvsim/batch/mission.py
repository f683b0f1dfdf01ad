"""B REMUS plants (:class:`~auvsim.remus.vehicle.RemusVehicle`, the missions'
:class:`~auvsim.remus.missions.RemusMission`) as one plant of the batch runner
(:func:`auvsim.batch.runner.run_batch`), on a :class:`~auvsim.batch.vehicle.BatchVehicle`.

The batch runner drops a sample that stops (its controller raised, its input went non-finite, its outputs
diverged) with ``select``; its body is then held at its last command and no longer read. A body the vehicle
itself stops (speed or angular-rate bound, a non-finite state: :attr:`BatchVehicle.diverged`) is reported by
:meth:`BatchMissionPlant.take_stops` after the step, with the single vehicle's SimulationError message, time and
quantity, so its trajectory ends where the single run's does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auvsim.batch.vehicle import BatchVehicle
from auvsim.errors import AuvsimError
from auvsim.remus.vehicle import diverged_message

__all__ = ["BatchMissionPlant"]


class BatchMissionPlant:
    """B REMUS vehicles with the batch-plant interface of :class:`~auvsim.batch.linear.BatchLinearPlant`.

    Parameters
    ----------
    vehicles : sequence of RemusVehicle
        One per sample (:meth:`BatchVehicle.from_vehicles`: same physics step, force model, outputs, MJCF).
    dt : float
        The control step, s (an integer multiple of the physics step).

    Attributes
    ----------
    vehicle : BatchVehicle
        The B bodies.
    names : dict
        ``outputs``, ``inputs``, ``states`` (and ``model_states`` of a mission's reduced design model).
    """

    def __init__(self, vehicles: Sequence, dt: float) -> None:
        vs = list(vehicles)
        if not vs:
            raise AuvsimError("batch plant: no vehicles")
        self.vehicle = BatchVehicle.from_vehicles(vs)
        self.dt = float(dt)
        v0 = vs[0]
        self.name = str(getattr(v0, "name", "remus"))
        self.names = {
            "outputs": list(v0.output_names),
            "inputs": list(v0.input_names),
            "states": list(v0.state_names),
        }
        model_states = getattr(v0, "design_state_names", None)
        if model_states is not None:
            self.names["model_states"] = list(model_states)
        B = len(vs)
        fm = self.vehicle.fin_max
        self._range = np.empty((B, 2, 2))
        self._range[:, :, 0] = -fm[:, None]
        self._range[:, :, 1] = fm[:, None]
        self._all = np.arange(B)
        self._rows = self._all
        self._cmd = self.vehicle.u0.copy()
        self._reported = np.zeros(B, dtype=bool)
        self._stops: list[tuple[int, tuple[str, float, str]]] = []

    @property
    def n_samples(self) -> int:
        """B (the current samples)."""
        return int(self._rows.size)

    @property
    def u0(self) -> np.ndarray:
        """The initial fins of the current samples, (B, 2) rad."""
        return self.vehicle.u0[self._rows]

    @property
    def input_range(self) -> np.ndarray:
        """(lo, hi) per current sample and fin, shape (B, 2, 2), rad: ±``fin_max``."""
        return self._range[self._rows]

    @property
    def state(self) -> np.ndarray:
        """NED states of the current samples, (B, 12)."""
        return self.vehicle.state[self._rows]

    @property
    def x(self) -> np.ndarray:
        """:attr:`state`."""
        return self.state

    def reset(self) -> np.ndarray:
        """Every body back to its ``x0`` with the fins at its ``u0`` (also the dropped ones); returns y, (B, q)."""
        self._rows = self._all
        self._reported[:] = False
        self._stops = []
        self._cmd = self.vehicle.u0.copy()
        y: np.ndarray = self.vehicle.reset()
        return y

    def select(self, idx: np.ndarray) -> None:
        """Keep only the current samples ``idx`` (int array); the others' bodies hold their last command."""
        self._rows = self._rows[idx]

    def step(self, U: np.ndarray, dt: float) -> np.ndarray:
        """Hold the fin commands U (B, 2) of the current samples for ``dt``; returns their outputs, (B, q).

        Bodies that stopped in this step are listed by :meth:`take_stops` (their outputs are the frozen body's).
        """
        if abs(float(dt) - self.dt) > 1e-12 * self.dt:
            raise AuvsimError(f"batch plant: built for dt = {self.dt}, stepped with {dt}")
        rows = self._rows
        self._cmd[rows] = U
        y = self.vehicle.step(self._cmd, float(dt))[rows]
        v = self.vehicle
        new = v.diverged[rows] & ~self._reported[rows]
        for row in np.flatnonzero(new).tolist():
            i = int(rows[row])
            self._reported[i] = True
            t = float(v.stop_time[i])
            msg = diverged_message(self.name, t, str(v.stop_detail[i]))
            self._stops.append((row, (msg, t, str(v.stop_reason[i]))))
        return y

    def take_stops(self) -> list[tuple[int, tuple[str, float, str]]]:
        """The samples the vehicle stopped in the last step: ``(row, (message, time s, quantity))``, then cleared."""
        out, self._stops = self._stops, []
        return out
