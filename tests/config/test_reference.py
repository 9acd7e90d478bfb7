"""docs/scenario.md is generated from the field declarations and kept up to date."""

from pathlib import Path

from grinding.config.fields import ScenarioFields
from grinding.config.reference import REGENERATE_COMMAND, ReferenceMarkdown, main
from grinding.config.scenario import Scenario

PAGE = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"


def test_the_committed_reference_page_is_up_to_date():
    assert PAGE.exists(), f"docs/scenario.md is missing; generate it with: {REGENERATE_COMMAND}"
    if PAGE.read_text() != ReferenceMarkdown():
        raise AssertionError("docs/scenario.md is stale (the field declarations changed); "
                             f"regenerate it with: {REGENERATE_COMMAND}")


def test_the_page_names_every_field_with_its_meaning():
    text = ReferenceMarkdown()
    for name, f, _ in ScenarioFields(Scenario):
        doc = f.metadata.get("doc", "").strip()
        assert doc, f"scenario field '{name}' has no Field(doc=...)"
        assert f"| `{name}` |" in text, name
    assert "## Contents" in text and "[`hardware`](#hardware)" in text


def test_the_module_writes_the_page_where_it_is_told(tmp_path):
    out = tmp_path / "scenario.md"
    assert main([str(out)]) == 0
    assert out.read_text() == ReferenceMarkdown()
