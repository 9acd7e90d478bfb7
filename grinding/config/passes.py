"""Long runs: a scenario's path ground several times, back and forth."""

from __future__ import annotations

import copy

from grinding.config.scenario import PathWaypoints, Scenario, ScenarioError
from grinding.config.validation import ValidateScenario


def RepeatPath(scenario: Scenario, passes: int) -> Scenario:
    """A copy of the scenario that grinds its path ``passes`` times, back and forth.

    Pass 1 follows the path (``task.waypoints_m``, or the waypoints a
    ``task.raster`` expands into, which the copy then lists), pass 2 the same points in reverse,
    pass 3 forward again, and so on: [w0 .. wn] becomes [w0 .. wn, wn-1 ..
    w0, w1 .. wn, ...]. The approach, the touch-down, the dwell and each
    segment's profile are the path's own (``grinding.control.trajectory``
    stops at every waypoint, so a turn is one more waypoint).

    Raises:
        ScenarioError: If ``passes`` < 1, or the path has a single waypoint.

    One pass returns ``scenario`` itself.
    """
    if passes < 1:
        raise ScenarioError(f"--repeat must be >= 1 pass, got {passes}")
    if passes == 1:
        return scenario
    points = [list(p) for p in PathWaypoints(scenario.task)]
    if len(points) < 2:
        raise ScenarioError("scenario field 'task.waypoints_m': one waypoint has no path to "
                            "grind back and forth")
    out = copy.deepcopy(scenario)
    waypoints = list(points)
    for k in range(1, passes):
        leg = points[::-1] if k % 2 else points
        waypoints += [list(p) for p in leg[1:]]
    out.task.waypoints_m = waypoints
    out.task.raster = None
    ValidateScenario(out)
    return out
