"""grinding.cell.ft_sensor: the simulated F/T sensor (the weld's reaction, sampled, with noise)
and the spindle's vibration."""

import math

import numpy as np
import pytest
from pydrake.multibody.math import SpatialForce
from pydrake.systems.analysis import Simulator

from grinding.cell.ft_sensor import (
    ForceTorqueSensor,
    SpindleVibration,
    VibrationWrench,
    WrenchOnSensor,
)
from grinding.config import LoadScenario


def test_vibration_spectrum_has_the_spindle_harmonics():
    s = LoadScenario(overrides=["ft_sensor.vibration_force_N=[3.0, 1.0]"])
    omega = s.tool.spindle_rpm * 2 * math.pi / 60
    lever = s.tool.tool_length_m - s.tool.disc_thickness_m / 2
    dut = SpindleVibration(s)
    context = dut.CreateDefaultContext()
    rate, n = 10000.0, 30000  # 3 s at 10 kHz: a whole number of revolutions (550)
    t = np.arange(n) / rate
    samples = []
    for ti in t[:2000]:  # the C++ blocks against the plain function
        context.SetTime(ti)
        samples.append(dut.get_output_port().Eval(context))
    expected = np.array([VibrationWrench(ti, [3.0, 1.0], omega, lever) for ti in t])
    np.testing.assert_allclose(samples, expected[:2000], atol=1e-9)
    spectrum = np.abs(np.fft.rfft(expected[:, 3])) * 2 / n  # fx
    freqs = np.fft.rfftfreq(n, 1 / rate)
    f1 = omega / (2 * math.pi)
    assert f1 == pytest.approx(183.3, abs=0.1)
    for k, amplitude in ((1, 3.0), (2, 1.0)):
        band = np.abs(freqs - k * f1) < 2.0
        assert spectrum[band].max() == pytest.approx(amplitude, rel=0.05)
    assert spectrum[np.abs(freqs - 3 * f1) < 2.0].max() < 0.05
    # The moment is the force's about S through the lever; nothing along Sz.
    np.testing.assert_allclose(expected[:, 1], lever * expected[:, 3], atol=1e-12)
    np.testing.assert_allclose(expected[:, 0], -lever * expected[:, 4], atol=1e-12)
    assert np.all(expected[:, [2, 5]] == 0.0)


def test_the_sensor_feels_the_negative_of_the_reaction_on_the_tool():
    np.testing.assert_array_equal(WrenchOnSensor([0.1, 0.0, -0.2, 1.0, 2.0, -30.0]),
                                  [-0.1, 0.0, 0.2, -1.0, -2.0, 30.0])


def test_the_sensor_samples_its_weld_plus_the_noise_at_its_rate_and_holds_it():
    dut = ForceTorqueSensor(weld_joint_index=1, rate_hz=100.0)
    context = dut.CreateDefaultContext()
    reaction = [SpatialForce(np.zeros(3), np.zeros(3)),
                SpatialForce([0.0, 0.0, 0.5], [1.0, -2.0, 40.0])]  # the weld is joint 1
    dut.GetInputPort("reaction_forces").FixValue(context, reaction)
    noise = dut.GetInputPort("noise").FixValue(context, np.full(6, 0.25))
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(0.005)  # the tick of t = 0 sampled it
    expected = -np.array([0.0, 0.0, 0.5, 1.0, -2.0, 40.0]) + 0.25
    np.testing.assert_allclose(dut.GetOutputPort("wrench_S").Eval(context), expected)
    noise.GetMutableData().set_value(np.zeros(6))
    simulator.AdvanceTo(0.009)  # held until the next tick
    np.testing.assert_allclose(dut.GetOutputPort("wrench_S").Eval(context), expected)
    simulator.AdvanceTo(0.0101)
    np.testing.assert_allclose(dut.GetOutputPort("wrench_S").Eval(context), expected - 0.25)
