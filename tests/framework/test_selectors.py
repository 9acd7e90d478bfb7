"""grinding.framework.selectors: named slices, joins and memories as Drake's C++ blocks."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, ZeroOrderHold

from grinding.framework.selectors import (
    AddConcatenation,
    AddJoin,
    AddMemory,
    AddSelectors,
    ExportLawWithMemory,
)


def _Source(builder, value, name="source"):
    return builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(value, float))
                                  ).get_output_port()


def test_selectors_hand_out_consecutive_slices_and_keep_an_inf():
    builder = DiagramBuilder()
    source = _Source(builder, [1.0, math.inf, 3.0, 4.0, -5.0, 6.0])
    ports = AddSelectors(builder, source, (("a", 1), ("b", 3), ("c", 2)), prefix="true_")
    assert list(ports) == ["a", "b", "c"]
    for name, port in ports.items():
        builder.ExportOutput(port, name)
    dut = builder.Build()
    assert dut.GetSubsystemByName("true_y0_slices") is not None  # prefix + the port's name
    context = dut.CreateDefaultContext()
    np.testing.assert_array_equal(dut.GetOutputPort("a").Eval(context), [1.0])
    np.testing.assert_array_equal(dut.GetOutputPort("b").Eval(context), [math.inf, 3.0, 4.0])
    np.testing.assert_array_equal(dut.GetOutputPort("c").Eval(context), [-5.0, 6.0])


def test_selectors_whose_sizes_do_not_add_up_are_refused():
    builder = DiagramBuilder()
    source = _Source(builder, np.zeros(4))
    with pytest.raises(ValueError, match="add up to 5, the port 'y0' has 4"):
        AddSelectors(builder, source, (("a", 2), ("b", 3)))


def test_concatenation_joins_the_sources_in_order():
    builder = DiagramBuilder()
    first, second = _Source(builder, [1.0, 2.0], "s1"), _Source(builder, [-3.0], "s2")
    builder.ExportOutput(AddConcatenation(builder, [second, first], "joined"), "y")
    dut = builder.Build()
    np.testing.assert_array_equal(dut.GetOutputPort("y").Eval(dut.CreateDefaultContext()),
                                  [-3.0, 1.0, 2.0])


def test_a_join_names_its_inputs_by_the_layout_and_reads_them_in_order():
    builder = DiagramBuilder()
    selector, y = AddJoin(builder, (("q", 2), ("F", 1)), "inputs")
    for name in ("q", "F"):
        builder.ExportInput(selector.GetInputPort(name), name)
    builder.ExportOutput(y, "y")
    dut = builder.Build()
    context = dut.CreateDefaultContext()
    dut.GetInputPort("q").FixValue(context, [0.5, -0.5])
    dut.GetInputPort("F").FixValue(context, [7.0])
    assert y.size() == 3
    np.testing.assert_array_equal(dut.GetOutputPort("y").Eval(context), [0.5, -0.5, 7.0])


def _Memory(initial, period_s=0.1):
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("u", ConstantVectorSource([2.0, -1.0]))
    builder.ExportOutput(AddMemory(builder, source.get_output_port(), period_s, "memory",
                                   initial), "y")
    return builder.Build()


@pytest.mark.parametrize("initial, kind", [(None, ZeroOrderHold), ([0.0, 0.0], ZeroOrderHold),
                                           ([1.0, 3.0], LinearSystem)])
def test_a_memory_holds_initial_until_its_first_tick_then_the_sample(initial, kind):
    dut = _Memory(initial)
    assert isinstance(dut.GetSubsystemByName("memory"), kind)
    simulator = Simulator(dut)
    context = simulator.get_context()
    y = dut.GetOutputPort("y")
    np.testing.assert_array_equal(y.Eval(context), initial or [0.0, 0.0])  # before t = 0's tick
    simulator.AdvanceTo(0.05)
    np.testing.assert_array_equal(y.Eval(context), [2.0, -1.0])


@pytest.mark.parametrize("initial, match", [([1.0], r"shape \(1,\), expected \(2,\)"),
                                            ([1.0, math.inf], "must be finite")])
def test_a_memory_refuses_an_initial_of_the_wrong_shape_or_not_finite(initial, match):
    with pytest.raises(ValueError, match=f"memory 'memory': .*{match}"):
        _Memory(initial)


class _Accumulate(LeafSystem):
    """y = last + u (its whole output is what it remembers)."""

    def __init__(self, outputs=1):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", 2)
        self._last = self.DeclareVectorInputPort("last", 2)
        for i in range(outputs):
            self.DeclareVectorOutputPort(
                f"y{i}", 2, lambda c, out: out.SetFromVector(
                    self._last.Eval(c) + self._u.Eval(c)))


class _CountAndDouble(LeafSystem):
    """y = [count, 2 u]: the count (last count + 1) is the slice it remembers."""

    def __init__(self):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", 1)
        self._last = self.DeclareVectorInputPort("last", 1)
        self.DeclareVectorOutputPort("y", 2, lambda c, out: out.SetFromVector(
            [self._last.Eval(c)[0] + 1.0, 2.0 * self._u.Eval(c)[0]]))


def test_whole_output_memory_starts_at_initial_and_adds_a_tick_each_period():
    builder = DiagramBuilder()
    law = builder.AddNamedSystem("law", _Accumulate())
    ports = ExportLawWithMemory(builder, law, None, 0.1, initial=[1.0, 2.0])
    assert list(ports) == ["y0"]
    dut = builder.Build()
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == ["u"]
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("u").FixValue(context, [0.5, -1.0])
    y = dut.GetOutputPort("y0")
    np.testing.assert_array_equal(y.Eval(context), [1.5, 1.0])  # initial + u
    simulator.AdvanceTo(0.25)  # the samples of 0 and 0.1 and 0.2: three ticks
    np.testing.assert_allclose(y.Eval(context), [1.0 + 4 * 0.5, 2.0 - 4 * 1.0])


def test_whole_output_memory_needs_one_output_port():
    builder = DiagramBuilder()
    law = builder.AddNamedSystem("law", _Accumulate(outputs=2))
    with pytest.raises(ValueError, match="one output port"):
        ExportLawWithMemory(builder, law, None, 0.1)


def test_a_remembered_slice_is_fed_back_and_the_other_slices_exported():
    builder = DiagramBuilder()
    law = builder.AddNamedSystem("law", _CountAndDouble())
    ports = ExportLawWithMemory(builder, law, (("count", 1), ("doubled", 1)), 0.1,
                                memory="count")
    assert list(ports) == ["doubled"]  # the remembered slice is not exported
    dut = builder.Build()
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == \
        ["doubled"]
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("u").FixValue(context, [3.0])
    np.testing.assert_array_equal(dut.GetOutputPort("doubled").Eval(context), [6.0])
    simulator.AdvanceTo(0.25)  # three ticks: the count reads 4 (last 3 + 1) now
    law_context = law.GetMyContextFromRoot(context)
    assert law.GetOutputPort("y").Eval(law_context)[0] == 4.0
