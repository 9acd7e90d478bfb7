"""grinding.cell.kuka_driver: KUKA's joint-impedance law, its gravity and Coriolis
compensation and the external torques, as the simulated cell runs them."""

import numpy as np
import pytest
from pydrake.multibody.tree import MultibodyForces

from conftest import quiet_scenario
from grinding.cell.kuka_driver import EmulatedKukaDriver, JointImpedanceTorque
from grinding.model.cell_model import MakeArmModel
from grinding.model.kinematics import StartPose


def test_joint_impedance_law_by_hand():
    q, v = np.full(7, 0.1), np.full(7, -0.2)
    q_cmd, tau_ff = np.full(7, 0.3), np.arange(7.0)
    k, zeta, M = np.full(7, 50.0), np.full(7, 0.5), np.full(7, 2.0)
    g = np.linspace(-1, 1, 7)
    expected = 50 * 0.2 - 2 * 0.5 * np.sqrt(50 * 2.0) * (-0.2) + tau_ff + g
    got = JointImpedanceTorque(q, v, q_cmd, tau_ff, k, zeta, M, g)
    assert np.allclose(got, expected)


def test_driver_compensates_gravity_of_its_model():
    s = quiet_scenario()
    model, handles = MakeArmModel(s)
    effort = np.full(7, 1e4)
    dut = EmulatedKukaDriver(model, handles, effort)
    context = dut.CreateDefaultContext()
    q = StartPose(s)
    v = np.linspace(-0.1, 0.1, 7)
    dut.GetInputPort("state").FixValue(context, np.concatenate([q, v]))
    dut.GetInputPort("position_command").FixValue(context, q + 0.01)
    dut.GetInputPort("torque_command").FixValue(context, np.full(7, 0.5))
    k, zeta = np.full(7, 100.0), np.full(7, 0.7)
    dut.GetInputPort("stiffness").FixValue(context, k)
    dut.GetInputPort("damping").FixValue(context, zeta)
    tau = dut.GetOutputPort("actuation").Eval(context)
    # Independent: gravity compensation from inverse dynamics at zero
    # velocity and acceleration (tau_id = -tau_g), damping from M's diagonal.
    mc = model.CreateDefaultContext()
    model.SetPositions(mc, q)
    forces = MultibodyForces(model)
    model.CalcForceElementsContribution(mc, forces)  # gravity
    g_comp = model.CalcInverseDynamics(mc, np.zeros(7), forces)
    M = model.CalcMassMatrixViaInverseDynamics(mc)
    expected = k * 0.01 - 2 * zeta * np.sqrt(k * np.diag(M)) * v + 0.5 + g_comp
    assert np.allclose(tau, expected)
    # Saturation at the torque limits.
    dut_limited = EmulatedKukaDriver(model, handles, np.full(7, 1.0))
    c2 = dut_limited.CreateDefaultContext()
    for port in ("state", "position_command", "torque_command", "stiffness", "damping"):
        dut_limited.GetInputPort(port).FixValue(c2, dut.GetInputPort(port).Eval(context))
    assert np.allclose(dut_limited.GetOutputPort("actuation").Eval(c2),
                       np.clip(expected, -1.0, 1.0))
    assert np.abs(expected).max() > 1.0  # the clip is exercised


@pytest.mark.parametrize("load", [True, False])
def test_driver_with_gravity_coriolis_adds_its_models_coriolis_torques(load):
    # driver.dynamics: gravity_coriolis: f_dyn holds the model's weight and cancels its
    # Coriolis and centrifugal torques c(q, v) (the KRC's model: the tool with its load data).
    s = quiet_scenario(f"driver.compensate_tool_load={str(load).lower()}")
    full, handles = MakeArmModel(s)
    model, _ = MakeArmModel(s, with_tool=load)  # what the KRC's model holds
    q = StartPose(s)
    v = np.array([0.4, -0.3, 0.2, 0.5, -0.6, 0.7, 0.3])
    taus = {}
    for dynamics in ("gravity", "gravity_coriolis"):
        dut = EmulatedKukaDriver(full, handles, np.full(7, 1e4), dynamics, load_data=load)
        context = dut.CreateDefaultContext()
        dut.GetInputPort("state").FixValue(context, np.concatenate([q, v]))
        for port in ("position_command", "torque_command", "stiffness", "damping"):
            dut.GetInputPort(port).FixValue(context, q if port == "position_command"
                                            else np.zeros(7))
        taus[dynamics] = dut.GetOutputPort("actuation").Eval(context).copy()
    # Independent: inverse dynamics at zero acceleration without gravity is c(q, v).
    mc = model.CreateDefaultContext()
    model.SetPositions(mc, q)
    model.SetVelocities(mc, v)
    c = model.CalcInverseDynamics(mc, np.zeros(7), MultibodyForces(model))
    assert np.linalg.norm(c) > 0.1
    np.testing.assert_allclose(taus["gravity_coriolis"] - taus["gravity"], c, atol=1e-9)
    with pytest.raises(ValueError, match="dynamics"):
        EmulatedKukaDriver(full, handles, np.full(7, 1e4), "full")


def test_driver_reports_the_external_torques_of_contact_and_process_force(rng):
    # Independent: the virtual work of the process wrench (force F and torque M
    # at the disc face centre To) over a joint displacement, by central
    # differences of To's position and of the tool's orientation:
    # dp . F + dtheta . M, dtheta from R(q + h e) R(q - h e)^T.
    from pydrake.math import RotationMatrix

    s = quiet_scenario()
    model, handles = MakeArmModel(s)
    dut = EmulatedKukaDriver(model, handles, np.full(7, 1e4))
    context = dut.CreateDefaultContext()
    q = StartPose(s) + rng.uniform(-0.2, 0.2, 7)
    mc = model.CreateDefaultContext()
    F, M, tau_c = rng.normal(size=3) * 20.0, rng.normal(size=3) * 2.0, rng.normal(size=7)
    for name, value in (("state", np.r_[q, np.zeros(7)]), ("position_command", q),
                        ("torque_command", np.zeros(7)), ("stiffness", np.zeros(7)),
                        ("damping", np.zeros(7)), ("contact_torque", tau_c),
                        ("process_force_W", F), ("process_torque_W", M)):
        dut.GetInputPort(name).FixValue(context, value)

    def pose(qq):
        model.SetPositions(mc, qq)
        return model.CalcRelativeTransform(mc, model.world_frame(), handles.tool_frame)

    h = 1e-6
    work = []
    for e in np.eye(7):
        plus, minus = pose(q + h * e), pose(q - h * e)
        dp = (plus.translation() - minus.translation()) / (2 * h)
        turn = RotationMatrix(plus.rotation().matrix() @ minus.rotation().matrix().T)
        aa = turn.ToAngleAxis()
        dtheta = aa.axis() * aa.angle() / (2 * h)
        work.append(dp @ F + dtheta @ M)
    np.testing.assert_allclose(dut.GetOutputPort("joint_torque_external").Eval(context),
                               tau_c + np.array(work), atol=1e-6)


def test_external_torque_adds_the_process_wrench_through_the_jacobians_transpose():
    from grinding.cell.kuka_driver import ExternalTorque

    J = np.zeros((6, 7))
    J[5, 0] = 2.0  # joint 1 moves To along z at 2 m/s per rad/s
    J[0, 3] = 1.0  # joint 4 turns the tool about x
    tau = ExternalTorque(np.arange(7.0), J, np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.0, -3.0]))
    expected = np.arange(7.0)
    expected[0] += 2.0 * -3.0  # the force's work along z
    expected[3] += 0.5  # the torque's about x
    np.testing.assert_allclose(tau, expected)
