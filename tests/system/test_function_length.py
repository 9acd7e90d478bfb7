"""No function body in grinding/ and diagrams/ is over MAX_BODY_LINES lines (its docstring aside).

A long orchestrating function is split into named steps; only the allow-list below may stay
long, each with its reason.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("grinding", "diagrams")
MAX_BODY_LINES = 80
# (path from the repository root, function name): why it may stay long.
# Empty: no generated or declarative table is written as a function.
ALLOWED: dict[tuple[str, str], str] = {}


def BodyLines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """The lines a function's body spans, its docstring left out (0 for a docstring alone)."""
    body = node.body
    if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)):
        body = body[1:]
    if not body:
        return 0
    return body[-1].end_lineno - body[0].lineno + 1


def LongFunctions(path: Path, limit: int = MAX_BODY_LINES) -> list[tuple[str, int]]:
    """The functions (nested ones and methods too) of ``path`` whose bodies exceed ``limit``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return [(node.name, BodyLines(node)) for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and BodyLines(node) > limit]


def test_no_function_body_is_over_the_limit():
    files = sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))
    assert len(files) > 50
    long = {(str(p.relative_to(ROOT)), name): n for p in files for name, n in LongFunctions(p)}
    over = [f"{path}: {name} has {n} lines" for (path, name), n in sorted(long.items())
            if (path, name) not in ALLOWED]
    assert not over, f"function bodies over {MAX_BODY_LINES} lines: " + "; ".join(over)


def test_the_allow_list_holds_only_long_functions():
    for path, name in ALLOWED:
        assert (name in dict(LongFunctions(ROOT / path))), \
            f"{path}: {name} is no longer over {MAX_BODY_LINES} lines; drop it from ALLOWED"


def test_the_count_leaves_the_docstring_out_and_sees_a_long_body(tmp_path):
    path = tmp_path / "m.py"
    doc = '    """' + "\n".join(["doc"] * 100) + '"""\n'
    path.write_text("def Short():\n" + doc + "    return 1\n\n"
                    "class C:\n    def Long(self):\n" + "        x = 1\n" * 81)
    assert LongFunctions(path) == [("Long", 81)]
    assert LongFunctions(path, limit=81) == []
    assert BodyLines(ast.parse(path.read_text()).body[0]) == 1
