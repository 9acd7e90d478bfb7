"""A test skipped for a missing system package says the exact line that installs it."""

import re
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
# The system programs the tests look for, and the Debian package that installs each.
SYSTEM_PACKAGES = {"chromium": "chromium", "dot": "graphviz"}


def test_every_apt_get_in_a_test_is_a_line_to_copy():
    for path in sorted(TESTS.rglob("*.py")):
        if path.name == Path(__file__).name:
            continue
        for line in path.read_text().splitlines():
            for match in re.finditer(r"apt-get install[^\"'`)]*", line):
                assert re.fullmatch(r"apt-get install -y [a-z0-9.+-]+( [a-z0-9.+-]+)*",
                                    match.group().strip()), f"{path.name}: {line.strip()}"
                assert "sudo apt-get install -y" in line, f"{path.name}: {line.strip()}"


def test_the_skips_for_system_packages_name_their_install_line():
    for path in sorted(TESTS.rglob("*.py")):
        text = path.read_text()
        for program, package in SYSTEM_PACKAGES.items():
            looks = (f'which("{program}")' in text or f"/usr/bin/{program}" in text)
            if looks and ("skipif" in text or "pytest.skip" in text):
                assert f"sudo apt-get install -y {package}" in text, (
                    f"{path.name} skips without {program} but does not print "
                    f"'sudo apt-get install -y {package}'")
