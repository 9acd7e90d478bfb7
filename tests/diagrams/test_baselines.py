"""grinding.diagrams.baselines: the baselines' controller diagrams (their laws:
tests/control/test_baselines.py)."""

import numpy as np
from pydrake.systems.analysis import Simulator

from conftest import quiet_scenario
from grinding.control.opspace import POSITIONING_JOINTS
from grinding.diagrams.controller import MakeController
from grinding.model.kinematics import StartPose


def _advance(system, context, t):
    simulator = Simulator(system, context)
    simulator.Initialize()
    simulator.AdvanceTo(t)
    return simulator.get_context()


def test_admittance_commands_a_position_controlled_arm():
    s = quiet_scenario(name="Short")
    dut = MakeController(s, controller="admittance")
    context = dut.CreateDefaultContext()
    q0 = StartPose(s)
    dut.GetInputPort("joint_position_measured").FixValue(context, q0 + 0.01)
    dut.GetInputPort("joint_velocity_estimated").FixValue(context, np.zeros(7))
    dut.GetInputPort("ft_wrench_S").FixValue(context, np.zeros(6))
    _advance(dut, context, 0.01)
    idx = list(POSITIONING_JOINTS)
    k = dut.GetOutputPort("joint_stiffness").Eval(context)
    assert np.allclose(k[idx], s.baselines.position_stiffness_Nm_per_rad)
    assert np.allclose(dut.GetOutputPort("joint_damping").Eval(context)[idx],
                       s.baselines.position_damping)
    assert np.allclose(dut.GetOutputPort("joint_torque_command").Eval(context)[idx], 0.0)
    # The setpoints of the positioning joints come from the IK (the path's start, q0), not
    # from the measured joints (q0 + 0.01) that a torque-controlled joint would follow.
    q_cmd = dut.GetOutputPort("joint_position_command").Eval(context)
    assert np.allclose(q_cmd[idx], q0[idx], atol=1e-4)
