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


import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from grinding.paths import models_dir

DEFAULT_SCENARIO_FILE = models_dir() / "scenarios" / "grinding.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "Paper"


class ScenarioError(ValueError):
    """A scenario file, field or value is invalid; the message names it."""


@dataclass
class RobotConfig:
    """The arm: model file, initial pose and the locked redundant joint."""

    # Robot model, relative to models/ (or absolute).
    model_file: str = "lwr4plus.urdf"
    # Initial joint positions q(0) of joints 1..7 [deg].
    initial_q_deg: list[float] = field(
        default_factory=lambda: [6.49, -23.81, 0.0, 85.11, 19.33, 19.96, -108.24]
    )
    # The redundant joint E1 that the paper blocks (joint 3, 1-based).
    locked_joint: int = 3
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


@dataclass
class DriverConfig:
    """The emulated KUKA joint-impedance controller (FRI joint impedance mode).

    tau = k_j (q_FRI - q) - D_j qdot + tau_FRI + f_dyn(q), with
    D_j = 2 zeta_j sqrt(k_j M_jj(q)) (KUKA's normalised damping zeta_j) and
    f_dyn the gravity of the arm plus, if ``compensate_tool_load``, of the tool
    load data configured on the controller.
    """

    # Whether the tool's mass is entered as load data on the KUKA controller,
    # so its gravity is compensated by the driver (True on a well set-up arm;
    # False leaves it to the controller's mu, Eq. 3).
    compensate_tool_load: bool = True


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
    # resolution hint [m] and friction with the wall [-]. At 0.015 m the rigid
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
    disc_friction: float = 0.1
    # Spindle speed [rpm]; the sign gives the sense of rotation about Tz.
    spindle_rpm: float = 11000.0
    # Grinding process force: tangential force = coefficient x normal force,
    # direction from the spindle's rotation at the engagement point (fixed in
    # T by the engagement lever below; see grinding.process_force).
    tangential_force_coefficient: float = 0.2
    # Lever from the disc centre to where the abrasive bites, in T [m, deg]:
    # a grinder held with a slight tilt bites on one side of its disc.
    engagement_radius_m: float = 0.04
    engagement_angle_deg: float = 90.0


@dataclass
class ForceTorqueSensorConfig:
    """The F/T sensor's sampling and noise."""

    rate_hz: float = 1000.0
    # Standard deviation of white noise on each force [N] / torque [N.m] axis
    # (the spindle's vibrations).
    force_noise_std_N: float = 2.0
    torque_noise_std_Nm: float = 0.05
    # Seed of the noise (Drake's RandomSource, state in the Context).
    seed: int = 7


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
    # camera's own (grinding.camera_calibration).
    calibration_file: str = ""
    # The simulated camera's imperfections (grinding.camera_sim): lens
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
    # How the marker's corners are refined (grinding.camera_distance):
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
    # it feels a smooth pressure distribution (grinding.cell_model.AddWall).
    # The default stands for the series compliance of the disc's backing pad
    # and the smoothing layer on the concrete: with the 0.1 m thickness, 1 MPa
    # gives about 0.25 MN/m over the 125 mm disc's face (80 N compress it by
    # about 0.3 mm).
    hydroelastic: str = "compliant"
    hydroelastic_modulus_Pa: float = 1.0e6
    dissipation_s_per_m: float = 50.0
    relaxation_time_s: float = 0.002
    friction: float = 0.1
    marker: MarkerConfig = field(default_factory=MarkerConfig)


@dataclass
class TaskConfig:
    """The grinding task: force target and the path on the wall."""

    # The paper's F^d_final [N], ramp period w [s] and initial value F_0 [N]
    # (Eq. 13).
    force_N: float = 80.0
    ramp_time_s: float = 1.0
    initial_force_N: float = 0.0
    # Grinding path: waypoints (x, y) on the wall face, in P [m]; the first is
    # where the disc touches down.
    waypoints_m: list[list[float]] = field(
        default_factory=lambda: [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.04], [-0.06, 0.04]]
    )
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
    # Pause between touch-down and the start of the grinding path [s].
    dwell_s: float = 1.5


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
    # The filtered F/T normal force that means contact [N]: it latches
    # t_impact if the distance has not (contact felt before the distance says
    # so), and starts the force loop's feedback.
    contact_force_N: float = 1.5


@dataclass
class GainsConfig:
    """Controller gains (the paper's Table 1) and the added force damping."""

    K_PF: float = 1.2
    K_Pr: float = 1000.0
    K_Dr: float = 60.0
    # Wrist joint impedance (Eq. 14): stiffness [N.m/rad] and KUKA's
    # normalised damping [-] on joints 5-7.
    k_i_Nm_per_rad: float = 10.0
    d_i: float = 1.0
    # Damping along the force-controlled direction [N.s/m], h_f = S_f
    # (F_cmd - D_f v_n); 0 gives the paper's law as printed (see ForceLoop).
    force_damping_Ns_per_m: float = 3000.0
    # Moving-average filter of the measured normal force [samples].
    filter_samples: int = 200
    # Eq. 7's feedback error: "matched" compares the filtered force with the
    # reference through the same filter, from the first felt contact on;
    # "eq7" compares it with F_d itself, as printed (see ForceCommand).
    force_feedback: str = "matched"
    # The wrist motors cancel the moment of the measured lateral force about
    # the wrist centre (the paper's "active orientation control" outlook; see
    # grinding.wrist_impedance); false: Eq. 14 alone.
    wrist_moment_compensation: bool = True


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
    here. The tuning rules behind the defaults are in ``grinding.baseline_laws``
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
    (``diagrams.lcm_station``), which a ``grinding-fri-bridge`` connects to
    the KUKA controller (KRC); the bridge's impedance is the one the
    controller commands (``grinding.wrist_impedance``).
    """

    # "simulation" (the simulated cell) or "lcm" (a real arm, through LCM).
    interface: str = "simulation"
    # LCM URL shared by the controller and the bridge; memq://null keeps
    # every message in the process (tests, loopback).
    lcm_url: str = "memq://null"
    # Channels: joint commands (lcmt_iiwa_command), status (lcmt_iiwa_status),
    # the F/T wrench (lcmt_force_torque) and camera images (lcmt_image).
    command_channel: str = "LWR_COMMAND"
    status_channel: str = "LWR_STATUS"
    ft_channel: str = "LWR_FT"
    camera_channel: str = "LWR_CAMERA"
    # The UDP port the bridge listens on for the KRC's measurement packets
    # (KUKA's default 49938) and the FRI cycle [s] (1-100 ms; the paper 2 ms).
    fri_port: int = 49938
    fri_cycle_s: float = 0.002
    # Where the bridge takes the F/T wrench from: "krl" (the KRC forwards it
    # in the packet's KRL reals 1-6: fx fy fz tx ty tz) or "lcm" (an F/T
    # driver publishes ft_channel itself; the bridge only checks it).
    ft_source: str = "krl"
    # How long the bridge waits for the command answering a measurement
    # before it replies with the latest one, as a fraction of the FRI cycle.
    command_wait_fraction: float = 0.5
    # Safety: the bridge holds (measured position, zero additive torque)
    # after this many FRI cycles without a fresh command or measurement.
    max_missed_cycles: int = 5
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
    """The safety supervisor at the end of the controller (``grinding.safety``).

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
    # retract_distance_m [m], with the force command at zero.
    max_force_ratio: float = 1.5
    retract_distance_m: float = 0.02
    # While grinding (from t_impact + task.ramp_time_s on), the same median
    # above F_d + force_error_ratio x task.force_N [-] retracts too: the
    # force loop has lost hold of the force (a bump, an unstable loop) before
    # it reaches F_max. 0 turns the check off.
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
class Scenario:
    """One grinding run: the cell, the sensors, the task and the controller."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    ft_sensor: ForceTorqueSensorConfig = field(default_factory=ForceTorqueSensorConfig)
    camera: CameraSpec = field(default_factory=CameraSpec)
    wall: WallConfig = field(default_factory=WallConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    transition: TransitionConfig = field(default_factory=TransitionConfig)
    gains: GainsConfig = field(default_factory=GainsConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    baselines: BaselinesConfig = field(default_factory=BaselinesConfig)
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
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


# ---------------------------------------------------------------------------
# Loading.


def _schema_fields(schema) -> dict[str, typing.Any] | None:
    """The field names and types of a dataclass or a Drake serializable."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    if schema is MultibodyPlantConfig:
        return {f.name: f.type for f in MultibodyPlantConfig.__fields__}
    return None


def _type_name(hint) -> str:
    return getattr(hint, "__name__", str(hint))


def _check_value(value, hint, dotted: str) -> None:
    """Raises ScenarioError if ``value`` cannot be a ``hint``, naming the field."""
    if _schema_fields(hint) is not None:
        if not isinstance(value, dict):
            raise ScenarioError(f"scenario field '{dotted}': must be a group of fields")
        _check_keys(value, hint, dotted)
        return
    origin = typing.get_origin(hint)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ScenarioError(f"scenario field '{dotted}': must be a list, got {value!r}")
        for i, v in enumerate(value):
            _check_value(v, item, f"{dotted}[{i}]")
        return
    ok = {
        float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        bool: lambda v: isinstance(v, bool),
        str: lambda v: isinstance(v, str),
    }.get(hint)
    if ok is not None and not ok(value):
        raise ScenarioError(
            f"scenario field '{dotted}': expected {_type_name(hint)}, got {value!r}"
        )


def _check_keys(data, schema, path: str) -> None:
    """Raises ScenarioError naming the first unknown or mistyped field."""
    fields = _schema_fields(schema)
    if fields is None or not isinstance(data, dict):
        return
    for key, value in data.items():
        dotted = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise ScenarioError(
                f"unknown scenario field '{dotted}' (known: {', '.join(fields)})"
            )
        _check_value(value, fields[key], dotted)


def _parse_override(text: str) -> tuple[list[str], typing.Any]:
    if "=" not in text:
        raise ScenarioError(f"--set '{text}': expected dotted.path=value")
    key, value = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError(f"--set '{text}': empty field name")
    try:
        parsed = yaml.safe_load(value) if value.strip() else None
    except yaml.YAMLError as e:
        raise ScenarioError(f"--set {key}: cannot parse value '{value}': {e}") from None
    return parts, parsed


def _apply_override(data: dict, parts: list[str], value) -> None:
    node = data
    schema = Scenario
    for i, part in enumerate(parts):
        fields = _schema_fields(schema)
        dotted = ".".join(parts[: i + 1])
        if fields is None or part not in fields:
            raise ScenarioError(f"--set: unknown scenario field '{dotted}'")
        if i == len(parts) - 1:
            node[part] = value
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ScenarioError(f"--set: '{dotted}' is not a group of fields")
            node, schema = child, fields[part]


def load_scenario(
    filename: str | Path | None = None,
    name: str = DEFAULT_SCENARIO_NAME,
    overrides: typing.Sequence[str] = (),
    text: str | None = None,
) -> Scenario:
    """Loads, overrides and validates a scenario.

    Args:
        filename: A scenario YAML file whose root maps names to scenarios;
            defaults to the project's ``models/scenarios`` file.
        name: Which scenario of the file.
        overrides: ``dotted.path=value`` strings, applied in order.
        text: YAML text of one scenario (its root is the scenario) used instead
            of a file; fields it omits keep their defaults.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: With a one-line message naming the file, field or value.
    """
    if text is not None:
        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as e:
            raise ScenarioError(f"scenario text is not valid YAML: {e}") from None
        source = "scenario text"
    else:
        path = Path(filename) if filename is not None else DEFAULT_SCENARIO_FILE
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        try:
            document = yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError(f"scenario file {path} is unreadable: {e}") from None
        except yaml.YAMLError as e:
            first = str(e).splitlines()[0]
            raise ScenarioError(f"scenario file {path} is not valid YAML: {first}") from None
        if not isinstance(document, dict) or name not in document:
            known = ", ".join(document) if isinstance(document, dict) else "none"
            raise ScenarioError(
                f"scenario '{name}' not found in {path} (scenarios: {known})"
            )
        data = document[name] or {}
        source = f"{path}:{name}"
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a mapping of fields")
    for override in overrides:
        _apply_override(data, *_parse_override(override))
    _check_keys(data, Scenario, "")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(data))
    except (RuntimeError, ValueError, TypeError) as e:
        raise ScenarioError(f"{source}: {str(e).splitlines()[0]}") from None
    validate(scenario)
    return scenario


# ---------------------------------------------------------------------------
# Validation.


def _require(ok: bool, field_name: str, message: str) -> None:
    if not ok:
        raise ScenarioError(f"scenario field '{field_name}': {message}")


def _positive(value: float, field_name: str) -> None:
    _require(
        math.isfinite(value) and value > 0, field_name, f"must be > 0, got {value}"
    )


def _non_negative(value: float, field_name: str) -> None:
    _require(
        math.isfinite(value) and value >= 0, field_name, f"must be >= 0, got {value}"
    )


def _finite_list(values, n: int | None, field_name: str) -> None:
    ok = all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
    _require(ok, field_name, f"must hold finite numbers, got {values}")
    if n is not None:
        _require(len(values) == n, field_name, f"must hold {n} numbers, got {len(values)}")


def validate(s: Scenario) -> None:
    """Checks every value of a scenario that can be checked without a plant.

    Raises:
        ScenarioError: For the first invalid value, naming its field.
    """
    _finite_list(s.robot.initial_q_deg, 7, "robot.initial_q_deg")
    _require(1 <= s.robot.locked_joint <= 7, "robot.locked_joint", "must be 1..7")
    _require(
        s.robot.lock_mode in ("stiff", "weld"),
        "robot.lock_mode",
        f"must be 'stiff' or 'weld', got '{s.robot.lock_mode}'",
    )
    _require(
        s.robot.lock_mode != "weld" or s.plant.discrete_contact_approximation == "sap",
        "robot.lock_mode",
        "'weld' locks the joint in the plant, which needs "
        "plant.discrete_contact_approximation: sap",
    )
    _positive(s.robot.locked_joint_stiffness_Nm_per_rad, "robot.locked_joint_stiffness_Nm_per_rad")
    _non_negative(s.robot.locked_joint_damping, "robot.locked_joint_damping")
    _finite_list(s.robot.joint_friction_Nms_per_rad, 7, "robot.joint_friction_Nms_per_rad")
    for i, c in enumerate(s.robot.joint_friction_Nms_per_rad):
        _non_negative(c, f"robot.joint_friction_Nms_per_rad[{i}]")

    t = s.tool
    for name in (
        "ft_sensor_mass_kg", "ft_sensor_length_m", "spindle_mass_kg", "spindle_com_m",
        "spindle_radius_m", "tool_length_m", "disc_diameter_m", "disc_thickness_m",
        "disc_mass_kg", "disc_hydroelastic_modulus_Pa", "disc_resolution_hint_m",
        "disc_relaxation_time_s",
    ):
        _positive(getattr(t, name), f"tool.{name}")
    for name in ("disc_dissipation_s_per_m", "disc_friction", "tangential_force_coefficient",
                 "engagement_radius_m"):
        _non_negative(getattr(t, name), f"tool.{name}")
    _require(math.isfinite(t.spindle_rpm), "tool.spindle_rpm", "must be finite")
    _require(
        t.disc_thickness_m < t.tool_length_m, "tool.disc_thickness_m",
        "must be shorter than tool.tool_length_m",
    )
    _require(
        t.engagement_radius_m <= t.disc_diameter_m / 2, "tool.engagement_radius_m",
        "must lie on the disc (<= disc_diameter_m / 2)",
    )

    _positive(s.ft_sensor.rate_hz, "ft_sensor.rate_hz")
    _non_negative(s.ft_sensor.force_noise_std_N, "ft_sensor.force_noise_std_N")
    _non_negative(s.ft_sensor.torque_noise_std_Nm, "ft_sensor.torque_noise_std_Nm")

    c = s.camera
    _positive(c.rate_hz, "camera.rate_hz")
    _require(c.width >= 16 and c.height >= 16, "camera.width", "image must be >= 16 px")
    _require(0 < c.fov_y_deg < 170, "camera.fov_y_deg", f"must be in (0, 170), got {c.fov_y_deg}")
    _positive(c.d_m, "camera.d_m")
    _finite_list(c.lateral_offset_m, 2, "camera.lateral_offset_m")
    _finite_list(c.distortion_coefficients, 5, "camera.distortion_coefficients")
    _require(1 <= c.supersampling <= 4, "camera.supersampling",
             f"must be 1..4, got {c.supersampling}")
    _non_negative(c.blur_sigma_px, "camera.blur_sigma_px")
    _non_negative(c.image_noise_std, "camera.image_noise_std")
    _require(c.lighting in ("workshop", "headlight"), "camera.lighting",
             f"must be 'workshop' or 'headlight', got '{c.lighting}'")
    _positive(c.max_measurement_age_s, "camera.max_measurement_age_s")
    _require(c.max_measurement_age_s >= 1.0 / c.rate_hz, "camera.max_measurement_age_s",
             f"must be at least one frame period (1 / camera.rate_hz = {1.0 / c.rate_hz} s)")
    _non_negative(c.lost_marker_near_wall_m, "camera.lost_marker_near_wall_m")
    _require(c.corner_refinement in ("edges", "subpix", "none"), "camera.corner_refinement",
             f"must be 'edges', 'subpix' or 'none', got '{c.corner_refinement}'")
    _require(c.frames_averaged >= 1, "camera.frames_averaged",
             f"must be >= 1, got {c.frames_averaged}")

    w = s.wall
    for name in ("distance_m", "hydroelastic_modulus_Pa", "relaxation_time_s"):
        _positive(getattr(w, name), f"wall.{name}")
    _non_negative(w.dissipation_s_per_m, "wall.dissipation_s_per_m")
    _non_negative(w.friction, "wall.friction")
    _require(abs(w.yaw_deg) < 45, "wall.yaw_deg", f"must be within +-45 deg, got {w.yaw_deg}")
    _require(abs(w.pitch_deg) < 45, "wall.pitch_deg", f"must be within +-45 deg, got {w.pitch_deg}")
    _finite_list(w.size_m, 3, "wall.size_m")
    for i, v in enumerate(w.size_m):
        _positive(v, f"wall.size_m[{i}]")
    _require(
        t.disc_hydroelastic in ("rigid", "compliant"), "tool.disc_hydroelastic",
        f"must be 'rigid' or 'compliant', got '{t.disc_hydroelastic}'",
    )
    _require(
        t.disc_hydroelastic == "compliant" or w.hydroelastic == "compliant",
        "wall.hydroelastic", "a rigid disc needs a compliant wall (Drake has no rigid-rigid "
        "hydroelastic contact)",
    )
    _require(
        w.hydroelastic in ("rigid", "compliant"), "wall.hydroelastic",
        f"must be 'rigid' or 'compliant', got '{w.hydroelastic}'",
    )
    m = w.marker
    _positive(m.side_m, "wall.marker.side_m")
    _positive(m.thickness_m, "wall.marker.thickness_m")
    _finite_list(m.position_m, 2, "wall.marker.position_m")
    _require(0 <= m.texture_margin_fraction < 0.5, "wall.marker.texture_margin_fraction",
             "must be in [0, 0.5)")
    _require(m.id >= 0, "wall.marker.id", f"must be >= 0, got {m.id}")
    half = np.array(w.size_m[:2]) / 2
    _require(
        bool(np.all(np.abs(m.position_m) + m.side_m / 2 <= half)), "wall.marker.position_m",
        "the marker must lie on the wall face",
    )

    k = s.task
    _positive(k.force_N, "task.force_N")
    _positive(k.ramp_time_s, "task.ramp_time_s")
    _require(
        0 <= k.initial_force_N <= k.force_N, "task.initial_force_N",
        f"must be in [0, task.force_N], got {k.initial_force_N}",
    )
    _require(len(k.waypoints_m) >= 1, "task.waypoints_m", "needs at least one waypoint")
    for i, p in enumerate(k.waypoints_m):
        _finite_list(p, 2, f"task.waypoints_m[{i}]")
        r = t.disc_diameter_m / 2
        _require(
            bool(np.all(np.abs(p) + r <= half)), f"task.waypoints_m[{i}]",
            f"{p} puts the disc off the wall face (half size {half.tolist()} m)",
        )
    for name in ("v_max_m_per_s", "a_max_m_per_s2", "j_max_m_per_s3", "approach_speed_m_per_s"):
        _positive(getattr(k, name), f"task.{name}")
    _non_negative(k.approach_overtravel_m, "task.approach_overtravel_m")
    _non_negative(k.dwell_s, "task.dwell_s")

    tr = s.transition
    _require(
        0 < tr.S_f_final < 1, "transition.S_f_final", f"must be in (0, 1), got {tr.S_f_final}"
    )
    _non_negative(tr.D_final_m, "transition.D_final_m")
    _require(
        tr.D_final_m < tr.D_initial_m, "transition.D_final_m",
        f"must be < transition.D_initial_m ({tr.D_final_m} >= {tr.D_initial_m})",
    )
    _positive(tr.contact_force_N, "transition.contact_force_N")
    # The filter (n samples) divides the sensor's white noise by sqrt(n).
    noise = s.ft_sensor.force_noise_std_N / math.sqrt(max(s.gains.filter_samples, 1))
    _require(
        tr.contact_force_N > 5 * noise, "transition.contact_force_N",
        f"{tr.contact_force_N} N must exceed 5 x the filtered force's noise "
        f"(ft_sensor.force_noise_std_N / sqrt(gains.filter_samples) = {noise:.3f} N), "
        "or the sensor's noise alone latches t_impact",
    )

    g = s.gains
    for name in ("K_Pr", "K_Dr", "k_i_Nm_per_rad"):
        _positive(getattr(g, name), f"gains.{name}")
    for name in ("K_PF", "d_i", "force_damping_Ns_per_m"):
        _non_negative(getattr(g, name), f"gains.{name}")
    _require(g.filter_samples >= 1, "gains.filter_samples", "must be >= 1")
    _require(g.force_feedback in ("matched", "eq7"), "gains.force_feedback",
             f"must be 'matched' or 'eq7', got '{g.force_feedback}'")

    _positive(s.control.rate_hz, "control.rate_hz")
    _non_negative(s.control.distance_noise_std_m, "control.distance_noise_std_m")
    _positive(s.plant.time_step, "plant.time_step")
    _require(
        s.plant.discrete_contact_approximation in ("sap", "lagged", "similar", "tamsi"),
        "plant.discrete_contact_approximation",
        f"unknown solver '{s.plant.discrete_contact_approximation}'",
    )
    control_period = 1.0 / s.control.rate_hz
    ratio = control_period / s.plant.time_step
    _require(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "plant.time_step",
        f"the control period {control_period} s must be a multiple of it",
    )
    _non_negative(s.settle_time_s, "settle_time_s")
    _validate_baselines(s)
    _validate_hardware(s)
    _validate_safety(s)


def _validate_baselines(s: Scenario) -> None:
    """Checks the baseline controllers' gains (the section is used only by them)."""
    b = s.baselines
    for name in ("impedance_stiffness_N_per_m", "admittance_mass_kg",
                 "position_stiffness_Nm_per_rad"):
        _positive(getattr(b, name), f"baselines.{name}")
    for name in ("impedance_damping_Ns_per_m", "admittance_damping_Ns_per_m",
                 "position_damping", "ik_damping_m"):
        _non_negative(getattr(b, name), f"baselines.{name}")
    dt = 1.0 / s.control.rate_hz
    _require(
        b.admittance_damping_Ns_per_m * dt / b.admittance_mass_kg < 2.0,
        "baselines.admittance_mass_kg",
        f"{b.admittance_mass_kg} kg is too light for the damping at the control rate "
        f"(needs > admittance_damping_Ns_per_m / (2 control.rate_hz) = "
        f"{b.admittance_damping_Ns_per_m * dt / 2:.3g} kg)",
    )

def _validate_safety(s: Scenario) -> None:
    """Checks the safety supervisor's limits."""
    f = s.safety
    _require(math.isfinite(f.max_force_ratio) and f.max_force_ratio > 1.0,
             "safety.max_force_ratio",
             f"must be > 1 (F_max above F_final), got {f.max_force_ratio}")
    _require(math.isfinite(f.contact_loss_ratio) and 0.0 < f.contact_loss_ratio < 1.0,
             "safety.contact_loss_ratio", f"must be in (0, 1), got {f.contact_loss_ratio}")
    for name in ("retract_distance_m", "contact_loss_time_s", "max_penetration_m"):
        _positive(getattr(f, name), f"safety.{name}")
    for name in ("force_error_ratio", "joint_limit_margin_deg", "ft_stale_time_s",
                 "ft_mismatch_N", "ft_mismatch_time_s", "stop_after_s"):
        _non_negative(getattr(f, name), f"safety.{name}")
    for name in ("velocity_limit_fraction", "torque_limit_fraction"):
        value = getattr(f, name)
        _require(math.isfinite(value) and 0.0 < value <= 1.0, f"safety.{name}",
                 f"must be in (0, 1], got {value}")
    period = 1.0 / s.control.rate_hz
    _require(f.contact_loss_time_s >= period, "safety.contact_loss_time_s",
             f"must be at least one control period ({period} s)")


def _validate_hardware(s: Scenario) -> None:
    """Checks the hardware section; the timing only where the LCM interface is used."""
    h = s.hardware
    _require(
        h.interface in ("simulation", "lcm"), "hardware.interface",
        f"must be 'simulation' or 'lcm', got '{h.interface}'",
    )
    _require(bool(h.lcm_url.strip()), "hardware.lcm_url", "must not be empty")
    for name in ("command_channel", "status_channel", "ft_channel", "camera_channel"):
        _require(bool(getattr(h, name).strip()), f"hardware.{name}", "must not be empty")
    _require(1 <= h.fri_port <= 65535, "hardware.fri_port", f"must be 1..65535, got {h.fri_port}")
    _require(
        math.isfinite(h.fri_cycle_s) and 0.001 - 1e-12 <= h.fri_cycle_s <= 0.1 + 1e-12,
        "hardware.fri_cycle_s", f"FRI cycles are 1-100 ms, got {h.fri_cycle_s} s",
    )
    _require(
        h.ft_source in ("krl", "lcm"), "hardware.ft_source",
        f"must be 'krl' or 'lcm', got '{h.ft_source}'",
    )
    _require(
        math.isfinite(h.command_wait_fraction) and 0 <= h.command_wait_fraction < 1,
        "hardware.command_wait_fraction", f"must be in [0, 1), got {h.command_wait_fraction}",
    )
    _require(h.max_missed_cycles >= 1, "hardware.max_missed_cycles", "must be >= 1")
    _positive(h.max_contact_force_N, "hardware.max_contact_force_N")
    _non_negative(h.joint_limit_margin_deg, "hardware.joint_limit_margin_deg")
    for name in ("max_additive_torque_Nm", "hold_stiffness_Nm_per_rad"):
        values = getattr(h, name)
        _finite_list(values, 7, f"hardware.{name}")
        for i, v in enumerate(values):
            _positive(v, f"hardware.{name}[{i}]")
    _non_negative(h.hold_damping, "hardware.hold_damping")
    if h.interface != "lcm":
        return
    # The controller is clocked by the status messages: each control tick
    # must fall on an FRI cycle, and the simulated KRC steps its plant in
    # whole time steps.
    control_period = 1.0 / s.control.rate_hz
    ratio = control_period / h.fri_cycle_s
    _require(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "hardware.fri_cycle_s",
        f"the control period {control_period} s must be a multiple of it ({h.fri_cycle_s} s)",
    )
    _require(
        h.max_missed_cycles >= round(ratio), "hardware.max_missed_cycles",
        f"must be >= {round(ratio)}, the FRI cycles per control period",
    )
    steps = h.fri_cycle_s / s.plant.time_step
    _require(
        abs(steps - round(steps)) < 1e-6, "hardware.fri_cycle_s",
        f"must be a multiple of plant.time_step ({s.plant.time_step} s)",
    )
