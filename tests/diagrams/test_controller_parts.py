"""grinding.diagrams.controller_parts: the pieces every controller diagram shares."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from conftest import quiet_scenario
from grinding.diagrams.controller_parts import (
    MEASUREMENT_INPUTS,
    AddMeasurementInputs,
    GuardMeasurements,
    PositionResponse,
)
from grinding.model.cell_model import WallFacePose, WristToDiscFace
from grinding.model.kinematics import StartPose


def _Guarded(scenario):
    builder = DiagramBuilder()
    raw = AddMeasurementInputs(builder)
    q, v = GuardMeasurements(builder, scenario, raw[0], raw[1])
    builder.ExportOutput(q, "q")
    builder.ExportOutput(v, "v")
    return builder.Build()


def test_the_measurements_are_the_stations_port_names():
    dut = _Guarded(quiet_scenario(name="Short"))
    names = [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())]
    assert names == [port for _, _, port in MEASUREMENT_INPUTS]


def test_the_guard_holds_both_q_and_v_at_their_last_finite_tick():
    s = quiet_scenario(name="Short")
    dut = _Guarded(s)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    q_in = dut.GetInputPort("joint_position_measured").FixValue(context, np.full(7, 0.1))
    v_in = dut.GetInputPort("joint_velocity_estimated").FixValue(context, np.full(7, 0.2))
    dut.GetInputPort("ft_wrench_S").FixValue(context, np.zeros(6))
    period = 1.0 / s.control.rate_hz
    simulator.AdvanceTo(1.5 * period)
    np.testing.assert_allclose(dut.GetOutputPort("q").Eval(context), np.full(7, 0.1), atol=1e-15)
    q_in.GetMutableData().set_value(np.full(7, 0.3))
    v_in.GetMutableData().set_value(np.r_[math.nan, np.zeros(6)])  # v not finite: both held
    simulator.AdvanceTo(2.5 * period)
    np.testing.assert_allclose(dut.GetOutputPort("q").Eval(context), np.full(7, 0.1), atol=1e-15)
    np.testing.assert_allclose(dut.GetOutputPort("v").Eval(context), np.full(7, 0.2), atol=1e-15)


def test_before_any_measurement_the_guard_gives_the_start_pose_at_rest():
    s = quiet_scenario(name="Short")
    dut = _Guarded(s)
    context = dut.CreateDefaultContext()
    for _, size, port in MEASUREMENT_INPUTS:
        dut.GetInputPort(port).FixValue(context, np.full(size, math.nan))
    np.testing.assert_allclose(dut.GetOutputPort("q").Eval(context), StartPose(s))
    np.testing.assert_array_equal(dut.GetOutputPort("v").Eval(context), np.zeros(7))


class _Kinematics:
    """Stands in for ArmKinematics: constant ports by name."""

    def __init__(self, builder, values):
        self._ports = {name: builder.AddNamedSystem(name, ConstantVectorSource(value))
                       .get_output_port() for name, value in values.items()}

    def GetOutputPort(self, name):
        return self._ports[name]


def test_the_disc_position_response_is_shifted_to_the_wrist_by_the_lever():
    for point in ("disc", "wrist"):
        s = quiet_scenario(f"gains.position_point={point}", name="Short")
        builder = DiagramBuilder()
        kin = _Kinematics(builder, {"p_disc_W": [0.5, 0.1, 0.6], "v_disc_W": [0.01, 0, 0],
                                    "p_wrist_W": [0.2, 0.1, 0.6], "v_wrist_W": [0.02, 0, 0]})
        P_res, V_res = PositionResponse(builder, s, kin)
        builder.ExportOutput(P_res, "P")
        builder.ExportOutput(V_res, "V")
        dut = builder.Build()
        context = dut.CreateDefaultContext()
        n_W = WallFacePose(s.wall).rotation().matrix()[:, 2]
        if point == "disc":
            expected = np.array([0.5, 0.1, 0.6]) + WristToDiscFace(s) * n_W
            np.testing.assert_allclose(dut.GetOutputPort("P").Eval(context), expected)
            np.testing.assert_allclose(dut.GetOutputPort("V").Eval(context), [0.01, 0, 0])
        else:
            np.testing.assert_allclose(dut.GetOutputPort("P").Eval(context), [0.2, 0.1, 0.6])
            np.testing.assert_allclose(dut.GetOutputPort("V").Eval(context), [0.02, 0, 0])
