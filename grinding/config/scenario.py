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

from grinding.config.paths import ModelsDir

DEFAULT_SCENARIO_FILE = ModelsDir() / "scenarios" / "grinding.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "Paper"


class ScenarioError(ValueError):
    """A scenario file, field or value is invalid; the message names it."""


@dataclass
class RobotConfig:
    """The arm: model file, initial pose and the locked redundant joint."""

    # Robot model, relative to models/ (or absolute).
    model_file: str = "lwr4plus.urdf"
    # Initial joint positions q(0) of joints 1..7 [deg]; omitted (null), the
    # start pose is solved: the disc task.start_distance_m in front of the
    # first waypoint, facing the wall the controller knows, E1 at
    # locked_joint_angle_deg (grinding.model.kinematics.StartPose). A given
    # pose must have the disc facing that wall (robot.start_pose_tolerance_deg).
    initial_q_deg: list[float] | None = None
    # The redundant joint E1 that the paper blocks (joint 3, 1-based), and
    # the angle it is held at [deg].
    locked_joint: int = 3
    locked_joint_angle_deg: float = 0.0
    # How far a given initial_q_deg may turn the disc away from facing the
    # wall [deg] (the wrist's setpoints would swing it that much at t = 0).
    start_pose_tolerance_deg: float = 1.0
    # "stiff": held by the emulated KUKA driver with a high joint stiffness,
    # as the real arm holds it; "weld": locked in the plant (SAP only).
    lock_mode: str = "stiff"
    # Joint stiffness [N.m/rad] and normalised damping [-] commanded to the
    # KUKA controller for the locked joint in "stiff" mode.
    locked_joint_stiffness_Nm_per_rad: float = 2000.0
    locked_joint_damping: float = 0.7
    # Viscous friction of the drives [N.m.s/rad], joints 1..7 (the plant's
    # joint damping; KUKA's controller does not cancel it).
    joint_friction_Nms_per_rad: list[float] = field(
        default_factory=lambda: [0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1]
    )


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

    # Whether the tool's mass is entered as load data on the KUKA controller,
    # so its dynamics are compensated by the driver (True on a well set-up arm;
    # False leaves them to the controller's mu, Eq. 3).
    compensate_tool_load: bool = True
    # What the KRC's f_dynamics compensates: "gravity" (the default: the LWR's
    # joint impedance controller as DLR designed it, tau = ... + g(q),
    # Albu-Schaeffer, Ott, Hirzinger, IJRR 26(1) 2007; KUKA's FRI papers write
    # the term f_dynamics(q, qdot, qddot) without saying more, Schreiber et al.,
    # ICRA 2010 workshop) or "gravity_coriolis" (gravity plus the Coriolis and
    # centrifugal torques c(q, qdot)).
    dynamics: str = "gravity"


@dataclass
class ToolConfig:
    """Flange -> F/T sensor -> spindle -> abrasive disc (estimates; see models/)."""

    # F/T sensor with its adapter plates: mass [kg] and the distance from the
    # flange to its measuring frame S (the tool-side face) along Ez [m].
    ft_sensor_mass_kg: float = 0.52
    ft_sensor_length_m: float = 0.045
    # Spindle motor and housing: mass [kg], COM distance past S along Sz [m].
    spindle_mass_kg: float = 2.4
    spindle_com_m: float = 0.075
    spindle_radius_m: float = 0.04
    # Distance from S to the disc's grinding face T along Sz [m].
    tool_length_m: float = 0.17
    # Abrasive disc: diameter [m] (125 mm), thickness [m], mass [kg].
    disc_diameter_m: float = 0.125
    disc_thickness_m: float = 0.010
    disc_mass_kg: float = 0.18
    # The disc's hydroelastic contact: "rigid" (the default: the compliance of
    # the backing pad and of the wall's smoothing layer is the wall's, see
    # WallConfig) or "compliant" with a modulus [Pa]; Hunt-Crossley
    # dissipation [s/m] (TAMSI/lagged/similar), relaxation time [s] (SAP), mesh
    # resolution hint [m]. At 0.015 m the rigid
    # face is a polygon within 0.2 % of the disc's area and the contact surface
    # has about 80 faces (each one contact constraint of the solver; 0.01 m:
    # about 120). Coarser is cheaper but not the same disc: at 0.03 m (98 % of
    # the area, 40 faces) the contact costs half as much, and the 10 ms
    # command-delay fault's force stays above 1.5 x F_final for 8 ms, not 4.
    disc_hydroelastic: str = "rigid"
    disc_hydroelastic_modulus_Pa: float = 2.0e6
    disc_dissipation_s_per_m: float = 50.0
    disc_relaxation_time_s: float = 0.002
    disc_resolution_hint_m: float = 0.015
    # The plant's Coulomb friction between disc and wall [-] (Drake combines
    # it with wall.friction). The disc does not spin in the plant, so this
    # resists the disc's own motion across the wall (at mu N): the abrasive's
    # resistance to the feed (plowing, the pad's hysteresis), which the
    # spin-driven drag of the process force leaves out. Small, not zero: at 0
    # the disc, free across the wall, walks in a circle under the admittance
    # baseline (3 Hz, +-12 mm), as a loosely held grinder does; at 0.1 the
    # feed's friction (8 N) is as large as the process's own net side force.
    disc_friction: float = 0.05
    # Spindle speed [rpm]; the sign gives the sense of rotation about Tz.
    spindle_rpm: float = 11000.0
    # Grinding process force: on each element of the contact's pressure
    # field, a drag of coefficient x its normal force against the disc's
    # local sliding velocity (grinding.cell.process_force); the grinding
    # force ratio F_t / F_n, 0.2-0.5 for abrasive grinding of mineral
    # materials (Malkin & Guo, Grinding Technology, 2008).
    tangential_force_coefficient: float = 0.2


@dataclass
class ForceTorqueSensorConfig:
    """The F/T sensor's sampling and noise."""

    rate_hz: float = 1000.0
    # Standard deviation of white noise on each force [N] / torque [N.m] axis
    # (the spindle's vibrations).
    force_noise_std_N: float = 2.0
    torque_noise_std_Nm: float = 0.05
    # The spindle's vibration in the signal [N]: a force rotating in the
    # disc's plane at 1x, 2x, 3x the spindle's rotation (11000 rpm: 183 Hz),
    # with its moment about S through the lever to the disc. Default from an
    # unbalance of ISO 21940-11 balance grade G6.3 (e w = 6.3 mm/s) on a 0.5 kg
    # rotor (disc and spindle shaft) at 1152 rad/s: m e w^2 = 3.6 N at 1x;
    # misalignment and bearings add the harmonics. [] turns it off.
    vibration_force_N: list[float] = field(default_factory=lambda: [3.5, 1.2, 0.6])


@dataclass
class CameraSpec:
    """The tool-mounted camera that sees the ArUco marker."""

    # Frame rate [Hz] and image size [px]; vertical field of view [deg].
    rate_hz: float = 30.0
    width: int = 640
    height: int = 480
    fov_y_deg: float = 45.0
    # The paper's d: distance from the camera to the disc face along Tz [m]
    # (the camera sits behind the face, so D_wall = D_cam - d).
    d_m: float = 0.12
    # Lateral offset of the camera from the spindle axis, in T [m].
    lateral_offset_m: list[float] = field(default_factory=lambda: [0.0, -0.11])
    # Whether the station renders images at all (off for fast runs).
    enabled: bool = True
    # OpenCV calibration file (cv2.FileStorage YAML/XML: camera_matrix,
    # distortion_coefficients, image_width, image_height) of the camera the
    # controller uses, relative to models/ or absolute; "" takes the simulated
    # camera's own (grinding.perception.camera_calibration).
    calibration_file: str = ""
    # The simulated camera's imperfections (grinding.cell.camera_sim): lens
    # distortion [k1 k2 p1 p2 k3], render supersampling (N x N render pixels
    # averaged into one: the sensor's pixel area), optical blur (Gaussian
    # sigma [px]), sensor noise (std of 8-bit grey levels, seeded) and the
    # lighting ("workshop": an off-axis work lamp and a dim ring light;
    # "headlight": Drake's default, uniform).
    distortion_coefficients: list[float] = field(
        default_factory=lambda: [-0.06, 0.02, 0.0, 0.0, 0.0])
    supersampling: int = 1
    blur_sigma_px: float = 0.6
    image_noise_std: float = 3.0
    noise_seed: int = 11
    lighting: str = "workshop"
    # A distance older than this [s] (no good frame since) counts as lost:
    # before contact it stops the approach, unless D_wall is already below
    # lost_marker_near_wall_m [m], where the distance goes on from the arm's
    # motion and the F/T contact force latches the contact.
    max_measurement_age_s: float = 0.15
    lost_marker_near_wall_m: float = 0.005
    # How the marker's corners are refined (grinding.perception.camera_distance):
    # "edges" (lines fitted to sub-pixel edge points), "subpix" (OpenCV's
    # cornerSubPix) or "none".
    corner_refinement: str = "edges"
    # The wall's offset is averaged over about this many good frames (the
    # wall does not move; 1: each frame replaces the last).
    frames_averaged: int = 4


@dataclass
class MarkerConfig:
    """The ArUco marker textured on the wall."""

    dictionary: str = "DICT_4X4_50"
    id: int = 7
    # Side length of the black square [m] (the texture adds a white margin).
    side_m: float = 0.05
    # Centre of the marker on the wall face, (x, y) in P [m].
    position_m: list[float] = field(default_factory=lambda: [-0.06, 0.11])
    # Texture file relative to models/ (or absolute); white margin included.
    texture_file: str = "textures/aruco_4x4_50_id7.png"
    # Fraction of the texture's width that the white margin takes on each side.
    texture_margin_fraction: float = 0.125
    # Thickness of the marker's plate [m]: its face stands this far proud of
    # the wall face.
    thickness_m: float = 0.001


@dataclass
class WallConfig:
    """The wall: a box whose face pose the scenario sets."""

    # Distance from the robot base axis to the face centre along Wx [m], the
    # face centre's lateral position (Wy) and height (Wz) [m].
    distance_m: float = 0.90
    lateral_m: float = 0.0
    height_m: float = 0.55
    # Tilt of the face [deg]: yaw about Wz, then pitch about the face's Px.
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    # Box size: width (Px), height (Py), thickness (-Pz) [m].
    size_m: list[float] = field(default_factory=lambda: [1.0, 1.0, 0.1])
    # "rigid" or "compliant" hydroelastic; modulus [Pa] if compliant. The
    # wall collides as the half-space behind its face with a compliant slab of
    # half the thickness: a pressure field linear in the depth (E depth /
    # (half the thickness)), as Drake's compliant box has, so a flat disc on
    # it feels a smooth pressure distribution (grinding.model.cell_model.AddWall).
    # The default stands for the series compliance of the disc's backing pad
    # and the smoothing layer on the concrete: with the 0.1 m thickness, 1 MPa
    # gives about 0.25 MN/m over the 125 mm disc's face (80 N compress it by
    # about 0.3 mm).
    hydroelastic: str = "compliant"
    hydroelastic_modulus_Pa: float = 1.0e6
    dissipation_s_per_m: float = 50.0
    relaxation_time_s: float = 0.002
    friction: float = 0.1
    # The material's specific grinding energy e_c [J/mm^3]: the grinding work
    # per volume removed (grinding.cell.removal: dh/dt = c p v / e_c, Preston's
    # law with k_p = c / e_c). Default 10 J/mm^3 for concrete with an abrasive
    # disc: the specific energy of abrasive grinding falls from the tens of
    # J/mm^3 of ductile, fine-chip removal (steels: 20-60 J/mm^3, Malkin &
    # Guo, Grinding Technology, 2nd ed., 2008, ch. 6) toward a few J/mm^3
    # where brittle fracture removes the material, as in stone and concrete
    # (diamond grinding of granite: Xu, Huang et al., Key Eng. Mater. 238-239,
    # 2003, and "An experimental study of specific energy in grinding
    # granite", Mater. Sci. Forum 471-472, 2004); 10 J/mm^3 sits in that range
    # for a fine abrasive on the cement paste and aggregate. The map's depths
    # scale as 1 / e_c: one measured pass of a real wall calibrates it.
    specific_grinding_energy_J_per_mm3: float = 10.0
    marker: MarkerConfig = field(default_factory=MarkerConfig)


@dataclass
class WallDeviationConfig:
    """How the real wall in the cell differs from ``wall``, which is what the controller is told.

    ``wall`` is the wall as a CAD model or a survey gives it: the
    controller's force direction, wrist setpoints and geometric D_wall use
    it. The simulated cell builds the wall turned by these angles (added to
    ``wall``'s) and moved along its own normal.
    """

    # Extra yaw about Wz and pitch about the face's Px [deg].
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    # The face moved along its normal [m], + toward the robot.
    normal_offset_m: float = 0.0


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

    # The first pass's start, (x, y) in P [m]: the rectangle's corner nearest
    # the origin of its axes (the passes run toward +x and step toward +y for
    # direction "x").
    origin_m: list[float] = field(default_factory=lambda: [-0.1, -0.05])
    # The rectangle the disc centre covers, (x, y) extents in P [m]: along the
    # passes > 0, across >= 0.
    size_m: list[float] = field(default_factory=lambda: [0.2, 0.1])
    # The distance between neighbouring passes [m] (the disc's diameter
    # times the overlap's complement: 0.25-0.5 diameters overlap well).
    step_over_m: float = 0.03125
    # "x": the passes run along Px and step along Py; "y": the other way round.
    direction: str = "x"


@dataclass
class TaskConfig:
    """The grinding task: force target and the path on the wall."""

    # The paper's F^d_final [N], ramp period w [s] and initial value F_0 [N]
    # (Eq. 13).
    force_N: float = 80.0
    ramp_time_s: float = 1.0
    initial_force_N: float = 0.0
    # Grinding path: waypoints (x, y) on the wall face, in P [m]; the first is
    # where the disc touches down. Exactly one of waypoints_m and raster: a
    # scenario that gives raster sets waypoints_m to null (or omits it, if it
    # does not derive from a scenario that gives it). PathWaypoints gives the
    # path either way.
    waypoints_m: list[list[float]] | None = field(
        default_factory=lambda: [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.04], [-0.06, 0.04]]
    )
    # A raster (back-and-forth passes) over a rectangle instead of waypoints.
    raster: RasterConfig | None = None
    # Trapezoidal profile with continuous acceleration (Khalil & Dombre 2004):
    # maximum speed [m/s], acceleration [m/s^2] and jerk [m/s^3].
    v_max_m_per_s: float = 0.015
    a_max_m_per_s2: float = 0.1
    j_max_m_per_s3: float = 1.0
    # Approach from the initial pose to the first waypoint: its speed [m/s]
    # and how far behind the wall face the approach's end point lies [m]
    # (the transition, not the path, decides where the arm stops).
    approach_speed_m_per_s: float = 0.015
    approach_overtravel_m: float = 0.005
    # Where a solved start pose puts the disc: this far in front of the first
    # waypoint, along the wall's normal [m].
    start_distance_m: float = 0.08
    # Pause between touch-down and the start of the grinding path [s].
    dwell_s: float = 1.5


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

    # S_f at the start of the transition range, 0 < S_f_final < 1.
    S_f_final: float = 0.01
    # Transition range in D_wall [m]: S_f = S_f_final at D_initial and 1 at
    # D_final (the disc counts as touching: about the camera's precision),
    # 0 <= D_final < D_initial.
    D_final_m: float = 0.0005
    D_initial_m: float = 0.05
    # The filtered F/T normal force that means contact [N]: it starts the
    # force loop's feedback and, with contact_latch, latches t_impact if the
    # distance has not (contact felt before the distance says so). Omitted
    # (null), it follows the sensor: ContactThreshold (10 x the filtered
    # noise plus twice the filtered vibration, 1.5 N for the paper's sensor).
    contact_force_N: float | None = None
    # Whether the felt contact latches t_impact too (ours); false: only S_f
    # reaching 1 does, as Eq. 13 is printed.
    contact_latch: bool = True
    # Ours: D_wall fused with the disc's own motion before Eq. 9 sees it
    # (grinding.control.force_sensing.WallDistanceEstimate): the wall does not
    # move, so the measured distance's noise is averaged with this time
    # constant [s] while the kinematics carry the motion (no lag). 0: Eq. 9 on
    # the measured D_wall, as printed (its noise then latches t_impact early).
    distance_filter_time_s: float = 0.1
    # Ours: the approach's speed scheduled by the (filtered) D_wall
    # (grinding.control.transition.ApproachSpeed): the path decelerates at
    # approach_deceleration_m_per_s2 [m/s^2] so that it reaches the creep
    # speed at creep_distance_m [m] from the wall and holds it to the felt
    # contact; before the contact the force channel's damping acts against
    # the disc's speed relative to the path's, and from S_f reaching 1 F_d
    # holds the touch force D_f x contact_speed_m_per_s (TouchForce), which
    # that damping balances at the creep speed. Needs gains.force_ramp_start
    # "contact", gains.approach_damping and a force damping. false: the
    # approach at the path's speed, as printed.
    approach_schedule: bool = True
    # The creep speed [m/s]: the disc's speed along the normal when it
    # touches (the touch force over gains.force_damping_Ns_per_m).
    contact_speed_m_per_s: float = 0.002
    approach_deceleration_m_per_s2: float = 0.5
    # Where the creep begins [m], at least D_final_m: D_final_m (where S_f
    # reaches 1 and F_d holds the touch force) plus the filtered distance's
    # uncertainty (4 sigma: 0.4 mm with 1 mm of noise and a 0.1 s filter), plus
    # R sin(theta) for a wall that may be turned theta from the one the
    # controller is told (its disc's rim touches that much early: 3.3 mm at 3
    # deg on the 125 mm disc).
    creep_distance_m: float = 0.001


@dataclass
class GainsConfig:
    """Controller gains (the paper's Table 1) and the added force damping."""

    K_PF: float = 1.2
    K_Pr: float = 1000.0
    K_Dr: float = 60.0
    # The point Eq. 8 regulates (P_res, V_res, "the end-effector from direct
    # kinematics"): "disc" (the disc face centre, shifted by the nominal lever
    # L n to the wrist centre where h_c acts, Eq. 1: our reading) or "wrist"
    # (the wrist centre itself; the disc then strays from the path by the
    # lever times the tilt whenever the compliant wrist tilts it).
    position_point: str = "disc"
    # Wrist joint impedance (Eq. 14): stiffness [N.m/rad] and KUKA's
    # normalised damping [-] on joints 5-7.
    k_i_Nm_per_rad: float = 10.0
    d_i: float = 1.0
    # Damping along the force-controlled direction [N.s/m], h_f = S_f
    # (F_cmd - D_f v_n); 0 gives the paper's law as printed (see ForceLoop).
    force_damping_Ns_per_m: float = 3000.0
    # Whether D_f acts before the first felt contact too: through S_f it then
    # brakes the approach in the transition range (velocity-proportional
    # impact control, a mechanism of its own); false: D_f from the felt
    # contact on (as the hard switch gets it).
    approach_damping: bool = True
    # Moving-average filter of the measured normal force [samples].
    filter_samples: int = 200
    # Eq. 7's feedback error: "matched" compares the filtered force with the
    # reference through the same filter, from the first felt contact on;
    # "eq7" compares it with F_d itself, as printed (see ForceCommand).
    force_feedback: str = "matched"
    # When Eq. 13's ramp starts: "latch" at t_impact, as printed (S_f reaching
    # 1, or the felt contact with transition.contact_latch), or "contact" (ours)
    # at the felt contact: F_d holds F_0 (TouchForce) from t_impact until the
    # disc is felt on the wall, so no force ramps in free space.
    force_ramp_start: str = "contact"
    # The wrist motors cancel the moment of the measured lateral force about
    # the wrist centre (the paper's "active orientation control" outlook; see
    # grinding.control.wrist_impedance); false (the default): Eq. 14 alone.
    # Off by default because it rings: it acts on the moving average's
    # lateral force 0.1 s late, a 3.5-4 Hz limit cycle on a wall pitched
    # +8 deg (benchmarks/robustness_compensation.md), and on a faster
    # estimate it feeds on the tool's own inertia, which the F/T sensor
    # feels (gains.wrist_moment_filter_samples).
    wrist_moment_compensation: bool = False
    # The share of that moment the wrist motors cancel [-], in (0, 1] (1: all
    # of it).
    wrist_moment_compensation_fraction: float = 1.0
    # The moving average of the lateral force the compensation acts on
    # [samples at ft_sensor.rate_hz]; 0: the force loop's (gains.filter_samples).
    wrist_moment_filter_samples: int = 0
    # Eq. 14's setpoints q_FRI of the wrist joints 5-7: "flat_on_wall" (ours:
    # the wrist angles that put the disc flat on the wall at the measured
    # positioning joints, every tick) or "initial" (the paper's fixed q_FRI:
    # the wrist angles of the start pose, where the disc faces the wall).
    wrist_setpoint: str = "flat_on_wall"
    # Ours, with "flat_on_wall": the setpoints lead by the KUKA damping's lag.
    # The KRC's damping acts on the measured joint speed, so a wrist whose
    # setpoint moves (the positioning joints carry it) lags it by D_j / k_j
    # times the setpoint's speed (about 0.35 s here: at a 100 mm/s approach the
    # disc trails flat by 2 deg, its rim 2 mm nearer the wall than its
    # centre); the setpoint sent is the one that lag ahead
    # (grinding.control.wrist_impedance.LeadTimes). false: the setpoint at the
    # measured pose.
    wrist_setpoint_lead: bool = True


@dataclass
class ControlConfig:
    """Controller rates and noise of the geometric distance."""

    rate_hz: float = 500.0
    # Noise on the geometric D_wall [m] (std), standing in for the camera.
    distance_noise_std_m: float = 0.0002


@dataclass
class BaselinesConfig:
    """Gains of the baseline controllers (``grinding-sim --controller``, ``grinding-bench``).

    Each baseline shares the cell, the path, F_final and the ramp w, the F/T
    filter and the contact threshold (``transition.contact_force_N``) with the
    paper's controller; ``hard-switch`` also shares all its gains and has none
    here. The tuning rules behind the defaults are in ``grinding.control.baselines``
    and benchmarks/README.md.
    """

    # impedance: constant Cartesian stiffness K [N/m] and damping D [N.s/m] of
    # the wrist centre. Default K = K_Pr x Lambda, D = K_Dr x Lambda with
    # Lambda = 12 kg (the task-space inertia at the initial pose, mean
    # eigenvalue): the free-space tracking of Eq. 8 with Table 1's gains. The
    # virtual setpoint goes task.force_N / K behind the wall face.
    impedance_stiffness_N_per_m: float = 12000.0
    impedance_damping_Ns_per_m: float = 720.0
    # admittance: virtual mass M [kg] and damping D [N.s/m] along the wall
    # normal (M x'' + D x' = F_filtered - F_d); the positioning joints'
    # stiffness [N.m/rad] and KUKA normalised damping [-] while they track
    # the joint setpoints; the damped least-squares IK's damping [m]. Default
    # D: force-loop time constant D / k = 0.1 s (k = 57 kN/m, the stiff arm
    # in series with the wall), the lowest of a factor-2 scan that settles
    # without losing contact (half of it limit-cycles through the 0.1 s lag of
    # the force filter); M / D = 10 ms.
    admittance_mass_kg: float = 50.0
    admittance_damping_Ns_per_m: float = 5500.0
    position_stiffness_Nm_per_rad: float = 3000.0
    position_damping: float = 0.7
    ik_damping_m: float = 0.001


@dataclass
class HardwareConfig:
    """The hardware interface: LCM, and the bridge to the KUKA FRI 1.x.

    ``interface: lcm`` runs the controller on the LCM station
    (``grinding.diagrams.lcm_station``), which a ``grinding-fri-bridge`` connects to
    the KUKA controller (KRC); the bridge's impedance is the one the
    controller commands (``grinding.control.wrist_impedance``).
    """

    # "simulation" (the simulated cell) or "lcm" (a real arm, through LCM).
    interface: str = "simulation"
    # LCM URL shared by the controller and the bridge; memq://null keeps
    # every message in the process (tests, loopback). Between processes on
    # one machine: udpm://239.255.76.67:7667?ttl=0 (TTL 0: the multicast
    # never leaves the machine). A TTL above 0, or another provider, puts
    # the arm's commands on the network: refused unless allow_network_lcm.
    lcm_url: str = "memq://null"
    # true: allow an LCM URL that reaches beyond this machine (a controller
    # on another computer than the bridge, on a network of its own).
    allow_network_lcm: bool = False
    # Channels: joint commands (lcmt_iiwa_command), status (lcmt_iiwa_status),
    # the F/T wrench (lcmt_force_torque) and camera images (lcmt_image).
    command_channel: str = "LWR_COMMAND"
    status_channel: str = "LWR_STATUS"
    ft_channel: str = "LWR_FT"
    camera_channel: str = "LWR_CAMERA"
    # The UDP port the bridge listens on for the KRC's measurement packets
    # (KUKA's default 49938) and the FRI cycle [s] (1-100 ms; the paper 2 ms).
    fri_port: int = 49938
    # The IPv4 address the bridge listens on: the interface facing the KRC
    # (127.0.0.1, the default, exposes nothing; 0.0.0.0 is every interface).
    bridge_host: str = "127.0.0.1"
    # The KRC's IPv4 address: the bridge accepts measurement packets from it
    # alone (and, once it has seen one, from its port alone); every other
    # packet is dropped, counted by source and never answered.
    krc_address: str = "127.0.0.1"
    fri_cycle_s: float = 0.002
    # Where the bridge takes the F/T wrench from: "krl" (the KRC forwards it
    # in the packet's KRL reals 1-6: fx fy fz tx ty tz) or "lcm" (an F/T
    # driver publishes ft_channel itself; the bridge only checks it).
    ft_source: str = "krl"
    # The bridge's deadline, as a fraction of the FRI cycle after a
    # measurement arrives: it waits that long at most for a command that
    # answers the previous status (a controller in another process had a
    # cycle for it) before it replies with the freshest it has (a stale
    # answer); in one process with the controller it never waits.
    command_wait_fraction: float = 0.2
    # Safety: the bridge holds (measured position, zero additive torque)
    # after this many FRI cycles without a fresh command or measurement.
    max_missed_cycles: int = 5
    # The controller stops (and asks the bridge for a hold) at a status more
    # than this after the last one [s]: a forged or corrupt utime, which it
    # would otherwise spend ticks catching up with.
    max_status_gap_s: float = 0.1
    # Largest F/T force magnitude allowed [N]; margin inside the joint
    # position limits [deg]; largest additive torques, joints 1..7 [N.m].
    max_contact_force_N: float = 200.0
    joint_limit_margin_deg: float = 2.0
    max_additive_torque_Nm: list[float] = field(
        default_factory=lambda: [176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0]
    )
    # Joint stiffness [N.m/rad] and normalised damping [-] of the safe hold,
    # joints 1..7 (the positioning joints have none while commanded).
    hold_stiffness_Nm_per_rad: list[float] = field(
        default_factory=lambda: [1000.0, 1000.0, 1000.0, 1000.0, 300.0, 100.0, 100.0]
    )
    hold_damping: float = 0.7


@dataclass
class SafetyConfig:
    """The safety supervisor at the end of the controller (``grinding.control.safety``).

    Checked every control tick. A trip records its reason and time; the run
    then ends with ``completed: false`` and ``safety_stop`` in metrics.json.
    The hold's joint impedance is the FRI bridge's safe hold
    (``hardware.hold_stiffness_Nm_per_rad``, ``hardware.hold_damping``).
    """

    # true: a trip acts on the commands; false: the supervisor only records
    # its trips (a benchmark of a deliberately unsafe law).
    enabled: bool = True
    # F_max = max_force_ratio x task.force_N [-]: the raw normal force above
    # it on 2 of the last 3 ticks retracts the disc along the wall normal by
    # retract_distance_m [m], with the force command at zero. F_max is at
    # least task.force_N plus the raw force's noise band (RawForceNoiseBand:
    # 4 x ft_sensor.force_noise_std_N), so noise alone never trips it.
    max_force_ratio: float = 1.5
    retract_distance_m: float = 0.02
    # While grinding (from t_impact + task.ramp_time_s on), the same median
    # above F_d + force_error_ratio x task.force_N [-] retracts too: the
    # force loop has lost hold of the force (a bump, an unstable loop) before
    # it reaches F_max; the band is at least the raw force's noise band
    # (RawForceNoiseBand). 0 turns the check off.
    force_error_ratio: float = 0.3
    # Contact lost while grinding (from t_impact + task.ramp_time_s on): the
    # raw normal force below contact_loss_ratio x task.force_N [-] for
    # contact_loss_time_s [s] stops the path and re-approaches through the
    # smooth transition; during the re-approach the disc more than
    # max_penetration_m [m] beyond the wall face without contact holds.
    contact_loss_ratio: float = 0.25
    contact_loss_time_s: float = 0.05
    max_penetration_m: float = 0.01
    # Joint limits that hold: the measured position within this margin of
    # the position limits [deg]; the measured speed above this fraction of
    # the velocity limits [-]; the commanded additive torque at or above
    # this fraction of the torque limits [-].
    joint_limit_margin_deg: float = 1.0
    velocity_limit_fraction: float = 0.9
    torque_limit_fraction: float = 0.99
    # An F/T reading repeated bit for bit for this long [s] is frozen (a live
    # sensor's noise never repeats): retract. 0 turns the check off.
    ft_stale_time_s: float = 0.02
    # The measured normal force that far [N] from the force the arm is
    # commanded to press (F_cmd) for ft_mismatch_time_s [s], in contact,
    # means the F/T reading is wrong (a drifting bias, a frozen sample):
    # retract. 0 turns the check off.
    ft_mismatch_N: float = 30.0
    ft_mismatch_time_s: float = 0.2
    # How long a run goes on after a trip into hold or retract [s] (the safe
    # state is recorded, then the run ends).
    stop_after_s: float = 0.5


@dataclass
class RemovalConfig:
    """The material-removal map: the depth ground off the wall (``grinding.cell.removal``)."""

    # Whether the simulated cell keeps the map (off: no map, fig12 nor removal
    # metrics; the cost benchmark's baseline).
    enabled: bool = True
    # The map's square cells [m], on a grid fixed in the real wall's face
    # (RealWallPose) over the path's waypoints plus the disc's radius plus
    # margin_m on every side.
    cell_size_m: float = 0.001
    margin_m: float = 0.01
    # The map's update period [s] (a multiple of plant.time_step): each
    # update adds the contact's removal rate x the period. The disc travels
    # task.v_max_m_per_s x this per update, which must stay within half a
    # cell (the error this leaves: grinding.cell.removal). Omitted (null):
    # RemovalUpdatePeriod, the longest that does, at most 0.05 s.
    update_period_s: float | None = None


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
    # The plant's time step [s] and contact solver (Drake's own config). One
    # step per 2 ms control period: the F/T sensor still samples at its own
    # rate, the contact's force is the same as at 1 ms (the closed-loop tests
    # hold at either) and the emulated driver's explicit joint impedance is
    # far inside its stability limit (k / M_jj << (2 / time_step)^2).
    plant: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.002,
            discrete_contact_approximation="sap",
            contact_model="hydroelastic_with_fallback",
            contact_surface_representation="polygon",
        )
    )
    # Extra simulated time after the path ends [s].
    settle_time_s: float = 0.5
    # Seed of every random source of a run (the F/T noise, the distance
    # noise: Drake's RandomSources, their state in the Context), set by one
    # SetRandomContext of the whole diagram (grinding.diagrams.station.InitializeContext).
    seed: int = 7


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
