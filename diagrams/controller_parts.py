"""The plumbing every controller diagram shares: measurements, guard, supervisor, Eq. 8's
point, the force filter and the wrist-moment torques.

The paper's controller (``grinding.diagrams.smooth_controller``) and the
baselines (``grinding.diagrams.baselines``) take their measurements through
the same guard and send their commands through the same safety supervisor.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import Adder, ConstantVectorSource, PassThrough

from grinding.config import Scenario
from grinding.control.finite_guard import FiniteGuard
from grinding.control.force_sensing import WallForceFilter
from grinding.control.safety import COMMAND_PORTS, SafetySupervisor
from grinding.control.wrist_impedance import WristMomentCompensation
from grinding.framework.selectors import AddSelectors
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import WallFacePose, WristToDiscFace
from grinding.model.kinematics import StartPose

MEASUREMENT_INPUTS = (("q_measured", 7, "joint_position_measured"),
                      ("v_measured", 7, "joint_velocity_estimated"),
                      ("ft_measured", 6, "ft_wrench_S"))


def AddMeasurementInputs(builder: DiagramBuilder) -> tuple[OutputPort, ...]:
    """One exported input per measurement (a PassThrough, fanned out to its readers).

    Returns:
        The raw (q, v, ft) output ports: the supervisor's; the laws read the
        guarded ones (``GuardMeasurements``, and the F/T's own guard in
        ``NormalForceEstimate``).
    """
    raw = []
    for name, size, port in MEASUREMENT_INPUTS:
        through = builder.AddNamedSystem(name, PassThrough(size))
        builder.ExportInput(through.get_input_port(), port)
        raw.append(through.get_output_port())
    return tuple(raw)


def GuardMeasurements(builder: DiagramBuilder, scenario: Scenario, q: OutputPort,
                      v: OutputPort) -> tuple[OutputPort, OutputPort]:
    """q and v through one FiniteGuard (their last finite values); returns the guarded ports.

    One guard for both, at the control rate (one Python callback per tick):
    a tick where either is not finite holds both, as the supervisor's last
    valid state does; before any finite measurement, the initial pose at
    rest. The F/T wrench, sampled faster, is guarded by the block that reads
    it (``grinding.control.force_sensing.WallForceEstimate``).
    """
    initial = np.concatenate([StartPose(scenario), np.zeros(7)])
    guard = builder.AddNamedSystem("measurement_guard", FiniteGuard(
        14, scenario.control.rate_hz, initial, inputs=(("q", 7), ("v", 7))))
    builder.Connect(q, guard.GetInputPort("q"))
    builder.Connect(v, guard.GetInputPort("v"))
    ports = AddSelectors(builder, guard.get_output_port(), (("q", 7), ("v", 7)),
                         name="guarded")
    return ports["q"], ports["v"]


def AddSafetySupervisor(builder: DiagramBuilder, scenario: Scenario, model: ArmModel, raw,
                        signals: dict, commands: dict, reapproach: bool, approach_stop=None):
    """The SafetySupervisor at the end of a controller; exports the commands it sends.

    Args:
        builder: The controller's builder.
        scenario: The scenario (limits, hold impedance).
        model: The controller's arm model.
        raw: The output ports of the raw measurements (q, v, ft).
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
    sup = builder.AddNamedSystem("safety", SafetySupervisor(scenario, model,
                                                            reapproach=reapproach))
    for port, name in zip(raw, ("joint_position_measured", "joint_velocity_estimated",
                                "ft_wrench_S"), strict=True):
        builder.Connect(port, sup.GetInputPort(name))
    for name, port in {**signals, **commands}.items():
        builder.Connect(port, sup.GetInputPort(name))
    if approach_stop is not None:
        builder.Connect(approach_stop, sup.GetInputPort("approach_stop"))
    for name in (COMMAND_PORTS[1], COMMAND_PORTS[0], *COMMAND_PORTS[2:], "safety_status"):
        builder.ExportOutput(sup.GetOutputPort(name), name)
    return sup


def PositionResponse(builder: DiagramBuilder, scenario: Scenario, kin):
    """(P_res, V_res) of Eq. 8 from the kinematics, as ``gains.position_point`` says.

    "disc": the disc face centre, shifted to the wrist centre by the nominal
    lever L n (where the path's r_d is given and h_c acts, Eq. 1), so Eq. 8
    regulates the disc even when the compliant wrist tilts it; "wrist": the
    wrist centre itself. Drake blocks only (a constant and an adder).
    """
    if scenario.gains.position_point == "wrist":
        return kin.GetOutputPort("p_wrist_W"), kin.GetOutputPort("v_wrist_W")
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    lever = builder.AddNamedSystem("disc_to_wrist", ConstantVectorSource(
        WristToDiscFace(scenario) * n_W))
    shifted = builder.AddNamedSystem("disc_position_response", Adder(2, 3))
    builder.Connect(kin.GetOutputPort("p_disc_W"), shifted.get_input_port(0))
    builder.Connect(lever.get_output_port(), shifted.get_input_port(1))
    return shifted.get_output_port(), kin.GetOutputPort("v_disc_W")


def AddWallForceFilter(builder: DiagramBuilder, scenario: Scenario, F_wall_W: OutputPort):
    """The moving average of the wall's force (``gains.filter_samples`` at the F/T's rate;
    the lateral force's own window ``gains.wrist_moment_filter_samples``, 0: the same)."""
    g = scenario.gains
    filt = builder.AddNamedSystem("force_filter", WallForceFilter(
        scenario, g.filter_samples, scenario.ft_sensor.rate_hz,
        g.wrist_moment_filter_samples or None))
    builder.Connect(F_wall_W, filt.GetInputPort("F_wall_W"))
    return filt


def AddWristMoment(builder: DiagramBuilder, scenario: Scenario, filt, kin) -> OutputPort:
    """The wrist-moment compensation's additive torques (7) from the filtered lateral force
    and the kinematics (``gains.wrist_moment_compensation``; the caller adds them)."""
    moment = builder.AddNamedSystem("wrist_moment", WristMomentCompensation(
        scenario.gains.wrist_moment_compensation_fraction))
    builder.Connect(filt.GetOutputPort("F_lateral_W"), moment.GetInputPort("F_lateral_W"))
    for name in ("p_wrist_W", "p_disc_W", "J_w_wrist"):
        builder.Connect(kin.GetOutputPort(name), moment.GetInputPort(name))
    return moment.GetOutputPort("tau")
