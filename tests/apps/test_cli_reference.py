"""Every console script's --help: examples, exit codes, one set of metavars; docs/cli.md current."""

import re

import pytest

from grinding.apps.cli_reference import COMMANDS, PAGE, REGENERATE, CliPage, HelpText

# What a value of an option is called, everywhere.
METAVARS = {"FILE", "DIR", "N", "S", "NAME", "ADDRESS", "URL", "SPEC", "ROWS", "MM_PER_S",
            "KIND[:param=value,...]", "dotted.path=value"}
# The scripts that simulate: an interrupt is exit 130 (SIGTERM 143), and they say so.
INTERRUPTIBLE = {"grinding-sim", "grinding-replay", "grinding-sweep", "grinding-bench",
                 "grinding-faults"}


@pytest.mark.parametrize("command,module", COMMANDS, ids=[c for c, _ in COMMANDS])
def test_help_has_examples_exit_codes_and_the_common_metavars(command, module):
    text = HelpText(module)
    assert text.startswith(f"usage: {command}"), text[:80]
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith("examples")), None)
    assert start is not None, f"{command} --help has no examples"
    assert any(line.startswith(f"  {command} ") for line in lines[start + 1:start + 4]), \
        lines[start:start + 4]
    codes = text[text.index("exit codes:"):]
    assert re.search(r"^  0 ", codes, re.M), codes
    if command in INTERRUPTIBLE:
        assert "130" in codes and "143" in codes, f"{command}: the interrupt's exit codes"
    names = Metavars(text, command)
    assert names <= METAVARS, f"{command}: {sorted(names - METAVARS)}"


def Metavars(help_text: str, command: str) -> set[str]:
    """The names the usage line gives option values and positionals (choices aside)."""
    tokens = help_text[:help_text.index("\n\n")].split()[1 + len(command.split()):]
    names = set()
    for token in tokens:
        bare = token.lstrip("[")
        if bare.startswith(("-", "{", "|", "...")):
            continue
        while bare.endswith("]") and bare.count("[") < bare.count("]"):
            bare = bare[:-1]
        names.add(bare)
    return names


def test_the_figures_named_in_sims_help_are_the_ones_a_run_writes():
    from grinding.evaluation.figures import FIGURE_FILES, REMOVAL_FIGURE

    text = HelpText("grinding.apps.sim")
    names = sorted((*FIGURE_FILES, REMOVAL_FIGURE))
    first, last = names[0][:5], names[-1][:5]
    assert f"{first}..{last}" in text, (first, last)


def test_the_cli_reference_page_is_current():
    assert PAGE.read_text() == CliPage(), f"docs/cli.md is stale: run {REGENERATE}"
