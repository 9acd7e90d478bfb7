"""The docs/ pages: each a title and a table of contents of its sections; the sweep page's
SPEC table and example are SweepSpec's."""

import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted((ROOT / "docs").glob("*.md"))


def Anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_the_anchor_is_githubs():
    assert Anchor("The paper's claim under a fair test") == "the-papers-claim-under-a-fair-test"
    assert Anchor("`wall.marker`") == "wallmarker"
    assert Anchor("python -m grinding.apps.cli_reference") == "python--m-grindingappscli_reference"


@pytest.mark.parametrize("page", DOCS, ids=[p.name for p in DOCS])
def test_each_page_has_a_title_and_a_table_of_contents(page):
    text = page.read_text()
    assert text.startswith("# "), f"{page.name}: no title"
    headings = [h for h in re.findall(r"(?m)^## (.+)$", text) if h != "Contents"]
    assert headings, f"{page.name}: no sections"
    links = set(re.findall(r"\]\(#([^)]+)\)", text))
    missing = [h for h in headings if Anchor(h) not in links]
    assert not missing, f"{page.name}: sections missing from its table of contents: {missing}"
    first_section = text.index(f"\n## {headings[0]}")
    assert any(text.index(f"(#{Anchor(h)})") < first_section for h in headings), \
        f"{page.name}: the table of contents must come before the first section"


def test_the_sweep_pages_spec_table_and_example_are_sweepspecs():
    from grinding.evaluation.studies import LoadSweepSpec, SpecPoints, SweepSpec

    text = (ROOT / "docs" / "sweeps.md").read_text()
    table = text[text.index("| field | default | what |"):].split("\n\n")[0]
    named = set(re.findall(r"`(\w+)`", "\n".join(line.split("|")[1] for line in
                                                  table.splitlines()[2:])))
    assert named == set(SweepSpec.__dataclass_fields__), named ^ set(SweepSpec.__dataclass_fields__)
    example = ROOT / "examples" / "force_sweep.yaml"
    block = re.search(r"```yaml\n(.*?)```", text, re.S).group(1)
    assert block == example.read_text()
    spec = LoadSweepSpec(example)
    assert yaml.safe_load(block)["grid"] == spec.grid
    assert len(SpecPoints(spec)) == 6  # the page says six runs
