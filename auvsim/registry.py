"""The one registry: ``[controller] type`` and ``[plant] name`` to their builders and schema sections.

Every design and every plant a scenario can name is an entry here, the user's ``type = "python"`` controller and
``name = "python"`` plant included. An entry says which schema section model it takes (its keys are the only
ones an unknown-key error lists for it) and where its builder is (``"module:function"``, imported when first
used, so that importing the registry stays light, or the callable itself).

Builders
--------
controller
    ``builder(scenario, plant, spec) -> Controller``: ``scenario`` is the validated
    :class:`auvsim.schema.Scenario` (its ``controller`` section is an instance of the entry's ``section``),
    ``plant`` the built plant and ``spec`` the :class:`auvsim.build.RunSpec` being filled (a builder may set
    ``spec.state_feedback``, ``spec.design``, ``spec.observer_gain`` and ``spec.extra``).
plant
    ``factory(**options) -> Plant``: the ``[plant]`` keys but ``name`` as keyword arguments (for a
    ``user_code`` entry, ``source`` too: the scenario file, for its messages).

Registering your own
--------------------
A controller type with its own keys (an ``auvsim.schema.controller._Controller`` subclass whose ``type`` is a
``Literal``)::

    from typing import Literal

    from auvsim.registry import register_controller
    from auvsim.schema.base import PosReal
    from auvsim.schema.controller import _Controller

    class GainController(_Controller):
        type: Literal["gain"]
        k: PosReal = 1.0

    def make_gain(scenario, plant, spec):
        return MyGainController(scenario.controller.k, dt=scenario.simulation.dt)

    register_controller("gain", make_gain, GainController)

after which ``[controller] type = "gain"`` with ``k = 2`` validates, builds and runs like a shipped design
(``k = "x"`` is an error naming ``controller.k``, an unknown key lists ``k`` only). A plant likewise, with an
``auvsim.schema.plant._Plant`` subclass whose ``name`` is a ``Literal``:
``register_plant("mine", "mypkg.plants:MyPlant", MyPlantSection)``.
"""

from __future__ import annotations

import builtins
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel

from auvsim.errors import ScenarioError
from auvsim.plants import PLANTS as THESIS_PLANTS
from auvsim.schema import CONTROLLER_MODELS, PLANT_BY_NAME, register_section

__all__ = [
    "CONTROLLERS",
    "PLANTS",
    "ControllerEntry",
    "PlantEntry",
    "controller_entry",
    "make_plant",
    "plant_entry",
    "register_controller",
    "register_plant",
]


def _resolve(target: str | Callable[..., Any]) -> Callable[..., Any]:
    if callable(target):
        return target
    mod, attr = target.split(":")
    return getattr(importlib.import_module(mod), attr)


@dataclass(frozen=True)
class ControllerEntry:
    """``[controller] type = <type>``: its schema section and its builder (``"module:function"`` or callable)."""

    type: str
    section: builtins.type[BaseModel]
    builder: str | Callable[..., Any]

    def load(self) -> Callable[..., Any]:
        """The builder, imported."""
        return _resolve(self.builder)


@dataclass(frozen=True)
class PlantEntry:
    """``[plant] name = <name>``: its schema section and its factory; ``user_code``: the factory runs the
    user's code (it gets ``source``, and its plant is never cached, since it need not be a pure function of its
    options)."""

    name: str
    section: type[BaseModel]
    factory: str | Callable[..., Any]
    user_code: bool = False

    def load(self) -> Callable[..., Any]:
        """The factory, imported (a ScenarioError with key ``plant.name`` when this build lacks it)."""
        try:
            return _resolve(self.factory)
        except (ImportError, AttributeError) as exc:
            raise ScenarioError(
                f"plant {self.name!r} is not available in this build: {exc}", key="plant.name"
            ) from None


#: controller type -> entry
CONTROLLERS: dict[str, ControllerEntry] = {}
#: plant name -> entry
PLANTS: dict[str, PlantEntry] = {}

#: the REMUS vehicles (the layer above the thesis plants of :data:`auvsim.plants.PLANTS`)
REMUS_PLANTS: dict[str, str] = {
    "remus_diveturn_nonlinear": "auvsim.remus.diveturn:RemusDiveTurnNonlinear",
    "remus_linear": "auvsim.remus.linear:RemusLinear",
    "remus": "auvsim.remus.vehicle:RemusVehicle",
    "remus_mission": "auvsim.remus.missions:RemusMission",
    "remus_vehicle_diveturn": "auvsim.remus.diveturn_vehicle:RemusVehicleDiveTurn",
}


def _section(
    kind: str, tag: str, section: type[BaseModel] | None, known: Mapping[str, type[BaseModel]]
) -> type[BaseModel]:
    """The schema model of a registry entry: the schema's own for a known tag (``section`` None), else
    ``section``, added to the schema's union first."""
    if section is None:
        if tag not in known:
            raise TypeError(f"{kind} {tag!r} is new: give its schema section model")
        return known[tag]
    if known.get(tag) is not section:
        register_section(kind, section)
    return section


def register_controller(type: str, builder: str | Callable[..., Any], section: type[BaseModel] | None = None) -> None:
    """Make ``[controller] type = <type>`` build with ``builder(scenario, plant, spec)``.

    ``section``: the schema model of the type's ``[controller]`` keys; a new one is added to the schema's
    union (:func:`auvsim.schema.register_section`), None keeps the model the schema has for ``type``.

    Raises
    ------
    TypeError
        No ``section`` for a type the schema does not know, or a model without a ``Literal`` ``type``.
    """
    CONTROLLERS[type] = ControllerEntry(type, _section("controller", type, section, CONTROLLER_MODELS), builder)


def register_plant(
    name: str, factory: str | Callable[..., Any], section: type[BaseModel] | None = None, *, user_code: bool = False
) -> None:
    """Make ``[plant] name = <name>`` build with ``factory(**options)`` (``section``: as
    :func:`register_controller`)."""
    PLANTS[name] = PlantEntry(name, _section("plant", name, section, PLANT_BY_NAME), factory, user_code)


def controller_entry(type: str) -> ControllerEntry:
    """The entry of controller ``type`` (a ScenarioError listing the registered types when there is none)."""
    entry = CONTROLLERS.get(type)
    if entry is None:
        raise ScenarioError(
            f"unknown controller type {type!r}; available: {', '.join(CONTROLLERS)}", key="controller.type"
        )
    return entry


def plant_entry(name: str) -> PlantEntry:
    """The entry of plant ``name`` (a ScenarioError listing the registered plants when there is none).

    A name a caller added to :data:`auvsim.plants.PLANTS` (``"module:factory"``) is found too.
    """
    entry = PLANTS.get(name)
    if entry is None and name in THESIS_PLANTS:
        entry = PlantEntry(name, PLANT_BY_NAME.get(name, BaseModel), THESIS_PLANTS[name])
    if entry is None:
        raise ScenarioError(f"unknown plant {name!r}; available: {', '.join(sorted(PLANTS))}", key="plant.name")
    return entry


def make_plant(name: str, **options: Any) -> Any:
    """Build plant ``name`` with its ``[plant]`` options (``auvsim.plants.make_plant`` is this function).

    The options of a scenario are checked by the typed schema (:mod:`auvsim.schema`) before this is
    called; a library caller's unknown option is a ScenarioError too.
    """
    fn = plant_entry(name).load()
    try:
        return fn(**options)
    except TypeError as exc:
        raise ScenarioError(f"plant {name!r}: {exc}", key="plant") from None


for _type, _builder in (
    ("cmpc", "auvsim.build:_make_cmpc"),
    ("impc", "auvsim.build:_make_impc"),
    ("nmpcfl", "auvsim.nmpc_factories:make_nmpcfl"),
    ("nmpctaylor", "auvsim.nmpc_factories:make_nmpctaylor"),
    ("python", "auvsim.plugins:make_python_controller"),
    ("autopilot", "auvsim.build:_make_autopilot"),
):
    register_controller(_type, _builder)
for _name, _factory in {**THESIS_PLANTS, **REMUS_PLANTS}.items():
    register_plant(_name, _factory)
register_plant("python", "auvsim.plugins:python_plant", user_code=True)
