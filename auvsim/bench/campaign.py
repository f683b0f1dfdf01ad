"""Deprecated: ``auvsim bench campaign`` moved to :mod:`auvsim.campaign.benchmark` (it measures the campaign layer,
which sits beside the benchmarks, not below them); ``bench_campaign`` is still importable from here, with a
DeprecationWarning (:mod:`auvsim.moved`).
"""

from __future__ import annotations

from typing import Any

from auvsim.moved import moved


def __getattr__(name: str) -> Any:
    return moved(__name__, name)
