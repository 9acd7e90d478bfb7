"""The baseline controllers: their laws alone, their blocks, and closed loops to contact.

Closed loops start the disc 20 mm from the wall (``task.start_distance_m``) so each
run reaches contact and settles within a few simulated seconds.
"""

import math

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator

from conftest import WithArmKinematics, contact_pose, quiet_scenario
from grinding.config import ContactThreshold, LoadScenario, ScenarioError
from grinding.control.baselines import (
    AdmittanceStep,
    CartesianImpedance,
    CartesianImpedanceForce,
    ContactSwitch,
    DampedLeastSquaresStep,
    IsContactDetected,
    NormalAdmittance,
    ResolvedRateIK,
    WallClampedSetpoint,
)
from grinding.control.opspace import POSITIONING_JOINTS
from grinding.evaluation.run import RunScenario
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import MakeArmModel, WallFacePose, WristToDiscFace
from grinding.model.kinematics import StartPose


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


# ---------------------------------------------------------------------------
# Pure laws.


def test_contact_latch():
    assert not IsContactDetected(False, 1.49, 1.5)
    assert IsContactDetected(False, 1.5, 1.5)
    assert IsContactDetected(True, 0.0, 1.5)  # latched: stays
    assert not IsContactDetected(False, math.nan, 1.5)


@pytest.mark.parametrize("n", [[-1.0, 0.0, 0.0], [-0.9, 0.3, 0.2]])
def test_wall_clamped_setpoint(n):
    n = _unit(n)
    p_WP = np.array([0.9, 0.0, 0.5])
    L, depth, overtravel = 0.3, 0.006, 0.010
    tangent = _unit(np.cross(n, [0.0, 0.0, 1.0]))

    def face(r):  # the disc face's distance from the wall plane
        return float(n @ (r - p_WP)) - L

    v = -0.02 * n + 0.01 * tangent
    # In front of the wall: the path itself.
    r = p_WP + (L + 0.01) * n + 0.1 * tangent
    r_ref, v_ref, pen = WallClampedSetpoint(r, v, p_WP, n, L, depth, overtravel)
    assert np.allclose(r_ref, r) and np.allclose(v_ref, v) and pen == 0.0
    # Behind, above the clamp: the path's depth.
    r = p_WP + (L - 0.004) * n + 0.1 * tangent
    r_ref, v_ref, pen = WallClampedSetpoint(r, v, p_WP, n, L, depth, overtravel)
    assert np.isclose(face(r_ref), -0.004) and np.isclose(pen, 0.004)
    assert np.allclose(v_ref, v)
    # Deeper than the clamp: held at -depth, in-plane motion kept, normal motion removed.
    r = p_WP + (L - 0.009) * n + 0.1 * tangent
    r_ref, v_ref, pen = WallClampedSetpoint(r, v, p_WP, n, L, depth, overtravel)
    assert np.isclose(face(r_ref), -depth) and np.isclose(pen, depth)
    assert np.isclose(float(n @ v_ref), 0.0)
    assert np.allclose(v_ref, 0.01 * tangent)
    assert np.allclose(r_ref - n * float(n @ r_ref), r - n * float(n @ r))
    # A path ending shallower than the depth is stretched so its end lies at -depth.
    r_end = p_WP + (L - 0.004) * n
    r_ref, v_ref, pen = WallClampedSetpoint(r_end, v, p_WP, n, L, depth, 0.004)
    assert np.isclose(face(r_ref), -depth) and np.isclose(pen, depth)
    r_mid = p_WP + (L - 0.002) * n
    r_ref, v_ref, pen = WallClampedSetpoint(r_mid, v, p_WP, n, L, depth, 0.004)
    assert np.isclose(face(r_ref), -0.003)  # 2 mm x 6/4
    assert np.isclose(float(n @ v_ref), 1.5 * float(n @ v))


def test_cartesian_impedance_force_is_a_spring_and_damper():
    P, V, mu = np.array([0.1, 0.2, 0.3]), np.array([0.01, 0.0, -0.02]), np.array([1.0, 2.0, 3.0])
    r_ref = P + np.array([0.002, -0.001, 0.0])
    h = CartesianImpedanceForce(5000.0, 100.0, r_ref, np.zeros(3), P, V, mu)
    # Independently: the negative gradient of 1/2 K |P - r|^2, minus D V, plus mu.
    assert np.allclose(h, [10.0 - 1.0 + 1.0, -5.0 + 2.0, 2.0 + 3.0])


def test_admittance_step_matches_the_continuous_response():
    M, D, F, dt = 10.0, 1000.0, 50.0, 0.002
    x, x_dot = 0.0, 0.0
    for _ in range(500):
        x, x_dot = AdmittanceStep(x, x_dot, F, M, D, dt)
    t = 500 * dt
    tau = M / D
    x_exact = F / D * (t - tau * (1.0 - math.exp(-t / tau)))
    assert math.isclose(x_dot, F / D, rel_tol=1e-6)
    assert math.isclose(x, x_exact, rel_tol=0.01)
    # The force error sets the direction: pressing too hard moves away (+n).
    assert AdmittanceStep(0.0, 0.0, 10.0, M, D, dt)[1] > 0


def test_damped_least_squares_step(rng):
    J = rng.normal(size=(3, 3))
    e = rng.normal(size=3)
    assert np.allclose(DampedLeastSquaresStep(J, e, 0.0), np.linalg.solve(J, e))
    lam = 0.3
    # Independently: the minimiser of |J dq - e|^2 + lam^2 |dq|^2.
    expected = np.linalg.solve(J.T @ J + lam**2 * np.eye(3), J.T @ e)
    assert np.allclose(DampedLeastSquaresStep(J, e, lam), expected)


# ---------------------------------------------------------------------------
# Blocks.


def _advance(system, context, t):
    simulator = Simulator(system, context)
    simulator.Initialize()
    simulator.AdvanceTo(t)
    return simulator.get_context()


def test_contact_switch_flips_once_at_the_threshold():
    dut = ContactSwitch(1.5, 500.0)
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, [1.4])
    _advance(dut, context, 0.1)
    assert dut.GetOutputPort("S_f").Eval(context)[0] == 0.0
    assert dut.GetOutputPort("S_v").Eval(context)[0] == 1.0
    assert math.isinf(dut.GetOutputPort("t_impact").Eval(context)[0])
    dut.get_input_port().FixValue(context, [1.6])
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(0.2)
    t_impact = dut.GetOutputPort("t_impact").Eval(context)[0]
    assert 0.1 <= t_impact <= 0.1 + 0.002 + 1e-9
    assert dut.GetOutputPort("t_contact").Eval(context)[0] == t_impact
    assert dut.GetOutputPort("S_f").Eval(context)[0] == 1.0
    dut.get_input_port().FixValue(context, [0.0])  # latched
    simulator.AdvanceTo(0.3)
    assert dut.GetOutputPort("S_f").Eval(context)[0] == 1.0
    assert dut.GetOutputPort("t_impact").Eval(context)[0] == t_impact


def test_normal_admittance_yields_to_excess_force():
    n = np.array([-1.0, 0.0, 0.0])
    dut = NormalAdmittance(n, 10.0, 1000.0, 80.0, 1.0, 0.0, 500.0)
    context = dut.CreateDefaultContext()
    r_d = np.array([0.5, 0.1, 0.6])
    dut.GetInputPort("r_d").FixValue(context, r_d)
    dut.GetInputPort("t_impact").FixValue(context, [0.0])
    dut.GetInputPort("F_filtered").FixValue(context, [100.0])
    _advance(dut, context, 2.0)
    assert dut.GetOutputPort("F_d").Eval(context)[0] == 80.0  # the ramp is over
    offset = dut.GetOutputPort("r_ref").Eval(context) - r_d
    assert np.allclose(offset[1:], 0.0) and offset[0] < 0  # along +n, away from the wall
    # Independently: x = (integral of F - F_d) / D less the mass's lag (M / D) x_dot:
    # (100 x 2 - (40 + 80)) / 1000 - 0.01 x 0.02.
    assert math.isclose(-offset[0], 0.08 - 0.01 * 0.02, rel_tol=0.005)


def test_resolved_rate_ik_converges_to_the_reference():
    s = quiet_scenario(name="Short")
    plant, h = MakeArmModel(s)
    context = plant.CreateDefaultContext()
    q_target = StartPose(s)
    q_target[list(POSITIONING_JOINTS)] += [0.05, -0.04, 0.06]
    plant.SetPositions(context, q_target)
    p_target = plant.CalcRelativeTransform(
        context, plant.world_frame(), h.wrist_frame).translation()
    dut = ResolvedRateIK(ArmModel(s), 0.001, 500.0)
    dut_context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(dut_context, p_target)
    _advance(dut, dut_context, 0.02)
    q_cmd = dut.get_output_port().Eval(dut_context)
    assert np.allclose(q_cmd, q_target[list(POSITIONING_JOINTS)], atol=1e-6)


def test_cartesian_impedance_torque():
    s = quiet_scenario(name="Short")
    n = WallFacePose(s.wall).rotation().matrix()[:, 2]
    K, D = 12000.0, 720.0
    model = ArmModel(s)
    dut = WithArmKinematics(model, CartesianImpedance(model, n, K, D))
    context = dut.CreateDefaultContext()
    q = contact_pose(s)
    plant, h = MakeArmModel(s)
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, q)
    world = plant.world_frame()
    P = plant.CalcRelativeTransform(pc, world, h.wrist_frame).translation()
    J = plant.CalcJacobianTranslationalVelocity(
        pc, JacobianWrtVariable.kV, h.wrist_frame, np.zeros(3), world, world)
    e = np.array([0.001, -0.002, 0.0015])
    for name, value in (("q", q), ("v", np.zeros(7)), ("r_ref", P + e),
                        ("r_ref_dot", np.zeros(3)), ("P_res", P), ("V_res", np.zeros(3))):
        dut.GetInputPort(name).FixValue(context, value)
    tau = dut.GetOutputPort("tau").Eval(context)
    # At rest with the tool's load compensated by the driver, mu = 0: tau = J^T K e.
    expected = J.T @ (K * e)
    expected[[2, 4, 5, 6]] = 0.0
    assert np.allclose(tau, expected, atol=1e-9)
    assert np.isclose(dut.GetOutputPort("F_cmd").Eval(context)[0], -K * float(n @ e))


# ---------------------------------------------------------------------------
# Diagrams.






def test_baseline_gains_are_validated():
    with pytest.raises(ScenarioError, match="baselines.admittance_mass_kg"):
        LoadScenario(overrides=["baselines.admittance_mass_kg=1.0"])
    with pytest.raises(ScenarioError, match="baselines.impedance_stiffness_N_per_m"):
        LoadScenario(overrides=["baselines.impedance_stiffness_N_per_m=0"])


def _near_wall_run(controller, *overrides, duration_s=4.5):
    # The safety supervisor only records (as in grinding-bench's sweep): the admittance's
    # impact passes its 1.5 F_final limit, and the law, not the retract, is under test.
    s = quiet_scenario(name="Short")
    s = quiet_scenario("task.start_distance_m=0.02", "task.dwell_s=3.0", "safety.enabled=false",
                       *overrides, name="Short")
    metrics, log = RunScenario(s, out_dir=None, replay=False, figures=False, progress=False,
                               duration_s=duration_s, controller=controller)
    return s, metrics, log


@pytest.mark.slow
def test_hard_switch_flips_at_the_contact_threshold():
    s, m, log = _near_wall_run("hard-switch")
    S_f, t = log["S_f"], log["t"]
    threshold = ContactThreshold(s)
    # S_f only takes 0 and 1 and steps once, at t_impact.
    assert set(np.unique(S_f)) == {0.0, 1.0}
    k = int(np.flatnonzero(S_f == 1.0)[0])
    assert np.all(S_f[k:] == 1.0)
    assert math.isclose(m["impact_time_s"], t[k], abs_tol=0.0021)
    # It flipped on the tick the filtered force first reached the threshold.
    F_f = log["F_filtered"]
    first = int(np.flatnonzero(F_f >= threshold)[0])
    assert abs(first - k) <= 1
    assert m["first_contact_time_s"] < m["impact_time_s"]
    # Then the paper's force loop holds F_final.
    tail = t > t[-1] - 0.5
    assert abs(np.mean(log["F_contact"][tail]) - s.task.force_N) < 2.0


@pytest.mark.slow
def test_impedance_presses_about_the_target_force():
    s, m, log = _near_wall_run("impedance")
    tail = log["t"] > log["t"][-1] - 0.5
    assert np.allclose(log["F_d"][tail], s.task.force_N)  # the setpoint is at full depth
    F = float(np.mean(log["F_contact"][tail]))
    # The setpoint lies F_final (1/K + c) deep, c the contact's compliance: the spring holds
    # F_final once the disc has sunk F_final c into the wall. The impedance has no force
    # feedback, so whatever moves the disc along the normal shows as K x that: the wrist's
    # additive torques and the disc's small tilt, about 0.3 mm, i.e. 4 N (5 %). A wrong sign
    # gives 0 N or a runaway; the path's own 5 mm overtravel instead of the setpoint's 7 mm
    # depth about 56 N.
    assert abs(F - s.task.force_N) < 4.0, F
    assert np.std(log["F_contact"][tail]) < 1.0


@pytest.mark.slow
def test_admittance_reaches_the_target_force():
    s, m, log = _near_wall_run("admittance")
    tail = log["t"] > log["t"][-1] - 0.5
    # The admittance integrates the force error away: F_final within the noise-free 1 N.
    assert abs(np.mean(log["F_filtered"][tail]) - s.task.force_N) < 1.0
    assert abs(np.mean(log["F_contact"][tail]) - s.task.force_N) < 1.5
    assert math.isfinite(m["impact_time_s"])




@pytest.mark.slow
def test_grinding_sim_runs_a_baseline(tmp_path):
    from grinding.apps.sim import main

    out = tmp_path / "run"
    code = main(["--scenario-name", "Short", "--controller", "impedance", "--out", str(out),
                 "--quiet", "--no-replay", "--duration", "0.3",
                 "--set", "task.start_distance_m=0.02"])
    assert code == 1  # 0.3 s cannot finish the path
    assert (out / "metrics.json").is_file()


def test_near_wall_overrides_start_where_asked():
    near = quiet_scenario("task.start_distance_m=0.02", name="Short")
    plant, h = MakeArmModel(near)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, StartPose(near))
    X_WP = WallFacePose(near.wall)
    p_disc = plant.CalcRelativeTransform(context, plant.world_frame(), h.tool_frame).translation()
    assert math.isclose(float(X_WP.inverse().multiply(p_disc)[2]), 0.02, abs_tol=1e-4)
    assert WristToDiscFace(near) > 0
