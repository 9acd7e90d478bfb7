"""Tests of the operational-space control (Eq. 1-8), the wrist impedance (Eq. 14)
and the normal-force / wall-distance estimates, against independent computations."""

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces
from pydrake.systems.analysis import Simulator

from conftest import WithArmKinematics, quiet_scenario
from grinding.control.force_sensing import (
    G_W,
    DiscWallDistance,
    LateralForce,
    NormalForce,
    NormalForceEstimate,
    WallForceFilter,
)
from grinding.control.opspace import (
    POSITIONING_JOINTS,
    ArmKinematics,
    HybridForce,
    HybridForceOnNormal,
    OperationalBias,
    OperationalSpaceCombiner,
    PositionLoop,
    PositionLoopSystem,
    SaturateTorque,
    SelectionMatrices,
    TaskSpaceInertia,
)
from grinding.control.wrist_impedance import (
    SphericalWristAngles,
    WristAxisAngles,
    WristImpedance,
    WristMomentCompensation,
    WristMomentTorques,
)
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import (
    DesiredToolOrientation,
    JointLimits,
    MakeArmModel,
    WallFacePose,
)
from grinding.model.kinematics import StartPose

IDX = np.array(POSITIONING_JOINTS)
OTHERS = np.array([j for j in range(7) if j not in POSITIONING_JOINTS])
G = 9.81


# --- Helpers: independent kinematics and dynamics ---------------------------


@pytest.fixture(scope="module")
def scenario():
    return quiet_scenario()


@pytest.fixture(scope="module")
def model(scenario):
    plant, handles = MakeArmModel(scenario)
    return plant, handles, plant.CreateDefaultContext()


def q0_of(scenario):
    return StartPose(scenario)


def wrist_position(plant, handles, context, q):
    plant.SetPositions(context, q)
    return plant.CalcRelativeTransform(
        context, plant.world_frame(), handles.wrist_frame).translation().copy()


def fd_jacobian(plant, handles, context, q, h=1e-6):
    """3x3 Jacobian of the wrist centre w.r.t. joints (0, 1, 3), by central differences."""
    J = np.zeros((3, 3))
    for col, j in enumerate(IDX):
        dq = np.zeros(7)
        dq[j] = h
        J[:, col] = (wrist_position(plant, handles, context, q + dq)
                     - wrist_position(plant, handles, context, q - dq)) / (2 * h)
    plant.SetPositions(context, q)
    return J


def drake_jacobian(plant, handles, context, q):
    plant.SetPositions(context, q)
    world = plant.world_frame()
    return plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, handles.wrist_frame, np.zeros(3), world, world)


def reduced_mass_matrix(plant, context, q):
    plant.SetPositions(context, q)
    plant.SetVelocities(context, np.zeros(7))
    return plant.CalcMassMatrixViaInverseDynamics(context)[np.ix_(IDX, IDX)]


def coriolis_by_inverse_dynamics(plant, context, q, v):
    """C(q, v): inverse dynamics at vdot = 0 without any applied force (no gravity)."""
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    return plant.CalcInverseDynamics(context, np.zeros(7), MultibodyForces(plant))


def positioning_velocity(values):
    v = np.zeros(7)
    v[IDX] = values
    return v


def eval_combiner(scenario, q, v, alpha_v, S_f, F_cmd):
    """The combiner's tau, its dynamics from ArmKinematics of q, v (as in the controller)."""
    model = ArmModel(scenario)
    dut = WithArmKinematics(model, OperationalSpaceCombiner(scenario, model))
    ctx = dut.CreateDefaultContext()
    dut.GetInputPort("q").FixValue(ctx, q)
    dut.GetInputPort("v").FixValue(ctx, v)
    dut.GetInputPort("alpha_v").FixValue(ctx, alpha_v)
    dut.GetInputPort("S_f").FixValue(ctx, [S_f])
    dut.GetInputPort("F_cmd").FixValue(ctx, [F_cmd])
    return dut.GetOutputPort("tau").Eval(ctx)


# --- TaskSpaceInertia (Eq. 2) ------------------------------------------------


def test_drake_jacobian_matches_finite_difference(scenario, model):
    plant, handles, context = model
    q = q0_of(scenario)
    J = drake_jacobian(plant, handles, context, q)
    np.testing.assert_allclose(J[:, IDX], fd_jacobian(plant, handles, context, q), atol=1e-8)


def test_a_shared_jacobian_inverse_gives_the_same_lambda_and_mu(rng):
    """The combiner passes one J^-1 to both: the results are those without it."""
    J = rng.normal(size=(3, 3)) + 2.0 * np.eye(3)
    A = rng.normal(size=(3, 3))
    H = A @ A.T + np.eye(3)
    c, Jdot_qdot, g = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    J_inv = np.linalg.inv(J)
    Lambda = TaskSpaceInertia(J, H)
    np.testing.assert_allclose(Lambda, np.linalg.inv(J @ np.linalg.solve(H, J.T)), rtol=1e-9)
    np.testing.assert_allclose(TaskSpaceInertia(J, H, J_inv), Lambda, rtol=1e-9)
    mu = OperationalBias(J, Lambda, c, Jdot_qdot, g)
    np.testing.assert_allclose(OperationalBias(J, Lambda, c, Jdot_qdot, g, J_inv), mu,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mu, np.linalg.solve(J.T, c + g) - Lambda @ Jdot_qdot,
                               rtol=1e-9, atol=1e-12)


def test_task_space_inertia_maps_force_to_acceleration(scenario, model, rng):
    plant, handles, context = model
    q = q0_of(scenario)
    J = fd_jacobian(plant, handles, context, q)
    H = reduced_mass_matrix(plant, context, q)
    Lambda = TaskSpaceInertia(J, H)
    H_inv = np.linalg.inv(H)
    for _ in range(5):
        f = rng.normal(size=3) * 20.0
        # A force f at the wrist of the reduced arm at rest: qddot = H^-1 J^T f,
        # the wrist accelerates by a = J qddot = Lambda^-1 f.
        a = J @ H_inv @ J.T @ f
        np.testing.assert_allclose(np.linalg.lstsq(Lambda, f, rcond=None)[0], a, rtol=1e-7,
                                   atol=1e-9)
        np.testing.assert_allclose(Lambda @ a, f, rtol=1e-7, atol=1e-7)


def test_task_space_inertia_spd_and_kinetic_energy(scenario, model, rng):
    plant, handles, context = model
    q = q0_of(scenario)
    J = fd_jacobian(plant, handles, context, q)
    Lambda = TaskSpaceInertia(J, reduced_mass_matrix(plant, context, q))
    np.testing.assert_allclose(Lambda, Lambda.T, rtol=1e-9, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(0.5 * (Lambda + Lambda.T)) > 0.0)
    # Physical meaning: moving the wrist at xdot with the positioning joints only
    # (qdot = J^-1 xdot) costs the kinetic energy 1/2 xdot^T Lambda xdot.
    for _ in range(3):
        xdot = rng.normal(size=3) * 0.3
        plant.SetPositions(context, q)
        plant.SetVelocities(context, positioning_velocity(np.linalg.solve(J, xdot)))
        assert plant.CalcKineticEnergy(context) == pytest.approx(
            0.5 * xdot @ Lambda @ xdot, rel=1e-7)


# --- OperationalBias (Eq. 3-5) ----------------------------------------------


def test_bias_term_matches_inverse_dynamics(scenario, model):
    plant, _, context = model
    q = q0_of(scenario)
    v = positioning_velocity([0.4, -0.3, 0.5])
    c_id = coriolis_by_inverse_dynamics(plant, context, q, v)
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    c = plant.CalcBiasTerm(context)
    assert np.linalg.norm(c[IDX]) > 1e-3  # Not trivially zero.
    np.testing.assert_allclose(c, c_id, rtol=1e-9, atol=1e-10)


def test_bias_acceleration_matches_finite_difference(scenario, model):
    plant, handles, context = model
    q = q0_of(scenario)
    v = positioning_velocity([0.4, -0.3, 0.5])
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    world = plant.world_frame()
    Jdot_qdot = plant.CalcBiasTranslationalAcceleration(
        context, JacobianWrtVariable.kV, handles.wrist_frame, np.zeros(3), world, world)[:, 0]
    h = 1e-5
    fd = (drake_jacobian(plant, handles, context, q + h * v) @ v
          - drake_jacobian(plant, handles, context, q - h * v) @ v) / (2 * h)
    assert np.linalg.norm(fd) > 1e-3
    np.testing.assert_allclose(Jdot_qdot, fd, atol=1e-8)


def test_operational_bias_satisfies_its_definition(scenario, model):
    plant, handles, context = model
    q = q0_of(scenario)
    v = positioning_velocity([0.4, -0.3, 0.5])
    J = fd_jacobian(plant, handles, context, q)
    Lambda = TaskSpaceInertia(J, reduced_mass_matrix(plant, context, q))
    c = coriolis_by_inverse_dynamics(plant, context, q, v)[IDX]
    h = 1e-5
    Jdot_qdot = (fd_jacobian(plant, handles, context, q + h * v) @ v[IDX]
                 - fd_jacobian(plant, handles, context, q - h * v) @ v[IDX]) / (2 * h)
    mu = OperationalBias(J, Lambda, c, Jdot_qdot, np.zeros(3))
    # J^T mu = c - J^T Lambda Jdot qdot (with g = 0).
    np.testing.assert_allclose(J.T @ mu, c - J.T @ Lambda @ Jdot_qdot, rtol=1e-7, atol=1e-9)
    # The gravity term enters as J^T (mu(g) - mu(0)) = g.
    g = np.array([3.0, -7.0, 1.5])
    mu_g = OperationalBias(J, Lambda, c, Jdot_qdot, g)
    np.testing.assert_allclose(J.T @ (mu_g - mu), g, rtol=1e-9, atol=1e-9)


# --- HybridForce, SelectionMatrices, PositionLoop, SaturateTorque ---------------


def test_hybrid_force_on_the_normal_is_eq1_with_the_selection_matrices(rng):
    A = rng.normal(size=(3, 3))
    Lambda, alpha, mu = A @ A.T + np.eye(3), rng.normal(size=3), rng.normal(size=3)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    for s_f, F in ((0.0, 30.0), (0.37, 55.0), (1.0, 80.0)):
        S_f, S_v = SelectionMatrices(s_f, n)
        np.testing.assert_allclose(HybridForceOnNormal(Lambda, alpha, s_f, F, n, mu),
                                   HybridForce(Lambda, S_v, alpha, S_f, -F * n, mu),
                                   rtol=1e-12, atol=1e-12)


def test_hybrid_force_by_hand():
    Lambda = np.diag([2.0, 3.0, 4.0])
    S_v = np.diag([1.0, 1.0, 0.0])
    S_f = np.diag([0.0, 0.0, 1.0])
    alpha_v = np.array([1.0, 2.0, 3.0])
    F_cmd = np.array([7.0, 8.0, -50.0])
    mu = np.array([0.1, 0.2, 0.3])
    h_c = HybridForce(Lambda, S_v, alpha_v, S_f, F_cmd, mu)
    np.testing.assert_allclose(h_c, [2.1, 6.2, -49.7])


@pytest.mark.parametrize("s", [0.0, 0.3, 1.0])
def test_selection_matrices(s, rng):
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    S_f, S_v = SelectionMatrices(s, n)
    np.testing.assert_allclose(S_f + S_v, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(S_f, S_f.T, atol=1e-15)
    np.testing.assert_allclose(S_f @ n, s * n, atol=1e-14)
    np.testing.assert_allclose(S_v @ n, (1 - s) * n, atol=1e-14)
    t1 = np.cross(n, rng.normal(size=3))
    t2 = np.cross(n, t1)
    for t in (t1, t2):
        np.testing.assert_allclose(S_f @ t, 0.0, atol=1e-14)
        np.testing.assert_allclose(S_v @ t, t, atol=1e-14)


def test_selection_matrices_wall_frame_diagonal():
    S_f, S_v = SelectionMatrices(1.0, np.array([-1.0, 0.0, 0.0]))
    np.testing.assert_allclose(S_f, np.diag([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(S_v, np.diag([0.0, 1.0, 1.0]))


def test_position_loop_eq8_by_hand():
    r_d = np.array([0.5, 0.0, 0.5])
    P = np.array([0.499, 0.002, 0.5])
    r_d_dot = np.array([0.1, 0.0, 0.0])
    V = np.array([0.05, 0.0, 0.01])
    r_d_ddot = np.array([0.0, 0.0, 1.0])
    # 60*0.05 + 1000*0.001 = 4; 1000*(-0.002) = -2; 1 + 60*(-0.01) = 0.4.
    expected = [4.0, -2.0, 0.4]
    np.testing.assert_allclose(PositionLoop(r_d, r_d_dot, r_d_ddot, P, V, 1000.0, 60.0),
                               expected, atol=1e-12)
    dut = PositionLoopSystem(1000.0, 60.0)
    ctx = dut.CreateDefaultContext()
    for name, value in (("r_d", r_d), ("r_d_dot", r_d_dot), ("r_d_ddot", r_d_ddot),
                        ("P_res", P), ("V_res", V)):
        dut.GetInputPort(name).FixValue(ctx, value)
    np.testing.assert_allclose(dut.GetOutputPort("alpha_v").Eval(ctx), expected, atol=1e-12)


def test_saturate_torque(model):
    plant, handles, _ = model
    limits = JointLimits(plant, handles.arm)["effort"]
    np.testing.assert_allclose(limits, [176, 176, 100, 100, 100, 38, 38])
    tau = np.array([200.0, -200.0, 50.0, -150.0, 0.0, 40.0, -37.0])
    np.testing.assert_allclose(SaturateTorque(tau, limits),
                               [176.0, -176.0, 50.0, -100.0, 0.0, 38.0, -37.0])


# --- OperationalSpaceCombiner (Eq. 1, 6) ---------------------------------------


@pytest.fixture(scope="module")
def tilted():
    """A yawed and pitched wall, so that n has no zero component."""
    return quiet_scenario("wall.yaw_deg=20", "wall.pitch_deg=10")


def test_wall_normal_points_toward_robot(scenario):
    n = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    np.testing.assert_allclose(n, [-1.0, 0.0, 0.0], atol=1e-15)


def test_combiner_pure_force(tilted, model):
    plant, handles, context = model
    q = q0_of(tilted)
    n = WallFacePose(tilted.wall).rotation().matrix()[:, 2]
    assert np.all(np.abs(n) > 0.1)
    J = fd_jacobian(plant, handles, context, q)
    tau = eval_combiner(tilted, q, np.zeros(7), np.zeros(3), 1.0, 50.0)
    np.testing.assert_allclose(tau[IDX], J.T @ (-50.0 * n), rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(tau[OTHERS], 0.0)


def test_combiner_force_plus_tangential_motion(tilted, model):
    plant, handles, context = model
    q = q0_of(tilted)
    n = WallFacePose(tilted.wall).rotation().matrix()[:, 2]
    J = fd_jacobian(plant, handles, context, q)
    Lambda = TaskSpaceInertia(J, reduced_mass_matrix(plant, context, q))
    a = np.array([0.3, -0.5, 0.8])
    tau = eval_combiner(tilted, q, np.zeros(7), a, 1.0, 50.0)
    a_t = a - (a @ n) * n  # Only the motion along the wall is commanded.
    np.testing.assert_allclose(tau[IDX], J.T @ (Lambda @ a_t - 50.0 * n), rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(tau[OTHERS], 0.0)


def test_combiner_pure_motion_at_rest(tilted, model):
    plant, handles, context = model
    q = q0_of(tilted)
    J = fd_jacobian(plant, handles, context, q)
    Lambda = TaskSpaceInertia(J, reduced_mass_matrix(plant, context, q))
    a = np.array([0.3, -0.5, 0.8])
    tau = eval_combiner(tilted, q, np.zeros(7), a, 0.0, 123.0)  # F_cmd ignored.
    np.testing.assert_allclose(tau[IDX], J.T @ Lambda @ a, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(tau[OTHERS], 0.0)


def test_combiner_moving_arm_reaches_commanded_acceleration(tilted, model):
    """With S_f = 0 and the non-positioning joints locked, the reduced arm driven by
    tau (gravity held by the KUKA controller) accelerates its wrist centre at alpha_v.
    The acceleration is measured by a second difference of the wrist position."""
    plant, handles, context = model
    q = q0_of(tilted)
    v = positioning_velocity([0.4, -0.3, 0.5])
    a = np.array([0.3, -0.5, 0.8])
    tau = eval_combiner(tilted, q, v, a, 0.0, 0.0)
    H = reduced_mass_matrix(plant, context, q)
    c = coriolis_by_inverse_dynamics(plant, context, q, v)[IDX]
    qddot = np.zeros(7)
    qddot[IDX] = np.linalg.solve(H, tau[IDX] - c)
    h = 1e-4

    def p(t):
        return wrist_position(plant, handles, context, q + v * t + 0.5 * qddot * t**2)

    xddot = (p(h) - 2 * p(0.0) + p(-h)) / h**2
    np.testing.assert_allclose(xddot, a, atol=2e-5)
    # Without mu, the same torque would miss it (the check is not trivial).
    J = fd_jacobian(plant, handles, context, q)
    Lambda = TaskSpaceInertia(J, H)
    qddot_no_mu = np.linalg.solve(H, J.T @ Lambda @ a - c)
    assert np.linalg.norm(J @ qddot_no_mu - a) > 1e-2


def test_combiner_holds_tool_weight_when_not_compensated(model):
    s = quiet_scenario("driver.compensate_tool_load=false")
    plant, handles, context = model
    q = q0_of(s)
    # The tool's (sensor + spindle + disc) potential energy m g z_com; the torque
    # holding it is its gradient.
    m = sum(plant.get_body(b).default_mass()
            for b in plant.GetBodyIndices(handles.tool_instance))
    assert m == pytest.approx(s.tool.ft_sensor_mass_kg + s.tool.spindle_mass_kg
                              + s.tool.disc_mass_kg)

    def energy(qq):
        plant.SetPositions(context, qq)
        return m * G * plant.CalcCenterOfMassPositionInWorld(context, [handles.tool_instance])[2]

    h = 1e-6
    hold = np.array([(energy(q + h * e) - energy(q - h * e)) / (2 * h) for e in np.eye(7)])
    assert np.linalg.norm(hold[IDX]) > 1.0
    # The tool's weight loads the wrist too (about 5 N.m on joint 6 here): the
    # KUKA controller without the load data leaves every joint of it to us.
    assert np.abs(hold[OTHERS]).max() > 1.0
    tau = eval_combiner(s, q, np.zeros(7), np.zeros(3), 0.0, 0.0)
    np.testing.assert_allclose(tau, hold, rtol=1e-6, atol=1e-6)
    # With the load data on the KUKA controller, nothing is left to hold.
    np.testing.assert_allclose(
        eval_combiner(quiet_scenario(), q, np.zeros(7), np.zeros(3), 0.0, 0.0), 0.0, atol=1e-9)


def test_combiner_saturates(scenario, model):
    plant, handles, _ = model
    limits = JointLimits(plant, handles.arm)["effort"]
    tau = eval_combiner(scenario, q0_of(scenario), np.zeros(7), np.zeros(3), 1.0, 1e5)
    assert np.all(np.abs(tau) <= limits + 1e-12)
    assert np.any(np.isclose(np.abs(tau[IDX]), limits[IDX]))


# --- WristImpedance (Eq. 14) -------------------------------------------------


def test_arm_kinematics_wrist_outputs(model, scenario, rng):
    plant, handles, context = model
    B, L7 = _frames(plant, handles)
    dut = ArmKinematics(ArmModel(scenario))
    ctx = dut.CreateDefaultContext()
    q = q0_of(scenario) + rng.uniform(-0.3, 0.3, size=7)
    dut.GetInputPort("q").FixValue(ctx, q)
    dut.GetInputPort("v").FixValue(ctx, np.zeros(7))
    plant.SetPositions(context, q)
    world = plant.world_frame()
    R_WB = plant.CalcRelativeTransform(context, world, B).rotation().matrix()
    np.testing.assert_allclose(dut.GetOutputPort("R_WB").Eval(ctx), R_WB.ravel(), atol=1e-12)
    R_WS = plant.CalcRelativeTransform(context, world, handles.sensor_frame).rotation().matrix()
    np.testing.assert_allclose(dut.GetOutputPort("R_WS").Eval(ctx), R_WS.ravel(), atol=1e-12)
    # J_w by finite differences of the tool's orientation over joints 5-7.
    R_WT = plant.CalcRelativeTransform(context, world, handles.tool_frame).rotation().matrix()
    J = np.zeros((3, 3))
    h = 1e-6
    for col, j in enumerate((4, 5, 6)):
        dq = np.zeros(7)
        dq[j] = h
        plant.SetPositions(context, q + dq)
        R = plant.CalcRelativeTransform(context, world, handles.tool_frame).rotation().matrix()
        W = (R - R_WT) @ R_WT.T / h  # skew(omega)
        J[:, col] = [W[2, 1], W[0, 2], W[1, 0]]
    np.testing.assert_allclose(dut.GetOutputPort("J_w_wrist").Eval(ctx).reshape(3, 3), J,
                               atol=1e-5)


def _frames(plant, handles):
    B = plant.GetJointByName("lwr_joint_5", handles.arm).frame_on_parent()
    L7 = plant.GetBodyByName("lwr_link_7", handles.arm).body_frame()
    return B, L7


def test_spherical_wrist_angles_invert_forward_kinematics(model, scenario, rng):
    plant, handles, context = model
    B, L7 = _frames(plant, handles)
    for _ in range(20):
        q = q0_of(scenario) + rng.uniform(-1.0, 1.0, size=7)
        plant.SetPositions(context, q)
        R_BL7 = plant.CalcRelativeTransform(context, B, L7).rotation().matrix()
        # From near the true angles: the same branch, the same 2 pi copy.
        got = SphericalWristAngles(R_BL7, q[4:] + rng.uniform(-0.3, 0.3, size=3))
        np.testing.assert_allclose(got, q[4:], atol=1e-9)
        # From near the other branch (q5 + pi, -q6, q7 + pi): that one.
        other = q[4:] + np.array([np.pi, 0, np.pi]) * [1, 0, 1]
        other[1] = -q[5]
        got = SphericalWristAngles(R_BL7, other + 0.1)
        np.testing.assert_allclose(got, other, atol=1e-9)
        # Both give the same orientation (forward kinematics of the result).
        q2 = q.copy()
        q2[4:] = got
        plant.SetPositions(context, q2)
        np.testing.assert_allclose(
            plant.CalcRelativeTransform(context, B, L7).rotation().matrix(), R_BL7, atol=1e-9)


def test_spherical_wrist_angles_at_the_singularity(model, scenario):
    plant, handles, context = model
    B, L7 = _frames(plant, handles)
    q = q0_of(scenario)
    q[4:] = [0.4, 0.0, -0.9]  # q6 = 0: only q5 + q7 is defined.
    plant.SetPositions(context, q)
    R_BL7 = plant.CalcRelativeTransform(context, B, L7).rotation().matrix()
    got = SphericalWristAngles(R_BL7, np.array([0.1, 0.05, -0.2]))
    assert got[0] == pytest.approx(0.1) and got[1] == pytest.approx(0.0, abs=1e-12)
    assert got[0] + got[2] == pytest.approx(0.4 - 0.9)


def test_wrist_axis_angles_point_link_7_along_the_axis(rng):
    def z_of(q5, q6):  # link 7's z in B: Rz(q5) Ry(-q6) z
        return RotationMatrix.MakeZRotation(q5).multiply(
            RotationMatrix.MakeYRotation(-q6)).matrix()[:, 2]

    for _ in range(50):
        q = rng.uniform([-2.9, -2.0], [2.9, 2.0])
        if abs(q[1]) < 1e-3:
            continue
        a = z_of(*q)
        near = q + rng.uniform(-0.3, 0.3, size=2)
        got = WristAxisAngles(3.0 * a, near)  # any length
        np.testing.assert_allclose(z_of(*got), a, atol=1e-12)
        np.testing.assert_allclose(got, q, atol=1e-9)  # the branch nearest q
        other = WristAxisAngles(a, np.array([q[0] + np.pi, -q[1]]))
        np.testing.assert_allclose(z_of(*other), a, atol=1e-12)
        assert abs(other[1] + q[1]) < 1e-9  # the other branch
    # Along joint 5's axis only q6 is defined: q5 stays.
    np.testing.assert_allclose(WristAxisAngles([0, 0, 1.0], [0.4, 0.1]), [0.4, 0.0])
    assert np.isnan(WristAxisAngles([np.nan, 0, 1], [0.0, 0.0])).all()


def test_spherical_wrist_angles_of_a_nan_rotation_are_nan():
    """NaN in, NaN out (the supervisor then holds), never a None or a branch at random."""
    R = np.eye(3)
    R[0, 2] = np.nan
    assert np.isnan(SphericalWristAngles(R, np.zeros(3))).all()
    assert np.isnan(SphericalWristAngles(np.eye(3), np.full(3, np.nan))).all()


def test_wrist_impedance(model, scenario, rng):
    plant, handles, context = model
    B, _ = _frames(plant, handles)
    dut = WristImpedance(scenario)
    ctx = dut.CreateDefaultContext()
    k_i, d_i = scenario.gains.k_i_Nm_per_rad, scenario.gains.d_i
    k_lock = scenario.robot.locked_joint_stiffness_Nm_per_rad
    d_lock = scenario.robot.locked_joint_damping
    assert scenario.robot.locked_joint == 3
    np.testing.assert_array_equal(dut.GetOutputPort("stiffness").Eval(ctx),
                                  [0.0, 0.0, k_lock, 0.0, k_i, k_i, k_i])
    np.testing.assert_array_equal(dut.GetOutputPort("damping").Eval(ctx),
                                  [0.0, 0.0, d_lock, 0.0, d_i, d_i, d_i])
    q0 = q0_of(scenario)
    R_WT_desired = DesiredToolOrientation(scenario)
    for _ in range(5):
        q = q0 + rng.uniform(-0.3, 0.3, size=7)
        plant.SetPositions(context, q)
        R_WB = plant.CalcRelativeTransform(context, plant.world_frame(), B).rotation().matrix()
        dut.GetInputPort("q").FixValue(ctx, q)
        dut.GetInputPort("R_WB").FixValue(ctx, R_WB.ravel())
        setpoint = dut.GetOutputPort("position_command").Eval(ctx)
        # Positioning joints follow; E1 holds its initial angle; joint 7 (the
        # roll about the disc's axis) holds the start pose's.
        np.testing.assert_array_equal(setpoint[[0, 1, 3]], q[[0, 1, 3]])
        assert setpoint[2] == q0[2] and setpoint[6] == q0[6]
        # Joints 5 and 6 put the disc's axis along the wall's normal (Tz = -Pz)
        # at the measured q1..q4: forward kinematics of (q1..q4, setpoints).
        q_set = q.copy()
        q_set[4:] = setpoint[4:]
        plant.SetPositions(context, q_set)
        R_WT = plant.CalcRelativeTransform(
            context, plant.world_frame(), handles.tool_frame).rotation().matrix()
        n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
        np.testing.assert_allclose(R_WT[:, 2], -n_W, atol=1e-9)
        np.testing.assert_allclose(R_WT[:, 2], R_WT_desired[:, 2], atol=1e-9)
        # The nearest branch: close to the measured wrist.
        assert np.all(np.abs(setpoint[4:6] - q[4:6]) < 1.5)


def test_wrist_impedance_initial_setpoints_are_fixed(model, scenario, rng):
    # gains.wrist_setpoint: initial is Eq. 14 as printed: q_FRI of joints 5-7
    # is the start pose's, whatever the arm does.
    plant, handles, context = model
    B, _ = _frames(plant, handles)
    s = quiet_scenario("gains.wrist_setpoint=initial")
    dut = WristImpedance(s)
    ctx = dut.CreateDefaultContext()
    q0 = q0_of(s)
    for _ in range(3):
        q = q0 + rng.uniform(-0.3, 0.3, size=7)
        plant.SetPositions(context, q)
        R_WB = plant.CalcRelativeTransform(context, plant.world_frame(), B).rotation().matrix()
        dut.GetInputPort("q").FixValue(ctx, q)
        dut.GetInputPort("R_WB").FixValue(ctx, R_WB.ravel())
        setpoint = dut.GetOutputPort("position_command").Eval(ctx)
        np.testing.assert_array_equal(setpoint[4:], q0[4:])
        np.testing.assert_array_equal(setpoint[[0, 1, 3]], q[[0, 1, 3]])
        # The tracking setpoints of the default differ (the check can fail).
        tracking = WristImpedance(scenario)
        tctx = tracking.CreateDefaultContext()
        tracking.GetInputPort("q").FixValue(tctx, q)
        tracking.GetInputPort("R_WB").FixValue(tctx, R_WB.ravel())
        assert np.abs(tracking.GetOutputPort("position_command").Eval(tctx)[4:]
                      - q0[4:]).max() > 1e-3


def test_wrist_moment_torques_cancel_the_lateral_force(model, scenario, rng):
    # Independent: Drake's Jacobian of the disc face point gives the torques
    # the lateral force itself produces; the compensation is their opposite.
    plant, handles, context = model
    world = plant.world_frame()
    dut = WristMomentCompensation()
    ctx = dut.CreateDefaultContext()
    for _ in range(5):
        q = q0_of(scenario) + rng.uniform(-0.3, 0.3, size=7)
        F = rng.normal(0, 10, size=3)
        plant.SetPositions(context, q)
        p_E = plant.CalcRelativeTransform(context, world, handles.wrist_frame).translation()
        p_T = plant.CalcRelativeTransform(context, world, handles.tool_frame).translation()
        J_v = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, handles.tool_frame, np.zeros(3), world, world)
        J_w = plant.CalcJacobianAngularVelocity(
            context, JacobianWrtVariable.kV, handles.tool_frame, world, world)[:, 4:]
        tau_F = J_v.T @ F
        got = WristMomentTorques(F, p_E, p_T, J_w.ravel())
        np.testing.assert_allclose(got, -tau_F[4:], atol=1e-9)
        for name, value in (("F_lateral_W", F), ("p_wrist_W", p_E), ("p_disc_W", p_T),
                            ("J_w_wrist", J_w.ravel())):
            dut.GetInputPort(name).FixValue(ctx, value)
        tau = dut.GetOutputPort("tau").Eval(ctx)
        np.testing.assert_array_equal(tau[:4], 0.0)
        np.testing.assert_allclose(tau[4:], got, atol=1e-12)
        # A fraction of the compensation cancels that share of the moment.
        part = WristMomentCompensation(0.4)
        part_ctx = part.CreateDefaultContext()
        for name, value in (("F_lateral_W", F), ("p_wrist_W", p_E), ("p_disc_W", p_T),
                            ("J_w_wrist", J_w.ravel())):
            part.GetInputPort(name).FixValue(part_ctx, value)
        np.testing.assert_allclose(part.GetOutputPort("tau").Eval(part_ctx)[4:], 0.4 * got,
                                   atol=1e-12)


# --- NormalForce, DiscWallDistance, NormalForceEstimate ---------------------------


def _rotation(rng):
    return RotationMatrix.MakeZRotation(rng.uniform(-3, 3)) @ RotationMatrix.MakeXRotation(
        rng.uniform(-3, 3)) @ RotationMatrix.MakeYRotation(rng.uniform(-3, 3))


def _sensor_wrench(R_WS, F_wall_W, m):
    """What the sensor reads (tool on sensor, in S) for a tool at rest."""
    f_W = F_wall_W + m * np.array([0.0, 0.0, -G])
    return np.concatenate([[0.1, -0.2, 0.3], R_WS.T @ f_W])


def test_normal_force_hanging_and_pushed(rng):
    m = 2.58
    n = np.array([-0.9, 0.3, 0.1])
    n /= np.linalg.norm(n)
    t = np.cross(n, [0.0, 0.0, 1.0])
    for _ in range(3):
        R_WS = _rotation(rng).matrix()
        # Hanging tool, no contact: the sensor carries only its weight.
        assert NormalForce(_sensor_wrench(R_WS, np.zeros(3), m), R_WS, m, n) == (
            pytest.approx(0.0, abs=1e-10))
        # The wall pushes the disc with 40 N along n, plus friction along the wall.
        w = _sensor_wrench(R_WS, 40.0 * n + 5.0 * t, m)
        assert NormalForce(w, R_WS, m, n) == pytest.approx(40.0, abs=1e-10)
        # With the wrong mass the weight leaks into the estimate (the mass matters).
        assert abs(NormalForce(w, R_WS, m + 1.0, n) - 40.0) > 0.05
        # The lateral part is the friction along the wall, whatever the pose.
        np.testing.assert_allclose(LateralForce(w, R_WS, m, n), 5.0 * t, atol=1e-10)
        np.testing.assert_allclose(
            LateralForce(_sensor_wrench(R_WS, np.zeros(3), m), R_WS, m, n), 0.0, atol=1e-10)


def test_disc_wall_distance(rng):
    R = 0.0625
    p_WP = np.array([0.9, 0.0, 0.55])
    n = np.array([-1.0, 0.0, 0.0])
    p_disc = p_WP + 0.01 * n + np.array([0.0, 0.1, -0.05])
    assert DiscWallDistance(p_disc, -n, R, p_WP, n) == pytest.approx(0.01)
    assert DiscWallDistance(p_disc, n, R, p_WP, n) == pytest.approx(0.01)
    for tilt in (0.05, 0.3):
        axis = RotationMatrix.MakeZRotation(tilt).matrix() @ -n
        assert DiscWallDistance(p_disc, axis, R, p_WP, n) == pytest.approx(
            0.01 - R * np.sin(tilt), abs=1e-12)
    # In contact (face centre on the wall) and tilted: negative, the rim is inside.
    axis = RotationMatrix.MakeYRotation(0.1).matrix() @ -n
    assert DiscWallDistance(p_WP, axis, R, p_WP, n) == pytest.approx(-R * np.sin(0.1))


def test_normal_force_estimate_block(scenario, rng):
    dut = NormalForceEstimate(scenario)
    ctx = dut.CreateDefaultContext()
    n = np.array([-1.0, 0.0, 0.0])  # The Paper wall faces the robot along -Wx.
    m = scenario.tool.spindle_mass_kg + scenario.tool.disc_mass_kg
    R_WS = _rotation(rng).matrix()
    lateral = np.array([0.0, 4.0, -3.0])  # In the wall's plane: the process's drag.
    dut.GetInputPort("wrench_S").FixValue(ctx, _sensor_wrench(R_WS, 30.0 * n + lateral, m))
    dut.GetInputPort("R_WS").FixValue(ctx, R_WS.ravel())  # Row-major, as ArmKinematics.
    # Moving toward the wall (along -n = +Wx) at 2 cm/s, and sliding along it.
    dut.GetInputPort("v_disc_W").FixValue(ctx, -0.02 * n + np.array([0.0, 0.1, -0.05]))
    assert dut.GetOutputPort("F_normal").Eval(ctx)[0] == pytest.approx(30.0, abs=1e-9)
    assert dut.GetOutputPort("v_normal").Eval(ctx)[0] == pytest.approx(0.02)
    np.testing.assert_allclose(dut.GetOutputPort("F_lateral_W").Eval(ctx), lateral, atol=1e-9)
    np.testing.assert_allclose(dut.GetOutputPort("F_wall_W").Eval(ctx), 30.0 * n + lateral,
                               atol=1e-9)


def test_wall_force_estimate_holds_its_last_finite_value(scenario, rng):
    """A wrench with a NaN: the last finite wall force, so no NaN reaches the filter."""
    dut = NormalForceEstimate(scenario)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    R_WS = RotationMatrix.MakeXRotation(0.3).matrix()
    m = scenario.tool.spindle_mass_kg + scenario.tool.disc_mass_kg
    wrench = np.r_[rng.normal(size=3), rng.normal(scale=30.0, size=3)]
    dut.GetInputPort("wrench_S").FixValue(context, wrench)
    dut.GetInputPort("R_WS").FixValue(context, R_WS.ravel())
    dut.GetInputPort("v_disc_W").FixValue(context, np.zeros(3))
    simulator.Initialize()
    expected = R_WS @ wrench[3:] - m * G_W
    np.testing.assert_allclose(dut.GetOutputPort("F_wall_W").Eval(context), expected, atol=1e-12)
    simulator.AdvanceTo(0.0015)  # its memory sampled it at 1 ms
    bad = wrench.copy()
    bad[4] = np.nan
    dut.GetInputPort("wrench_S").FixValue(context, bad)
    np.testing.assert_allclose(dut.GetOutputPort("F_wall_W").Eval(context), expected, atol=1e-12)
    simulator.AdvanceTo(0.0105)  # held however long
    np.testing.assert_allclose(dut.GetOutputPort("F_wall_W").Eval(context), expected, atol=1e-12)
    assert np.isfinite(dut.GetOutputPort("F_normal").Eval(context)).all()


@pytest.mark.parametrize("n_lateral", [None, 3])
def test_wall_force_filter_is_the_normal_and_lateral_averages(scenario, rng, n_lateral):
    """One filter of F_wall_W, projected = the mean of the last n projected samples.

    Read at each sample's tick, before its update: the tick's own sample is in.
    With ``n_lateral`` the lateral force has a window of its own
    (gains.wrist_moment_filter_samples), the normal force keeps n.
    """
    n_samples, rate = 5, 1000.0
    dut = WallForceFilter(scenario, n_samples, rate, n_lateral)
    m_samples = n_lateral or n_samples
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    port = dut.GetInputPort("F_wall_W")
    port.FixValue(context, np.zeros(3))
    simulator.Initialize()
    n = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    normals, laterals = [0.0] * n_samples, [np.zeros(3)] * n_samples
    for i in range(17):
        F = rng.normal(scale=20.0, size=3)
        normals.append(float(F @ n))
        laterals.append(F - float(F @ n) * n)
        if i > 0:
            simulator.AdvanceTo((i - 0.5) / rate)  # the previous tick's update done
        port.FixValue(context, F)
        if i > 0:
            simulator.AdvanceTo(i / rate)
        assert dut.GetOutputPort("F_filtered").Eval(context)[0] == pytest.approx(
            np.mean(normals[-n_samples:]), abs=1e-9)
        np.testing.assert_allclose(dut.GetOutputPort("F_lateral_W").Eval(context),
                                   np.mean(laterals[-m_samples:], axis=0), atol=1e-9)


@pytest.mark.parametrize("dynamics", ["gravity", "gravity_coriolis"])
@pytest.mark.parametrize("load", [True, False])
def test_the_controller_supplies_what_the_driver_leaves_and_nothing_twice(dynamics, load):
    """The KRC's f_dynamics plus the combiner's torque drive the arm as Eq. 1 commands.

    With the non-positioning joints locked, the reduced arm under gravity, driven by
    the driver's f_dyn (its model's weight, and its Coriolis torques with
    gravity_coriolis) plus the combiner's tau, accelerates its wrist centre at
    alpha_v, for every driver: mu leaves out exactly what the driver compensates.
    """
    s = quiet_scenario(f"driver.dynamics={dynamics}",
                       f"driver.compensate_tool_load={str(load).lower()}",
                       "wall.yaw_deg=20", "wall.pitch_deg=10")
    full, handles = MakeArmModel(s)
    krc, _ = MakeArmModel(s, with_tool=load)
    fc, kc = full.CreateDefaultContext(), krc.CreateDefaultContext()
    q = StartPose(s)
    v = positioning_velocity([0.4, -0.3, 0.5])
    a = np.array([0.3, -0.5, 0.8])
    tau = eval_combiner(s, q, v, a, 0.0, 0.0)
    for plant, context in ((full, fc), (krc, kc)):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)

    def f_dyn(coriolis: bool):
        out = -krc.CalcGravityGeneralizedForces(kc)
        return out + krc.CalcBiasTerm(kc) if coriolis else out

    # The plant: H qddot + c(q, v) = tau + f_dyn + tau_gravity (all of the arm and tool).
    H = full.CalcMassMatrix(fc)[np.ix_(IDX, IDX)]
    load_side = full.CalcGravityGeneralizedForces(fc) - full.CalcBiasTerm(fc)

    def wrist_acceleration(f):
        qddot = np.zeros(7)
        qddot[IDX] = np.linalg.solve(H, (tau + f + load_side)[IDX])
        h = 1e-4
        p = lambda t: wrist_position(full, handles, fc, q + v * t + 0.5 * qddot * t**2)  # noqa: E731
        return (p(h) - 2 * p(0.0) + p(-h)) / h**2

    np.testing.assert_allclose(wrist_acceleration(f_dyn(dynamics == "gravity_coriolis")), a,
                               atol=2e-5)
    # The other driver, the same controller: the Coriolis torques counted twice (or not at
    # all) miss the commanded acceleration.
    miss = wrist_acceleration(f_dyn(dynamics != "gravity_coriolis"))
    assert np.linalg.norm(miss - a) > 1e-3
    model = ArmModel(s)
    expected = {("gravity", True): "all", ("gravity", False): "all",
                ("gravity_coriolis", True): "none", ("gravity_coriolis", False): "tool"}
    assert model.coriolis_left == expected[(dynamics, load)]
