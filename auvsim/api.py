"""The Python API: load a scenario, run it (optionally with your own controller or plant), look at the result.

::

    import auvsim
    sc = auvsim.load_scenario("extruder_cmpc_case2", {"simulation.duration": 50.0})
    traj = auvsim.run(sc)                      # the same run as `auvsim run extruder_cmpc_case2`
    traj.metrics(); traj.to_pandas(); traj.plot("case2.png")

Everything is re-exported at the package top (``auvsim.load_scenario``, ``auvsim.run``, …).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from auvsim.errors import ScenarioError
from auvsim.trajectory import Trajectory

__all__ = ["Scenario", "list_scenarios", "load_scenario", "load_trajectory", "run"]


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario (what ``auvsim show`` prints).

    Attributes
    ----------
    name : str
        The file's stem (names the saved ``<name>.npz``).
    source : str or None
        The file it was read from (None for a scenario made from a mapping).
    overrides : tuple of str
        The ``section.key=value`` overrides applied (``--set``).
    config : dict
        The resolved configuration (defaults filled in, SI units, angles in radians); use
        :meth:`as_dict` for a copy to edit.
    typed : auvsim.schema.Scenario or None
        The validated scenario ``config`` was made from (validation happens once, when the scenario is loaded;
        :func:`run` builds this one while ``config`` is unchanged).
    """

    name: str
    source: str | None
    overrides: tuple[str, ...] = ()
    config: dict = field(default_factory=dict, repr=False)
    typed: Any = field(default=None, repr=False, compare=False)

    @property
    def model(self):
        """The typed scenario: the validated :class:`auvsim.schema.Scenario` pydantic model."""
        current = self._current()
        if current is not None:
            return current
        from auvsim.schema import validate_model

        body = {k: v for k, v in self.config.items() if k not in ("name", "source")}
        return validate_model(body, self.source)

    def _current(self):
        """``typed`` while ``config`` is still its mapping (None once ``config`` was edited in place)."""
        if self.typed is None:
            return None
        from auvsim.scenario import to_config

        return self.typed if to_config(self.typed) == self.config else None

    def as_dict(self) -> dict:
        """A deep copy of the resolved configuration (the dict :func:`auvsim.scenario.load_scenario` returns)."""
        return copy.deepcopy(self.config)

    def with_overrides(self, overrides: Mapping[str, Any] | Iterable[str]) -> Scenario:
        """The same file loaded again with more overrides (for a file-less scenario: applied to its mapping)."""
        more = _override_strings(overrides)
        if self.source is None:
            from auvsim.scenario import apply_overrides, to_config, validate_scenario

            typed = validate_scenario(apply_overrides(self.as_dict(), more)).locate(name=self.name)
            return Scenario(self.name, None, (*self.overrides, *more), to_config(typed), typed)
        return load_scenario(self.source, [*self.overrides, *more])

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any], name: str = "scenario") -> Scenario:
        """Validate a mapping (the sections of a scenario file, ``extends`` resolved) into a Scenario."""
        from auvsim.scenario import to_config, validate_scenario

        raw = copy.deepcopy(dict(cfg))
        src = raw.get("source")
        typed = validate_scenario(raw, source=src).locate(name=str(raw.get("name") or name))
        out = to_config(typed)
        return cls(out["name"], src, (), out, typed)


def _override_strings(overrides: Mapping[str, Any] | Iterable[str] | None) -> list[str]:
    """``{"simulation.duration": 5.0}`` or ``["simulation.duration=5"]`` → TOML override strings."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        from auvsim.scenario import format_toml

        out = []
        for k, v in overrides.items():
            try:
                out.append(f"{k}={format_toml(v)}")
            except Exception as exc:  # tomli-w refuses e.g. None or arbitrary objects
                raise ScenarioError(f"override value {v!r} cannot be written as TOML ({exc})", key=str(k)) from None
        return out
    return [str(o) for o in overrides]


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | Iterable[str] | None = None) -> Scenario:
    """Read, merge (``extends``), override and validate a scenario: ``auvsim show NAME --set …``.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped scenario's name (``auvsim.list_scenarios()``) or a TOML file.
    overrides : mapping or iterable of str, optional
        ``{"controller.p": "1/10", "simulation.duration": 50.0}`` (values as Python/TOML values) or
        ``["controller.p=1/10"]`` (``--set`` strings).

    Returns
    -------
    Scenario
        Frozen; ``.config`` the resolved dict, ``.model`` the typed pydantic model.

    Raises
    ------
    ScenarioError
        Naming the file and the key, as the CLI's exit 2.
    """
    from auvsim.scenario import load, to_config

    ov = _override_strings(overrides)
    typed = load(str(name_or_path), ov)  # validated once
    cfg = to_config(typed)
    return Scenario(cfg["name"], cfg.get("source"), tuple(ov), cfg, typed)


def list_scenarios() -> list[str]:
    """The shipped scenarios' names (``auvsim list``)."""
    from auvsim.scenario import list_scenarios as _list

    return _list()


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a trajectory written by :meth:`Trajectory.save` or ``auvsim run --out``."""
    return Trajectory.load(path)


def _as_scenario(scenario: Scenario | Mapping[str, Any] | str | Path) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | Path):
        return load_scenario(scenario)
    if isinstance(scenario, Mapping):
        return Scenario.from_dict(scenario)
    raise ScenarioError(
        f"auvsim.run needs a Scenario, a scenario name or path, or a mapping; got {type(scenario).__name__}"
    )


def run(
    scenario: Scenario | Mapping[str, Any] | str | Path,
    *,
    controller: Any = None,
    plant: Any = None,
    record: str | Path | None = None,
    out: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Trajectory:
    """Run a scenario's closed loop: the same run, trajectory and metrics as ``auvsim run``.

    Parameters
    ----------
    scenario : Scenario, mapping, or str/Path
        A :func:`load_scenario` result, a scenario mapping (validated like a file) or a name/path.
    controller : object, optional
        Replaces the scenario's ``[controller]``: anything with ``reset(y0, u0)`` and
        ``step(meas, r) -> Move`` (:class:`controllers.Controller`). Its moves are checked at every sample
        (shape (r,), finite). ``controller.state_feedback = True`` passes the plant state in ``meas.x``.
    plant : object, optional
        Replaces the scenario's ``[plant]`` (:class:`auvsim.plants.base.Plant`); the scenario's controller
        is then designed on ``plant.model()``. Set-points, limits and disturbances must fit its channels.
    record : str or Path, optional
        Also write a Rerun recording (``.rrd``) there (``--record``).
    out : str or Path, optional
        Also save ``<out>/<name>.npz`` (``--out``); a run that stops early saves
        ``<out>/<name>.partial.npz`` instead.
    progress : callable(k, K), optional
        Called after each sample.

    Returns
    -------
    Trajectory

    Raises
    ------
    ScenarioError
        Bad scenario, a factory or object that is not a controller/plant, before anything runs.
    OutputError
        An unusable ``out`` or ``record`` location, before anything runs.
    SimulationError
        The run stopped early (divergence, a plant's error, a user controller's bad move); ``.trajectory``
        holds what was computed, also saved to ``<out>/<name>.partial.npz`` and recorded to ``record`` when
        given.
    """
    from auvsim.build import run_config
    from auvsim.outputs import check_output, check_output_dir
    from auvsim.runner import partial_path

    sc = _as_scenario(scenario)
    cfg = sc.as_dict()
    name = str(cfg.get("name") or "scenario")
    cfg["name"] = name
    typed = sc._current()  # the validated scenario, built as it is (a config edited in place: validated again)
    if typed is not None and typed.name != name:
        typed = typed.relocated(name=name)
    inputs = [cfg["source"]] if cfg.get("source") else []
    npz = None
    if out is not None:
        out = check_output_dir(out)
        npz = check_output(Path(out) / f"{name}.npz", "npz", inputs=inputs)
        check_output(partial_path(out, {"scenario": name}), "npz", inputs=inputs)
    if record is not None:
        record = check_output(record, "rrd", inputs=inputs)
    from auvsim.errors import SimulationError
    from auvsim.recording import record_partial, record_trajectory

    try:
        traj = run_config(
            cfg if typed is None else typed, progress=progress, partial_dir=out, plant=plant, controller=controller
        )
    except SimulationError as exc:
        # what was computed is kept as the CLI keeps it: the partial .npz (written by the runner when ``out``
        # is given) and a partial recording, then the error goes to the caller with the trajectory
        if record is not None and exc.trajectory is not None and exc.trajectory.n_samples:
            record_partial(exc, record)
        raise
    if npz is not None:
        traj.save(npz)
    if record is not None:
        record_trajectory(traj, record)
    return traj
