"""The thesis plants and the REMUS vehicle, by scenario name.

``make_plant(name, **options)`` builds one; each factory's keyword arguments are
the keys its ``[plant]`` section accepts.
"""

from __future__ import annotations

import importlib
from typing import Any

from auvsim.errors import ScenarioError
from auvsim.plants.base import Plant, PlantBase

__all__ = ["PLANTS", "Plant", "PlantBase", "make_plant"]

#: scenario plant name -> "module:factory"
PLANTS: dict[str, str] = {
    "extruder": "auvsim.plants.extruder:extruder",
    "extruder_siso": "auvsim.plants.extruder:extruder_siso",
    "copolymer": "auvsim.plants.copolymer:copolymer",
    "tanks": "auvsim.plants.tanks:CoupledTanks",
    "tanks_linear": "auvsim.plants.tanks:linear_tanks",
    "mimo515": "auvsim.plants.nonlinear:Mimo515",
    "mimo517": "auvsim.plants.nonlinear:Mimo517",
    "ballbeam_thesis": "auvsim.plants.nonlinear:BallBeamThesis",
    "ballbeam": "auvsim.plants.nonlinear:BallBeam",
    "cstr": "auvsim.plants.nonlinear:CSTR",
    "remus_diveturn_nonlinear": "auvsim.remus.diveturn:RemusDiveTurnNonlinear",
    "remus_linear": "auvsim.remus.linear:RemusLinear",
    "remus": "auvsim.remus.vehicle:RemusVehicle",
    "remus_mission": "auvsim.remus.missions:RemusMission",
    "remus_vehicle_diveturn": "auvsim.remus.diveturn_vehicle:RemusVehicleDiveTurn",
}


def _factory(name: str):
    if name not in PLANTS:
        raise ScenarioError(f"unknown plant {name!r}; available: {', '.join(sorted(PLANTS))}", key="plant.name")
    mod, attr = PLANTS[name].split(":")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise ScenarioError(f"plant {name!r} is not available in this build: {exc}", key="plant.name") from None


def make_plant(name: str, **options: Any):
    """Build plant ``name`` with its ``[plant]`` options.

    The options of a scenario are checked by the typed schema (:mod:`auvsim.schema`) before this is
    called; a library caller's unknown option is a ScenarioError too.
    """
    fn = _factory(name)
    try:
        return fn(**options)
    except TypeError as exc:
        raise ScenarioError(f"plant {name!r}: {exc}", key="plant") from None
