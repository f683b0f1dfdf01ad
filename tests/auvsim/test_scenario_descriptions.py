"""A shipped scenario's ``description`` is what ``auvsim list``/``show`` and a recording's run/info print: a few lines
saying what the scenario is, never a page of design notes (those live in README)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from auvsim.campaign.spec import CAMPAIGN_DIR
from auvsim.scenario import SCENARIO_DIR, list_scenarios

MAX_CHARS = 300
MAX_LINES = 4

SCENARIO_FILES = sorted(SCENARIO_DIR.glob("*.toml"))
CAMPAIGN_FILES = sorted(CAMPAIGN_DIR.glob("*.toml"))


def _own_description(path: Path) -> str | None:
    """The file's own top-level ``description`` (not one inherited through ``extends``)."""
    return tomllib.loads(path.read_text(encoding="utf-8")).get("description")


def test_every_shipped_scenario_is_checked() -> None:
    assert len(SCENARIO_FILES) >= 60
    assert {p.stem for p in SCENARIO_FILES} == set(list_scenarios())


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_scenario_description_is_short(path: Path) -> None:
    desc = _own_description(path)
    assert isinstance(desc, str) and desc.strip(), f"{path.name}: no description"
    assert len(desc) <= MAX_CHARS, f"{path.name}: {len(desc)} characters (at most {MAX_CHARS})"
    assert len(desc.strip().splitlines()) <= MAX_LINES, f"{path.name}: more than {MAX_LINES} lines"


@pytest.mark.parametrize("path", CAMPAIGN_FILES, ids=lambda p: p.stem)
def test_campaign_description_is_short(path: Path) -> None:
    desc = _own_description(path)
    if desc is None:
        return
    assert desc.strip(), f"{path.name}: empty description"
    assert len(desc) <= MAX_CHARS, f"{path.name}: {len(desc)} characters (at most {MAX_CHARS})"
    assert len(desc.strip().splitlines()) <= MAX_LINES, f"{path.name}: more than {MAX_LINES} lines"
