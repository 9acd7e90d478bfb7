"""The measurements' guard (grinding.control.finite_guard): the last finite value."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator

from grinding.control.finite_guard import AllFinite, FiniteGuard


def test_finite_guard_passes_finite_values_and_holds_the_last_one():
    dut = FiniteGuard(3, 500.0, initial=[1.0, 2.0, 3.0])
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, [np.nan, 0.0, 0.0])
    np.testing.assert_array_equal(dut.get_output_port().Eval(context), [1.0, 2.0, 3.0])
    simulator = Simulator(dut, context)
    dut.get_input_port().FixValue(context, [4.0, 5.0, 6.0])
    simulator.Initialize()
    np.testing.assert_array_equal(dut.get_output_port().Eval(context), [4.0, 5.0, 6.0])
    simulator.AdvanceTo(0.001)  # the tick at 0 keeps it
    dut.get_input_port().FixValue(context, [np.inf, 0.0, 0.0])
    np.testing.assert_array_equal(dut.get_output_port().Eval(context), [4.0, 5.0, 6.0])
    simulator.AdvanceTo(0.01)  # held over the ticks, however long
    np.testing.assert_array_equal(dut.get_output_port().Eval(context), [4.0, 5.0, 6.0])
    dut.get_input_port().FixValue(context, [7.0, 8.0, 9.0])
    np.testing.assert_array_equal(dut.get_output_port().Eval(context), [7.0, 8.0, 9.0])


def test_all_finite_over_several_vectors():
    assert AllFinite([1.0, 2.0], (3.0,), [])
    assert not AllFinite([1.0], [math.nan])
    assert not AllFinite([-math.inf])
    assert AllFinite()
