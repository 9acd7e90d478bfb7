"""grinding.evaluation.benchmark_report: results.md rendered from the bench's typed results
(here the committed benchmarks/results.json)."""

import copy
import json
from pathlib import Path

import pytest

from grinding.evaluation.benchmark_report import Markdown
from grinding.evaluation.cells import Cell

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results.json"


@pytest.fixture(scope="module")
def results():
    return json.loads(RESULTS.read_text())


def test_the_report_has_its_sections_in_order(results):
    text = Markdown(results)
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    numbered = [h for h in headings if h[3].isdigit()]
    assert headings[0] == "## Targets" and numbered == sorted(numbered)
    assert [h.split()[2] for h in numbered[:3]] == ["Contact", "Cost", "Where"]
    assert text.endswith("\n") and text.startswith("# Benchmarks")


def test_each_target_is_a_row_with_its_measure_goal_and_verdict(results):
    rows = Markdown(results).splitlines()
    for t in results["targets"]:
        row = next(r for r in rows if r.startswith(f"| {t['target']} |"))
        assert row == (f"| {t['target']} | {Cell(t['measured'], 2)} | {t['goal']} | "
                       f"{Cell(t['met'])} |")


def test_each_quality_run_is_a_row_and_a_changed_value_shows(results):
    text = Markdown(results)
    section = text.split("## 1. Contact quality")[1].split("\n## ")[0]
    table = [r for r in section.splitlines()
             if r.startswith("| ") and not r.startswith("| variant")]
    assert len(table) == len(results["quality"])
    changed = copy.deepcopy(results)
    changed["quality"][0]["approach_speed_mm_s"] = 987654.0
    assert "| 987654 |" in Markdown(changed) and "| 987654 |" not in text


def test_a_quick_runs_report_says_so(results):
    quick = dict(results, quick=True)
    assert "--quick` (tiny durations: not the figures)" in Markdown(quick)
    assert "--quick`" not in Markdown(dict(results, quick=False))
