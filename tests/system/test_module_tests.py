"""Every module of grinding/ and diagrams/ has a test file of its name, where the tree mirrors
the package: grinding/<layer>/<module>.py -> tests/<layer>/test_<module>.py, diagrams/<module>.py
-> tests/diagrams/test_<module>.py."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# Modules without one (none: a module added without its test file fails the test below).
WITHOUT: set[str] = set()


def TestFileFor(module: Path) -> Path:
    """The test file a module's tests belong in."""
    relative = module.relative_to(ROOT)
    layer = "diagrams" if relative.parts[0] == "diagrams" else relative.parts[1]
    return ROOT / "tests" / layer / f"test_{module.stem}.py"


def Modules() -> list[Path]:
    """The package's modules (no __init__ or __main__)."""
    found = [*(ROOT / "grinding").glob("*/*.py"), *(ROOT / "diagrams").glob("*.py")]
    return sorted(p for p in found if not p.name.startswith("__"))


def test_every_module_has_a_test_file_of_its_name():
    modules = Modules()
    assert len(modules) > 60
    missing = {str(m.relative_to(ROOT)) for m in modules if not TestFileFor(m).is_file()}
    assert missing <= WITHOUT, sorted(missing - WITHOUT)
    assert not WITHOUT - missing, f"these have a test file now: {sorted(WITHOUT - missing)}"


def test_the_mirror_maps_a_layers_module_and_a_builder():
    assert TestFileFor(ROOT / "grinding" / "framework" / "selectors.py") == \
        ROOT / "tests" / "framework" / "test_selectors.py"
    assert TestFileFor(ROOT / "diagrams" / "station.py") == \
        ROOT / "tests" / "diagrams" / "test_station.py"
