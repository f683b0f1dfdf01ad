"""Sensor models of the closed loop: what the controller measures of the plant's outputs.

A scenario's ``[sensors]`` section gives one table per sensor, keyed by a REMUS instrument — ``depth`` (pressure
sensor: z), ``ahrs`` (attitude and heading: phi, theta, psi), ``dvl`` (body velocity: u, v, w), ``gyro`` (body
rates: p, q, r), ``position`` (an acoustic fix: x, y) — or, on any plant, by an output's name (``[sensors.SME]``).
Each channel j of a sensor measures

    ỹ_j(t_k) = y_j(t_s) + b_j + σ_j·n_j(s),   n_j(s) ~ N(0, 1) white, independent across channels,

where t_s is the sensor's latest sample instant at or before t_k (zero-order hold between samples, the first
sample at t = 0): a sensor at least as fast as the loop (``rate ≥ 1/dt``) gives a fresh sample at every control
instant; a slower one samples every n-th control instant (its period 1/rate must be a whole number n of control
steps, since the loop sees the plant only at those instants) and the controller gets the held sample in between.
Each output channel j draws from its own stream, ``SeedSequence(seed, spawn_key=(j,))``, and only at its sample
instants: a run is reproducible, and one channel's noise does not depend on which other sensors exist.

Sensors act on the outputs y only: ``Measurement.y`` is the sensor output, ``Measurement.x`` (the state-feedback
designs) stays the plant's true state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from auvsim.errors import ScenarioError
from auvsim.schema import SENSOR_GROUPS, Quantity
from auvsim.trajectory import split_channel

__all__ = ["REMUS_PLANTS", "SensorChannel", "SensorSuite"]

#: plants whose outputs are the vehicle's (x, y, z, phi, …): the instruments of SENSOR_GROUPS apply to them
REMUS_PLANTS = frozenset(
    {"remus", "remus_mission", "remus_linear", "remus_vehicle_diveturn", "remus_diveturn_nonlinear"}
)
#: a sensor period within this fraction of a whole number of control steps counts as that number
PERIOD_TOL = 1e-9
_LABELS = {"depth": "pressure sensor", "ahrs": "AHRS", "dvl": "DVL", "gyro": "gyro", "position": "position fix"}


@dataclass(frozen=True)
class SensorChannel:
    """One measured output channel.

    Attributes
    ----------
    index : int
        The output's index in y.
    name : str
        The output's channel name (``"z [m]"``).
    key : str
        The scenario key of its sensor (``"sensors.depth"``).
    sigma, bias : float
        White-noise standard deviation and constant bias, in the output's unit (SI, rad).
    every : int
        A new sample every ``every`` control steps (1: at every control instant).
    rate : float or None
        The sensor's sample rate, Hz (None: the control rate).
    """

    index: int
    name: str
    key: str
    sigma: float
    bias: float
    every: int
    rate: float | None


class SensorSuite:
    """The sensors of a run: :meth:`measure` turns the plant output y into what the controller sees.

    Parameters
    ----------
    channels : sequence of SensorChannel
        At most one per output; outputs without one are measured exactly.
    q : int
        Number of outputs.
    dt : float
        Control interval, s (the runner calls :meth:`measure` at t_k = kΔt).
    seed : int
        Noise seed (``[sensors] seed``).
    """

    def __init__(self, channels: Sequence[SensorChannel], q: int, dt: float, seed: int = 0) -> None:
        idx = [c.index for c in channels]
        if len(set(idx)) != len(idx) or any(not 0 <= i < q for i in idx):
            raise ValueError(f"SensorSuite: one channel per output index in 0…{q - 1}, got {idx}")
        self.channels = tuple(sorted(channels, key=lambda c: c.index))
        self.q, self.dt, self.seed = int(q), float(dt), int(seed)
        self.reset()

    def reset(self) -> None:
        """Restart the noise streams and forget the held samples (a run calls it before its first sample)."""
        self._rngs = [
            np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(c.index,))) for c in self.channels
        ]
        self._last = [-1] * len(self.channels)
        self._held = np.zeros(len(self.channels))

    def measure(self, t: float, y: np.ndarray) -> np.ndarray:
        """The measurement at t.

        Parameters
        ----------
        t : float
            Sample time, s (non-decreasing from call to call; the same t twice returns the same value).
        y : ndarray, shape (q,)
            The plant output at t.

        Returns
        -------
        ndarray, shape (q,)
            A new array: y where no sensor is configured, else each sensor's latest sample.
        """
        out = np.array(y, dtype=float, copy=True).reshape(-1)
        for j, c in enumerate(self.channels):
            s = math.floor(t / (c.every * self.dt) + PERIOD_TOL)  # the latest sample's number
            if s > self._last[j]:
                noise = c.sigma * self._rngs[j].standard_normal() if c.sigma > 0 else 0.0
                self._held[j] = out[c.index] + c.bias + noise
                self._last[j] = s
            out[c.index] = self._held[j]
        return out

    def describe(self) -> dict:
        """The sensors by output name (the trajectory's ``meta["sensors"]``): key, sigma, bias, rate (Hz, None:
        the control rate) and the hold in control steps."""
        return {
            c.name: {"key": c.key, "sigma": c.sigma, "bias": c.bias, "rate": c.rate, "every": c.every}
            for c in self.channels
        }

    # ------------------------------------------------------------------------------- from a scenario
    @classmethod
    def from_config(
        cls,
        table: Mapping | None,
        output_names: Sequence[str],
        dt: float,
        *,
        plant_name: str | None = None,
        source: str | None = None,
    ) -> SensorSuite | None:
        """The suite of a validated ``[sensors]`` table (None without one).

        Parameters
        ----------
        table : mapping or None
            ``cfg["sensors"]``: ``seed`` and the sensor tables (``sigma``, ``bias``, ``rate``).
        output_names : sequence of str
            The plant's output channel names (``plant.output_names``; the scenario's ``plant.outputs``).
        dt : float
            Control interval, s.
        plant_name : str, optional
            ``plant.name``: the REMUS instruments exist only on the REMUS plants (:data:`REMUS_PLANTS`).

        Raises
        ------
        ScenarioError
            A sensor on an output the plant does not have, a unit that is not the channel's, a value list of the
            wrong length, a rate whose period is not a whole number of control steps; naming the key.
        """
        if not table:
            return None
        quantities = [split_channel(n)[0] for n in output_names]
        by_name = {n: i for i, n in enumerate(quantities)}
        owner: dict[int, str] = {}
        channels: list[SensorChannel] = []
        remus = plant_name in REMUS_PLANTS
        outs = ", ".join(quantities)
        for name, entry in table.items():
            if name == "seed":
                continue
            key = f"sensors.{name}"
            if name in SENSOR_GROUPS and name not in by_name:
                if not remus:
                    raise ScenarioError(
                        f"[sensors.{name}] is a REMUS instrument ({_LABELS[name]}: {', '.join(SENSOR_GROUPS[name])});"
                        f" plant {plant_name!r} has the outputs {outs}: key a sensor by output name "
                        f"([sensors.<output>])",
                        source=source,
                        key=key,
                    )
                present = [by_name[o] for o in SENSOR_GROUPS[name] if o in by_name]
                if not present:
                    raise ScenarioError(
                        f"the {_LABELS[name]} measures {', '.join(SENSOR_GROUPS[name])}, and none of them is an "
                        f"output of this scenario (outputs: {outs}; plant.outputs chooses them)",
                        source=source,
                        key=key,
                    )
            elif name in by_name:
                present = [by_name[name]]
            else:
                hint = f" or a REMUS instrument ({', '.join(SENSOR_GROUPS)})" if remus else ""
                raise ScenarioError(
                    f"no output named {name!r}: a sensor is keyed by an output's name ({outs}){hint}",
                    source=source,
                    key=key,
                )
            sigma = _per_channel(entry.get("sigma", 0.0), present, output_names, f"{key}.sigma", source)
            bias = _per_channel(entry.get("bias", 0.0), present, output_names, f"{key}.bias", source)
            rate = entry.get("rate")
            every = _every(rate, dt, f"{key}.rate", source)
            for j, i in enumerate(present):
                if i in owner:
                    raise ScenarioError(
                        f"output {quantities[i]!r} is already measured by [{owner[i]}]; give each output one sensor",
                        source=source,
                        key=key,
                    )
                owner[i] = key
                channels.append(
                    SensorChannel(
                        i, output_names[i], key, sigma[j], bias[j], every, None if rate is None else float(rate)
                    )
                )
        return cls(channels, len(output_names), dt, int(table.get("seed", 0)))


def _per_channel(value, present: list[int], output_names: Sequence[str], key: str, source: str | None) -> list[float]:
    """One float per present channel from a scalar or a list (1 or len(present) values), units checked."""
    vals = value if isinstance(value, list) else [value]
    names = [output_names[i] for i in present]
    if len(vals) == 1:
        vals = vals * len(present)
    if len(vals) != len(present):
        raise ScenarioError(
            f"expected {'1 value' if len(present) == 1 else f'1 or {len(present)} values'} (one per channel measured: "
            f"{', '.join(split_channel(n)[0] for n in names)}), got {len(vals)}",
            source=source,
            key=key,
        )
    for j, (v, ch) in enumerate(zip(vals, names, strict=True)):
        if isinstance(v, Quantity):
            unit = split_channel(ch)[1]
            want = "rad/s" if v.is_rate else "rad"
            if unit != want:
                raise ScenarioError(
                    f"{'angular rate' if v.is_rate else 'angle'} unit {v.unit!r} given for {ch!r}, whose unit is "
                    f"{'[' + unit + ']' if unit else 'not given'}; write a plain number in the channel's unit",
                    source=source,
                    key=f"{key}[{j}]" if isinstance(value, list) else key,
                )
    return [float(v) for v in vals]


def _every(rate, dt: float, key: str, source: str | None) -> int:
    """Control steps per sensor sample: 1 for a sensor at least as fast as the loop, else 1/(rate·dt), whole."""
    if rate is None or rate * dt >= 1.0 - PERIOD_TOL:
        return 1
    n = 1.0 / (rate * dt)
    if abs(n - round(n)) > PERIOD_TOL * n:
        raise ScenarioError(
            f"rate = {rate:g} Hz: its period {1 / rate:.6g} s is not a whole number of control steps "
            f"(dt = {dt:g} s); the loop sees the plant only every dt, so a sensor slower than the loop needs "
            f"rate = 1/(n·dt) for a whole n (n = 2: {1 / (2 * dt):g} Hz, n = 10: {1 / (10 * dt):g} Hz), or "
            f"rate ≥ {1 / dt:g} Hz (a fresh sample at every control instant)",
            source=source,
            key=key,
        )
    return round(n)
