"""The README: its Quick start (two commands through a venv), and every number it quotes from a
committed file; the docs' commands and Python."""

import importlib.util
import json
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _QuickStartTimes():
    spec = importlib.util.spec_from_file_location(
        "quick_start_times", ROOT / "benchmarks" / "quick_start_times.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


QuickStartCommands = _QuickStartTimes().QuickStartCommands


def ThroughVenv(command: str) -> bool:
    """Whether a command makes a venv in the checkout and runs pip and Python only from it.

    Every step after ``python3 -m venv .venv`` must call a program of
    ``.venv/bin``: a bare ``pip install`` or ``python3 -m pip install``
    into the interpreter is what a distribution's Python refuses (PEP 668).
    """
    steps = [shlex.split(step) for step in command.split("&&")]
    if not steps or steps[0][:3] != ["python3", "-m", "venv"] or steps[0][3:] != [".venv"]:
        return False
    return all(step and step[0].startswith(".venv/bin/") for step in steps[1:])


def test_the_quick_start_has_two_commands_through_a_venv():
    commands = QuickStartCommands((ROOT / "README.md").read_text())
    assert len(commands) == 2, commands
    main_job, tests = commands
    assert ThroughVenv(main_job), main_job
    assert ThroughVenv(tests), tests
    assert ".venv/bin/grinding-sim" in main_job
    assert '.venv/bin/pip install -e ".[test]"' in tests
    assert tests.endswith(".venv/bin/python -m pytest")


def test_ci_runs_the_readme_test_command_exactly():
    _, tests = QuickStartCommands((ROOT / "README.md").read_text())
    assert tests in (ROOT / ".ci" / "run").read_text().splitlines()


def test_a_bare_pip_install_is_not_through_a_venv():
    # The check can fail: the old Quick start's commands do.
    assert not ThroughVenv('python3 -m pip install -e ".[test]" && python3 -m pytest')
    assert not ThroughVenv("python3 -m venv .venv && pip install -e . && grinding-sim")
    assert not ThroughVenv("pip install -e .")


def test_venv_and_runs_are_ignored_by_git():
    ignored = (ROOT / ".gitignore").read_text().splitlines()
    assert ".venv/" in ignored and "runs/" in ignored


def _CodeBlocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.M | re.S)


DOCS = sorted((ROOT / "docs").glob("*.md"))


def test_every_program_the_readme_and_the_docs_run_exists():
    # Each ".venv/bin/NAME" is a console script of pyproject.toml, pip or python;
    # each "python benchmarks/X.py" or "examples/X.py" a file of the checkout.
    import tomllib

    scripts = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])
    for page in [ROOT / "README.md", *DOCS]:
        text = page.read_text()
        named = set(re.findall(r"\.venv/bin/([\w-]+)", text))
        assert named <= scripts | {"pip", "python"}, (page.name, named - scripts)
        for path in re.findall(r"\.venv/bin/python ((?:benchmarks|examples)/[\w/]+\.py)",
                               text):
            assert (ROOT / path).is_file(), (page.name, path)
        for module in re.findall(r"python -m (grinding[\w.]*)", text):
            assert importlib.util.find_spec(module) is not None, (page.name, module)


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    for page in [ROOT / "README.md", *DOCS]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), (page.name, target)


@pytest.mark.slow
def test_the_api_pages_python_runs_as_written(tmp_path, monkeypatch):
    # docs/api.md's snippets, executed as a user would paste them (in a
    # scratch folder: the first writes runs/short/).
    blocks = _CodeBlocks((ROOT / "docs" / "api.md").read_text(), "python")
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "docs/api.md", "exec"), {"__name__": "__readme__"})
    assert (tmp_path / "runs" / "short" / "metrics.json").is_file()


def test_the_readme_is_a_map():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for page in DOCS:  # every page is linked from it
        assert f"(docs/{page.name})" in text, page.name


def StatusRows(text: str) -> list[list[str]]:
    """The cells of the README status table's rows (the one headed ``| scenario | law |``)."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| scenario | law |"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def StatusCells(r: dict) -> list[str]:
    """A status row's cells from an ablation row, as the README rounds them."""
    def N(key, digits=1):
        text = f"{r[key]:.{digits}f}"
        return text[1:] if text.lstrip("-0.") == "" else text  # no "-0.0"

    return [f"{N('contact_speed_mm_s')} mm/s", f"{N('impact_excess_N')} N",
            f"{N('contact_force_max_N')} N",
            f"{N('force_error_true_rms_N', 2)} / {N('force_error_true_max_N')} N",
            f"{N('force_error_max_N')} N", f"{N('path_error_max_mm')} mm",
            f"{N('cop_median_offset_mm')} mm", "yes" if r["completed"] else "no"]


def test_the_status_table_is_the_ablations_numbers():
    """Every number of the README's status table is benchmarks/ablation.json's, as rounded."""
    ablation = json.loads((ROOT / "benchmarks" / "ablation.json").read_text())
    by = {(name, r["row"]): r for name, rows in ablation["scenarios"].items() for r in rows}
    by.update({("UnknownTilt", r["row"]): r for r in ablation["unknown_tilt"]})
    rows = StatusRows((ROOT / "README.md").read_text())
    assert len(rows) >= 6
    for scenario, law, *cells in rows:
        label = law.replace("(k_i = 200)", "(k_i = 200 N.m/rad)")
        assert cells == StatusCells(by[(scenario.strip("`"), label)]), (scenario, law)


def test_the_status_test_fails_on_a_changed_number():
    row = {"contact_speed_mm_s": 1.94, "impact_excess_N": 0.3, "contact_force_max_N": 81.0,
           "force_error_true_rms_N": 0.2, "force_error_true_max_N": 1.2,
           "force_error_max_N": 0.7, "path_error_max_mm": 2.3, "cop_median_offset_mm": 17.2,
           "completed": True}
    assert StatusCells(row)[0] == "1.9 mm/s"
    assert StatusCells({**row, "contact_speed_mm_s": 2.06})[0] != "1.9 mm/s"


def QuotedFigures(text: str) -> list[str]:
    """The figures of a text's sentences: numbers followed by a unit or "min"."""
    return re.findall(r"\b(\d+(?:\.\d+)?) ?(?:mm/s|N\b|min\b|x\b)", text)


def test_the_quick_start_times_are_the_committed_measurement():
    # The README's minutes are benchmarks/quick_start.json's (each command's wall time).
    times = json.loads((ROOT / "benchmarks" / "quick_start.json").read_text())
    text = (ROOT / "README.md").read_text()
    paragraph = text[text.index("<!-- quick-start-times -->"):].split("\n\n")[0]
    minutes = [f"{c['wall_time_s'] / 60:.0f}" for c in times["commands"]]
    assert QuotedFigures(paragraph) == minutes, (QuotedFigures(paragraph), minutes)


def test_the_claim_is_the_impact_studys_numbers():
    """The README and docs/paper.md quote the claim as the committed impact.json gives it."""
    from grinding.evaluation.impact_study import Claim

    impact = json.loads((ROOT / "benchmarks" / "impact.json").read_text())
    assert Claim(impact) in (ROOT / "README.md").read_text()
    assert Claim(impact, "../benchmarks/impact.md") in (ROOT / "docs" / "paper.md").read_text()


def test_the_hardware_paragraph_is_the_latency_benchmarks_numbers():
    """The README quotes the committed hardware_latency.json's target rows, and the
    paragraph changes with them."""
    from grinding.evaluation.hardware_runs import HardwareSummary

    latency = json.loads((ROOT / "benchmarks" / "hardware_latency.json").read_text())
    text = (ROOT / "README.md").read_text()
    assert "<!-- hardware -->\n" + HardwareSummary(latency) + "\n" in text
    changed = json.loads(json.dumps(latency))
    changed["targets"][0]["stale_fraction"] += 0.01
    assert HardwareSummary(changed) not in text

