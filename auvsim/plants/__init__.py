"""The thesis plants, by scenario name.

:data:`PLANTS` maps the thesis plants' scenario names to their factories (``"module:factory"``); each
factory's keyword arguments are the keys its ``[plant]`` section accepts. This package is the layer below the
REMUS vehicles (:mod:`auvsim.remus`) and knows nothing of them: the one registry of every plant a scenario can
name, the vehicles and the user's ``name = "python"`` included, is :mod:`auvsim.registry`, and
:func:`auvsim.registry.make_plant` builds any of them (``from auvsim.plants import make_plant`` still works, with
a DeprecationWarning naming it).
"""

from __future__ import annotations

from typing import Any

from auvsim.moved import moved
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
    return moved(__name__, name)  # the names that moved to a higher layer (auvsim.moved.MOVED), with a warning
