"""Start poses solved from the scenario, and the path checked end to end before a run."""

import math

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Cylinder,
    HydroelasticContactRepresentation,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction

from conftest import ElbowMarginBetweenEnds
from grinding.config import LoadScenario, ScenarioError
from grinding.model.cell_model import ContactTiltStiffness, MakeArmModel, WallFacePose
from grinding.model.kinematics import StartPose, StartPoseProblem
from grinding.model.reach import CheckPathReachable, CheckWristHoldsTheForce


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


def test_a_path_that_crosses_the_margin_between_waypoints_is_refused():
    # A stroke up a low, near wall folds the elbow (joint 4) most in its
    # middle, not at its ends: checking the waypoints alone would pass it.
    # (The start pose 1 cm off the wall: the approach bends the elbow less.)
    path = ["wall.distance_m=0.75", "wall.height_m=0.35",
            "task.waypoints_m=[[0.0, -0.2], [0.0, 0.2]]", "task.start_distance_m=0.01"]
    margin = ElbowMarginBetweenEnds(path)
    CheckPathReachable(LoadScenario(overrides=path))  # with the default margin, it passes
    # A supervisor margin that the ends respect and the middle does not.
    s = LoadScenario(overrides=[*path, f"safety.joint_limit_margin_deg={margin}"])
    with pytest.raises(ScenarioError, match=r"'task.waypoints_m'.*between waypoints 0 and 1"
                                            r".*joint 4"):
        CheckPathReachable(s)


def test_a_force_the_joints_cannot_hold_is_refused_naming_the_force():
    with pytest.raises(ScenarioError, match="'task.force_N'.*joint"):
        CheckPathReachable(LoadScenario(overrides=["task.force_N=3000"]))


def test_an_unreachable_first_waypoint_is_named():
    with pytest.raises(ScenarioError, match=r"'task.waypoints_m\[0\]'.*reach"):
        StartPose(LoadScenario(overrides=["wall.distance_m=1.5"]))


def _ContactMomentPerTilt(scenario, tilt_rad: float, depth_m: float) -> float:
    """Drake's hydroelastic pressure's moment on the disc about its face centre, per radian of tilt.

    The scenario's wall (AddWall) and its disc (a free body with the tool's
    collision geometry), the face ``depth_m`` into the wall at its centre and
    turned by ``tilt_rad`` about the face's Px.
    """
    from pydrake.math import RollPitchYaw
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    from grinding.cell.process_force import SurfaceTriangles, TriangleElements
    from grinding.model.cell_model import AddWall

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.001,
                                                      contact_model="hydroelastic"), builder)
    X_WP = AddWall(plant, scenario, with_marker=False)
    disc = plant.AddRigidBody("disc", SpatialInertia.SolidCylinderWithMass(
        1.0, 0.0625, 0.01, [0, 0, 1]))
    t = scenario.tool
    props = ProximityProperties()
    AddContactMaterial(dissipation=0.0, point_stiffness=None,
                       friction=CoulombFriction(0.0, 0.0), properties=props)
    if t.disc_hydroelastic == "rigid":
        AddRigidHydroelasticProperties(0.004, props)
    else:
        AddCompliantHydroelasticProperties(0.004, t.disc_hydroelastic_modulus_Pa, props)
    # The face (Dz = +half thickness) toward the wall: the disc's z along -Pz.
    plant.RegisterCollisionGeometry(disc, RigidTransform([0, 0, -t.disc_thickness_m / 2]),
                                    Cylinder(t.disc_diameter_m / 2, t.disc_thickness_m),
                                    "disc", props)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    # Disc frame D: its face centre at the origin, z out of the face; R_PD
    # faces the wall (Dz = -Pz), then tilts about Px.
    R_PD = RotationMatrix(RollPitchYaw(math.pi + tilt_rad, 0.0, 0.0))
    X_PD = RigidTransform(R_PD, [0.0, 0.0, -depth_m])
    plant.SetFreeBodyPose(pc, disc, X_WP @ X_PD)
    surfaces = plant.get_geometry_query_input_port().Eval(pc).ComputeContactSurfaces(
        HydroelasticContactRepresentation.kPolygon)
    assert len(surfaces) == 1
    vertices, p = SurfaceTriangles(surfaces[0])
    area = TriangleElements(vertices, p)[0]
    # The pressure pushes the disc out of the wall (+Pz); its moment about the
    # face centre on Px comes from the integral of Py p over each triangle,
    # exact for a linear field: A / 12 (sum y_i p_i + sum y_i sum p_i).
    R_WP = X_WP.rotation().matrix()
    y = (vertices - (X_WP @ X_PD).translation()) @ R_WP[:, 1]
    moment = area / 12.0 * ((y * p).sum(axis=1) + y.sum(axis=1) * p.sum(axis=1))
    return abs(float(moment.sum())) / abs(tilt_rad)


@pytest.mark.parametrize("overrides", [
    ["wall.hydroelastic_modulus_Pa=1e5"], [],
    ["tool.disc_hydroelastic=compliant", "wall.hydroelastic=rigid"]])
def test_the_wall_tilt_stiffness_is_the_pressure_fields(overrides):
    """ContactTiltStiffness against Drake's hydroelastic pressure on a tilted disc.

    Shallow (0.3 mm, a 0.1 deg tilt), where the face alone carries the
    pressure; deeper into a compliant wall, the rim's side adds to it (the
    term is the face's).
    """
    s = LoadScenario(overrides=overrides)
    k_wall = ContactTiltStiffness(s)
    shallow = _ContactMomentPerTilt(s, math.radians(0.1), 0.0003)
    assert shallow == pytest.approx(k_wall, rel=0.03)
    if s.wall.hydroelastic == "compliant":
        assert _ContactMomentPerTilt(s, math.radians(0.1), 0.002) > shallow


@pytest.mark.parametrize("force, needed", [(80, 15), (120, 24)])
def test_a_force_the_wrist_cannot_hold_on_a_soft_wall_is_refused(force, needed):
    """On a wall of 1e5 Pa the paper's wrist (k_i = 10 N.m/rad) lets the disc roll over.

    The stiffness the refusal names is one measured to hold it
    (CheckWristHoldsTheForce's docstring: at 80 N the one below it was
    measured to let it roll); on the paper's wall k_i = 10 holds either force.
    """
    CheckWristHoldsTheForce(LoadScenario(overrides=[f"task.force_N={force}"]))
    soft = ["wall.hydroelastic_modulus_Pa=1e5", f"task.force_N={force}"]
    with pytest.raises(ScenarioError, match=rf"gains.k_i_Nm_per_rad.*at least {needed} N.m/rad"):
        CheckWristHoldsTheForce(LoadScenario(overrides=soft))
    with pytest.raises(ScenarioError, match="gains.k_i_Nm_per_rad"):
        CheckWristHoldsTheForce(LoadScenario(overrides=[
            *soft, f"gains.k_i_Nm_per_rad={needed - 1}"]))
    CheckWristHoldsTheForce(LoadScenario(overrides=[*soft, f"gains.k_i_Nm_per_rad={needed}"]))
