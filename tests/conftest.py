"""Project-wide pytest options.

``--update-golden`` rewrites the golden files under ``tests/golden/`` from what the code computes now, instead of
comparing against them (README: "Golden files"). Run it only after a deliberate change of results, and say why in
the commit.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="rewrite tests/golden/ from the current code instead of comparing against it",
    )


@pytest.fixture(scope="session")
def update_golden(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--update-golden"))
