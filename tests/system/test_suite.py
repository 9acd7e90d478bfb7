"""The quick run (``pytest -m "not slow"``) still touches every test file's subject."""

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
# Files whose every test needs what the quick run leaves out: a browser and a run; whole
# runs of the removal map (tests/cell/test_removal.py tests the map itself quickly).
ALL_SLOW = {"test_replay_browser.py", "test_removal_run.py"}


def _IsSlow(node: ast.AST) -> bool:
    return any("slow" in ast.unparse(d) for d in getattr(node, "decorator_list", []))


def QuickTests(path: Path) -> list[str]:
    """The test functions of a file that carry no slow marker (nor does the module)."""
    tree = ast.parse(path.read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                getattr(t, "id", "") == "pytestmark" for t in node.targets):
            if "slow" in ast.unparse(node.value):
                return []
    return [n.name for n in tree.body
            if isinstance(n, ast.FunctionDef) and n.name.startswith("test_") and not _IsSlow(n)]


def test_every_test_file_has_a_quick_test():
    files = sorted(TESTS.rglob("test_*.py"))
    assert len(files) > 40
    without = {p.name for p in files if not QuickTests(p)}
    assert without == ALL_SLOW, without ^ ALL_SLOW


def test_the_count_sees_a_slow_marker(tmp_path):
    path = tmp_path / "test_x.py"
    path.write_text("import pytest\n\n@pytest.mark.slow\ndef test_a():\n    pass\n\n"
                    "def test_b():\n    pass\n")
    assert QuickTests(path) == ["test_b"]
    path.write_text("import pytest\npytestmark = pytest.mark.slow\n\ndef test_b():\n    pass\n")
    assert QuickTests(path) == []
