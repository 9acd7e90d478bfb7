"""Start poses solved from the scenario (the path checked end to end: tests/model/test_reach.py)."""

import math

import numpy as np
import pytest

from grinding.config import LoadScenario, ScenarioError
from grinding.model.cell_model import MakeArmModel, WallFacePose
from grinding.model.kinematics import StartPose, StartPoseProblem
from grinding.model.reach import CheckPathReachable


def _Disc(scenario, q):
    plant, h = MakeArmModel(scenario)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    X_WT = plant.CalcRelativeTransform(context, plant.world_frame(), h.tool_frame)
    X_PT = WallFacePose(scenario.wall).inverse() @ X_WT
    return X_PT.translation(), X_PT.rotation().matrix()


@pytest.mark.parametrize("overrides", [
    [], ["wall.pitch_deg=10"], ["wall.yaw_deg=-8", "wall.pitch_deg=6"],
    ["robot.locked_joint_angle_deg=10", "task.start_distance_m=0.05"]])
def test_a_solved_start_pose_faces_the_wall_in_front_of_the_first_waypoint(overrides):
    s = LoadScenario(overrides=overrides)
    assert s.robot.initial_q_deg is None
    q = StartPose(s)
    p_P, R_PT = _Disc(s, q)
    x, y = s.task.waypoints_m[0]
    np.testing.assert_allclose(p_P, [x, y, s.task.start_distance_m], atol=1e-6)
    np.testing.assert_allclose(R_PT, np.diag([1.0, -1.0, -1.0]), atol=5e-4)  # Tz = -Pz
    assert math.degrees(q[2]) == pytest.approx(s.robot.locked_joint_angle_deg, abs=1e-6)
    assert StartPoseProblem(s) is None
    CheckPathReachable(s)


def test_a_given_start_pose_that_does_not_face_the_wall_is_refused():
    # The paper's pose on a wall pitched 10 degrees: the wrist would swing the
    # disc at t = 0.
    paper_q = list(np.degrees(StartPose(LoadScenario())))
    s = LoadScenario(overrides=["wall.pitch_deg=10",
                                "robot.initial_q_deg=[" + ", ".join(map(str, paper_q)) + "]"])
    problem = StartPoseProblem(s)
    assert problem is not None and "robot.initial_q_deg" in problem and "10.0 deg" in problem
    with pytest.raises(ScenarioError, match="robot.initial_q_deg"):
        CheckPathReachable(s)
    # With Eq. 14's fixed setpoints nothing swings: accepted.
    fixed = LoadScenario(overrides=["wall.pitch_deg=10", "gains.wrist_setpoint=initial",
                                    "robot.initial_q_deg=[" + ", ".join(map(str, paper_q)) + "]"])
    assert StartPoseProblem(fixed) is None


def test_the_locked_joint_of_a_given_pose_must_be_its_lock_angle():
    with pytest.raises(ScenarioError, match=r"robot.initial_q_deg\[2\]"):
        LoadScenario(overrides=["robot.initial_q_deg=[0, 0, 5, 90, 0, 0, 0]"])






def test_an_unreachable_first_waypoint_is_named():
    with pytest.raises(ScenarioError, match=r"'task.waypoints_m\[0\]'.*reach"):
        StartPose(LoadScenario(overrides=["wall.distance_m=1.5"]))






