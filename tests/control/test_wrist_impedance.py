"""The wrist's setpoint lead (ours, ``gains.wrist_setpoint_lead``): LeadTimes and WristImpedance.

The KRC's joint impedance (Eq. 14) damps the measured joint speed, so a joint
whose setpoint moves trails it; the flat-on-wall setpoints move whenever the
positioning joints do. Sent that lag ahead, the wrist follows them.
"""

import math

import numpy as np
import pytest

from conftest import quiet_scenario
from grinding.cell.kuka_driver import JointImpedanceTorque
from grinding.control.opspace import ArmKinematics
from grinding.control.wrist_impedance import LeadTimes, WristImpedance
from grinding.model.arm_model import ArmModel
from grinding.model.kinematics import StartPose


def _Follow(lead: bool, k=10.0, zeta=1.0, M=0.3, speed=0.05, T_end=3.0, dt=1e-4) -> float:
    """A joint of inertia M held by KUKA's law (kuka_driver.JointImpedanceTorque) on a
    setpoint moving at ``speed``; its error at the end [rad]."""
    T = LeadTimes(np.array([k]), np.array([zeta]), np.array([M]))[0] if lead else 0.0
    q, v = 0.0, 0.0
    for i in range(int(T_end / dt)):
        t = i * dt
        q_set = speed * t + T * speed  # lead: the setpoint T ahead, q_set + T q_set'
        tau = JointImpedanceTorque(np.array([q]), np.array([v]), np.array([q_set]),
                                   np.zeros(1), np.array([k]), np.array([zeta]),
                                   np.array([M]), np.zeros(1))[0]
        v += dt * tau / M
        q += dt * v
    return speed * T_end - q


def test_the_lead_time_is_the_lag_of_kukas_damping():
    k, zeta, M, speed = 10.0, 1.0, 0.3, 0.05
    T = LeadTimes(np.array([k, 0.0]), np.array([zeta, 0.7]), np.array([M, 2.0]))
    assert T[0] == pytest.approx(2 * zeta * math.sqrt(M / k))
    assert T[1] == 0.0  # no stiffness: no spring to lag behind
    # Without the lead the joint trails by T x speed; with it, by nothing.
    assert _Follow(False) == pytest.approx(T[0] * speed, rel=0.01)
    assert abs(_Follow(True)) < 0.01 * T[0] * speed


@pytest.fixture(scope="module")
def setup():
    s = quiet_scenario()
    model = ArmModel(s)
    return s, model, ArmKinematics(model)


def _Kinematics(kin, q, v):
    ctx = kin.CreateDefaultContext()
    kin.GetInputPort("q").FixValue(ctx, q)
    kin.GetInputPort("v").FixValue(ctx, v)
    return {name: kin.GetOutputPort(name).Eval(ctx).copy() for name in ("R_WB", "w_WB_W")}


def _Setpoint(dut, q, kin_out):
    ctx = dut.CreateDefaultContext()
    dut.GetInputPort("q").FixValue(ctx, q)
    dut.GetInputPort("R_WB").FixValue(ctx, kin_out["R_WB"])
    if dut.HasInputPort("w_WB_W"):
        dut.GetInputPort("w_WB_W").FixValue(ctx, kin_out["w_WB_W"])
    return dut.GetOutputPort("position_command").Eval(ctx).copy()


def test_w_WB_W_is_the_wrist_base_links_angular_velocity(setup):
    s, model, kin = setup
    plant = model.plant
    rng = np.random.default_rng(5)
    q = StartPose(s) + rng.uniform(-0.2, 0.2, 7)
    v = rng.uniform(-0.5, 0.5, 7)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    link4 = model.wrist_base_frame.body()
    w = plant.EvalBodySpatialVelocityInWorld(context, link4).rotational()
    np.testing.assert_allclose(_Kinematics(kin, q, v)["w_WB_W"], w, atol=1e-12)


def test_the_wrist_setpoint_leads_by_its_speed_times_the_lag(setup):
    s, model, kin = setup
    led, plain = WristImpedance(s, model), WristImpedance(
        quiet_scenario("gains.wrist_setpoint_lead=false"), model)
    assert led.HasInputPort("w_WB_W") and not plain.HasInputPort("w_WB_W")
    plant = model.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, model.q0)
    k = np.full(2, s.gains.k_i_Nm_per_rad)
    T = LeadTimes(k, np.full(2, s.gains.d_i), np.diag(plant.CalcMassMatrix(context))[4:6])
    rng = np.random.default_rng(8)
    for _ in range(3):
        q = model.q0 + rng.uniform(-0.2, 0.2, 7)
        v = np.zeros(7)
        v[[0, 1, 3]] = rng.uniform(-0.3, 0.3, 3)  # the positioning joints carry B
        # Independently: the plain setpoint's speed by central differences along v.
        h = 1e-5
        ahead = _Setpoint(plain, q + h * v, _Kinematics(kin, q + h * v, v))[4:6]
        behind = _Setpoint(plain, q - h * v, _Kinematics(kin, q - h * v, v))[4:6]
        now = _Setpoint(plain, q, _Kinematics(kin, q, v))
        expected = now[4:6] + T * (ahead - behind) / (2 * h)
        got = _Setpoint(led, q, _Kinematics(kin, q, v))
        # The lead itself within 2 % (the block steps ahead 1 ms; this takes the
        # derivative at the point).
        np.testing.assert_allclose(got[4:6] - now[4:6], expected - now[4:6], rtol=0.02,
                                   atol=1e-6)
        np.testing.assert_array_equal(got[[0, 1, 2, 3, 6]], now[[0, 1, 2, 3, 6]])
        assert np.abs(got[4:6] - now[4:6]).max() > 1e-3  # it does lead
    # At rest there is nothing to lead.
    rest = model.q0 + 0.1
    np.testing.assert_allclose(_Setpoint(led, rest, _Kinematics(kin, rest, np.zeros(7))),
                               _Setpoint(plain, rest, _Kinematics(kin, rest, np.zeros(7))))
