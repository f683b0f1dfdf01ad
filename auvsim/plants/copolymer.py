"""The MMA/VA copolymerisation reactor of §2.4 (2.28): 5 inputs, 4 outputs, 18 states.

Published matrix of Congalidis, Richards & Ray (1986) as used by Rao, Wright &
Rawlings (1998), from ``shared/reference/plants.md``: it corrects the thesis's
garbled copy (G15's denominator, G25's gain −3.72 → −0.372, G34, G45).
"""

from __future__ import annotations

from auvsim.plants.linear import LinearPlant
from controllers.models import Element, LinearModel, tf2ss

__all__ = ["COPOLYMER_TF", "copolymer", "copolymer_model"]

COPOLYMER_TF: list[list[Element]] = [
    [
        ([0.34], [0.85, 1.0]),
        ([0.21], [0.42, 1.0]),
        ([0.5 * 0.5, 0.5], [12.0, 0.4, 1.0]),
        None,
        ([6.46 * 0.9, 6.46], [0.007, 0.3, 1.0]),
    ],
    [([-0.41], [2.41, 1.0]), ([0.66], [1.51, 1.0]), ([-0.3], [1.45, 1.0]), None, ([-0.372], [0.8, 1.0])],
    [
        ([0.3], [2.54, 1.0]),
        ([0.49], [1.54, 1.0]),
        ([-0.71], [1.35, 1.0]),
        ([-0.2], [2.71, 1.0]),
        ([-4.71], [0.008, 0.41, 1.0]),
    ],
    [None, None, None, None, ([1.02 * 0.23, 1.02], [0.07, 0.31, 1.0])],
]


def copolymer_model() -> LinearModel:
    """Minimal realisation of (2.28): 18 states, 5 inputs, 4 outputs."""
    return tf2ss(COPOLYMER_TF)


def copolymer() -> LinearPlant:
    """The copolymerisation reactor as a linear plant, at rest."""
    return LinearPlant(
        copolymer_model(),
        name="copolymer",
        input_names=("MMA flow", "VA flow", "initiator flow", "transfer agent flow", "jacket temperature"),
        output_names=("production rate", "MMA mole fraction", "molecular weight", "reactor temperature"),
    )
