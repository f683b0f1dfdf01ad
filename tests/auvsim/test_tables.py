"""The one table writer (auvsim.tables): text as given, numbers as the CLI prints them, nothing cut or wrapped."""

from __future__ import annotations

from auvsim.tables import cell, text_table


def test_brackets_are_text_not_markup() -> None:
    out = text_table(["output", "rise [s]"], [["delta_r [rad]", 1.5], ["z [m]", None]], terminal=False)
    assert "rise [s]" in out and "delta_r [rad]" in out and "z [m]" in out


def test_numbers_and_missing_values() -> None:
    assert cell(283.428697) == "283.4" and cell(None) == "-" and cell(3) == "3" and cell(1e-16) == "1e-16"
    lines = text_table(["run", "IAE"], [["p=1/20", 10.5912], ["p=1/15", 8.586]], terminal=False).splitlines()
    assert lines[0].split() == ["run", "IAE"] and set(lines[1]) <= {"-", " "}
    assert lines[2].split() == ["p=1/20", "10.59"] and lines[3].split() == ["p=1/15", "8.586"]
    # labels left, numbers right: the IAE column ends where its header ends
    assert lines[2].rstrip().endswith("10.59") and len(lines[2].rstrip()) == len(lines[3].rstrip())


def test_a_long_cell_is_never_cut_or_wrapped() -> None:
    long = "x" * 500
    out = text_table(["name", "v"], [[long, 1.0]], terminal=False)
    assert long in out and len(out.splitlines()) == 3
