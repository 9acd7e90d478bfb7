"""grinding.evaluation.removal_map: the removal map's masks and log (its metrics and estimate:
tests/cell/test_removal.py, beside the map's closed forms)."""

import numpy as np
import pytest

from grinding.cell.removal import RemovalGrid, RemovalGridFor
from grinding.config import LoadScenario
from grinding.evaluation.removal_map import BandMask, IntendedRegion, PolygonMask, RemovalLog


def _Grid(x0=-0.05, y0=-0.05, columns=100, rows=100, cell=0.001) -> RemovalGrid:
    return RemovalGrid(np.eye(4), np.array([x0, y0]), cell, (rows, columns))


def test_a_polygon_mask_holds_the_cells_whose_centres_are_inside_in_either_turn():
    grid = _Grid()
    square = np.array([[-0.01, -0.02], [0.03, -0.02], [0.03, 0.02], [-0.01, 0.02]])
    mask = PolygonMask(grid, square)
    assert mask.sum() == 40 * 40  # 4 cm x 4 cm of 1 mm cells
    np.testing.assert_array_equal(PolygonMask(grid, square[::-1]), mask)  # clockwise too
    x, y = grid.Centres()
    rows, columns = np.nonzero(mask)
    assert x[columns].min() > -0.01 and x[columns].max() < 0.03
    assert y[rows].min() > -0.02 and y[rows].max() < 0.02
    triangle = PolygonMask(grid, np.array([[0.0, 0.0], [0.02, 0.0], [0.0, 0.02]]))
    assert triangle.sum() == pytest.approx(0.5 * 20 * 20, rel=0.1)


def test_a_band_is_a_disc_at_one_point_and_a_stadiums_middle_along_a_stroke():
    grid = _Grid()
    point = BandMask(grid, np.array([[0.0, 0.0], [0.0, 0.0]]), 0.01)  # no segment: the disc
    assert point.sum() == pytest.approx(np.pi * 10**2, rel=0.05)
    stroke = BandMask(grid, np.array([[-0.02, 0.0], [0.02, 0.0]]), 0.01)
    assert stroke.sum() == 40 * 20  # the rectangle swept, its ends not rounded
    assert not stroke[50, 25] and stroke[50, 35] and stroke[59, 50] and not stroke[60, 50]


def test_the_log_holds_the_map_on_the_scenarios_grid_with_its_intended_region():
    s = LoadScenario(name="Short")
    grid = RemovalGridFor(s)
    depth = np.full(grid.shape, 1e-6)
    log = RemovalLog(s, depth.ravel(), 2e-9, estimated=True)
    assert log["removal_depth_m"].shape == grid.shape
    np.testing.assert_array_equal(log["removal_region"], IntendedRegion(s, grid))
    assert log["removal_region"].any() and not log["removal_region"].all()
    assert float(log["removal_outside_m3"]) == 2e-9 and bool(log["removal_estimated"])
