"""The baseline controllers as diagrams with exactly the paper's controller's ports.

``grinding.diagrams.controller.MakeController(scenario, controller=name)``
builds any of ``grinding.control.baselines.CONTROLLER_NAMES``: ``smooth`` is
``grinding.diagrams.smooth_controller.MakeSmoothController``; the three baselines below export the
same inputs and outputs in the same order (``BuildClosedLoop`` and the logger
cannot tell them apart). They reuse the paper's blocks for everything but the
law that differs, so the comparison isolates that law:

- the same measurement front end: ArmKinematics, TrajectoryGenerator (the same
  path), GeometricWallDistance (logged; only the smooth transition uses it),
  NormalForceEstimate and the WallForceFilter (the moving average);
- the same contact signal and threshold as the smooth transition: the filtered
  normal force against ``transition.contact_force_N`` (:class:`ContactSwitch`);
- the same wrist: WristImpedance (Eq. 14) on joints 5-7, E1 held stiff, and
  (``gains.wrist_moment_compensation``) the same additive wrist torques
  against the lateral force's moment.

``hard-switch``: PositionLoopSystem, ForceLoop and OperationalSpaceCombiner
with the paper's gains, S_f from ContactSwitch instead of TransitionSelector.

``impedance``: WallClampedReference -> CartesianImpedance (tau on joints 1, 2,
4). Log outputs: F_d is the steady-state force the setpoint's depth behind the
wall asks for, F_cmd the commanded normal force; S_f/S_v/t_impact report the
contact switch.

``admittance``: NormalAdmittance -> ResolvedRateIK -> the joint setpoints of
joints 1, 2, 4, held by ``baselines.position_stiffness_Nm_per_rad``; no
additive torque on them. F_d (= F_cmd) is Eq. 13's ramp from the detected
contact.

Like the smooth controller, each takes one arm model (``ArmModel``, built by
``MakeController``) for all its blocks, runs one Python callback per block
and tick, and needs nothing after building but the one ``SetRandomContext``
of the diagram it is part of (``grinding.diagrams.station.InitializeContext``).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
    RandomSource,
)

from grinding.config import ContactThreshold, Scenario
from grinding.control.baselines import (
    CartesianImpedance,
    ContactSwitch,
    NormalAdmittance,
    ResolvedRateIK,
    WallClampedReference,
)
from grinding.control.force_sensing import (
    GeometricWallDistance,
    NormalForceEstimate,
)
from grinding.control.opspace import (
    POSITIONING_JOINTS,
    ArmKinematics,
    OperationalSpaceCombiner,
    PositionLoopSystem,
)
from grinding.control.trajectory import (
    ApproachDepth,
    MakePath,
    PathTrajectory,
    TrajectoryGenerator,
)
from grinding.control.wrist_impedance import WristImpedance
from grinding.diagrams.controller_parts import (
    AddMeasurementInputs,
    AddSafetySupervisor,
    AddWallForceFilter,
    AddWristMoment,
    GuardMeasurements,
    PositionResponse,
)
from grinding.diagrams.smooth_controller import MakeForceLoop
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import ContactCompliance, WallFacePose, WristToDiscFace


def _FrontEnd(builder: DiagramBuilder, scenario: Scenario, path: PathTrajectory, model):
    """The measurement side every controller shares, wired as in MakeSmoothController."""
    period = 1.0 / scenario.control.rate_hz
    f = SimpleNamespace()
    raw = AddMeasurementInputs(builder)
    f.raw = raw  # the safety supervisor's; the laws see the guarded ones
    f.q, f.v = GuardMeasurements(builder, scenario, raw[0], raw[1])

    f.kin = builder.AddNamedSystem("kinematics", ArmKinematics(model))
    builder.Connect(f.q, f.kin.GetInputPort("q"))
    builder.Connect(f.v, f.kin.GetInputPort("v"))
    f.traj = builder.AddNamedSystem(
        "trajectory", TrajectoryGenerator(path, scenario.control.rate_hz))

    noise = builder.AddNamedSystem(
        "distance_noise", RandomSource(RandomDistribution.kGaussian, 1, period))
    f.dist = builder.AddNamedSystem("wall_distance", GeometricWallDistance(scenario))
    builder.Connect(f.kin.GetOutputPort("p_disc_W"), f.dist.GetInputPort("p_disc_W"))
    builder.Connect(f.kin.GetOutputPort("tool_axis_W"), f.dist.GetInputPort("tool_axis_W"))
    builder.Connect(noise.get_output_port(), f.dist.GetInputPort("noise"))

    f.force = builder.AddNamedSystem("normal_force", NormalForceEstimate(scenario))
    builder.Connect(raw[2], f.force.GetInputPort("wrench_S"))
    builder.Connect(f.kin.GetOutputPort("R_WS"), f.force.GetInputPort("R_WS"))
    builder.Connect(f.kin.GetOutputPort("v_disc_W"), f.force.GetInputPort("v_disc_W"))
    f.filt = AddWallForceFilter(builder, scenario, f.force.GetOutputPort("F_wall_W"))

    # The contact signal and threshold of the smooth transition's latch.
    f.switch = builder.AddNamedSystem("contact_switch", ContactSwitch(
        ContactThreshold(scenario), scenario.control.rate_hz))
    builder.Connect(f.filt.GetOutputPort("F_filtered"), f.switch.GetInputPort("F_normal"))

    f.wrist = builder.AddNamedSystem("wrist_impedance", WristImpedance(scenario, model))
    builder.Connect(f.q, f.wrist.GetInputPort("q"))
    builder.Connect(f.kin.GetOutputPort("R_WB"), f.wrist.GetInputPort("R_WB"))
    if f.wrist.HasInputPort("w_WB_W"):
        builder.Connect(f.kin.GetOutputPort("w_WB_W"), f.wrist.GetInputPort("w_WB_W"))
    # The wrist's additive torques, as smooth's.
    f.wrist_tau = (AddWristMoment(builder, scenario, f.filt, f.kin)
                   if scenario.gains.wrist_moment_compensation else None)
    f.model = model
    return f


def _Finish(builder: DiagramBuilder, scenario: Scenario, f, tau, position, stiffness, damping,
            F_d, F_cmd, name: str) -> Diagram:
    """Holds the commands, exports every port in MakeController's order, builds.

    The safety supervisor holds the commands (as MakeController's does); the
    baselines' paths cannot pause, so a contact loss holds.
    """
    if f.wrist_tau is not None:
        total = builder.AddNamedSystem("tau_total", Adder(2, 7))
        builder.Connect(tau, total.get_input_port(0))
        builder.Connect(f.wrist_tau, total.get_input_port(1))
        tau = total.get_output_port()
    AddSafetySupervisor(
        builder, scenario, f.model, f.raw,
        {"F_normal": f.force.GetOutputPort("F_normal"),
         "F_filtered": f.filt.GetOutputPort("F_filtered"), "F_cmd": F_cmd, "F_d": F_d,
         "D_wall": f.dist.GetOutputPort("D_wall"), "t_impact": f.switch.GetOutputPort("t_impact"),
         "t_contact": f.switch.GetOutputPort("t_contact")},
        {"position_command": position, "torque_command": tau, "stiffness": stiffness,
         "damping": damping}, reapproach=False)
    for port_name, port in (
            ("r_d", f.traj.GetOutputPort("r_d")), ("r_d_dot", f.traj.GetOutputPort("r_d_dot")),
            ("segment", f.traj.GetOutputPort("segment")),
            ("p_wrist_W", f.kin.GetOutputPort("p_wrist_W")),
            ("p_disc_W", f.kin.GetOutputPort("p_disc_W")),
            ("v_disc_W", f.kin.GetOutputPort("v_disc_W")),
            ("D_wall", f.dist.GetOutputPort("D_wall")), ("S_f", f.switch.GetOutputPort("S_f")),
            ("S_v", f.switch.GetOutputPort("S_v")),
            ("t_impact", f.switch.GetOutputPort("t_impact")),
            ("t_contact", f.switch.GetOutputPort("t_contact")),
            ("F_normal", f.force.GetOutputPort("F_normal")),
            ("F_filtered", f.filt.GetOutputPort("F_filtered")), ("F_d", F_d), ("F_cmd", F_cmd)):
        builder.ExportOutput(port, port_name)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def MakeHardSwitchController(scenario: Scenario, path: PathTrajectory | None = None,
                             model: ArmModel | None = None) -> Diagram:
    """Hybrid position/force control whose S_f steps 0 -> 1 at the detected contact."""
    builder = DiagramBuilder()
    model = ArmModel(scenario) if model is None else model
    path = MakePath(scenario, model) if path is None else path
    g = scenario.gains
    f = _FrontEnd(builder, scenario, path, model)
    pos = builder.AddNamedSystem("position_loop", PositionLoopSystem(g.K_Pr, g.K_Dr))
    for name in ("r_d", "r_d_dot", "r_d_ddot"):
        builder.Connect(f.traj.GetOutputPort(name), pos.GetInputPort(name))
    P_res, V_res = PositionResponse(builder, scenario, f.kin)
    builder.Connect(P_res, pos.GetInputPort("P_res"))
    builder.Connect(V_res, pos.GetInputPort("V_res"))
    # The smooth controller's force law (its F_0, ramp start and feedback); S_f is 0
    # before the switch, so the approach's damping reference (v_ref) has no use here.
    loop = builder.AddNamedSystem("force_loop", MakeForceLoop(scenario, reference_input=False))
    builder.Connect(f.switch.GetOutputPort("t_impact"), loop.GetInputPort("t_impact"))
    builder.Connect(f.switch.GetOutputPort("t_contact"), loop.GetInputPort("t_contact"))
    builder.Connect(f.filt.GetOutputPort("F_filtered"), loop.GetInputPort("F_filtered"))
    builder.Connect(f.force.GetOutputPort("v_normal"), loop.GetInputPort("v_normal"))
    combiner = builder.AddNamedSystem("opspace", OperationalSpaceCombiner(scenario, model))
    builder.Connect(f.kin.GetOutputPort("dynamics"), combiner.GetInputPort("dynamics"))
    builder.Connect(pos.GetOutputPort("alpha_v"), combiner.GetInputPort("alpha_v"))
    builder.Connect(f.switch.GetOutputPort("S_f"), combiner.GetInputPort("S_f"))
    builder.Connect(loop.GetOutputPort("F_cmd"), combiner.GetInputPort("F_cmd"))
    return _Finish(builder, scenario, f, combiner.GetOutputPort("tau"),
                   f.wrist.GetOutputPort("position_command"), f.wrist.GetOutputPort("stiffness"),
                   f.wrist.GetOutputPort("damping"), loop.GetOutputPort("F_d"),
                   loop.GetOutputPort("F_cmd"), "grinding_controller_hard_switch")


def MakeImpedanceController(scenario: Scenario, path: PathTrajectory | None = None,
                            model: ArmModel | None = None) -> Diagram:
    """Constant-gain Cartesian impedance pressing with a setpoint behind the wall."""
    builder = DiagramBuilder()
    model = ArmModel(scenario) if model is None else model
    path = MakePath(scenario, model) if path is None else path
    b = scenario.baselines
    X_WP = WallFacePose(scenario.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    f = _FrontEnd(builder, scenario, path, model)
    ref = builder.AddNamedSystem("wall_clamped_setpoint", WallClampedReference(
        X_WP.translation(), n_W, WristToDiscFace(scenario), b.impedance_stiffness_N_per_m,
        scenario.task.force_N, ApproachDepth(scenario.task), ContactCompliance(scenario)))
    builder.Connect(f.traj.GetOutputPort("r_d"), ref.GetInputPort("r_d"))
    builder.Connect(f.traj.GetOutputPort("r_d_dot"), ref.GetInputPort("r_d_dot"))
    imp = builder.AddNamedSystem("cartesian_impedance", CartesianImpedance(
        model, n_W, b.impedance_stiffness_N_per_m, b.impedance_damping_Ns_per_m))
    builder.Connect(f.kin.GetOutputPort("dynamics"), imp.GetInputPort("dynamics"))
    builder.Connect(ref.GetOutputPort("r_ref"), imp.GetInputPort("r_ref"))
    builder.Connect(ref.GetOutputPort("r_ref_dot"), imp.GetInputPort("r_ref_dot"))
    P_res, V_res = PositionResponse(builder, scenario, f.kin)
    builder.Connect(P_res, imp.GetInputPort("P_res"))
    builder.Connect(V_res, imp.GetInputPort("V_res"))
    return _Finish(builder, scenario, f, imp.GetOutputPort("tau"),
                   f.wrist.GetOutputPort("position_command"), f.wrist.GetOutputPort("stiffness"),
                   f.wrist.GetOutputPort("damping"), ref.GetOutputPort("F_d"),
                   imp.GetOutputPort("F_cmd"), "grinding_controller_impedance")


def MakeAdmittanceController(scenario: Scenario, path: PathTrajectory | None = None,
                             model: ArmModel | None = None) -> Diagram:
    """Admittance on the wall normal over a position-controlled arm (joint setpoints by IK)."""
    builder = DiagramBuilder()
    model = ArmModel(scenario) if model is None else model
    path = MakePath(scenario, model) if path is None else path
    b, task = scenario.baselines, scenario.task
    rate = scenario.control.rate_hz
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    f = _FrontEnd(builder, scenario, path, model)
    adm = builder.AddNamedSystem("normal_admittance", NormalAdmittance(
        n_W, b.admittance_mass_kg, b.admittance_damping_Ns_per_m, task.force_N,
        task.ramp_time_s, task.initial_force_N, rate))
    builder.Connect(f.traj.GetOutputPort("r_d"), adm.GetInputPort("r_d"))
    builder.Connect(f.filt.GetOutputPort("F_filtered"), adm.GetInputPort("F_filtered"))
    builder.Connect(f.switch.GetOutputPort("t_impact"), adm.GetInputPort("t_impact"))
    ik = builder.AddNamedSystem("inverse_kinematics", ResolvedRateIK(model, b.ik_damping_m,
                                                                      rate))
    builder.Connect(adm.GetOutputPort("r_ref"), ik.GetInputPort("r_ref"))

    # Joint setpoints: the IK's on joints 1, 2, 4, the wrist impedance's elsewhere.
    idx = list(POSITIONING_JOINTS)
    keep = np.eye(7)
    keep[idx, idx] = 0.0
    place = np.zeros((7, 3))
    place[idx, range(3)] = 1.0
    mux = builder.AddNamedSystem("setpoint_mux", Multiplexer([7, 3]))
    builder.Connect(f.wrist.GetOutputPort("position_command"), mux.get_input_port(0))
    builder.Connect(ik.GetOutputPort("q_cmd"), mux.get_input_port(1))
    merge = builder.AddNamedSystem("setpoint_merge", MatrixGain(np.hstack([keep, place])))
    builder.Connect(mux.get_output_port(), merge.get_input_port())
    gains = {}
    for name, value in (("stiffness", b.position_stiffness_Nm_per_rad),
                        ("damping", b.position_damping)):
        extra = np.zeros(7)
        extra[idx] = value
        source = builder.AddNamedSystem(f"position_{name}", ConstantVectorSource(extra))
        add = builder.AddNamedSystem(f"{name}_sum", Adder(2, 7))
        builder.Connect(f.wrist.GetOutputPort(name), add.get_input_port(0))
        builder.Connect(source.get_output_port(), add.get_input_port(1))
        gains[name] = add.get_output_port()
    no_torque = builder.AddNamedSystem("no_torque", ConstantVectorSource(np.zeros(7)))
    return _Finish(builder, scenario, f, no_torque.get_output_port(), merge.get_output_port(),
                   gains["stiffness"], gains["damping"], adm.GetOutputPort("F_d"),
                   adm.GetOutputPort("F_cmd"), "grinding_controller_admittance")
