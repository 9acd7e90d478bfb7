"""The paper's controller (Figure 2) as one Drake diagram.

Inputs (what the station, simulated or real, reports):
    joint_position_measured (7), joint_velocity_estimated (7), ft_wrench_S (6),
    camera_rgb (ImageRgba8U; only with distance="camera")
Outputs (the KUKA joint-impedance interface, held at the control rate by the
safety supervisor, grinding.safety):
    joint_position_command (7), joint_torque_command (7), joint_stiffness (7),
    joint_damping (7)
    safety_status (6): [mode, reason, trip_time, trips, first_reason,
    first_trip_time] (grinding.safety.Mode, Reason)
Outputs for logs and figures (controller-internal signals):
    r_d, r_d_dot (the wrist centre's desired path), segment, p_wrist_W,
    p_disc_W, v_disc_W, D_wall, S_f, S_v, t_impact, F_normal (raw F_res),
    F_filtered, F_d, F_cmd; with distance="camera" also D_cam, distance_valid,
    measurement_age_s, marker_lost_frames, stop_approach

Blocks: TrajectoryGenerator -> PositionLoopSystem (Eq. 8) ->
OperationalSpaceCombiner (Eq. 1-6) <- TransitionSelector (Eq. 9-12) <-
GeometricWallDistance or CameraWallDistance; ForceLoop (Eq. 7, 13) <- WallForceFilter
(the moving average of the wall force, normal and lateral) <- NormalForceEstimate;
WristImpedance (Eq. 14); SafetySupervisor (grinding.safety) last: the laws'
commands and the raw measurements in, the commands sent out. The laws
see the measurements through FiniteGuards (the last finite value), so a NaN
never reaches them; the supervisor sees them raw and holds.
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, PassThrough, RandomSource

from grinding.camera_calibration import CameraCalibrationFor
from grinding.camera_distance import CameraWallDistance
from grinding.cell_model import WRIST_TO_FLANGE_M, MakeArmModel, WallFacePose
from grinding.force_loop import ForceLoop
from grinding.force_sensing import (
    GeometricWallDistance,
    NormalForceEstimate,
    WallForceFilter,
)
from grinding.opspace import ArmKinematics, OperationalSpaceCombiner, PositionLoopSystem
from grinding.safety import COMMAND_PORTS, FiniteGuard, SafetySupervisor
from grinding.scenario import Scenario, ScenarioError
from grinding.trajectory import PathTrajectory, TrajectoryGenerator
from grinding.transition import TransitionSelector
from grinding.wrist_impedance import WristImpedance, WristMomentCompensation

DISTANCE_SOURCES = ("geometric", "camera")
# The camera distance block's outputs that a camera controller exports too.
CAMERA_OUTPUTS = ("D_cam", "distance_valid", "measurement_age_s", "marker_lost_frames",
                  "stop_approach")


def WristToDiscFace(scenario: Scenario) -> float:
    """Distance from the wrist centre to the disc face along the tool axis [m]."""
    return WRIST_TO_FLANGE_M + scenario.tool.ft_sensor_length_m + scenario.tool.tool_length_m


def SeedController(controller: Diagram, root_context, scenario: Scenario) -> None:
    """Seeds the controller's random sources in ``root_context`` from the scenario.

    The geometric distance's noise (if the controller has one) gets the seed
    ``ft_sensor.seed + 1``, so a run is repeatable and its noise independent of
    the F/T sensor's.
    """
    if controller.HasSubsystemNamed("distance_noise"):
        noise = controller.GetSubsystemByName("distance_noise")
        noise.SetRandomContext(noise.GetMyMutableContextFromRoot(root_context),
                               RandomGenerator(scenario.ft_sensor.seed + 1))


def MakePath(scenario: Scenario) -> PathTrajectory:
    """The wrist centre's path: the approach, then the grinding waypoints.

    The disc's targets are the scenario's waypoints on the wall, each
    ``approach_overtravel_m`` behind the face (the force loop, not the path,
    sets the depth); the wrist centre lies ``WristToDiscFace`` in front of
    the disc, along the wall normal (the disc faces the wall).
    """
    task = scenario.task
    X_WP = WallFacePose(scenario.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    L = WristToDiscFace(scenario)
    plant, h = MakeArmModel(scenario)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.radians(scenario.robot.initial_q_deg))
    p0 = plant.CalcRelativeTransform(context, plant.world_frame(), h.wrist_frame).translation()
    targets = [X_WP.multiply([x, y, -task.approach_overtravel_m]) + L * n_W
               for x, y in task.waypoints_m]
    D0 = float((X_WP.inverse().multiply(p0 - L * n_W))[2])
    if D0 <= scenario.transition.D_final_m:
        raise ScenarioError(
            f"scenario field 'robot.initial_q_deg': the disc starts {D0 * 1000:.1f} mm from "
            "the wall; it must start in free space")
    points = np.array([p0] + targets)
    v_max = [task.approach_speed_m_per_s] + [task.v_max_m_per_s] * (len(targets) - 1)
    dwell = [0.1, task.dwell_s] + [0.0] * (len(targets) - 1)
    return PathTrajectory(points, v_max, task.a_max_m_per_s2, task.j_max_m_per_s3, dwell)


def GuardMeasurements(builder: DiagramBuilder, scenario: Scenario, q, v, ft):
    """FiniteGuards after the measurement PassThroughs; returns the guards (q, v, ft)."""
    rate = scenario.control.rate_hz
    guards = []
    for raw, name, size, rate_hz, initial in (
            (q, "q_guard", 7, rate, np.radians(scenario.robot.initial_q_deg)),
            (v, "v_guard", 7, rate, None),
            (ft, "ft_guard", 6, scenario.ft_sensor.rate_hz, None)):
        guard = builder.AddNamedSystem(name, FiniteGuard(size, rate_hz, initial))
        builder.Connect(raw.get_output_port(), guard.get_input_port())
        guards.append(guard)
    return tuple(guards)


def AddSafetySupervisor(builder: DiagramBuilder, scenario: Scenario, raw, signals: dict,
                        commands: dict, reapproach: bool, approach_stop=None):
    """The SafetySupervisor at the end of a controller; exports the commands it sends.

    Args:
        builder: The controller's builder.
        scenario: The scenario (limits, hold impedance).
        raw: The (q, v, ft) PassThroughs of the raw measurements.
        signals: Output ports for F_normal, F_filtered, F_cmd, F_d, D_wall, t_impact,
            t_contact.
        commands: The laws' raw output ports for position_command,
            torque_command, stiffness, damping.
        reapproach: Whether the controller takes hold_path and
            reset_transition (contact loss re-approaches; else it holds).
        approach_stop: The camera's stop_approach port, if any.

    Returns:
        The supervisor; the four commands (in the order torque, position,
        stiffness, damping) and ``safety_status`` are exported.
    """
    sup = builder.AddNamedSystem("safety", SafetySupervisor(scenario, reapproach=reapproach))
    for system, name in zip(raw, ("joint_position_measured", "joint_velocity_estimated",
                                  "ft_wrench_S"), strict=True):
        builder.Connect(system.get_output_port(), sup.GetInputPort(name))
    for name, port in {**signals, **commands}.items():
        builder.Connect(port, sup.GetInputPort(name))
    if approach_stop is not None:
        builder.Connect(approach_stop, sup.GetInputPort("approach_stop"))
    for name in (COMMAND_PORTS[1], COMMAND_PORTS[0], *COMMAND_PORTS[2:], "safety_status"):
        builder.ExportOutput(sup.GetOutputPort(name), name)
    return sup


def MakeController(scenario: Scenario, path: PathTrajectory | None = None,
                   distance: str = "geometric") -> Diagram:
    """Builds the controller diagram for ``scenario`` (ports in the module doc).

    Args:
        scenario: A validated scenario.
        path: The wrist centre's path (default: ``MakePath(scenario)``).
        distance: Source of D_wall: "geometric" (the kinematics and the
            scenario's wall, plus noise) or "camera" (the ArUco marker in the
            ``camera_rgb`` input image, grinding.camera_distance; adds the
            outputs D_cam, distance_valid, measurement_age_s,
            marker_lost_frames, stop_approach).
    """
    if distance not in DISTANCE_SOURCES:
        raise ScenarioError(f"distance must be one of {DISTANCE_SOURCES}, got '{distance}'")
    builder = DiagramBuilder()
    rate = scenario.control.rate_hz
    period = 1.0 / rate
    g = scenario.gains
    task = scenario.task
    path = MakePath(scenario) if path is None else path

    # One exported port per measurement, fanned out to the blocks that use it.
    q = builder.AddNamedSystem("q_measured", PassThrough(7))
    v = builder.AddNamedSystem("v_measured", PassThrough(7))
    ft = builder.AddNamedSystem("ft_measured", PassThrough(6))
    builder.ExportInput(q.get_input_port(), "joint_position_measured")
    builder.ExportInput(v.get_input_port(), "joint_velocity_estimated")
    builder.ExportInput(ft.get_input_port(), "ft_wrench_S")
    raw = (q, v, ft)
    q, v, ft = GuardMeasurements(builder, scenario, *raw)

    kin = builder.AddNamedSystem("kinematics", ArmKinematics(scenario))
    builder.Connect(q.get_output_port(), kin.GetInputPort("q"))
    builder.Connect(v.get_output_port(), kin.GetInputPort("v"))

    traj = builder.AddNamedSystem("trajectory", TrajectoryGenerator(path, rate, hold_input=True))
    pos = builder.AddNamedSystem("position_loop", PositionLoopSystem(g.K_Pr, g.K_Dr))
    for name in ("r_d", "r_d_dot", "r_d_ddot"):
        builder.Connect(traj.GetOutputPort(name), pos.GetInputPort(name))
    builder.Connect(kin.GetOutputPort("p_wrist_W"), pos.GetInputPort("P_res"))
    builder.Connect(kin.GetOutputPort("v_wrist_W"), pos.GetInputPort("V_res"))

    if distance == "camera":
        dist = builder.AddNamedSystem("wall_distance", CameraWallDistance(
            scenario, CameraCalibrationFor(scenario.camera)))
        builder.ExportInput(dist.GetInputPort("camera_rgb"), "camera_rgb")
        builder.Connect(kin.GetOutputPort("p_disc_W"), dist.GetInputPort("p_disc_W"))
        # The tool frame T is welded to S without rotation: R_WT = R_WS.
        builder.Connect(kin.GetOutputPort("R_WS"), dist.GetInputPort("R_WT"))
    else:
        noise = builder.AddNamedSystem(
            "distance_noise", RandomSource(RandomDistribution.kGaussian, 1, period))
        dist = builder.AddNamedSystem("wall_distance", GeometricWallDistance(scenario))
        builder.Connect(kin.GetOutputPort("p_disc_W"), dist.GetInputPort("p_disc_W"))
        builder.Connect(kin.GetOutputPort("tool_axis_W"), dist.GetInputPort("tool_axis_W"))
        builder.Connect(noise.get_output_port(), dist.GetInputPort("noise"))

    force = builder.AddNamedSystem("normal_force", NormalForceEstimate(scenario))
    builder.Connect(ft.get_output_port(), force.GetInputPort("wrench_S"))
    builder.Connect(kin.GetOutputPort("R_WS"), force.GetInputPort("R_WS"))
    builder.Connect(kin.GetOutputPort("v_disc_W"), force.GetInputPort("v_disc_W"))

    tr = scenario.transition
    selector = builder.AddNamedSystem("transition", TransitionSelector(
        tr.S_f_final, tr.D_final_m, tr.D_initial_m, tr.contact_force_N, rate, reset_input=True))
    builder.Connect(dist.GetOutputPort("D_wall"), selector.GetInputPort("D_wall"))
    if distance == "camera":
        builder.Connect(selector.GetOutputPort("t_impact"), dist.GetInputPort("t_impact"))
        for port in CAMERA_OUTPUTS:
            builder.ExportOutput(dist.GetOutputPort(port), port)

    filt = builder.AddNamedSystem("force_filter", WallForceFilter(
        scenario, g.filter_samples, scenario.ft_sensor.rate_hz))
    builder.Connect(force.GetOutputPort("F_wall_W"), filt.GetInputPort("F_wall_W"))
    builder.Connect(filt.GetOutputPort("F_filtered"), selector.GetInputPort("F_normal"))
    loop = builder.AddNamedSystem("force_loop", ForceLoop(
        task.force_N, task.ramp_time_s, task.initial_force_N, g.K_PF,
        g.force_damping_Ns_per_m, rate, window_s=g.filter_samples / scenario.ft_sensor.rate_hz,
        feedback=g.force_feedback))
    builder.Connect(selector.GetOutputPort("t_impact"), loop.GetInputPort("t_impact"))
    builder.Connect(selector.GetOutputPort("t_contact"), loop.GetInputPort("t_contact"))
    builder.Connect(filt.GetOutputPort("F_filtered"), loop.GetInputPort("F_filtered"))
    builder.Connect(force.GetOutputPort("v_normal"), loop.GetInputPort("v_normal"))

    combiner = builder.AddNamedSystem("opspace", OperationalSpaceCombiner(scenario))
    builder.Connect(q.get_output_port(), combiner.GetInputPort("q"))
    builder.Connect(v.get_output_port(), combiner.GetInputPort("v"))
    builder.Connect(pos.GetOutputPort("alpha_v"), combiner.GetInputPort("alpha_v"))
    builder.Connect(selector.GetOutputPort("S_f"), combiner.GetInputPort("S_f"))
    builder.Connect(loop.GetOutputPort("F_cmd"), combiner.GetInputPort("F_cmd"))

    wrist = builder.AddNamedSystem("wrist_impedance", WristImpedance(scenario))
    builder.Connect(q.get_output_port(), wrist.GetInputPort("q"))
    builder.Connect(kin.GetOutputPort("R_WB"), wrist.GetInputPort("R_WB"))

    tau = combiner.GetOutputPort("tau")
    if g.wrist_moment_compensation:
        moment = builder.AddNamedSystem("wrist_moment", WristMomentCompensation())
        builder.Connect(filt.GetOutputPort("F_lateral_W"), moment.GetInputPort("F_lateral_W"))
        for name in ("p_wrist_W", "p_disc_W", "J_w_wrist"):
            builder.Connect(kin.GetOutputPort(name), moment.GetInputPort(name))
        total = builder.AddNamedSystem("tau_total", Adder(2, 7))
        builder.Connect(tau, total.get_input_port(0))
        builder.Connect(moment.GetOutputPort("tau"), total.get_input_port(1))
        tau = total.get_output_port()

    # The commands are sent once per control period and held in between, by
    # the safety supervisor, which replaces them on a trip.
    safety = AddSafetySupervisor(
        builder, scenario, raw,
        {"F_normal": force.GetOutputPort("F_normal"),
         "F_filtered": filt.GetOutputPort("F_filtered"), "F_cmd": loop.GetOutputPort("F_cmd"),
         "F_d": loop.GetOutputPort("F_d"), "D_wall": dist.GetOutputPort("D_wall"),
         "t_impact": selector.GetOutputPort("t_impact"),
         "t_contact": selector.GetOutputPort("t_contact")},
        {"position_command": wrist.GetOutputPort("position_command"), "torque_command": tau,
         "stiffness": wrist.GetOutputPort("stiffness"), "damping": wrist.GetOutputPort("damping")},
        reapproach=True,
        approach_stop=dist.GetOutputPort("stop_approach") if distance == "camera" else None)
    builder.Connect(safety.GetOutputPort("hold_path"), traj.GetInputPort("hold"))
    builder.Connect(safety.GetOutputPort("reset_transition"), selector.GetInputPort("reset"))

    for system, port in ((traj, "r_d"), (traj, "r_d_dot"), (traj, "segment"),
                         (kin, "p_wrist_W"), (kin, "p_disc_W"), (kin, "v_disc_W"),
                         (dist, "D_wall"), (selector, "S_f"), (selector, "S_v"),
                         (selector, "t_impact"), (force, "F_normal"),
                         (filt, "F_filtered"), (loop, "F_d"), (loop, "F_cmd")):
        builder.ExportOutput(system.GetOutputPort(port), port)
    diagram = builder.Build()
    diagram.set_name("grinding_controller")
    return diagram
