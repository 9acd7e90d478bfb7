"""The grinding cell's multibody model: the LWR 4+, its tool and the wall.

One function adds each part to a ``MultibodyPlant`` from the scenario, so that
the simulated cell, the emulated KUKA driver's dynamic model and the
controller's model are built from the same numbers.

The tool chain (see ``models/README.md``)::

    flange E --weld--> ft_sensor body --weld "ft_sensor_weld" (at S)--> tool body
                                                    (spindle + abrasive disc, face T)

The F/T sensor measures the reaction at ``ft_sensor_weld``. The disc is the
only collision geometry of the robot side: contact in the cell is disc-wall.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddCompliantHydroelasticPropertiesForHalfSpace,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    Cylinder,
    GeometryInstance,
    HalfSpace,
    IllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    RenderLabel,
    Rgba,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    ModelInstanceIndex,
    SpatialInertia,
    WeldJoint,
)

from grinding.config import ResolveModelPath, Scenario, ScenarioError, ToolConfig, WallConfig

ARM_JOINTS = [f"lwr_joint_{i}" for i in range(1, 8)]
# The positioning joints A1, A2, A3 (our joints 1, 2, 4; 0-based), which place the
# wrist centre; E1 (joint 3) is locked and the spherical wrist (5-7) is under impedance.
POSITIONING_JOINTS = (0, 1, 3)
BASE_LINK = "lwr_base_link"
FLANGE = "lwr_flange"
FT_WELD = "ft_sensor_weld"
# The wrist centre (joint-6 axis point) lies this far behind the flange [m].
WRIST_TO_FLANGE_M = 0.078


@dataclass
class CellHandles:
    """What the builders need to find in a plant built by :func:`AddArmAndTool`."""

    arm: ModelInstanceIndex
    tool_instance: ModelInstanceIndex
    flange_frame: object
    sensor_frame: object  # S
    tool_frame: object  # T (disc face centre)
    wrist_frame: object  # the wrist centre (joint 6 axis), Eq. 1's point
    tool_body: object
    sensor_body: object
    ft_weld: object
    disc_geometry: object | None


def AddArm(plant: MultibodyPlant, scenario: Scenario) -> ModelInstanceIndex:
    """Adds the LWR 4+ from its URDF and welds its base to the world."""
    path = ResolveModelPath(scenario.robot.model_file)
    if not path.is_file():
        raise ScenarioError(f"scenario field 'robot.model_file': file not found: {path}")
    try:
        (arm,) = Parser(plant, "arm").AddModels(str(path))
    except Exception as e:  # Drake's parser errors are long; keep the first line.
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ScenarioError(
            f"scenario field 'robot.model_file': cannot load {path}: {first}"
        ) from None
    for name in ARM_JOINTS:
        if not plant.HasJointNamed(name, arm):
            raise ScenarioError(
                f"scenario field 'robot.model_file': {path} has no joint '{name}'"
            )
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASE_LINK, arm))
    return arm


def ToolSpatialInertia(tool: ToolConfig) -> SpatialInertia:
    """Spindle and disc as one body (what the F/T sensor carries), about S, in S."""
    axis = np.array([0.0, 0.0, 1.0])
    spindle_len = tool.tool_length_m - tool.disc_thickness_m
    spindle = SpatialInertia.SolidCylinderWithMass(
        tool.spindle_mass_kg, tool.spindle_radius_m, spindle_len, axis
    )
    spindle = spindle.Shift([0.0, 0.0, -tool.spindle_com_m])
    disc = SpatialInertia.SolidCylinderWithMass(
        tool.disc_mass_kg, tool.disc_diameter_m / 2, tool.disc_thickness_m, axis
    )
    disc = disc.Shift([0.0, 0.0, -(tool.tool_length_m - tool.disc_thickness_m / 2)])
    total = spindle
    total += disc
    return total


def ToolMass(tool: ToolConfig) -> float:
    """The mass the F/T sensor carries: spindle and disc [kg]."""
    return tool.spindle_mass_kg + tool.disc_mass_kg


def AddTool(
    plant: MultibodyPlant,
    scenario: Scenario,
    arm: ModelInstanceIndex,
    with_geometry: bool = True,
) -> CellHandles:
    """Adds F/T sensor, spindle and disc on the flange of ``arm``.

    Args:
        plant: The plant, not yet finalized.
        scenario: Tool masses, offsets and contact parameters.
        arm: The arm's model instance (from :func:`AddArm`).
        with_geometry: Register visual and collision geometry (off for the
            controllers' internal models).
    """
    tool = scenario.tool
    instance = plant.AddModelInstance("tool")
    flange = plant.GetFrameByName(FLANGE, arm)
    L_s = tool.ft_sensor_length_m

    sensor_body = plant.AddRigidBody(
        "ft_sensor",
        instance,
        SpatialInertia.SolidCylinderWithMass(
            tool.ft_sensor_mass_kg, 0.0375, L_s, [0.0, 0.0, 1.0]
        ).Shift([0.0, 0.0, -L_s / 2]),
    )
    plant.WeldFrames(flange, sensor_body.body_frame(), RigidTransform())
    sensor_frame = plant.AddFrame(
        FixedOffsetFrame("ft_sensor_frame", sensor_body.body_frame(),
                         RigidTransform([0.0, 0.0, L_s]))
    )
    tool_body = plant.AddRigidBody("tool", instance, ToolSpatialInertia(tool))
    ft_weld = plant.AddJoint(
        WeldJoint(FT_WELD, sensor_frame, tool_body.body_frame(), RigidTransform())
    )
    tool_frame = plant.AddFrame(
        FixedOffsetFrame("tool_frame", tool_body.body_frame(),
                         RigidTransform([0.0, 0.0, tool.tool_length_m]))
    )
    # The wrist centre: the joint-6 axis point, 0.078 m behind the flange.
    link7 = plant.GetBodyByName("lwr_link_7", arm)
    X_L7E = plant.GetFrameByName(FLANGE, arm).GetFixedPoseInBodyFrame()
    wrist_frame = plant.AddFrame(
        FixedOffsetFrame(
            "wrist_centre", link7.body_frame(),
            X_L7E @ RigidTransform([0.0, 0.0, -WRIST_TO_FLANGE_M]),
        )
    )

    disc_geometry = None
    if with_geometry:
        grey = np.array([0.3, 0.3, 0.32, 1.0])
        _RegisterSeeThroughVisual(
            plant, sensor_body, RigidTransform([0, 0, L_s / 2]), Cylinder(0.0375, L_s),
            "ft_sensor_visual", np.array([0.75, 0.75, 0.78, 1.0]),
        )
        spindle_len = tool.tool_length_m - tool.disc_thickness_m
        _RegisterSeeThroughVisual(
            plant, tool_body, RigidTransform([0, 0, spindle_len / 2]),
            Cylinder(tool.spindle_radius_m, spindle_len), "spindle_visual", grey,
        )
        X_BD = RigidTransform([0, 0, tool.tool_length_m - tool.disc_thickness_m / 2])
        disc_shape = Cylinder(tool.disc_diameter_m / 2, tool.disc_thickness_m)
        plant.RegisterVisualGeometry(
            tool_body, X_BD, disc_shape, "disc_visual", np.array([0.55, 0.35, 0.2, 1.0])
        )
        props = ProximityProperties()
        AddContactMaterial(
            dissipation=tool.disc_dissipation_s_per_m,
            point_stiffness=None,
            friction=CoulombFriction(tool.disc_friction, tool.disc_friction),
            properties=props,
        )
        props.AddProperty("material", "relaxation_time", tool.disc_relaxation_time_s)
        if tool.disc_hydroelastic == "rigid":
            AddRigidHydroelasticProperties(tool.disc_resolution_hint_m, props)
        else:
            AddCompliantHydroelasticProperties(
                tool.disc_resolution_hint_m, tool.disc_hydroelastic_modulus_Pa, props
            )
        disc_geometry = plant.RegisterCollisionGeometry(
            tool_body, X_BD, disc_shape, "disc_collision", props
        )

    return CellHandles(
        arm=arm, tool_instance=instance, flange_frame=flange,
        sensor_frame=sensor_frame, tool_frame=tool_frame, wrist_frame=wrist_frame,
        tool_body=tool_body, sensor_body=sensor_body, ft_weld=ft_weld,
        disc_geometry=disc_geometry,
    )


class _DeformableHalfSpaceNotice(logging.Filter):
    """Drops Drake's notice that deformable contact ignores rigid half-spaces.

    SceneGraph prints it when a context is made for a scene with a half-space
    collision geometry (the wall, see :func:`AddWall`); the cell has no
    deformable body, so it never applies. Every other message passes.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return "half spaces are not currently supported for deformable" not in record.getMessage()


logging.getLogger("drake").addFilter(_DeformableHalfSpaceNotice())


# The wall face's axes before tilt: Pz = -Wx (toward the robot), Py = Wz (up),
# Px = Py x Pz = -Wy.
R_WP_UNTILTED = RotationMatrix(np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))


def WallFacePose(wall: WallConfig) -> RigidTransform:
    """X_WP: the wall face frame P in the world (yaw about Wz, pitch about Px)."""
    R = (
        RotationMatrix.MakeZRotation(np.radians(wall.yaw_deg))
        @ R_WP_UNTILTED
        @ RotationMatrix.MakeXRotation(np.radians(wall.pitch_deg))
    )
    return RigidTransform(R, [wall.distance_m, wall.lateral_m, wall.height_m])


def DesiredToolOrientation(scenario: Scenario) -> np.ndarray:
    """R_WT with the disc flat on the wall the controller knows: Tz = -Pz, Ty = -Py (Tx = Px)."""
    return WallFacePose(scenario.wall).rotation().matrix() @ np.diag([1.0, -1.0, -1.0])


def RealWallPose(scenario: Scenario) -> RigidTransform:
    """X_WP of the wall as the simulated cell builds it: ``wall`` with ``wall_deviation``.

    The deviation's angles add to the wall's (yaw about Wz, then pitch about
    the face's Px), and the face moves ``normal_offset_m`` along its own
    normal. Without a deviation this is :func:`WallFacePose` of ``wall``,
    which is what the controller is told.
    """
    wall, dev = scenario.wall, scenario.wall_deviation
    R = (
        RotationMatrix.MakeZRotation(np.radians(wall.yaw_deg + dev.yaw_deg))
        @ R_WP_UNTILTED
        @ RotationMatrix.MakeXRotation(np.radians(wall.pitch_deg + dev.pitch_deg))
    )
    p = np.array([wall.distance_m, wall.lateral_m, wall.height_m])
    return RigidTransform(R, p + dev.normal_offset_m * R.matrix()[:, 2])


def WristToDiscFace(scenario: Scenario) -> float:
    """Distance from the wrist centre to the disc face along the tool axis [m]."""
    return WRIST_TO_FLANGE_M + scenario.tool.ft_sensor_length_m + scenario.tool.tool_length_m


def DiscWallDistance(p_disc_W: np.ndarray, tool_axis_W: np.ndarray, disc_radius: float,
                     p_WP: np.ndarray, n_W: np.ndarray) -> float:
    """D_wall from geometry: the disc's nearest rim point to the wall plane [m].

    The face centre's height above the wall, less R sin(tilt) when the disc is
    not parallel to the wall (its near rim touches first).
    """
    cos_tilt = min(1.0, abs(float(tool_axis_W @ n_W)))
    return float((p_disc_W - p_WP) @ n_W) - disc_radius * np.sqrt(1.0 - cos_tilt**2)


def AverageOffset(previous: float, measured: float, good_frames: int, n: int) -> float:
    """The wall offset's running average: the mean of the first n samples, then exponential.

    c <- c + (c_measured - c) / min(k + 1, n) with k the good samples so far:
    the first sets c, samples 2..n give their plain mean, later ones an
    exponential average over about n samples. The wall does not move, so its
    offset from where the controller believes it is can be averaged while
    the arm's kinematics carry the disc's motion: the camera's marker frames
    (grinding.perception.camera_distance) and the transition's distance
    estimate (grinding.control.force_sensing.WallOffsetStep) both do.
    """
    return previous + (measured - previous) / min(good_frames + 1, max(1, n))


def ContactCompliance(scenario) -> float:
    """The disc-wall contact's compliance [m/N] from the scenario's hydroelastic models.

    Drake's compliant box and cylinder carry a pressure field linear in the
    depth, p = E d / h, h the distance from the surface to the deepest inner
    point (half the box's smallest extent; the cylinder's smaller of radius and
    half length), so the flat disc of area A pressed d into a compliant side
    feels F = E A d / h. The sides' compliances h / (E A) add (a rigid side
    adds none). This is what one calibration press would tell a user who
    tunes an impedance's setpoint depth.
    """
    tool, wall = scenario.tool, scenario.wall
    r = tool.disc_diameter_m / 2
    area = math.pi * r * r
    compliance = 0.0
    if wall.hydroelastic == "compliant":
        compliance += min(wall.size_m) / 2 / (wall.hydroelastic_modulus_Pa * area)
    if tool.disc_hydroelastic == "compliant":
        compliance += min(r, tool.disc_thickness_m / 2) / (tool.disc_hydroelastic_modulus_Pa * area)
    return compliance


def ContactTiltStiffness(scenario) -> float:
    """The contact's stiffness against a tilt of the disc pressed flat on the wall [N.m/rad].

    The pressure field of :func:`ContactCompliance` (p = d / (c A), c the
    compliance, A the face's area) on a face tilted by theta about a
    diameter: depth d + theta y, a moment theta integral(y^2 dA) / (c A) =
    theta R^2 / (4 c). The face alone: the rim's side, pressed deep into a
    soft wall, holds a little more (tested against Drake's field).
    """
    r = scenario.tool.disc_diameter_m / 2
    compliance = ContactCompliance(scenario)
    return math.inf if compliance == 0.0 else r * r / (4.0 * compliance)


def AddWall(plant: MultibodyPlant, scenario: Scenario, with_marker: bool = True):
    """Adds the wall (welded to the world) and its ArUco marker; returns X_WP.

    The wall is seen as its box; it collides as the half-space behind its
    face. A compliant half-space's hydroelastic slab is half the box's
    thickness: Drake's compliant box has a pressure field linear in depth that
    peaks at its mid-plane (E depth / (thickness / 2)), which is the slab's
    field, so the contact is the box's (same force for the same depth,
    tested) while its surface is cheaper to compute (the disc's faces are
    clipped by one plane, not by the box's tetrahedra). The half-space has no
    edges, the box has: a scenario's waypoints keep the disc on the face
    (validated), so the path never reaches them. The wall is the real one,
    :func:`RealWallPose` (``wall`` turned and moved by ``wall_deviation``).
    """
    wall = scenario.wall
    X_WP = RealWallPose(scenario)
    w, h, thick = wall.size_m
    X_WB = X_WP @ RigidTransform([0.0, 0.0, -thick / 2])
    box = Box(w, h, thick)
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=wall.dissipation_s_per_m, point_stiffness=None,
        friction=CoulombFriction(wall.friction, wall.friction), properties=props,
    )
    props.AddProperty("material", "relaxation_time", wall.relaxation_time_s)
    if wall.hydroelastic == "rigid":
        AddRigidHydroelasticProperties(props)
    else:
        AddCompliantHydroelasticPropertiesForHalfSpace(
            thick / 2, wall.hydroelastic_modulus_Pa, props)
    world = plant.world_body()
    # HalfSpace's outward normal is its frame's +z: the face's Pz.
    plant.RegisterCollisionGeometry(world, X_WP, HalfSpace(), "wall_collision", props)
    plant.RegisterVisualGeometry(world, X_WB, box, "wall_visual",
                                 np.array([0.78, 0.76, 0.72, 1.0]))
    if with_marker:
        AddMarkerVisual(plant, scenario, X_WP)
    return X_WP


# The name of the marker's illustration geometry: Meshcat shows it at
# drake/illustration/aruco_marker_visual (a replay's scene holds that path).
MARKER_VISUAL_NAME = "aruco_marker_visual"


def AddMarkerVisual(plant: MultibodyPlant, scenario: Scenario, X_WP: RigidTransform):
    """Registers the textured ArUco marker as a thin box on the wall face.

    Two geometries of one plate: the camera's (perception) a Box with the
    texture as its diffuse map, which the render engine applies; Meshcat's
    (illustration, :data:`MARKER_VISUAL_NAME`) the same box as a textured
    mesh (grinding.model.aruco_marker.MarkerMesh), since Meshcat draws a
    Box in one colour only.
    """
    from grinding.model.aruco_marker import EnsureMarkerTexture, MarkerMesh

    marker = scenario.wall.marker
    texture = EnsureMarkerTexture(marker)
    outer = marker.side_m / (1.0 - 2.0 * marker.texture_margin_fraction)
    thickness = marker.thickness_m
    # The texture's image x runs along Px and its rows run down (-Py).
    X_PM = RigidTransform([marker.position_m[0], marker.position_m[1], thickness / 2])
    instance = GeometryInstance(X_WP @ X_PM, Box(outer, outer, thickness), "aruco_marker")
    white = Rgba(1, 1, 1, 1)
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", white)
    perception.AddProperty("phong", "diffuse_map", str(texture))
    perception.AddProperty("label", "id", RenderLabel(int(plant.world_body().index())))
    instance.set_perception_properties(perception)
    plant.RegisterVisualGeometry(plant.world_body(), instance)
    visual = GeometryInstance(X_WP @ X_PM, MarkerMesh(marker, outer), MARKER_VISUAL_NAME)
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", white)
    visual.set_illustration_properties(illustration)
    plant.RegisterVisualGeometry(plant.world_body(), visual)


# The opacity of the F/T sensor's and the spindle's illustration (Meshcat): the
# contact force arrow (ContactVisualizer) starts at the disc face and points
# back along the tool axis, inside them. The camera (perception) sees them opaque.
SEE_THROUGH_ALPHA = 0.35


def _RegisterSeeThroughVisual(plant: MultibodyPlant, body, X_BG: RigidTransform, shape,
                              name: str, rgba: np.ndarray) -> None:
    """A visual opaque to the camera and drawn ``SEE_THROUGH_ALPHA`` opaque in Meshcat."""
    instance = GeometryInstance(X_BG, shape, name)
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(*rgba))
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", Rgba(*rgba[:3], SEE_THROUGH_ALPHA))
    instance.set_perception_properties(perception)
    instance.set_illustration_properties(illustration)
    plant.RegisterVisualGeometry(body, instance)


def AddArmAndTool(plant: MultibodyPlant, scenario: Scenario, with_geometry: bool = True):
    """Adds the arm and its tool; returns :class:`CellHandles`."""
    arm = AddArm(plant, scenario)
    return AddTool(plant, scenario, arm, with_geometry=with_geometry)


def MakeArmModel(scenario: Scenario, with_tool: bool = True):
    """A finalized continuous plant of the arm (and tool) for model-based blocks.

    This is the dynamic model that the emulated KUKA controller and our own
    controller evaluate: no wall, no geometry.

    Returns:
        (plant, handles) where handles is a :class:`CellHandles` (its tool
        fields are None when ``with_tool`` is False).
    """
    plant = MultibodyPlant(0.0)
    arm = AddArm(plant, scenario)
    if with_tool:
        handles = AddTool(plant, scenario, arm, with_geometry=False)
    else:
        handles = CellHandles(
            arm=arm, tool_instance=None, flange_frame=plant.GetFrameByName(FLANGE, arm),
            sensor_frame=None, tool_frame=None, wrist_frame=None, tool_body=None,
            sensor_body=None, ft_weld=None, disc_geometry=None,
        )
    plant.Finalize()
    return plant, handles


def JointLimits(plant: MultibodyPlant, arm: ModelInstanceIndex) -> dict[str, np.ndarray]:
    """Position [rad], velocity [rad/s] and effort [N.m] limits of the 7 joints."""
    joints = [plant.GetJointByName(n, arm) for n in ARM_JOINTS]
    effort_by_joint = {
        plant.get_joint_actuator(i).joint().index(): plant.get_joint_actuator(i).effort_limit()
        for i in plant.GetJointActuatorIndices(arm)
    }
    return {
        "position_lower": np.array([j.position_lower_limits()[0] for j in joints]),
        "position_upper": np.array([j.position_upper_limits()[0] for j in joints]),
        "velocity": np.array([j.velocity_upper_limits()[0] for j in joints]),
        "effort": np.array([effort_by_joint[j.index()] for j in joints]),
    }
