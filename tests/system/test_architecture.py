"""docs/architecture.md and its SVG: every block of the paper's Figure 2, named and located."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
SCRIPT = ROOT / "examples" / "show_diagram.py"
# Figure 2's blocks: their names in the controller diagram and their systems' classes.
FIGURE2 = {
    "trajectory": "grinding.control.trajectory.TrajectoryGenerator",
    "kinematics": "grinding.control.opspace.ArmKinematics",
    "position_loop": "grinding.control.opspace.PositionLoopSystem",
    "wall_distance": "grinding.perception.camera_distance.CameraWallDistance",
    "transition": "grinding.control.transition.TransitionSelector",
    "normal_force": "grinding.control.force_sensing.NormalForceEstimate",
    "force_filter": "grinding.control.force_sensing.WallForceFilter",
    "force_loop": "grinding.control.force_loop.ForceLoop",
    "opspace": "grinding.control.opspace.OperationalSpaceCombiner",
    "wrist_impedance": "grinding.control.wrist_impedance.WristImpedance",
}


def _Missing(svg: str) -> list[str]:
    return [f"{name} ({cls})" for name, cls in FIGURE2.items()
            if f"name={name}<" not in svg or cls not in svg]


@pytest.mark.skipif(shutil.which("dot") is None,
                    reason="graphviz's dot is not installed: sudo apt-get install -y graphviz")
def test_the_scripts_svg_names_every_figure2_block(tmp_path):
    out = tmp_path / "docs" / "architecture.svg"
    subprocess.run([sys.executable, str(SCRIPT), "--system", "controller", "--distance",
                    "camera", "--out", str(out)], check=True, capture_output=True, text=True,
                   timeout=600)
    svg = out.read_text()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    assert not _Missing(svg), _Missing(svg)


def test_the_committed_svg_names_every_figure2_block():
    assert not _Missing((DOCS / "architecture.svg").read_text())


def test_the_page_embeds_the_svg_and_locates_every_block():
    text = (DOCS / "architecture.md").read_text()
    assert "](architecture.svg)" in text
    assert "examples/show_diagram.py --system controller --distance camera" in text
    for name, cls in FIGURE2.items():
        assert f"`{name}`" in text and f"`{cls}`" in text, name
        module, _, leaf = cls.rpartition(".")
        assert Path(ROOT, *module.split(".")).with_suffix(".py").is_file(), module
