"""Deprecated: ``auvsim bench campaign`` moved to :mod:`auvsim.campaign.benchmark` (it measures the campaign layer,
which sits beside the benchmarks, not below them). The names here load it by name, with a DeprecationWarning.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any


def __getattr__(name: str) -> Any:
    if name.startswith("__"):
        raise AttributeError(name)
    warnings.warn(
        f"auvsim.bench.campaign.{name} moved to auvsim.campaign.benchmark.{name}; import it from there",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(importlib.import_module("auvsim.campaign.benchmark"), name)
