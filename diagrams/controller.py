"""The paper's controller (Figure 2) as one Drake diagram.

Inputs (what the station, simulated or real, reports):
    joint_position_measured (7), joint_velocity_estimated (7), ft_wrench_S (6)
Outputs (the KUKA joint-impedance interface, held at the control rate):
    joint_position_command (7), joint_torque_command (7), joint_stiffness (7),
    joint_damping (7)
Outputs for logs and figures (controller-internal signals):
    r_d, r_d_dot (the wrist centre's desired path), segment, p_wrist_W,
    p_disc_W, v_disc_W, D_wall, S_f, S_v, t_impact, F_normal (raw F_res),
    F_filtered, F_d, F_cmd

Blocks: TrajectoryGenerator -> PositionLoopSystem (Eq. 8) ->
OperationalSpaceCombiner (Eq. 1-6) <- TransitionSelector (Eq. 9-12) <-
GeometricWallDistance; ForceLoop (Eq. 7, 13) <- MovingAverageFilter <-
NormalForceEstimate; WristImpedance (Eq. 14).
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, PassThrough, RandomSource, ZeroOrderHold

from grinding.cell_model import WRIST_TO_FLANGE_M, MakeArmModel, WallFacePose
from grinding.force_loop import ForceLoop, MovingAverageFilter
from grinding.force_sensing import GeometricWallDistance, NormalForceEstimate
from grinding.opspace import ArmKinematics, OperationalSpaceCombiner, PositionLoopSystem
from grinding.scenario import Scenario, ScenarioError
from grinding.trajectory import PathTrajectory, TrajectoryGenerator
from grinding.transition import TransitionSelector
from grinding.wrist_impedance import WristImpedance, WristMomentCompensation


def WristToDiscFace(scenario: Scenario) -> float:
    """Distance from the wrist centre to the disc face along the tool axis [m]."""
    return WRIST_TO_FLANGE_M + scenario.tool.ft_sensor_length_m + scenario.tool.tool_length_m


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


def MakeController(scenario: Scenario, path: PathTrajectory | None = None) -> Diagram:
    """Builds the controller diagram for ``scenario`` (ports in the module doc)."""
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

    kin = builder.AddNamedSystem("kinematics", ArmKinematics(scenario))
    builder.Connect(q.get_output_port(), kin.GetInputPort("q"))
    builder.Connect(v.get_output_port(), kin.GetInputPort("v"))

    traj = builder.AddNamedSystem("trajectory", TrajectoryGenerator(path, rate))
    pos = builder.AddNamedSystem("position_loop", PositionLoopSystem(g.K_Pr, g.K_Dr))
    for name in ("r_d", "r_d_dot", "r_d_ddot"):
        builder.Connect(traj.GetOutputPort(name), pos.GetInputPort(name))
    builder.Connect(kin.GetOutputPort("p_wrist_W"), pos.GetInputPort("P_res"))
    builder.Connect(kin.GetOutputPort("v_wrist_W"), pos.GetInputPort("V_res"))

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
        tr.S_f_final, tr.D_final_m, tr.D_initial_m, tr.contact_force_N, rate))
    builder.Connect(dist.GetOutputPort("D_wall"), selector.GetInputPort("D_wall"))

    filt = builder.AddNamedSystem(
        "force_filter", MovingAverageFilter(g.filter_samples, scenario.ft_sensor.rate_hz))
    builder.Connect(force.GetOutputPort("F_normal"), filt.GetInputPort("F_measured"))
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
        lateral = builder.AddNamedSystem("lateral_force_filter", MovingAverageFilter(
            g.filter_samples, scenario.ft_sensor.rate_hz, size=3))
        builder.Connect(force.GetOutputPort("F_lateral_W"), lateral.GetInputPort("F_measured"))
        moment = builder.AddNamedSystem("wrist_moment", WristMomentCompensation())
        builder.Connect(lateral.GetOutputPort("F_filtered"), moment.GetInputPort("F_lateral_W"))
        for name in ("p_wrist_W", "p_disc_W", "J_w_wrist"):
            builder.Connect(kin.GetOutputPort(name), moment.GetInputPort(name))
        total = builder.AddNamedSystem("tau_total", Adder(2, 7))
        builder.Connect(tau, total.get_input_port(0))
        builder.Connect(moment.GetOutputPort("tau"), total.get_input_port(1))
        tau = total.get_output_port()

    # The commands are sent once per control period and held in between.
    for name, port in (("joint_torque_command", tau),
                       ("joint_position_command", wrist.GetOutputPort("position_command"))):
        hold = builder.AddNamedSystem(name + "_hold", ZeroOrderHold(period, 7))
        builder.Connect(port, hold.get_input_port())
        builder.ExportOutput(hold.get_output_port(), name)
    builder.ExportOutput(wrist.GetOutputPort("stiffness"), "joint_stiffness")
    builder.ExportOutput(wrist.GetOutputPort("damping"), "joint_damping")

    for system, port in ((traj, "r_d"), (traj, "r_d_dot"), (traj, "segment"),
                         (kin, "p_wrist_W"), (kin, "p_disc_W"), (kin, "v_disc_W"),
                         (dist, "D_wall"), (selector, "S_f"), (selector, "S_v"),
                         (selector, "t_impact"), (force, "F_normal"),
                         (filt, "F_filtered"), (loop, "F_d"), (loop, "F_cmd")):
        builder.ExportOutput(system.GetOutputPort(port), port)
    diagram = builder.Build()
    diagram.set_name("grinding_controller")
    return diagram
