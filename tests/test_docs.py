"""The README's per-FMU sections are generated from the interface tables and must agree."""

from __future__ import annotations

from pathlib import Path

import pytest

from emc_fmu import docs
from emc_fmu.build import main
from emc_fmu.fmi.interface import INTERFACES

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_holds_the_sections_generated_from_the_interface_tables():
    assert docs.generated_block() in README.read_text(encoding="utf-8"), \
        "README.md is out of date: run `emc-fmu docs --write README.md`"


@pytest.mark.parametrize("name", list(INTERFACES))
def test_each_fmu_section_lists_every_variable_with_its_value_reference_and_unit(name):
    section = docs.fmu_section(name)
    assert section.startswith(f"### {name}\n\n{docs.ABOUT[name]}")
    rows = [line for line in section.splitlines() if line.startswith("| ") and "`" in line]
    assert len(rows) == len(INTERFACES[name])
    for vr, (row, var) in enumerate(zip(rows, INTERFACES[name])):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[:5] == [str(vr), f"`{var.name}`", cells[2], var.type, var.unit or ""]
        assert cells[2].startswith(var.causality)


def test_docs_write_updates_a_stale_block_and_refuses_a_file_without_markers(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{docs.BEGIN}\nstale\n{docs.END}\noutro\n")
    assert main(["docs", "--write", str(readme)]) == 0
    text = readme.read_text()
    assert text == f"intro\n{docs.generated_block()}\noutro\n"
    assert main(["docs", "--write", str(readme)]) == 0
    assert "already up to date" in capsys.readouterr().out
    readme.write_text("no markers here\n")
    assert main(["docs", "--write", str(readme)]) == 1
    assert "expected the markers" in capsys.readouterr().err
    assert readme.read_text() == "no markers here\n"


def test_docs_prints_the_sections(capsys):
    assert main(["docs"]) == 0
    assert capsys.readouterr().out == docs.fmu_sections()
