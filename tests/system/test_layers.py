"""The package's layers: each imports only the layers below it (pyproject.toml's contract).

import-linter reads the installed layout, where the top-level diagrams/ folder
is the subpackage grinding.diagrams (pyproject.toml's package-dir). An
editable install maps that name with an import hook the linter does not
follow, so the test stages the layout a wheel would have (grinding/ with
diagrams/ copied into it) and lints that.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _Stage(tmp_path: Path) -> Path:
    """grinding/ and diagrams/ as grinding/ and grinding/diagrams/ under tmp_path."""
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "grinding", tmp_path / "grinding", ignore=skip)
    shutil.copytree(ROOT / "diagrams", tmp_path / "grinding" / "diagrams", ignore=skip)
    return tmp_path


def _LintImports(stage: Path) -> subprocess.CompletedProcess:
    code = ("import sys; from importlinter.cli import lint_imports; "
            f"sys.exit(lint_imports(config_filenames=({str(ROOT / 'pyproject.toml')!r},), "
            "no_cache=True, no_logo=True))")
    return subprocess.run([sys.executable, "-c", code], cwd=stage, capture_output=True,
                          text=True, env={"PYTHONPATH": str(stage), "PATH": "/usr/bin:/bin"},
                          timeout=120)


def test_every_layer_imports_only_the_layers_below_it(tmp_path):
    result = _LintImports(_Stage(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 kept, 0 broken" in result.stdout


@pytest.mark.parametrize("module, line", [
    # The model (low) importing a diagram builder (high).
    ("grinding/model/kinematics.py", "import grinding.diagrams.station\n"),
    # Two siblings marked independent.
    ("grinding/cell/ft_sensor.py", "import grinding.hardware.fri_packets\n"),
])
def test_the_contract_fails_on_an_import_that_runs_up(tmp_path, module, line):
    stage = _Stage(tmp_path)
    path = stage / module
    path.write_text(line + path.read_text())
    result = _LintImports(stage)
    assert result.returncode != 0
    assert "BROKEN" in result.stdout or "broken" in result.stdout, result.stdout


def test_diagrams_is_not_a_top_level_import_name():
    # The builders are reached as grinding.diagrams; "diagrams" stays free
    # for the package of that name on PyPI.
    import grinding.diagrams

    assert Path(grinding.diagrams.__file__).parent == ROOT / "diagrams"
    text = (ROOT / "pyproject.toml").read_text()
    assert '"grinding.diagrams" = "diagrams"' in text
    for path in [*ROOT.glob("grinding/**/*.py"), *ROOT.glob("diagrams/*.py"),
                 *ROOT.glob("tests/*.py"), *ROOT.glob("examples/*.py"),
                 *ROOT.glob("benchmarks/*.py")]:
        for line in path.read_text().splitlines():
            stripped = line.strip()
            assert not stripped.startswith(("import diagrams", "from diagrams")), (path, line)
