"""The paper's controller (Figure 2) as one Drake diagram: ``MakeSmoothController``.

Inputs (what the station, simulated or real, reports):
    joint_position_measured (7), joint_velocity_estimated (7), ft_wrench_S (6),
    camera_rgb (ImageRgba8U; only with distance="camera")
Outputs (the KUKA joint-impedance interface, held at the control rate by the
safety supervisor, grinding.control.safety):
    joint_position_command (7), joint_torque_command (7), joint_stiffness (7),
    joint_damping (7)
    safety_status (6): [mode, reason, trip_time, trips, first_reason,
    first_trip_time] (grinding.control.safety.Mode, Reason)
Outputs for logs and figures (controller-internal signals):
    r_d, r_d_dot (the wrist centre's desired path), segment, p_wrist_W,
    p_disc_W, v_disc_W, D_wall (the transition's: measured, or with
    ``transition.distance_filter_time_s`` the estimate), S_f, S_v, t_impact
    (S_f reaching 1, or the felt contact), t_contact (the felt contact),
    F_normal (raw F_res), F_filtered, F_d, F_cmd; with distance="camera" also D_cam, distance_valid,
    measurement_age_s, marker_lost_frames, stop_approach
Optional inputs (only with ``runtime_inputs=True``; unconnected, the
scenario's values): F_final (1) [N], the force target (ForceLoop's
``F_final``); speed_scale (1) [-], the path's speed as a fraction of the
planned one (TrajectoryGenerator's ``speed_scale``)

Blocks: TrajectoryGenerator -> PositionLoopSystem (Eq. 8) ->
OperationalSpaceCombiner (Eq. 1-6) <- TransitionSelector (Eq. 9-12) <-
GeometricWallDistance or CameraWallDistance; ForceLoop (Eq. 7, 13) <- WallForceFilter
(the moving average of the wall force, normal and lateral) <- NormalForceEstimate;
WristImpedance (Eq. 14); SafetySupervisor (grinding.control.safety) last: the laws'
commands and the raw measurements in, the commands sent out. The laws
see q and v through one FiniteGuard (the last finite value) and the F/T
wrench through NormalForceEstimate's own guard, so a NaN never reaches them;
the supervisor sees them raw and holds.

One arm model (``grinding.model.arm_model.ArmModel``) serves the whole
controller, and ArmKinematics computes the arm's kinematics and dynamics
once per tick for every block. Each block runs at most one Python callback
per tick of its rate (the F/T path at the sensor's, the rest at the
control rate); the position loop, the force filter, the selections and the
memories are Drake's C++ blocks.

Latency: every block between the measurement inputs and the supervisor
answers the tick's inputs at once, so q, v and the F/T sample of a control
tick all reach the commands the supervisor samples at that tick (zero
control periods added; the commands are then held to the next tick).

After building: nothing to set but the seed of the diagram it is part of
(its geometric distance's noise is a RandomSource): one
``SetRandomContext`` of the root diagram, which
``grinding.diagrams.station.InitializeContext`` does.
"""

from __future__ import annotations

from collections.abc import Callable

from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort, System
from pydrake.systems.primitives import Adder, MatrixGain, RandomSource, Saturation

from grinding.config import ContactThreshold, CreepSpeed, Scenario, ScenarioError, TouchForce
from grinding.control.force_loop import ForceLoop
from grinding.control.force_sensing import (
    GeometricWallDistance,
    NormalForceEstimate,
    WallDistanceEstimate,
)
from grinding.control.opspace import ArmKinematics, OperationalSpaceCombiner, PositionLoopSystem
from grinding.control.trajectory import MakePath, PathTrajectory, TrajectoryGenerator
from grinding.control.transition import ApproachSpeedLimit, TransitionSelector
from grinding.control.wrist_impedance import WristImpedance
from grinding.diagrams.controller_parts import (
    AddMeasurementInputs,
    AddSafetySupervisor,
    AddWallForceFilter,
    AddWristMoment,
    GuardMeasurements,
    PositionResponse,
)
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import WallFacePose
from grinding.perception.camera_calibration import CameraCalibrationFor
from grinding.perception.camera_distance import CameraWallDistance

DISTANCE_SOURCES = ("geometric", "camera")
# The camera distance block's outputs that a camera controller exports too.
CAMERA_OUTPUTS = ("D_cam", "distance_valid", "measurement_age_s", "marker_lost_frames",
                  "stop_approach")


# The force loop's ports, which a force law in its place must have (MakeSmoothController).
FORCE_LAW_INPUTS = ("t_impact", "t_contact", "F_filtered", "v_normal")
FORCE_LAW_OUTPUTS = ("F_d", "F_cmd")


def MakeForceLoop(scenario: Scenario, target_input: bool = False,
                  reference_input: bool | None = None) -> ForceLoop:
    """The paper's force loop (Eq. 7, 13) with the scenario's task and gains: the default law.

    F_0 is :func:`grinding.config.TouchForce` (``task.initial_force_N``, or the
    approach schedule's touch force). ``target_input`` declares its optional
    ``F_final`` input, ``reference_input`` its ``v_ref`` (ForceLoop; None:
    with ``transition.approach_schedule``).
    """
    task, g = scenario.task, scenario.gains
    if reference_input is None:
        reference_input = scenario.transition.approach_schedule
    return ForceLoop(
        task.force_N, task.ramp_time_s, TouchForce(scenario), g.K_PF,
        g.force_damping_Ns_per_m, scenario.control.rate_hz,
        window_s=g.filter_samples / scenario.ft_sensor.rate_hz,
        feedback=g.force_feedback, approach_damping=g.approach_damping,
        target_input=target_input, ramp_start=g.force_ramp_start,
        reference_input=reference_input)


def MakeSmoothController(scenario: Scenario, path: PathTrajectory | None = None,
                        distance: str = "geometric", model: ArmModel | None = None, *,
                        force_law: Callable[[Scenario], System] | None = None,
                        runtime_inputs: bool = False) -> Diagram:
    """Builds the controller diagram for ``scenario`` (ports in the module doc).

    Args:
        scenario: A validated scenario.
        path: The wrist centre's path (default: ``MakePath(scenario)``).
        distance: Source of D_wall: "geometric" (the kinematics and the
            scenario's wall, plus noise) or "camera" (the ArUco marker in the
            ``camera_rgb`` input image, grinding.perception.camera_distance; adds the
            outputs D_cam, distance_valid, measurement_age_s,
            marker_lost_frames, stop_approach).
        model: The controller's arm model (default: one built here, the one
            every block gets).
        force_law: Makes the block in the force loop's place (subsystem
            "force_loop") from the scenario: a System with the inputs
            ``FORCE_LAW_INPUTS`` (t_impact, t_contact, F_filtered, v_normal)
            and the outputs ``FORCE_LAW_OUTPUTS`` (F_d, F_cmd), ForceLoop's
            names, sizes 1, positive pressing. None: the paper's
            (:func:`MakeForceLoop`).
        runtime_inputs: Export the optional inputs ``F_final`` and
            ``speed_scale`` (module doc); with a ``force_law``, the law must
            then have an ``F_final`` input too.

    Raises:
        ScenarioError: An unknown distance.
        ValueError: A force law without ForceLoop's ports (the message
            names the port).
    """
    if distance not in DISTANCE_SOURCES:
        raise ScenarioError(f"distance must be one of {DISTANCE_SOURCES}, got '{distance}'")
    builder = DiagramBuilder()
    model = ArmModel(scenario) if model is None else model
    path = MakePath(scenario, model) if path is None else path

    # One exported port per measurement, fanned out to the blocks that use it.
    raw = AddMeasurementInputs(builder)
    q, v = GuardMeasurements(builder, scenario, raw[0], raw[1])
    kin = builder.AddNamedSystem("kinematics", ArmKinematics(model))
    builder.Connect(q, kin.GetInputPort("q"))
    builder.Connect(v, kin.GetInputPort("v"))

    traj, pos = _AddPathAndPositionLoop(builder, scenario, path, kin, runtime_inputs)
    tr = scenario.transition
    selector = builder.AddNamedSystem("transition", TransitionSelector(
        tr.S_f_final, tr.D_final_m, tr.D_initial_m, ContactThreshold(scenario),
        scenario.control.rate_hz, reset_input=True, contact_latch=tr.contact_latch))
    dist = _AddWallDistance(builder, scenario, distance, kin, selector)
    force = _AddNormalForce(builder, scenario, raw, kin)
    D_wall = _ConnectTransitionDistance(builder, scenario, dist, kin, selector, traj)
    filt = AddWallForceFilter(builder, scenario, force.GetOutputPort("F_wall_W"))
    builder.Connect(filt.GetOutputPort("F_filtered"), selector.GetInputPort("F_normal"))
    loop = _AddForceLaw(builder, scenario, force_law, runtime_inputs, traj, selector, force,
                        filt)
    combiner = _AddOpspaceCombiner(builder, scenario, model, kin, pos, selector, loop)
    wrist = _AddWristImpedance(builder, scenario, model, q, kin)
    tau = _TotalTorque(builder, scenario, combiner, filt, kin)

    # The commands are sent once per control period and held in between, by
    # the safety supervisor, which replaces them on a trip.
    stop = dist.GetOutputPort("stop_approach") if distance == "camera" else None
    safety = AddSafetySupervisor(
        builder, scenario, model, raw,
        {"F_normal": force.GetOutputPort("F_normal"),
         "F_filtered": filt.GetOutputPort("F_filtered"), "F_cmd": loop.GetOutputPort("F_cmd"),
         "F_d": loop.GetOutputPort("F_d"), "D_wall": D_wall,
         "t_impact": selector.GetOutputPort("t_impact"),
         "t_contact": selector.GetOutputPort("t_contact")},
        {"position_command": wrist.GetOutputPort("position_command"), "torque_command": tau,
         "stiffness": wrist.GetOutputPort("stiffness"), "damping": wrist.GetOutputPort("damping")},
        reapproach=True, approach_stop=stop)
    builder.Connect(_HoldOrStop(builder, safety.GetOutputPort("hold_path"), stop),
                    traj.GetInputPort("hold"))
    builder.Connect(safety.GetOutputPort("reset_transition"), selector.GetInputPort("reset"))

    for name, port in (
            *((name, traj.GetOutputPort(name)) for name in ("r_d", "r_d_dot", "segment")),
            *((name, kin.GetOutputPort(name)) for name in ("p_wrist_W", "p_disc_W", "v_disc_W")),
            ("D_wall", D_wall),
            *((name, selector.GetOutputPort(name))
              for name in ("S_f", "S_v", "t_impact", "t_contact")),
            ("F_normal", force.GetOutputPort("F_normal")),
            ("F_filtered", filt.GetOutputPort("F_filtered")),
            ("F_d", loop.GetOutputPort("F_d")), ("F_cmd", loop.GetOutputPort("F_cmd"))):
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("grinding_controller")
    return diagram


def _AddPathAndPositionLoop(builder: DiagramBuilder, scenario: Scenario, path: PathTrajectory,
                            kin: System, runtime_inputs: bool) -> tuple[System, System]:
    """Adds the trajectory generator and the position loop (Eq. 8), wired to the kinematics."""
    g, tr = scenario.gains, scenario.transition
    traj = builder.AddNamedSystem("trajectory", TrajectoryGenerator(
        path, scenario.control.rate_hz, hold_input=True, speed_input=runtime_inputs,
        limit_input=tr.approach_schedule))
    pos = builder.AddNamedSystem("position_loop", PositionLoopSystem(g.K_Pr, g.K_Dr))
    for name in ("r_d", "r_d_dot", "r_d_ddot"):
        builder.Connect(traj.GetOutputPort(name), pos.GetInputPort(name))
    P_res, V_res = PositionResponse(builder, scenario, kin)
    builder.Connect(P_res, pos.GetInputPort("P_res"))
    builder.Connect(V_res, pos.GetInputPort("V_res"))
    return traj, pos


def _AddWallDistance(builder: DiagramBuilder, scenario: Scenario, distance: str, kin: System,
                     selector: System) -> System:
    """Adds the D_wall source: the camera's (exporting its input and CAMERA_OUTPUTS) or the
    geometric one with its noise."""
    if distance == "camera":
        dist = builder.AddNamedSystem("wall_distance", CameraWallDistance(
            scenario, CameraCalibrationFor(scenario.camera)))
        builder.ExportInput(dist.GetInputPort("camera_rgb"), "camera_rgb")
        builder.Connect(kin.GetOutputPort("p_disc_W"), dist.GetInputPort("p_disc_W"))
        # The tool frame T is welded to S without rotation: R_WT = R_WS.
        builder.Connect(kin.GetOutputPort("R_WS"), dist.GetInputPort("R_WT"))
        builder.Connect(selector.GetOutputPort("t_impact"), dist.GetInputPort("t_impact"))
        for port in CAMERA_OUTPUTS:
            builder.ExportOutput(dist.GetOutputPort(port), port)
        return dist
    noise = builder.AddNamedSystem("distance_noise", RandomSource(
        RandomDistribution.kGaussian, 1, 1.0 / scenario.control.rate_hz))
    dist = builder.AddNamedSystem("wall_distance", GeometricWallDistance(scenario))
    builder.Connect(kin.GetOutputPort("p_disc_W"), dist.GetInputPort("p_disc_W"))
    builder.Connect(kin.GetOutputPort("tool_axis_W"), dist.GetInputPort("tool_axis_W"))
    builder.Connect(noise.get_output_port(), dist.GetInputPort("noise"))
    return dist


def _AddNormalForce(builder: DiagramBuilder, scenario: Scenario, raw, kin: System) -> System:
    """Adds the normal force estimate from the raw F/T wrench (``raw[2]``) and the kinematics."""
    force = builder.AddNamedSystem("normal_force", NormalForceEstimate(scenario))
    builder.Connect(raw[2], force.GetInputPort("wrench_S"))
    builder.Connect(kin.GetOutputPort("R_WS"), force.GetInputPort("R_WS"))
    builder.Connect(kin.GetOutputPort("v_disc_W"), force.GetInputPort("v_disc_W"))
    return force


def _ConnectTransitionDistance(builder: DiagramBuilder, scenario: Scenario, dist: System,
                               kin: System, selector: System, traj: System) -> OutputPort:
    """Feeds the transition its D_wall (the measured one, or with
    ``transition.distance_filter_time_s`` the estimate) and, with
    ``transition.approach_schedule``, the path its speed limit; returns that D_wall."""
    tr = scenario.transition
    D_wall = dist.GetOutputPort("D_wall")
    if tr.distance_filter_time_s > 0.0:  # ours: fused with the motion
        estimate = builder.AddNamedSystem("wall_distance_estimate", WallDistanceEstimate(
            scenario, tr.distance_filter_time_s, scenario.control.rate_hz))
        builder.Connect(D_wall, estimate.GetInputPort("D_measured"))
        builder.Connect(kin.GetOutputPort("p_disc_W"), estimate.GetInputPort("p_disc_W"))
        builder.Connect(kin.GetOutputPort("tool_axis_W"), estimate.GetInputPort("tool_axis_W"))
        D_wall = estimate.GetOutputPort("D_wall")
    builder.Connect(D_wall, selector.GetInputPort("D_wall"))
    if tr.approach_schedule:  # ours: the path slows to the creep speed near the wall
        limit = builder.AddNamedSystem("approach_speed_limit", ApproachSpeedLimit(
            CreepSpeed(scenario), tr.approach_deceleration_m_per_s2, tr.creep_distance_m))
        builder.Connect(D_wall, limit.GetInputPort("D_wall"))
        builder.Connect(selector.GetOutputPort("t_contact"), limit.GetInputPort("t_contact"))
        builder.Connect(limit.GetOutputPort("speed_limit"), traj.GetInputPort("speed_limit"))
    return D_wall


def _AddForceLaw(builder: DiagramBuilder, scenario: Scenario,
                 force_law: Callable[[Scenario], System] | None, runtime_inputs: bool,
                 traj: System, selector: System, force: System, filt: System) -> System:
    """Adds the force law ("force_loop": the paper's, or ``force_law``'s), checked for
    ForceLoop's ports, with its inputs and (``runtime_inputs``) the exported ones."""
    law = (MakeForceLoop(scenario, target_input=runtime_inputs) if force_law is None
           else force_law(scenario))
    CheckForceLaw(law, target_input=runtime_inputs)
    loop = builder.AddNamedSystem("force_loop", law)
    if runtime_inputs:
        builder.ExportInput(loop.GetInputPort("F_final"), "F_final")
        builder.ExportInput(traj.GetInputPort("speed_scale"), "speed_scale")
    builder.Connect(selector.GetOutputPort("t_impact"), loop.GetInputPort("t_impact"))
    builder.Connect(selector.GetOutputPort("t_contact"), loop.GetInputPort("t_contact"))
    builder.Connect(filt.GetOutputPort("F_filtered"), loop.GetInputPort("F_filtered"))
    builder.Connect(force.GetOutputPort("v_normal"), loop.GetInputPort("v_normal"))
    if scenario.transition.approach_schedule and loop.HasInputPort("v_ref"):
        # The path's speed toward the wall, which the approach's damping is relative to.
        n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
        toward = builder.AddNamedSystem("path_normal_speed", MatrixGain(-n_W.reshape(1, 3)))
        builder.Connect(traj.GetOutputPort("r_d_dot"), toward.get_input_port())
        builder.Connect(toward.get_output_port(), loop.GetInputPort("v_ref"))
    return loop


def _AddOpspaceCombiner(builder: DiagramBuilder, scenario: Scenario, model: ArmModel,
                        kin: System, pos: System, selector: System, loop: System) -> System:
    """Adds the operational-space combiner (Eq. 1-6) of the position and force commands."""
    combiner = builder.AddNamedSystem("opspace", OperationalSpaceCombiner(scenario, model))
    builder.Connect(kin.GetOutputPort("dynamics"), combiner.GetInputPort("dynamics"))
    builder.Connect(pos.GetOutputPort("alpha_v"), combiner.GetInputPort("alpha_v"))
    builder.Connect(selector.GetOutputPort("S_f"), combiner.GetInputPort("S_f"))
    builder.Connect(loop.GetOutputPort("F_cmd"), combiner.GetInputPort("F_cmd"))
    return combiner


def _AddWristImpedance(builder: DiagramBuilder, scenario: Scenario, model: ArmModel,
                       q: OutputPort, kin: System) -> System:
    """Adds the wrist impedance (Eq. 14) on the guarded q and the kinematics."""
    wrist = builder.AddNamedSystem("wrist_impedance", WristImpedance(scenario, model))
    builder.Connect(q, wrist.GetInputPort("q"))
    builder.Connect(kin.GetOutputPort("R_WB"), wrist.GetInputPort("R_WB"))
    if wrist.HasInputPort("w_WB_W"):
        builder.Connect(kin.GetOutputPort("w_WB_W"), wrist.GetInputPort("w_WB_W"))
    return wrist


def _TotalTorque(builder: DiagramBuilder, scenario: Scenario, combiner: System, filt: System,
                 kin: System) -> OutputPort:
    """The combiner's torques, plus (``gains.wrist_moment_compensation``) the wrist moment's."""
    tau = combiner.GetOutputPort("tau")
    if scenario.gains.wrist_moment_compensation:
        total = builder.AddNamedSystem("tau_total", Adder(2, 7))
        builder.Connect(tau, total.get_input_port(0))
        builder.Connect(AddWristMoment(builder, scenario, filt, kin), total.get_input_port(1))
        tau = total.get_output_port()
    return tau


def _HoldOrStop(builder: DiagramBuilder, hold: OutputPort,
                stop: OutputPort | None) -> OutputPort:
    """The path's hold: the supervisor's, or with the camera's stop max(hold, stop)."""
    if stop is None:
        return hold
    # The camera's stop reaches the path on its own tick: max(hold, stop)
    # of two 0/1 signals, in C++.
    either = builder.AddNamedSystem("hold_or_stop", Adder(2, 1))
    builder.Connect(hold, either.get_input_port(0))
    builder.Connect(stop, either.get_input_port(1))
    clip = builder.AddNamedSystem("hold_path", Saturation([0.0], [1.0]))
    builder.Connect(either.get_output_port(), clip.get_input_port())
    return clip.get_output_port()


def CheckForceLaw(law: System, target_input: bool = False) -> None:
    """Raises ValueError unless ``law`` has the force loop's ports (sizes 1; ``F_final`` too
    with ``target_input``)."""
    if not isinstance(law, System):
        raise ValueError(f"force_law must return a Drake System, got {type(law).__name__}")
    needed = [(name, "input") for name in FORCE_LAW_INPUTS + (
        ("F_final",) if target_input else ())] + [(name, "output") for name in FORCE_LAW_OUTPUTS]
    for name, kind in needed:
        has = law.HasInputPort(name) if kind == "input" else law.HasOutputPort(name)
        port = (law.GetInputPort(name) if kind == "input" else law.GetOutputPort(name)
                ) if has else None
        if port is None or port.size() != 1:
            raise ValueError(f"force law '{law.get_name()}': needs a vector {kind} port "
                             f"'{name}' of size 1 (ForceLoop's ports)")
