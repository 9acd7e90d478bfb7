"""grinding.config.passes: a path ground back and forth."""

import pytest

from grinding.config import LoadScenario, ScenarioError


def test_repeat_grinds_the_path_back_and_forth():
    from grinding.config import RepeatPath
    from grinding.control.trajectory import MakePath

    s = LoadScenario()
    w = s.task.waypoints_m
    three = RepeatPath(s, 3)
    assert three.task.waypoints_m == w + w[::-1][1:] + w[1:]
    assert s.task.waypoints_m == w  # a copy
    assert RepeatPath(s, 1).task.waypoints_m == w
    # Each pass takes as long as the first one's grinding.
    one, two = MakePath(s), MakePath(RepeatPath(s, 2))
    grinding = one.duration - one.segment_start_times[1]
    assert two.duration - one.duration == pytest.approx(grinding, rel=1e-9)
    with pytest.raises(ScenarioError, match="--repeat must be >= 1"):
        RepeatPath(s, 0)
    with pytest.raises(ScenarioError, match="one waypoint"):
        RepeatPath(LoadScenario(overrides=["task.waypoints_m=[[0.0, 0.0]]"]), 2)


def test_repeat_takes_a_raster_as_the_waypoints_it_expands_into():
    # The main job passes every scenario through RepeatPath, rasters too.
    from grinding.config import PathWaypoints, RepeatPath

    s = LoadScenario(overrides=["task.waypoints_m=null", "task.raster.origin_m=[-0.1, -0.05]",
                                "task.raster.size_m=[0.1, 0.05]",
                                "task.raster.step_over_m=0.025"])
    assert RepeatPath(s, 1) is s
    corners = [list(p) for p in PathWaypoints(s.task)]
    two = RepeatPath(s, 2)
    assert two.task.raster is None and s.task.raster is not None
    assert two.task.waypoints_m == corners + corners[::-1][1:]


def test_one_pass_is_the_scenario_itself_and_fewer_are_refused():
    from grinding.config import RepeatPath

    s = LoadScenario(name="Short")
    assert RepeatPath(s, 1) is s
    with pytest.raises(ScenarioError, match="--repeat must be >= 1"):
        RepeatPath(s, 0)
    single = LoadScenario(name="Short", overrides=["task.waypoints_m=[[0.0, 0.0]]"])
    with pytest.raises(ScenarioError, match="'task.waypoints_m': one waypoint"):
        RepeatPath(single, 2)
