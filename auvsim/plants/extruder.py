"""The food cooking extruder of §2.3 (2.25): 2 inputs, 2 outputs.

u1 screw speed, u2 liquid pump speed; y1 specific mechanical energy (SME), y2
motor torque; all in deviation units of Wang's identified model (time in s).
"""

from __future__ import annotations

from auvsim.plants.linear import LinearPlant
from controllers.models import LinearModel, tf2ss

__all__ = ["EXTRUDER_TF", "extruder", "extruder_model"]

#: (2.25), descending powers of s
EXTRUDER_TF = [
    [([0.193278], [1.0, 0.44745, 0.273987]), ([-0.005441], [1.0, 0.622671, 0.195854])],
    [([0.000976, -0.000226], [1.0, 0.422036, 0.091833, 0.003434]), ([-0.000017], [1.0, 0.060324, 0.006836])],
]


def extruder_model() -> LinearModel:
    """Minimal realisation of (2.25): 9 states, 2 inputs, 2 outputs."""
    return tf2ss(EXTRUDER_TF)


def extruder() -> LinearPlant:
    """The extruder as a linear plant, at rest."""
    return LinearPlant(
        extruder_model(), name="extruder", input_names=("screw speed", "pump speed"), output_names=("SME", "torque")
    )


def extruder_siso() -> LinearPlant:
    """The extruder's first loop alone, G11 (screw speed → SME): the SISO plant of the §3.6 timing table."""
    return LinearPlant(
        tf2ss([EXTRUDER_TF[0][:1]]), name="extruder_siso", input_names=("screw speed",), output_names=("SME",)
    )
