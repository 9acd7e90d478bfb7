"""Raster paths as scenario input: ``task.raster``, expanded, validated, checked like waypoints."""


import numpy as np
import pytest

from conftest import ElbowMarginBetweenEnds
from grinding.config import (
    LoadScenario,
    PathWaypoints,
    RasterConfig,
    RasterWaypoints,
    RemovalUpdatePeriod,
    ScenarioError,
    WriteScenario,
)
from grinding.control.trajectory import MakePath
from grinding.model.cell_model import WallFacePose, WristToDiscFace
from grinding.model.reach import CheckPathReachable

RASTER = ["task.waypoints_m=null"]


def test_a_raster_is_a_serpentine_of_passes_exactly_a_step_over_apart():
    corners = RasterWaypoints(RasterConfig(origin_m=[-0.1, -0.05], size_m=[0.2, 0.1],
                                           step_over_m=0.03125, direction="x"))
    # ceil(0.1 / 0.03125) + 1 = 5 passes, the last 25 mm beyond the far side.
    np.testing.assert_allclose(corners, [
        [-0.1, -0.05], [0.1, -0.05], [0.1, -0.01875], [-0.1, -0.01875], [-0.1, 0.0125],
        [0.1, 0.0125], [0.1, 0.04375], [-0.1, 0.04375], [-0.1, 0.075], [0.1, 0.075]],
        atol=1e-12)
    # A step-over that divides the width: the last pass on the far side.
    assert len(RasterWaypoints(RasterConfig([0.0, 0.0], [0.2, 0.1], 0.025, "x"))) == 2 * 5
    # Passes along y, stepping along x; a width of 0: one pass.
    np.testing.assert_allclose(RasterWaypoints(RasterConfig([0.0, 0.0], [0.05, 0.1], 0.05, "y")),
                               [[0.0, 0.0], [0.0, 0.1], [0.05, 0.1], [0.05, 0.0]])
    assert RasterWaypoints(RasterConfig([0.0, 0.0], [0.2, 0.0], 0.05, "x")) == [[0.0, 0.0],
                                                                             [0.2, 0.0]]


def test_a_scenario_takes_exactly_one_of_waypoints_and_raster():
    s = LoadScenario(overrides=[*RASTER, "task.raster.size_m=[0.1, 0.05]"])
    assert s.task.waypoints_m is None
    assert PathWaypoints(s.task) == RasterWaypoints(s.task.raster)
    with pytest.raises(ScenarioError, match="'task.raster'.*exactly one"):
        LoadScenario(overrides=["task.raster.size_m=[0.1, 0.05]"])  # Paper gives waypoints
    with pytest.raises(ScenarioError, match="'task.waypoints_m'.*exactly one"):
        LoadScenario(overrides=RASTER)
    # A scenario of its own that gives a raster needs no null.
    s = LoadScenario(text="task: {raster: {size_m: [0.1, 0.05]}}")
    assert s.task.waypoints_m is None and s.task.raster.size_m == [0.1, 0.05]


@pytest.mark.parametrize("override, field", [
    ("task.raster.direction=z", "task.raster.direction"),
    ("task.raster.size_m=[0.0, 0.1]", "task.raster.size_m.0."),
    ("task.raster.size_m=[0.1, -0.1]", "task.raster.size_m.1."),
    ("task.raster.step_over_m=0", "task.raster.step_over_m"),
    ("task.raster.origin_m=[0.3, 0.0]", "task.raster"),  # its far corner off the wall
    ("task.raster.spacing=1", "task.raster.spacing"),
    ("task.raster.origin_m=[0.0]", "task.raster.origin_m"),
])
def test_a_bad_raster_is_refused_naming_the_field(override, field):
    with pytest.raises(ScenarioError, match=f"'{field}"):
        LoadScenario(overrides=[*RASTER, override])


def test_a_raster_survives_the_run_folder(tmp_path):
    s = LoadScenario(overrides=[*RASTER, "task.raster.size_m=[0.1, 0.05]",
                                "task.raster.direction=y"])
    WriteScenario(tmp_path / "scenario.yaml", s, "mine")
    again = LoadScenario(tmp_path / "scenario.yaml")
    assert again.task.raster == s.task.raster and again.task.waypoints_m is None


def test_the_path_runs_through_the_raster_corners():
    s = LoadScenario(overrides=[*RASTER, "task.raster.origin_m=[-0.06, 0.0]",
                                "task.raster.size_m=[0.04, 0.03]"])
    path = MakePath(s)
    X_WP = WallFacePose(s.wall)
    L = WristToDiscFace(s)
    n_W = X_WP.rotation().matrix()[:, 2]
    ends = [path.eval(t)[0] for t in path.segment_start_times[2:]] + [path.eval(path.duration)[0]]
    for (x, y), p_W in zip(PathWaypoints(s.task)[1:], ends, strict=True):
        target = X_WP.multiply([x, y, -s.task.approach_overtravel_m]) + L * n_W
        np.testing.assert_allclose(p_W, target, atol=1e-9)


def test_a_raster_is_checked_along_its_passes_not_only_at_its_corners():
    # The stroke of the waypoints' test (a low, near wall folds the elbow most
    # in the middle of a vertical pass) as a raster of one pass along y.
    path = ["wall.distance_m=0.75", "wall.height_m=0.35", *RASTER,
            "task.raster.origin_m=[0.0, -0.2]", "task.raster.size_m=[0.0, 0.4]",
            "task.raster.direction=y", "task.start_distance_m=0.01"]
    margin = ElbowMarginBetweenEnds(path)
    CheckPathReachable(LoadScenario(overrides=path))
    s = LoadScenario(overrides=[*path, f"safety.joint_limit_margin_deg={margin}"])
    with pytest.raises(ScenarioError, match=r"'task.raster'.*between waypoints 0 and 1.*joint 4"):
        CheckPathReachable(s)


def test_an_unreachable_raster_start_is_named():
    with pytest.raises(ScenarioError, match=r"'task.raster.origin_m'.*reach"):
        CheckPathReachable(LoadScenario(overrides=[*RASTER, "task.raster.size_m=[0.1, 0.05]",
                                                   "wall.distance_m=1.5"]))


def test_the_removal_update_period_keeps_the_travel_within_half_a_cell():
    for speed, period in ((0.015, 0.032), (0.03, 0.016), (0.005, 0.05)):
        s = LoadScenario(overrides=[f"task.v_max_m_per_s={speed}"])
        assert RemovalUpdatePeriod(s) == pytest.approx(period)
        assert speed * RemovalUpdatePeriod(s) <= 0.5 * s.removal.cell_size_m + 1e-12
    with pytest.raises(ScenarioError, match="'removal.update_period_s'.*half a cell"):
        LoadScenario(overrides=["removal.update_period_s=0.05"])
    with pytest.raises(ScenarioError, match="'removal.update_period_s'.*multiple"):
        LoadScenario(overrides=["removal.update_period_s=0.003"])
    with pytest.raises(ScenarioError, match="'wall.specific_grinding_energy_J_per_mm3'"):
        LoadScenario(overrides=["wall.specific_grinding_energy_J_per_mm3=0"])
