"""The scenario: every number of a grinding run, as a typed dataclass tree.

A scenario file is YAML with one or more named scenarios at its root (the
default one is ``Paper``, the experiment of Mohy El Dine et al. 2018); YAML
anchors and merge keys derive variants from it. Loading is strict: a
misspelled key is an error naming the field, and every value is checked
(:func:`validate`) before anything is built.

Frames (monogram notation, as in Drake):
    W  world, at the robot base; Wz up.
    P  the wall's face ("plane"): origin at the face centre, Pz the outward
       normal (pointing from the wall toward the robot), Px horizontal, Py up
       (before tilt). Waypoints are (x, y) coordinates in P.
    E  the robot flange (end effector).
    S  the F/T sensor's measuring frame.
    T  the tool: origin at the centre of the disc's grinding face, Tz along the
       spindle axis, pointing out of the face (toward the wall in contact).
    C  the camera (Drake convention: Cz forward, Cx right, Cy down).
"""


import math
from dataclasses import dataclass, field

from pydrake.multibody.plant import MultibodyPlantConfig

from grinding.config import lwr4plus
from grinding.config.fields import Field, ScenarioError  # noqa: F401 (re-exported)
from grinding.config.paths import ModelsDir

DEFAULT_SCENARIO_FILE = ModelsDir() / "scenarios" / "grinding.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "Paper"


@dataclass
class RobotConfig:
    """The arm: model file, initial pose and the locked redundant joint."""

    model_file: str = Field("lwr4plus.urdf",
        doc="Robot model, relative to models/ (or absolute).")
    initial_q_deg: list[float] | None = Field(None, unit="deg", length=7,
        doc="Initial joint positions q(0) of joints 1..7; omitted (null), the start pose is "
            "solved: the disc task.start_distance_m in front of the first waypoint, facing "
            "the wall the controller knows, E1 at locked_joint_angle_deg "
            "(grinding.model.kinematics.StartPose). A given pose must have the disc facing "
            "that wall (robot.start_pose_tolerance_deg).")
    locked_joint: int = Field(3, ge=1, le=7,
        doc="The redundant joint E1 that the paper blocks (joint 3, 1-based).")
    locked_joint_angle_deg: float = Field(0.0, unit="deg",
        doc="The angle the locked joint E1 is held at.")
    start_pose_tolerance_deg: float = Field(1.0, unit="deg", ge=0,
        doc="How far a given initial_q_deg may turn the disc away from facing the wall (the "
            "wrist's setpoints would swing it that much at t = 0).")
    lock_mode: str = Field("stiff", choices=("stiff", "weld"),
        doc="\"stiff\": held by the emulated KUKA driver with a high joint stiffness, as the "
            "real arm holds it; \"weld\": locked in the plant (SAP only).")
    locked_joint_stiffness_Nm_per_rad: float = Field(2000.0, unit="N.m/rad", gt=0,
        doc="Joint stiffness commanded to the KUKA controller for the locked joint in "
            "\"stiff\" mode.")
    locked_joint_damping: float = Field(0.7, unit="-", ge=0,
        doc="KUKA's normalised damping of the locked joint in \"stiff\" mode.")
    joint_friction_Nms_per_rad: list[float] = Field(
        factory=lambda: [0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1], unit="N.m.s/rad", length=7, ge=0,
        doc="Viscous friction of the drives, joints 1..7 (the plant's joint damping; KUKA's "
            "controller does not cancel it).")


# driver.dynamics: what the KUKA controller's f_dynamics compensates.
DRIVER_DYNAMICS = ("gravity", "gravity_coriolis")


@dataclass
class DriverConfig:
    """The emulated KUKA joint-impedance controller (FRI joint impedance mode).

    tau = k_j (q_FRI - q) - D_j qdot + tau_FRI + f_dyn(q, qdot), with
    D_j = 2 zeta_j sqrt(k_j M_jj(q)) (KUKA's normalised damping zeta_j) and
    f_dyn what ``dynamics`` names, of the arm plus, if ``compensate_tool_load``,
    of the tool load data configured on the controller. The controller's mu
    (Eq. 3-5) supplies what f_dyn leaves out, so nothing is counted twice.
    """

    compensate_tool_load: bool = Field(True,
        doc="Whether the tool's mass is entered as load data on the KUKA controller, so its "
            "dynamics are compensated by the driver (True on a well set-up arm; False leaves "
            "them to the controller's mu, Eq. 3).")
    dynamics: str = Field("gravity", choices=DRIVER_DYNAMICS,
        doc="What the KRC's f_dynamics compensates: \"gravity\" (the default: the LWR's joint "
            "impedance controller as DLR designed it, tau = ... + g(q), Albu-Schaeffer, Ott, "
            "Hirzinger, IJRR 26(1) 2007; KUKA's FRI papers write the term f_dynamics(q, qdot, "
            "qddot) without saying more, Schreiber et al., ICRA 2010 workshop) or "
            "\"gravity_coriolis\" (gravity plus the Coriolis and centrifugal torques c(q, "
            "qdot)).")


@dataclass
class ToolConfig:
    """Flange -> F/T sensor -> spindle -> abrasive disc (estimates; see models/)."""

    ft_sensor_mass_kg: float = Field(0.52, unit="kg", gt=0,
        doc="Mass of the F/T sensor with its adapter plates.")
    ft_sensor_length_m: float = Field(0.045, unit="m", gt=0,
        doc="Distance from the flange to the F/T sensor's measuring frame S (its tool-side "
            "face) along Ez.")
    spindle_mass_kg: float = Field(2.4, unit="kg", gt=0,
        doc="Mass of the spindle motor and housing.")
    spindle_com_m: float = Field(0.075, unit="m", gt=0,
        doc="The spindle's centre of mass, its distance past S along Sz.")
    spindle_radius_m: float = Field(0.04, unit="m", gt=0,
        doc="Radius of the spindle's housing (its collision and visual cylinder).")
    tool_length_m: float = Field(0.17, unit="m", gt=0,
        doc="Distance from S to the disc's grinding face T along Sz.")
    disc_diameter_m: float = Field(0.125, unit="m", gt=0,
        doc="Diameter of the abrasive disc (125 mm).")
    disc_thickness_m: float = Field(0.010, unit="m", gt=0,
        doc="Thickness of the abrasive disc.")
    disc_mass_kg: float = Field(0.18, unit="kg", gt=0,
        doc="Mass of the abrasive disc.")
    disc_hydroelastic: str = Field("rigid", choices=("rigid", "compliant"),
        doc="The disc's hydroelastic contact: \"rigid\" (the default: the compliance of the "
            "backing pad and of the wall's smoothing layer is the wall's, see WallConfig) or "
            "\"compliant\" with a modulus; Hunt-Crossley dissipation (TAMSI/lagged/similar), "
            "relaxation time (SAP), mesh resolution hint. At 0.015 m the rigid face is a "
            "polygon within 0.2 % of the disc's area and the contact surface has about 80 "
            "faces (each one contact constraint of the solver; 0.01 m: about 120). Coarser is "
            "cheaper but not the same disc: at 0.03 m (98 % of the area, 40 faces) the "
            "contact costs half as much, and the 10 ms command-delay fault's force stays "
            "above 1.5 x F_final for 8 ms, not 4.")
    disc_hydroelastic_modulus_Pa: float = Field(2.0e6, unit="Pa", gt=0,
        doc="Hydroelastic modulus of a compliant disc.")
    disc_dissipation_s_per_m: float = Field(50.0, unit="s/m", ge=0,
        doc="Hunt-Crossley dissipation of the disc's contact (TAMSI, lagged, similar).")
    disc_relaxation_time_s: float = Field(0.002, unit="s", gt=0,
        doc="Relaxation time of the disc's contact (SAP).")
    disc_resolution_hint_m: float = Field(0.015, unit="m", gt=0,
        doc="Resolution hint of the disc's hydroelastic mesh (see disc_hydroelastic).")
    disc_friction: float = Field(0.05, unit="-", ge=0,
        doc="The plant's Coulomb friction between disc and wall (Drake combines it with "
            "wall.friction). The disc does not spin in the plant, so this resists the disc's "
            "own motion across the wall (at mu N): the abrasive's resistance to the feed "
            "(plowing, the pad's hysteresis), which the spin-driven drag of the process force "
            "leaves out. Small, not zero: at 0 the disc, free across the wall, walks in a "
            "circle under the admittance baseline (3 Hz, +-12 mm), as a loosely held grinder "
            "does; at 0.1 the feed's friction (8 N) is as large as the process's own net side "
            "force.")
    spindle_rpm: float = Field(11000.0, unit="rpm",
        doc="Spindle speed; the sign gives the sense of rotation about Tz.")
    tangential_force_coefficient: float = Field(0.2, unit="-", ge=0,
        doc="Grinding process force: on each element of the contact's pressure field, a drag "
            "of coefficient x its normal force against the disc's local sliding velocity "
            "(grinding.cell.process_force); the grinding force ratio F_t / F_n, 0.2-0.5 for "
            "abrasive grinding of mineral materials (Malkin & Guo, Grinding Technology, "
            "2008).")


@dataclass
class ForceTorqueSensorConfig:
    """The F/T sensor's sampling and noise."""

    rate_hz: float = Field(1000.0, unit="Hz", gt=0,
        doc="The F/T sensor's sampling rate.")
    force_noise_std_N: float = Field(2.0, unit="N", ge=0,
        doc="Standard deviation of white noise on each force axis (beside the spindle's "
            "vibration, vibration_force_N).")
    torque_noise_std_Nm: float = Field(0.05, unit="N.m", ge=0,
        doc="Standard deviation of white noise on each torque axis.")
    vibration_force_N: list[float] = Field(factory=lambda: [3.5, 1.2, 0.6], unit="N", ge=0,
        doc="The spindle's vibration in the signal: a force rotating in the disc's plane at "
            "1x, 2x, 3x the spindle's rotation (11000 rpm: 183 Hz), with its moment about S "
            "through the lever to the disc. Default from an unbalance of ISO 21940-11 balance "
            "grade G6.3 (e w = 6.3 mm/s) on a 0.5 kg rotor (disc and spindle shaft) at 1152 "
            "rad/s: m e w^2 = 3.6 N at 1x; misalignment and bearings add the harmonics. [] "
            "turns it off.")


@dataclass
class CameraSpec:
    """The tool-mounted camera that sees the ArUco marker."""

    rate_hz: float = Field(30.0, unit="Hz", gt=0,
        doc="The camera's frame rate.")
    width: int = Field(640, unit="px", ge=16,
        doc="Image width.")
    height: int = Field(480, unit="px", ge=16,
        doc="Image height.")
    fov_y_deg: float = Field(45.0, unit="deg", gt=0, lt=170,
        doc="Vertical field of view.")
    d_m: float = Field(0.12, unit="m", gt=0,
        doc="The paper's d: distance from the camera to the disc face along Tz (the camera "
            "sits behind the face, so D_wall = D_cam - d).")
    lateral_offset_m: list[float] = Field(factory=lambda: [0.0, -0.11], unit="m", length=2,
        doc="Lateral offset of the camera from the spindle axis, in T.")
    enabled: bool = Field(True,
        doc="Whether the station renders images at all (off for fast runs).")
    calibration_file: str = Field("",
        doc="OpenCV calibration file (cv2.FileStorage YAML/XML: camera_matrix, "
            "distortion_coefficients, image_width, image_height) of the camera the controller "
            "uses, relative to models/ or absolute; \"\" takes the simulated camera's own "
            "(grinding.perception.camera_calibration).")
    distortion_coefficients: list[float] = Field(
        factory=lambda: [-0.06, 0.02, 0.0, 0.0, 0.0], length=5,
        doc="The simulated camera's lens distortion [k1 k2 p1 p2 k3] (OpenCV's model; "
            "grinding.cell.camera_sim; the other imperfections are the fields below).")
    supersampling: int = Field(1, ge=1, le=4,
        doc="Render supersampling: N x N render pixels averaged into one (the sensor's pixel "
            "area).")
    blur_sigma_px: float = Field(0.6, unit="px", ge=0,
        doc="Optical blur: the Gaussian's sigma.")
    image_noise_std: float = Field(3.0, unit="grey level", ge=0,
        doc="Sensor noise: the std of 8-bit grey levels (seeded).")
    noise_seed: int = Field(11, ge=0, lt=2**32,
        doc="Seed of the sensor noise.")
    lighting: str = Field("workshop", choices=("workshop", "headlight"),
        doc="\"workshop\": an off-axis work lamp and a dim ring light; \"headlight\": Drake's "
            "default, uniform.")
    max_measurement_age_s: float = Field(0.15, unit="s", gt=0,
        doc="A distance older than this (no good frame since) counts as lost: before contact "
            "it stops the approach, unless D_wall is already below lost_marker_near_wall_m, "
            "where the distance goes on from the arm's motion and the F/T contact force "
            "latches the contact.")
    lost_marker_near_wall_m: float = Field(0.005, unit="m", ge=0,
        doc="Below this D_wall, a lost marker no longer stops the approach (see "
            "max_measurement_age_s).")
    corner_refinement: str = Field("edges", choices=("edges", "subpix", "none"),
        doc="How the marker's corners are refined (grinding.perception.camera_distance): "
            "\"edges\" (lines fitted to sub-pixel edge points), \"subpix\" (OpenCV's "
            "cornerSubPix) or \"none\".")
    frames_averaged: int = Field(4, ge=1,
        doc="The wall's offset is averaged over about this many good frames (the wall does "
            "not move; 1: each frame replaces the last).")


@dataclass
class MarkerConfig:
    """The ArUco marker textured on the wall."""

    dictionary: str = Field("DICT_4X4_50",
        doc="The ArUco dictionary (OpenCV's name).")
    id: int = Field(7, ge=0,
        doc="The marker's id in the dictionary.")
    side_m: float = Field(0.05, unit="m", gt=0,
        doc="Side length of the black square (the texture adds a white margin).")
    position_m: list[float] = Field(factory=lambda: [-0.06, 0.11], unit="m", length=2,
        doc="Centre of the marker on the wall face, (x, y) in P.")
    texture_file: str = Field("textures/aruco_4x4_50_id7.png",
        doc="Texture file relative to models/ (or absolute); white margin included.")
    texture_margin_fraction: float = Field(0.125, unit="-", ge=0, lt=0.5,
        doc="Fraction of the texture's width that the white margin takes on each side.")
    thickness_m: float = Field(0.001, unit="m", gt=0,
        doc="Thickness of the marker's plate: its face stands this far proud of the wall "
            "face.")


@dataclass
class WallConfig:
    """The wall: a box whose face pose the scenario sets."""

    distance_m: float = Field(0.90, unit="m", gt=0,
        doc="Distance from the robot base axis to the face centre along Wx.")
    lateral_m: float = Field(0.0, unit="m",
        doc="Lateral position (Wy) of the face centre.")
    height_m: float = Field(0.55, unit="m",
        doc="Height (Wz) of the face centre.")
    yaw_deg: float = Field(0.0, unit="deg", gt=-45, lt=45,
        doc="Tilt of the face: yaw about Wz (then pitch_deg about the face's Px).")
    pitch_deg: float = Field(0.0, unit="deg", gt=-45, lt=45,
        doc="Pitch of the face about its Px, after the yaw.")
    size_m: list[float] = Field(factory=lambda: [1.0, 1.0, 0.1], unit="m", length=3, gt=0,
        doc="Box size: width (Px), height (Py), thickness (-Pz).")
    hydroelastic: str = Field("compliant", choices=("rigid", "compliant"),
        doc="\"rigid\" or \"compliant\" hydroelastic; modulus if compliant. The wall collides "
            "as the half-space behind its face with a compliant slab of half the thickness: a "
            "pressure field linear in the depth (E depth / (half the thickness)), as Drake's "
            "compliant box has, so a flat disc on it feels a smooth pressure distribution "
            "(grinding.model.cell_model.AddWall). The default stands for the series "
            "compliance of the disc's backing pad and the smoothing layer on the concrete: "
            "with the 0.1 m thickness, 1 MPa gives about 0.25 MN/m over the 125 mm disc's "
            "face (80 N compress it by about 0.3 mm).")
    hydroelastic_modulus_Pa: float = Field(1.0e6, unit="Pa", gt=0,
        doc="Hydroelastic modulus of a compliant wall.")
    dissipation_s_per_m: float = Field(50.0, unit="s/m", ge=0,
        doc="Hunt-Crossley dissipation of the wall's contact (TAMSI, lagged, similar).")
    relaxation_time_s: float = Field(0.002, unit="s", gt=0,
        doc="Relaxation time of the wall's contact (SAP).")
    friction: float = Field(0.1, unit="-", ge=0,
        doc="Coulomb friction of the wall (Drake combines it with tool.disc_friction).")
    specific_grinding_energy_J_per_mm3: float = Field(10.0, unit="J/mm^3", gt=0,
        doc="The material's specific grinding energy e_c: the grinding work per volume "
            "removed (grinding.cell.removal: dh/dt = c p v / e_c, Preston's law with k_p = c "
            "/ e_c). Default 10 J/mm^3 for concrete with an abrasive disc: the specific "
            "energy of abrasive grinding falls from the tens of J/mm^3 of ductile, fine-chip "
            "removal (steels: 20-60 J/mm^3, Malkin & Guo, Grinding Technology, 2nd ed., 2008, "
            "ch. 6) toward a few J/mm^3 where brittle fracture removes the material, as in "
            "stone and concrete (diamond grinding of granite: Xu, Huang et al., Key Eng. "
            "Mater. 238-239, 2003, and \"An experimental study of specific energy in grinding "
            "granite\", Mater. Sci. Forum 471-472, 2004); 10 J/mm^3 sits in that range for a "
            "fine abrasive on the cement paste and aggregate. The map's depths scale as 1 / "
            "e_c: one measured pass of a real wall calibrates it.")
    marker: MarkerConfig = field(default_factory=MarkerConfig)


@dataclass
class WallDeviationConfig:
    """How the real wall in the cell differs from ``wall``, which is what the controller is told.

    ``wall`` is the wall as a CAD model or a survey gives it: the
    controller's force direction, wrist setpoints and geometric D_wall use
    it. The simulated cell builds the wall turned by these angles (added to
    ``wall``'s) and moved along its own normal.
    """

    yaw_deg: float = Field(0.0, unit="deg",
        doc="The real wall's extra yaw about Wz.")
    pitch_deg: float = Field(0.0, unit="deg",
        doc="The real wall's extra pitch about the face's Px.")
    normal_offset_m: float = Field(0.0, unit="m",
        doc="The face moved along its normal, + toward the robot.")


@dataclass
class RasterConfig:
    """A raster path: parallel passes over a rectangle of the wall face, back and forth.

    The disc centre starts at ``origin_m`` (where it touches down) and runs
    the first pass along ``direction`` over ``size_m``'s extent in it; the
    passes are exactly ``step_over_m`` apart across, joined by straight
    step-over moves at alternate ends (a serpentine), as many as cover
    ``size_m``'s extent across: ceil(extent / step_over_m) + 1 passes (one
    if the extent is 0), so the last pass lies at or up to one step-over
    beyond the far side. :func:`RasterWaypoints` lists the corners.
    """

    origin_m: list[float] = Field(factory=lambda: [-0.1, -0.05], unit="m", length=2,
        doc="The first pass's start, (x, y) in P: the rectangle's corner nearest the origin "
            "of its axes (the passes run toward +x and step toward +y for direction \"x\").")
    size_m: list[float] = Field(factory=lambda: [0.2, 0.1], unit="m", length=2, ge=0,
        doc="The rectangle the disc centre covers, (x, y) extents in P: along the passes > 0, "
            "across >= 0.")
    step_over_m: float = Field(0.03125, unit="m", gt=0,
        doc="The distance between neighbouring passes (the disc's diameter times the "
            "overlap's complement: 0.25-0.5 diameters overlap well).")
    direction: str = Field("x", choices=("x", "y"),
        doc="\"x\": the passes run along Px and step along Py; \"y\": the other way round.")


@dataclass
class TaskConfig:
    """The grinding task: force target and the path on the wall."""

    force_N: float = Field(80.0, unit="N", gt=0,
        doc="The paper's F^d_final, the force to grind at (Eq. 13).")
    ramp_time_s: float = Field(1.0, unit="s", gt=0,
        doc="The paper's ramp period w (Eq. 13).")
    initial_force_N: float = Field(0.0, unit="N", ge=0,
        doc="The paper's F_0 (Eq. 13), at most force_N.")
    waypoints_m: list[list[float]] | None = Field(
        factory=lambda: [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.04], [-0.06, 0.04]], unit="m",
        doc="Grinding path: waypoints (x, y) on the wall face, in P; the first is where the "
            "disc touches down. Exactly one of waypoints_m and raster: a scenario that gives "
            "raster sets waypoints_m to null (or omits it, if it does not derive from a "
            "scenario that gives it). PathWaypoints gives the path either way.")
    raster: RasterConfig | None = Field(None,
        doc="A raster (back-and-forth passes) over a rectangle instead of waypoints.")
    v_max_m_per_s: float = Field(0.015, unit="m/s", gt=0,
        doc="The path's maximum speed (a trapezoidal profile with continuous acceleration, "
            "Khalil & Dombre 2004).")
    a_max_m_per_s2: float = Field(0.1, unit="m/s^2", gt=0,
        doc="The path's maximum acceleration.")
    j_max_m_per_s3: float = Field(1.0, unit="m/s^3", gt=0,
        doc="The path's maximum jerk.")
    approach_speed_m_per_s: float = Field(0.015, unit="m/s", gt=0,
        doc="Speed of the approach from the initial pose to the first waypoint.")
    approach_overtravel_m: float = Field(0.005, unit="m", ge=0,
        doc="How far behind the wall face the approach's end point lies (the transition, not "
            "the path, decides where the arm stops).")
    start_distance_m: float = Field(0.08, unit="m",
        doc="Where a solved start pose puts the disc: this far in front of the first "
            "waypoint, along the wall's normal.")
    dwell_s: float = Field(1.5, unit="s", ge=0,
        doc="Pause between touch-down and the start of the grinding path.")


def RasterWaypoints(raster: RasterConfig) -> list[list[float]]:
    """The raster's corners, in path order: each pass's start and end, (x, y) in P [m].

    See :class:`RasterConfig`; the step-over moves are the segments between
    one pass's end and the next one's start.
    """
    along, across = (0, 1) if raster.direction == "x" else (1, 0)
    length, width = float(raster.size_m[along]), float(raster.size_m[across])
    s = float(raster.step_over_m)
    passes = 1 if width <= 0.0 else int(math.ceil(width / s - 1e-9)) + 1
    points = []
    for k in range(passes):
        ends = (0.0, length) if k % 2 == 0 else (length, 0.0)
        for a in ends:
            p = [0.0, 0.0]
            p[along], p[across] = raster.origin_m[along] + a, raster.origin_m[across] + k * s
            points.append(p)
    return points


def PathWaypoints(task: TaskConfig) -> list[list[float]]:
    """The grinding path's waypoints, (x, y) in P [m]: ``task.waypoints_m``, or the raster's.

    The one way to read the path: a scenario has exactly one of the two
    (validated).
    """
    if task.raster is not None:
        return RasterWaypoints(task.raster)
    return [list(map(float, p)) for p in task.waypoints_m or []]


@dataclass
class TransitionConfig:
    """The smooth position-to-force transition (Eq. 9-12)."""

    S_f_final: float = Field(0.01, unit="-", gt=0, lt=1,
        doc="S_f at the start of the transition range, 0 < S_f_final < 1.")
    D_final_m: float = Field(0.0005, unit="m", ge=0,
        doc="The end of the transition range in D_wall (Eq. 9-12): S_f = S_f_final at "
            "D_initial_m and 1 at D_final_m (the disc counts as touching: about the camera's "
            "precision), 0 <= D_final_m < D_initial_m.")
    D_initial_m: float = Field(0.05, unit="m",
        doc="S_f = S_f_final at this D_wall (the start of the transition range), above D_final_m.")
    contact_force_N: float | None = Field(None, unit="N", gt=0,
        doc="The filtered F/T normal force that means contact: it starts the force loop's "
            "feedback and, with contact_latch, latches t_impact if the distance has not "
            "(contact felt before the distance says so). Omitted (null), it follows the "
            "sensor: ContactThreshold (10 x the filtered noise plus twice the filtered "
            "vibration, 1.5 N for the paper's sensor).")
    contact_latch: bool = Field(True,
        doc="Whether the felt contact latches t_impact too (ours); false: only S_f reaching 1 "
            "does, as Eq. 13 is printed.")
    distance_filter_time_s: float = Field(0.1, unit="s", ge=0,
        doc="Ours: D_wall fused with the disc's own motion before Eq. 9 sees it "
            "(grinding.control.force_sensing.WallDistanceEstimate): the wall does not move, "
            "so the measured distance's noise is averaged with this time constant while the "
            "kinematics carry the motion (no lag). 0: Eq. 9 on the measured D_wall, as "
            "printed (its noise then latches t_impact early).")
    approach_schedule: bool = Field(True,
        doc="Ours: the approach's speed scheduled by the (filtered) D_wall "
            "(grinding.control.transition.ApproachSpeed): the path decelerates at "
            "approach_deceleration_m_per_s2 so that it reaches the creep speed at "
            "creep_distance_m from the wall and holds it to the felt contact; before the "
            "contact the force channel's damping acts against the disc's speed relative to "
            "the path's, and from S_f reaching 1 F_d holds the touch force D_f x "
            "contact_speed_m_per_s (TouchForce), which that damping balances at the creep "
            "speed. Needs gains.force_ramp_start \"contact\", gains.approach_damping and a "
            "force damping. false: the approach at the path's speed, as printed.")
    contact_speed_m_per_s: float = Field(0.002, unit="m/s", gt=0,
        doc="The creep speed: the disc's speed along the normal when it touches (the touch "
            "force over gains.force_damping_Ns_per_m).")
    approach_deceleration_m_per_s2: float = Field(0.5, unit="m/s^2", gt=0,
        doc="The approach schedule's deceleration toward the creep speed.")
    creep_distance_m: float = Field(0.001, unit="m",
        doc="Where the creep begins, at least D_final_m: D_final_m (where S_f reaches 1 and "
            "F_d holds the touch force) plus the filtered distance's uncertainty (4 sigma: "
            "0.4 mm with 1 mm of noise and a 0.1 s filter), plus R sin(theta) for a wall that "
            "may be turned theta from the one the controller is told (its disc's rim touches "
            "that much early: 3.3 mm at 3 deg on the 125 mm disc).")


@dataclass
class GainsConfig:
    """Controller gains (the paper's Table 1) and the added force damping."""

    K_PF: float = Field(1.2, unit="-", ge=0,
        doc="Proportional gain of the force loop (Table 1).")
    K_Pr: float = Field(1000.0, unit="1/s^2", gt=0,
        doc="Proportional gain of the position loop, Eq. 8 (Table 1).")
    K_Dr: float = Field(60.0, unit="1/s", gt=0,
        doc="Derivative gain of the position loop, Eq. 8 (Table 1).")
    position_point: str = Field("disc", choices=("disc", "wrist"),
        doc="The point Eq. 8 regulates (P_res, V_res, \"the end-effector from direct "
            "kinematics\"): \"disc\" (the disc face centre, shifted by the nominal lever L n "
            "to the wrist centre where h_c acts, Eq. 1: our reading) or \"wrist\" (the wrist "
            "centre itself; the disc then strays from the path by the lever times the tilt "
            "whenever the compliant wrist tilts it).")
    k_i_Nm_per_rad: float = Field(10.0, unit="N.m/rad", gt=0,
        doc="Wrist joint impedance (Eq. 14): the stiffness of joints 5-7.")
    d_i: float = Field(1.0, unit="-", ge=0,
        doc="KUKA's normalised damping of the wrist joints 5-7 (Eq. 14).")
    force_damping_Ns_per_m: float = Field(3000.0, unit="N.s/m", ge=0,
        doc="Damping along the force-controlled direction, h_f = S_f (F_cmd - D_f v_n); 0 "
            "gives the paper's law as printed (see ForceLoop).")
    approach_damping: bool = Field(True,
        doc="Whether D_f acts before the first felt contact too: through S_f it then brakes "
            "the approach in the transition range (velocity-proportional impact control, a "
            "mechanism of its own); false: D_f from the felt contact on (as the hard switch "
            "gets it).")
    filter_samples: int = Field(200, unit="samples", ge=1,
        doc="Moving-average filter of the measured normal force [samples].")
    force_feedback: str = Field("matched", choices=("matched", "eq7"),
        doc="Eq. 7's feedback error: \"matched\" compares the filtered force with the "
            "reference through the same filter, from the first felt contact on; \"eq7\" "
            "compares it with F_d itself, as printed (see ForceCommand).")
    force_ramp_start: str = Field("contact", choices=("contact", "latch"),
        doc="When Eq. 13's ramp starts: \"latch\" at t_impact, as printed (S_f reaching 1, or "
            "the felt contact with transition.contact_latch), or \"contact\" (ours) at the "
            "felt contact: F_d holds F_0 (TouchForce) from t_impact until the disc is felt on "
            "the wall, so no force ramps in free space.")
    wrist_moment_compensation: bool = Field(False,
        doc="The wrist motors cancel the moment of the measured lateral force about the wrist "
            "centre (the paper's \"active orientation control\" outlook; see "
            "grinding.control.wrist_impedance); false (the default): Eq. 14 alone. Off by "
            "default because it rings: it acts on the moving average's lateral force 0.1 s "
            "late, a 3.5-4 Hz limit cycle on a wall pitched +8 deg "
            "(benchmarks/robustness_compensation.md), and on a faster estimate it feeds on "
            "the tool's own inertia, which the F/T sensor feels "
            "(gains.wrist_moment_filter_samples).")
    wrist_moment_compensation_fraction: float = Field(1.0, unit="-", gt=0, le=1,
        doc="The share of that moment the wrist motors cancel, in (0, 1] (1: all of it).")
    wrist_moment_filter_samples: int = Field(0, unit="samples", ge=0,
        doc="The moving average of the lateral force the compensation acts on [samples at "
            "ft_sensor.rate_hz]; 0: the force loop's (gains.filter_samples).")
    wrist_setpoint: str = Field("flat_on_wall", choices=("flat_on_wall", "initial"),
        doc="Eq. 14's setpoints q_FRI of the wrist joints 5-7: \"flat_on_wall\" (ours: the "
            "wrist angles that put the disc flat on the wall at the measured positioning "
            "joints, every tick) or \"initial\" (the paper's fixed q_FRI: the wrist angles of "
            "the start pose, where the disc faces the wall).")
    wrist_setpoint_lead: bool = Field(True,
        doc="Ours, with \"flat_on_wall\": the setpoints lead by the KUKA damping's lag. The "
            "KRC's damping acts on the measured joint speed, so a wrist whose setpoint moves "
            "(the positioning joints carry it) lags it by D_j / k_j times the setpoint's "
            "speed (about 0.35 s here: at a 100 mm/s approach the disc trails flat by 2 deg, "
            "its rim 2 mm nearer the wall than its centre); the setpoint sent is the one that "
            "lag ahead (grinding.control.wrist_impedance.LeadTimes). false: the setpoint at "
            "the measured pose.")


@dataclass
class ControlConfig:
    """Controller rates and noise of the geometric distance."""

    rate_hz: float = Field(500.0, unit="Hz", gt=0,
        doc="The controller's rate.")
    distance_noise_std_m: float = Field(0.0002, unit="m", ge=0,
        doc="Noise on the geometric D_wall (std), standing in for the camera.")


@dataclass
class BaselinesConfig:
    """Gains of the baseline controllers (``grinding-sim --controller``, ``grinding-bench``).

    Each baseline shares the cell, the path, F_final and the ramp w, the F/T
    filter and the contact threshold (``transition.contact_force_N``) with the
    paper's controller; ``hard-switch`` also shares all its gains and has none
    here. The tuning rules behind the defaults are in ``grinding.control.baselines``
    and benchmarks/README.md.
    """

    impedance_stiffness_N_per_m: float = Field(12000.0, unit="N/m", gt=0,
        doc="impedance: the constant Cartesian stiffness K of the wrist centre. "
            "Default K = K_Pr x Lambda, D = K_Dr x Lambda with Lambda = 12 kg (the task-space "
            "inertia at the initial pose, mean eigenvalue): the free-space tracking of Eq. 8 "
            "with Table 1's gains. The virtual setpoint goes task.force_N / K behind the wall "
            "face.")
    impedance_damping_Ns_per_m: float = Field(720.0, unit="N.s/m", ge=0,
        doc="impedance: the wrist centre's Cartesian damping D.")
    admittance_mass_kg: float = Field(50.0, unit="kg", gt=0,
        doc="admittance: the virtual mass M along the wall normal (M x'' + D x' = "
            "F_filtered - F_d). Default D (admittance_damping_Ns_per_m): force-loop time "
            "constant D / k = 0.1 s (k = 57 kN/m, the stiff arm in "
            "series with the wall), the lowest of a factor-2 scan that settles without losing "
            "contact (half of it limit-cycles through the 0.1 s lag of the force filter); M / "
            "D = 10 ms.")
    admittance_damping_Ns_per_m: float = Field(5500.0, unit="N.s/m", ge=0,
        doc="admittance: the virtual damping D along the wall normal.")
    position_stiffness_Nm_per_rad: float = Field(3000.0, unit="N.m/rad", gt=0,
        doc="admittance: the positioning joints' stiffness while they track the joint setpoints.")
    position_damping: float = Field(0.7, unit="-", ge=0,
        doc="admittance: the positioning joints' KUKA normalised damping.")
    ik_damping_m: float = Field(0.001, unit="m", ge=0,
        doc="admittance: the damped least-squares IK's damping.")


@dataclass
class HardwareConfig:
    """The hardware interface: LCM, and the bridge to the KUKA FRI 1.x.

    ``interface: lcm`` runs the controller on the LCM station
    (``grinding.diagrams.lcm_station``), which a ``grinding-fri-bridge`` connects to
    the KUKA controller (KRC); the bridge's impedance is the one the
    controller commands (``grinding.control.wrist_impedance``).
    """

    interface: str = Field("simulation", choices=("simulation", "lcm"),
        doc="\"simulation\" (the simulated cell) or \"lcm\" (a real arm, through LCM).")
    lcm_url: str = Field("memq://null",
        doc="LCM URL shared by the controller and the bridge; memq://null keeps every message "
            "in the process (tests, loopback). Between processes on one machine: "
            "udpm://239.255.76.67:7667?ttl=0 (TTL 0: the multicast never leaves the machine). "
            "A TTL above 0, or another provider, puts the arm's commands on the network: "
            "refused unless allow_network_lcm.")
    allow_network_lcm: bool = Field(False,
        doc="true: allow an LCM URL that reaches beyond this machine (a controller on another "
            "computer than the bridge, on a network of its own).")
    command_channel: str = Field("LWR_COMMAND",
        doc="LCM channel of the joint commands (lcmt_iiwa_command).")
    status_channel: str = Field("LWR_STATUS",
        doc="LCM channel of the arm's status (lcmt_iiwa_status).")
    ft_channel: str = Field("LWR_FT",
        doc="LCM channel of the F/T wrench (lcmt_force_torque).")
    camera_channel: str = Field("LWR_CAMERA",
        doc="LCM channel of the camera images (lcmt_image).")
    fri_port: int = Field(49938, ge=1, le=65535,
        doc="The UDP port the bridge listens on for the KRC's measurement packets (KUKA's "
            "default 49938).")
    bridge_host: str = Field("127.0.0.1",
        doc="The IPv4 address the bridge listens on: the interface facing the KRC (127.0.0.1, "
            "the default, exposes nothing; 0.0.0.0 is every interface).")
    krc_address: str = Field("127.0.0.1",
        doc="The KRC's IPv4 address: the bridge accepts measurement packets from it alone "
            "(and, once it has seen one, from its port alone); every other packet is dropped, "
            "counted by source and never answered.")
    fri_cycle_s: float = Field(
        0.002, unit="s", ge=lwr4plus.FRI_CYCLE_RANGE_S[0], le=lwr4plus.FRI_CYCLE_RANGE_S[1],
        doc="The FRI cycle (1-100 ms; the paper 2 ms).")
    ft_source: str = Field("krl", choices=("krl", "lcm"),
        doc="Where the bridge takes the F/T wrench from: \"krl\" (the KRC forwards it in the "
            "packet's KRL reals 1-6: fx fy fz tx ty tz) or \"lcm\" (an F/T driver publishes "
            "ft_channel itself; the bridge only checks it).")
    command_wait_fraction: float = Field(0.2, unit="-", ge=0, lt=1,
        doc="The bridge's deadline, as a fraction of the FRI cycle after a measurement "
            "arrives: it waits that long at most for a command that answers the previous "
            "status (a controller in another process had a cycle for it) before it replies "
            "with the freshest it has (a stale answer); in one process with the controller it "
            "never waits.")
    max_missed_cycles: int = Field(5, ge=1,
        doc="Safety: the bridge holds (measured position, zero additive torque) after this "
            "many FRI cycles without a fresh command or measurement.")
    max_status_gap_s: float = Field(0.1, unit="s", le=1.0,
        doc="The controller stops (and asks the bridge for a hold) at a status more than this "
            "after the last one: a forged or corrupt utime, which it would otherwise spend "
            "ticks catching up with.")
    max_contact_force_N: float = Field(200.0, unit="N", gt=0,
        doc="Largest F/T force magnitude the bridge allows before it holds.")
    joint_limit_margin_deg: float = Field(2.0, unit="deg", ge=0,
        doc="Margin inside the joint position limits at which the bridge holds.")
    max_additive_torque_Nm: list[float] = Field(
        factory=lambda: [176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0], unit="N.m", length=7, gt=0,
        doc="Largest additive torques the bridge passes on, joints 1..7.")
    hold_stiffness_Nm_per_rad: list[float] = Field(
        factory=lambda: [1000.0, 1000.0, 1000.0, 1000.0, 300.0, 100.0, 100.0],
        unit="N.m/rad", length=7, gt=0,
        doc="Joint stiffness of the safe hold, joints 1..7 (the positioning joints have none "
            "while commanded).")
    hold_damping: float = Field(0.7, unit="-", ge=0,
        doc="KUKA's normalised damping of the safe hold.")


@dataclass
class SafetyConfig:
    """The safety supervisor at the end of the controller (``grinding.control.safety``).

    Checked every control tick. A trip records its reason and time; the run
    then ends with ``completed: false`` and ``safety_stop`` in metrics.json.
    The hold's joint impedance is the FRI bridge's safe hold
    (``hardware.hold_stiffness_Nm_per_rad``, ``hardware.hold_damping``).
    """

    enabled: bool = Field(True,
        doc="true: a trip acts on the commands; false: the supervisor only records its trips "
            "(a benchmark of a deliberately unsafe law).")
    max_force_ratio: float = Field(1.5, unit="-", gt=1,
        doc="F_max = max_force_ratio x task.force_N: the raw normal force above it on 2 of "
            "the last 3 ticks retracts the disc along the wall normal by retract_distance_m, "
            "with the force command at zero. F_max is at least task.force_N plus the raw "
            "force's noise band (RawForceNoiseBand: 4 x ft_sensor.force_noise_std_N), so "
            "noise alone never trips it.")
    retract_distance_m: float = Field(0.02, unit="m", gt=0,
        doc="How far a trip on the force retracts the disc along the wall normal.")
    force_error_ratio: float = Field(0.3, unit="-", ge=0,
        doc="While grinding (from t_impact + task.ramp_time_s on), the same median above F_d "
            "+ force_error_ratio x task.force_N retracts too: the force loop has lost hold of "
            "the force (a bump, an unstable loop) before it reaches F_max; the band is at "
            "least the raw force's noise band (RawForceNoiseBand). 0 turns the check off.")
    contact_loss_ratio: float = Field(0.25, unit="-", gt=0, lt=1,
        doc="Contact lost while grinding (from t_impact + task.ramp_time_s on): the raw "
            "normal force below contact_loss_ratio x task.force_N for contact_loss_time_s "
            "stops the path and re-approaches through the smooth transition; during the "
            "re-approach the disc more than max_penetration_m beyond the wall face without "
            "contact holds.")
    contact_loss_time_s: float = Field(0.05, unit="s", gt=0,
        doc="How long the force stays below contact_loss_ratio x task.force_N before the "
            "contact counts as lost.")
    max_penetration_m: float = Field(0.01, unit="m", gt=0,
        doc="During a re-approach, the disc more than this beyond the wall face without "
            "contact holds.")
    joint_limit_margin_deg: float = Field(1.0, unit="deg", ge=0,
        doc="The measured position within this margin of the joint position limits holds.")
    velocity_limit_fraction: float = Field(0.9, unit="-", gt=0, le=1,
        doc="The measured speed above this fraction of the velocity limits holds.")
    torque_limit_fraction: float = Field(0.99, unit="-", gt=0, le=1,
        doc="The commanded additive torque at or above this fraction of the torque limits holds.")
    ft_stale_time_s: float = Field(0.02, unit="s", ge=0,
        doc="An F/T reading repeated bit for bit for this long is frozen (a live sensor's "
            "noise never repeats): retract. 0 turns the check off.")
    ft_mismatch_N: float = Field(30.0, unit="N", ge=0,
        doc="The measured normal force that far from the force the arm is commanded to press "
            "(F_cmd) for ft_mismatch_time_s, in contact, means the F/T reading is wrong (a "
            "drifting bias, a frozen sample): retract. 0 turns the check off.")
    ft_mismatch_time_s: float = Field(0.2, unit="s", ge=0,
        doc="How long the F/T mismatch (ft_mismatch_N) lasts before it retracts.")
    stop_after_s: float = Field(0.5, unit="s", ge=0,
        doc="How long a run goes on after a trip into hold or retract (the safe state is "
            "recorded, then the run ends).")


@dataclass
class RemovalConfig:
    """The material-removal map: the depth ground off the wall (``grinding.cell.removal``)."""

    enabled: bool = Field(True,
        doc="Whether the simulated cell keeps the map (off: no map, fig12 nor removal "
            "metrics; the cost benchmark's baseline).")
    cell_size_m: float = Field(0.001, unit="m", gt=0,
        doc="The map's square cells, on a grid fixed in the real wall's face (RealWallPose) "
            "over the path's waypoints plus the disc's radius plus margin_m on every side.")
    margin_m: float = Field(0.01, unit="m", ge=0,
        doc="Margin of the map around the path plus the disc's radius, on every side.")
    update_period_s: float | None = Field(None, unit="s", gt=0,
        doc="The map's update period (a multiple of plant.time_step): each update adds the "
            "contact's removal rate x the period. The disc travels task.v_max_m_per_s x this "
            "per update, which must stay within half a cell (the error this leaves: "
            "grinding.cell.removal). Omitted (null): RemovalUpdatePeriod, the longest that "
            "does, at most 0.05 s.")


# The longest update of the removal map that RemovalUpdatePeriod derives [s]:
# the force changes over the touch-down's ramp and the force loop's settling
# (about 1 s), sampled at 20 Hz or faster.
MAX_REMOVAL_PERIOD_S = 0.05


def RemovalUpdatePeriod(s: "Scenario") -> float:
    """The removal map's update period [s]: ``removal.update_period_s``, or derived.

    Derived (the field omitted): the most whole plant steps over which the
    disc, at ``task.v_max_m_per_s``, travels at most half a cell
    (``removal.cell_size_m``), and at most MAX_REMOVAL_PERIOD_S; at least one
    step. The Paper scenario's 15 mm/s and 1 mm cells give 32 ms.
    """
    if s.removal.update_period_s is not None:
        return float(s.removal.update_period_s)
    dt = s.plant.time_step
    longest = min(0.5 * s.removal.cell_size_m / s.task.v_max_m_per_s, MAX_REMOVAL_PERIOD_S)
    return max(1, math.floor(longest / dt + 1e-9)) * dt


@dataclass
class Scenario:
    """One grinding run: the cell, the sensors, the task and the controller."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    ft_sensor: ForceTorqueSensorConfig = field(default_factory=ForceTorqueSensorConfig)
    camera: CameraSpec = field(default_factory=CameraSpec)
    wall: WallConfig = field(default_factory=WallConfig)
    wall_deviation: WallDeviationConfig = field(default_factory=WallDeviationConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    transition: TransitionConfig = field(default_factory=TransitionConfig)
    gains: GainsConfig = field(default_factory=GainsConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    baselines: BaselinesConfig = field(default_factory=BaselinesConfig)
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    removal: RemovalConfig = field(default_factory=RemovalConfig)
    plant: MultibodyPlantConfig = Field(
        factory=lambda: MultibodyPlantConfig(
            time_step=0.002,
            discrete_contact_approximation="sap",
            contact_model="hydroelastic_with_fallback",
            contact_surface_representation="polygon",
        ),
        doc="Drake's MultibodyPlantConfig (its own fields: time_step [s], "
            "discrete_contact_approximation, contact_model, ...). The default: a time step of "
            "0.002 s, SAP, hydroelastic_with_fallback contact with polygon surfaces. One step "
            "per 2 ms control period: the F/T sensor still samples at its own rate, the "
            "contact's force is the same as at 1 ms (the closed-loop tests hold at either) and "
            "the emulated driver's explicit joint impedance is far inside its stability limit "
            "(k / M_jj << (2 / time_step)^2). time_step must be > 0 and divide the control "
            "period.")
    settle_time_s: float = Field(0.5, unit="s", ge=0,
        doc="Extra simulated time after the path ends.")
    seed: int = Field(7, ge=0, lt=2**32,
        doc="Seed of every random source of a run (the F/T noise, the distance noise: Drake's "
            "RandomSources, their state in the Context), set by one SetRandomContext of the "
            "whole diagram (grinding.diagrams.station.InitializeContext).")


def FilteredSensorNoise(s: Scenario) -> tuple[float, float]:
    """The F/T normal force's noise after the moving average: (white std [N], vibration peak [N]).

    The filter (n = ``gains.filter_samples`` at ``ft_sensor.rate_hz``)
    divides the white noise's std by sqrt(n); a sinusoid of frequency f comes
    through with the gain |sin(pi f n / fs) / (n sin(pi f / fs))|, summed over
    the spindle's harmonics (``ft_sensor.vibration_force_N``).
    """
    n, fs = max(s.gains.filter_samples, 1), s.ft_sensor.rate_hz
    white = s.ft_sensor.force_noise_std_N / math.sqrt(n)
    f_spin = abs(s.tool.spindle_rpm) / 60.0
    peak = 0.0
    for k, a in enumerate(s.ft_sensor.vibration_force_N, start=1):
        x = math.pi * k * f_spin / fs
        den = n * math.sin(x)
        peak += a * (1.0 if abs(den) < 1e-12 else abs(math.sin(n * x) / den))
    return white, peak


def TouchForce(s: Scenario) -> float:
    """F_0 of Eq. 13 as the controller uses it [N]: what F_d holds before its ramp.

    ``task.initial_force_N``; with ``transition.approach_schedule``, at least
    the touch force D_f x ``transition.contact_speed_m_per_s``, which the
    approach's damping balances at the creep speed (:func:`CreepSpeed`).
    """
    F_0 = float(s.task.initial_force_N)
    if s.transition.approach_schedule:
        F_0 = max(F_0, s.gains.force_damping_Ns_per_m * s.transition.contact_speed_m_per_s)
    return F_0


def CreepSpeed(s: Scenario) -> float:
    """The approach schedule's creep speed [m/s]: :func:`TouchForce` over D_f.

    ``transition.contact_speed_m_per_s`` unless ``task.initial_force_N`` asks
    for a larger touch force. Only meaningful with the approach schedule.
    """
    D_f = s.gains.force_damping_Ns_per_m
    return TouchForce(s) / D_f if D_f > 0 else s.transition.contact_speed_m_per_s


def ContactThreshold(s: Scenario) -> float:
    """The filtered normal force that means contact [N]: ``transition.contact_force_N``, or derived.

    Derived (the field omitted): 10 x the filtered white noise plus twice the
    filtered vibration's peak (FilteredSensorNoise), at least 1 N: the
    noise then never latches a contact (a 10-sigma excursion), while a
    real touch-down crosses it within a few milliseconds.
    """
    if s.transition.contact_force_N is not None:
        return float(s.transition.contact_force_N)
    white, vibration = FilteredSensorNoise(s)
    return max(1.0, 10.0 * white + 2.0 * vibration)


# The raw normal force's noise band, in standard deviations of its white noise.
RAW_FORCE_NOISE_SIGMAS = 4.0


def RawForceNoiseBand(s: Scenario) -> float:
    """How far the raw normal force strays by noise alone [N]: 4 x ``ft_sensor.force_noise_std_N``.

    The safety supervisor's force checks act on the median of the last 3 raw
    ticks; with the band at 4 sigma the median crosses it by noise alone with
    a probability of 3 p^2 (p = 3.2e-5, one sample beyond 4 sigma), 3e-9 a
    tick: once in about 180 hours at 500 Hz. The spindle's vibration rotates
    in the disc's plane, across the wall normal, and is left out.
    """
    return RAW_FORCE_NOISE_SIGMAS * s.ft_sensor.force_noise_std_N
