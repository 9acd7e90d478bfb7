"""The README's Quick start: two commands, each through a virtual environment in the checkout."""

import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def QuickStartCommands(text: str) -> list[str]:
    """The shell commands of the README's Quick start section, one per line."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines)
                 if re.match(r"^#+\s+.*quick start", line, re.I))
    level = len(lines[start]) - len(lines[start].lstrip("#"))
    commands, in_code, buffer = [], False, ""
    for line in lines[start + 1:]:
        heading = re.match(r"^(#+)\s", line)
        if heading and not in_code and len(heading.group(1)) <= level:
            break
        if line.strip().startswith("```"):
            in_code = not in_code
            continue
        stripped = line.strip().removeprefix("$ ")
        if not in_code or not stripped or stripped.startswith("#"):
            continue
        if stripped.endswith("\\"):
            buffer += stripped[:-1] + " "
            continue
        commands.append(buffer + stripped)
        buffer = ""
    return commands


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


def test_every_program_the_readme_runs_exists():
    # Each ".venv/bin/NAME" is a console script of pyproject.toml, pip or python;
    # each "python benchmarks/X.py" or "examples/X.py" a file of the checkout.
    import tomllib

    text = (ROOT / "README.md").read_text()
    scripts = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])
    named = set(re.findall(r"\.venv/bin/([\w-]+)", text))
    assert named, "the README runs nothing through the venv"
    assert named <= scripts | {"pip", "python"}, named - scripts
    for path in re.findall(r"\.venv/bin/python ((?:benchmarks|examples)/[\w/]+\.py)", text):
        assert (ROOT / path).is_file(), path


def test_the_readmes_python_runs_as_written(tmp_path, monkeypatch):
    # The Python API section's snippets, executed as a user would paste them
    # (in a scratch folder: the first writes runs/short/).
    blocks = _CodeBlocks((ROOT / "README.md").read_text(), "python")
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {"__name__": "__readme__"})
    assert (tmp_path / "runs" / "short" / "metrics.json").is_file()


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


def test_the_status_table_is_the_ablations_numbers():
    """Every number of the README's status table is benchmarks/ablation.json's, as rounded."""
    import json

    ablation = json.loads((ROOT / "benchmarks" / "ablation.json").read_text())
    by = {(name, r["row"]): r for name, rows in ablation["scenarios"].items() for r in rows}
    by.update({("UnknownTilt", r["row"]): r for r in ablation["unknown_tilt"]})
    rows = StatusRows((ROOT / "README.md").read_text())
    assert len(rows) >= 6
    for scenario, law, *cells in rows:
        label = law.replace("(k_i = 200)", "(k_i = 200 N.m/rad)")
        r = by[(scenario.strip("`"), label)]

        def N(key, digits=1, r=r):
            return f"{r[key]:.{digits}f}"

        expected = [f"{N('touchdown_peak_N')} N", f"{N('force_error_ramp_max_N')} N",
                    f"{N('contact_force_max_N')} N",
                    f"{N('force_error_true_rms_N', 2)} / {N('force_error_true_max_N')} N",
                    f"{N('force_error_max_N')} N", f"{N('path_error_max_mm')} mm",
                    f"{N('cop_median_offset_mm')} mm", "yes" if r["completed"] else "no"]
        assert cells == expected, (scenario, law)
