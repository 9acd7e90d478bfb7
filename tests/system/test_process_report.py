"""benchmarks/process_report.py: the removal metrics it recomputes from a point's map."""

import importlib.util

import numpy as np
import pytest

from grinding.cell.removal import RemovalGridFor
from grinding.config import LoadScenario, WriteScenario
from grinding.config.paths import ModelsDir

RASTER = ["camera.enabled=false", "task.waypoints_m=null", "task.raster.origin_m=[-0.1, -0.05]",
          "task.raster.size_m=[0.2, 0.1]", "task.raster.step_over_m=0.03125"]


@pytest.fixture(scope="module")
def report():
    spec = importlib.util.spec_from_file_location(
        "process_report", ModelsDir().parent / "benchmarks" / "process_report.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _Point(folder, scenario, depth_of):
    """A point's folder: its scenario and a log whose map is depth_of(x, y) [m] on the grid."""
    folder.mkdir()
    WriteScenario(folder / "scenario.yaml", scenario, "Paper")
    grid = RemovalGridFor(scenario)
    x, y = grid.Centres()
    depth = depth_of(*np.meshgrid(x, y))
    t = np.linspace(0.0, 10.0, 11)
    np.savez(folder / "log.npz", removal_depth_m=depth, **grid.Arrays(), t=t,
             process_power_W=np.ones(t.size), F_contact=np.full(t.size, 80.0),
             removal_outside_m3=np.array(0.0), removal_estimated=np.array(False))
    return grid


def test_the_ends_uneven_and_the_interior_even(report, tmp_path):
    # Depth 1 um over the patch's interior, 3 um within a disc radius of the
    # passes' ends: uneven as a whole, even away from the ends, the deepest
    # cell at an end. (The check can fail: see the next test.)
    s = LoadScenario(name="Paper", overrides=RASTER)
    r, x0 = s.tool.disc_diameter_m / 2, s.task.raster.origin_m[0]
    x1 = x0 + s.task.raster.size_m[0]
    _Point(tmp_path / "ends", s, lambda x, y: np.where(
        (x < x0 + r) | (x > x1 - r), 3e-6, 1e-6) + 1e-9 * (x - x0))
    m = report.MapMetrics(tmp_path / "ends")
    assert m["removal_uniformity"] > 0.3
    assert m["removal_uniformity_interior"] < 0.01
    assert m["removal_max_at_pass_end"] is True
    assert m["removal_max_x_mm"] == pytest.approx(1000 * (x1 - x0), abs=1000 * r)


def test_an_even_map_with_a_deep_middle_says_so(report, tmp_path):
    s = LoadScenario(name="Paper", overrides=RASTER)
    x0, y0 = s.task.raster.origin_m
    mid_x, mid_y = x0 + s.task.raster.size_m[0] / 2, y0 + s.task.raster.size_m[1] / 2
    _Point(tmp_path / "middle", s, lambda x, y: 1e-6 + 2e-6 * (
        (np.abs(x - mid_x) < 0.005) & (np.abs(y - mid_y) < 0.005)))
    m = report.MapMetrics(tmp_path / "middle")
    assert m["removal_max_at_pass_end"] is False
    assert m["removal_max_x_mm"] == pytest.approx(1000 * (mid_x - x0), abs=5.0)
    assert m["removal_max_y_mm"] == pytest.approx(1000 * (mid_y - y0), abs=5.0)
    assert m["removal_uniformity_interior"] > 0.0


def test_the_ends_are_credited_only_when_the_interior_is_clearly_more_even(report):
    assert "make the difference:" in report.EndsVerdict(0.24, 0.14)
    assert "do not make the difference" in report.EndsVerdict(0.203, 0.199)  # 2 % is noise
    assert "as uneven" in report.EndsVerdict(0.26, 0.26)
    assert "more uneven" in report.EndsVerdict(0.26, 0.33)
