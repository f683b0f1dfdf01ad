"""The whole scenario: the sections together and the cross-section rules."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, TypeAlias, TypeVar

from pydantic import (
    Field,
    PlainValidator,
    PrivateAttr,
    StrictStr,
    model_validator,
)
from pydantic_core import PydanticCustomError

from auvsim.schema.base import MAX_INTERVAL_SAMPLES, Section, _err, _got
from auvsim.schema.constraints import Constraints
from auvsim.schema.controller import CONSTRAINT_KEYS_READ, QP_KEYS_READ, SENSORLESS, ControllerSection, _Controller
from auvsim.schema.environment import CURRENT_PLANTS, Environment
from auvsim.schema.guidance import _DEFAULT_OUTPUTS, GUIDED_PLANTS, GuidanceSection
from auvsim.schema.output import Output
from auvsim.schema.plant import PlantSection
from auvsim.schema.qp import QPSection
from auvsim.schema.sensors import OptSensors
from auvsim.schema.simulation import Simulation

if TYPE_CHECKING:
    OptGuidance: TypeAlias = GuidanceSection | None  # as OptBool: None is "not given"
    OptEnvironment: TypeAlias = Environment | None
else:
    OptGuidance = GuidanceSection
    OptEnvironment = Environment


def _sweep(v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err("table", f'expected a table of KEY = [values] (e.g. "controller.p" = [0.1, 0.2]), got {_got(v)}')
    return dict(v)


_C = TypeVar("_C", bound=_Controller)


class Scenario(Section):
    """A whole scenario (after ``extends`` is resolved), validated once: the build reads its typed sections
    (``scenario.controller.p``, ``scenario.simulation.dt``).

    ``name`` and ``source`` are not keys of a file: the loader sets them (:func:`auvsim.scenario.load`), to the
    file's stem and path, with :meth:`locate`.
    """

    description: StrictStr = ""
    plant: PlantSection
    controller: ControllerSection
    constraints: Constraints = Field(default_factory=Constraints)
    qp: QPSection = Field(default_factory=QPSection)
    simulation: Simulation
    environment: OptEnvironment = None
    output: Output = Field(default_factory=Output)
    guidance: OptGuidance = None
    sensors: OptSensors = None
    sweep: Annotated[Any, PlainValidator(_sweep)] = None
    #: the loader's keys (``name``, ``source``) given with the scenario, in the order given
    _loader: dict[str, Any] = PrivateAttr(default_factory=dict)

    @property
    def name(self) -> str | None:
        """The scenario's name (its file's stem), None when not loaded from a file or named."""
        return self._loader.get("name")

    @property
    def source(self) -> str | None:
        """The file the scenario was read from (error messages name it), None for a mapping."""
        return self._loader.get("source")

    @property
    def loader_keys(self) -> dict[str, Any]:
        """A copy of the loader's keys (``name``, ``source``) set on this scenario."""
        return dict(self._loader)

    def controller_as(self, model: type[_C]) -> _C:
        """The ``[controller]`` section as the model a builder takes (its registry entry's ``section``).

        Raises
        ------
        TypeError
            The section is of another type (a builder registered for one type and called for another).
        """
        c = self.controller
        if not isinstance(c, model):
            raise TypeError(f"[controller] is a {type(c).__name__} (type {c.type!r}), not a {model.__name__}")
        return c

    def relocated(self, **keys: Any) -> Scenario:
        """A copy (the sections shared) with these loader keys (``name=``, ``source=``) set over this one's."""
        out = self.model_copy()
        out._loader = {**self._loader, **keys}
        return out

    def locate(self, **keys: Any) -> Scenario:
        """Set the loader's keys (``name=``, ``source=``) and return this scenario."""
        self._loader.update(keys)
        return self

    @model_validator(mode="after")
    def _guided_plant(self) -> Scenario:
        """Guidance needs a position (x, y) in the plant's state and the heading ψ (and, for 3-D waypoints, the
        depth z) among its outputs (a python plant is checked when it is built)."""
        g = self.guidance
        if g is None:
            return self
        name = self.plant.name

        def bad(path: str, msg: str) -> PydanticCustomError:
            return PydanticCustomError("not_read", "{msg}", {"key": path, "path": path, "msg": msg})

        if name not in GUIDED_PLANTS:
            raise bad(
                "guidance",
                f"guidance needs a vehicle with a horizontal position (x, y) and a heading output: plant "
                f"{name!r} has none (guided plants: {', '.join(GUIDED_PLANTS)})",
            )
        if name == "python":
            return self
        outs = getattr(self.plant, "outputs", None) or _DEFAULT_OUTPUTS[name]
        if "psi" not in outs:
            raise bad("plant.outputs", f"guidance steers the heading: the outputs must include 'psi', got {list(outs)}")
        if len(g.waypoints[0]) == 3 and "z" not in outs:
            raise bad(
                "guidance.waypoints",
                f"3-D waypoints give a depth set-point: the outputs must include 'z', got {list(outs)} "
                f"(or give [x, y] waypoints)",
            )
        return self

    @model_validator(mode="after")
    def _keys_read(self) -> Scenario:
        env = self.environment
        if env is not None and env.model_fields_set and self.plant.name not in CURRENT_PLANTS:
            key = sorted(env.model_fields_set)[0]
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "path": f"environment.{key}",
                    "msg": f"an ocean current acts only on the MuJoCo REMUS plants ({', '.join(CURRENT_PLANTS)}); "
                    f"plant {self.plant.name!r} has no current (remove [environment])",
                },
            )
        ctype = self.controller.type
        ol = getattr(self.controller, "open_loop_interval", None)
        if ol is not None and not ol / self.simulation.dt <= MAX_INTERVAL_SAMPLES:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {
                    "key": "open_loop_interval",
                    "path": "controller.open_loop_interval",
                    "msg": f"open_loop_interval / dt = {ol / self.simulation.dt:.4g} fast samples; at most "
                    f"{MAX_INTERVAL_SAMPLES:,} are allowed (IMPC precomputes every one of them)",
                },
            )
        if self.sensors is not None and ctype in SENSORLESS:
            raise PydanticCustomError(
                "not_read",
                "{msg}",
                {"key": "sensors", "path": "sensors", "msg": SENSORLESS[ctype]},
            )
        for section, table in (("constraints", CONSTRAINT_KEYS_READ), ("qp", QP_KEYS_READ)):
            allowed = table.get(ctype)
            if allowed is None:
                continue
            given = getattr(self, section).model_fields_set
            extra = sorted(given - allowed)
            if extra:
                hint = (
                    "; the singular-β policy is controller.options.policy"
                    if section == "constraints" and "policy" in extra and ctype == "nmpcfl"
                    else ""
                )
                raise PydanticCustomError(
                    "not_read",
                    "'{key}' is not used by controller type '{ctype}'; in [{section}] it takes: {valid}{hint}",
                    {
                        "key": extra[0],
                        "path": f"{section}.{extra[0]}",
                        "ctype": ctype,
                        "section": section,
                        "valid": ", ".join(sorted(allowed)),
                        "hint": hint,
                    },
                )
        return self
