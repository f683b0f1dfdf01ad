"""The thesis plants, by scenario name.

:data:`PLANTS` maps the thesis plants' scenario names to their factories (``"module:factory"``); each
factory's keyword arguments are the keys its ``[plant]`` section accepts. This package is the layer below the
REMUS vehicles (:mod:`auvsim.remus`) and knows nothing of them: the one registry of every plant a scenario can
name, the vehicles and the user's ``name = "python"`` included, is :mod:`auvsim.registry`, and
:func:`auvsim.registry.make_plant` builds any of them (``from auvsim.plants import make_plant`` still works, with
a DeprecationWarning naming it).
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

from auvsim.plants.base import Plant, PlantBase

__all__ = ["PLANTS", "Plant", "PlantBase"]

#: scenario plant name -> "module:factory" (the thesis plants; :mod:`auvsim.registry` adds the vehicles)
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
}


def __getattr__(name: str) -> Any:
    if name == "make_plant":
        warnings.warn(
            "auvsim.plants.make_plant moved to auvsim.registry.make_plant (the registry of every plant, the REMUS "
            "vehicles included, is the layer above auvsim.plants)",
            DeprecationWarning,
            stacklevel=2,
        )
        # a deprecated alias, not a dependency: the registry is the layer above this package
        return importlib.import_module("auvsim.registry").make_plant
    raise AttributeError(f"module 'auvsim.plants' has no attribute {name!r}")
